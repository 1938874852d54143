"""The scenario schema: frozen pydantic models, unknown keys forbidden, units in field names.

The scenario is here; its sections live in rooms of their own: the common ground
(:mod:`~avoidopt.scenario.fields`), the problem's sections
(:mod:`~avoidopt.scenario.sections`), the prohibited volumes
(:mod:`~avoidopt.scenario.volumes`) and the episode (:mod:`~avoidopt.scenario.simulation`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import Field, PrivateAttr, field_validator

from avoidopt.aircraft.data import AircraftData, load_aircraft
from avoidopt.scenario.fields import (
    INIT_NAMES,
    Frozen,
)
from avoidopt.scenario.sections import (
    Bounds,
    Cost,
    CullingOptions,
    Horizon,
    InitialInput,
    InitialState,
    Rates,
    Safety,
    Solver,
)
from avoidopt.scenario.simulation import (
    Simulation,
)
from avoidopt.scenario.terrain import TerrainImport
from avoidopt.scenario.volumes import (
    FootprintImport,
    PVSpec,
)
from avoidopt.shapes import CanonicalPV


class Scenario(Frozen):
    """One avoidance problem: aircraft, state, horizon, limits, cost, solver and PVs."""

    name: str | None = None
    """Scenario name; default the file stem."""
    description: str = ""
    """Free text."""
    aircraft: str | dict[str, Any] = "b767-300"
    """Built-in aircraft id, path to an aircraft YAML file (relative to the scenario), or
    the aircraft data itself (a mapping, as the file would hold it)."""
    initial_state: InitialState
    """State x(t0)."""
    initial_input: InitialInput = Field(default_factory=InitialInput)
    """Input u(t0)."""
    horizon: Horizon = Field(default_factory=Horizon)
    """Transcription."""
    bounds: Bounds = Field(default_factory=Bounds)
    """Bounds."""
    rates: Rates = Field(default_factory=Rates)
    """Rate limits."""
    cost: Cost = Field(default_factory=Cost)
    """Cost weights."""
    init: str = "reference"
    """Initial guess: one of :data:`INIT_NAMES` (``separating`` is the reference with the
    duals that separate its nodes), or a path to a previous ``result.json``."""
    solver: Solver = Field(default_factory=Solver)
    """NLP form and Ipopt options."""
    culling: CullingOptions = Field(default_factory=CullingOptions)
    """Culling of unreachable PVs."""
    safety: Safety = Field(default_factory=Safety)
    """Clearance between nodes and a safety margin."""
    prohibited_volumes: list[PVSpec] = Field(default_factory=list)
    """The prohibited volumes."""
    footprints: list[FootprintImport] = Field(default_factory=list)
    """PVs imported from building footprints (GeoJSON)."""
    terrain: TerrainImport | None = None
    """The ground from an elevation raster (:mod:`avoidopt.scenario.terrain`)."""
    simulation: Simulation = Field(default_factory=Simulation)
    """Receding-horizon episode settings (``avoidopt simulate``)."""

    _pvs: tuple[CanonicalPV, ...] = PrivateAttr(default=())
    _source: str = PrivateAttr(default="<input>")
    _aircraft: AircraftData | None = PrivateAttr(default=None)
    _name: str = PrivateAttr(default="scenario")
    _warnings: tuple = PrivateAttr(default=())
    _terrain_s: float = PrivateAttr(default=float("inf"))
    _base_dir: Path | None = PrivateAttr(default=None)

    @property
    def terrain_flight_s(self) -> float:
        """Flight time (s) from x(t0) the terrain's cells were loaded for (inf: no terrain).

        The horizon, plus the episode's duration where the file has a simulation section
        (:func:`avoidopt.scenario.loader.for_episode` loads more for an episode); with
        ``terrain.reach_m``, what the default reach would cover at that length.
        """
        return self._terrain_s

    @property
    def warnings(self) -> tuple:
        """Problems that did not stop loading (for example a footprint's convex hull)."""
        return self._warnings

    @property
    def aircraft_data(self) -> AircraftData:
        """The resolved aircraft model."""
        if self._aircraft is None:
            self._aircraft = load_aircraft(self.aircraft)
        return self._aircraft

    @property
    def label(self) -> str:
        """Scenario name, or the file stem it was loaded from."""
        return self.name or self._name

    @property
    def pvs(self) -> tuple[CanonicalPV, ...]:
        """The PVs in canonical form (lowered at load)."""
        return self._pvs

    @property
    def source(self) -> str:
        """File the scenario came from."""
        return self._source

    @field_validator("init")
    @classmethod
    def _init(cls, v: str) -> str:
        if v not in INIT_NAMES and not v.endswith(".json"):
            raise ValueError(f"init must be one of {', '.join(INIT_NAMES)} or a path to a "
                             "result .json file")
        return v
