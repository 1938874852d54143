"""Aircraft data files (``models/*.yaml``): schema and resolution of built-in ids."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from avoidopt._resources import data_dir
from avoidopt.errors import AircraftError, Problem


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Aerodynamics(_Frozen):
    """Lift curve and parabolic drag polar."""

    cd0: float = Field(gt=0)
    """Zero-lift drag coefficient."""
    k_induced: float = Field(gt=0)
    """Induced-drag factor k in C_D = cd0 + k C_L^2."""
    cl0: float
    """Lift coefficient at zero angle of attack."""
    cl_alpha_per_rad: float = Field(gt=0)
    """Lift-curve slope (1/rad)."""
    cl_max: float = Field(gt=0)
    """Maximum lift coefficient, clean configuration."""


class Engine(_Frozen):
    """Turbofan data for the Bartel-Young maximum-thrust lapse model."""

    model: str
    """Engine designation, e.g. PW4056."""
    count: int = Field(ge=1)
    """Number of engines."""
    max_thrust_n: float = Field(gt=0)
    """Static sea-level maximum thrust per engine (N)."""
    bypass_ratio: float = Field(gt=0)
    """Engine bypass ratio."""


class Limits(_Frozen):
    """Airframe limits."""

    alpha_min_deg: float
    """Smallest angle of attack allowed (deg)."""
    alpha_max_deg: float
    """Largest angle of attack allowed (deg)."""
    vmo_kt: float = Field(gt=0)
    """Maximum operating calibrated airspeed (kt)."""
    mmo: float = Field(gt=0)
    """Maximum operating Mach number."""
    ceiling_m: float = Field(gt=0)
    """Service ceiling (m)."""


class AircraftData(_Frozen):
    """A point-mass aircraft model for the 3-DOF equations of motion."""

    id: str
    """Short identifier, e.g. ``b767-300``."""
    name: str
    """Human-readable name."""
    mass_kg: float = Field(gt=0)
    """Mass, constant over the horizon (kg)."""
    wing_area_m2: float = Field(gt=0)
    """Reference wing area (m^2)."""
    wing_span_m: float = Field(gt=0)
    """Wing span (m)."""
    aerodynamics: Aerodynamics
    """Lift and drag model."""
    engine: Engine
    """Engines."""
    limits: Limits
    """Airframe limits."""


def builtin_aircraft_ids() -> list[str]:
    """Ids of the aircraft models shipped with avoidopt."""
    return sorted(p.stem for p in data_dir("models").glob("*.yaml"))


def load_aircraft(ref: str | dict[str, Any],
                  base_dir: Path | None = None) -> AircraftData:
    """Load an aircraft by built-in id (``b767-300``), by path to a YAML file, or from data.

    Args:
        ref: Built-in id, ``openap:<type>``, a file path (relative paths are taken from
            ``base_dir``), or the aircraft data itself (a mapping, as an aircraft YAML file
            holds it).
        base_dir: Folder that relative file paths are resolved against.

    ``openap:<type>`` (``openap:<type>/<engine>``, or a mapping with an ``openap`` key)
    builds the model from OpenAP's data (:mod:`avoidopt.aircraft.from_openap`).

    Raises:
        AircraftError: Unknown id, unreadable file or invalid data.
    """
    from avoidopt.aircraft.from_openap import openap_model, parse_ref

    request = parse_ref(ref)
    if request is not None:
        code = str(request.pop("openap"))
        raw, _ = openap_model(code, **{k: v for k, v in request.items() if v is not None})
        path = Path(f"openap:{code}")
    elif isinstance(ref, dict):
        raw: Any = ref
        path = Path("<aircraft data>")
    else:
        path = data_dir("models") / f"{ref}.yaml"
        if not path.is_file():
            candidate = Path(ref)
            if not candidate.is_absolute() and base_dir is not None:
                candidate = base_dir / candidate
            if not (candidate.suffix in (".yaml", ".yml") and candidate.is_file()):
                known = ", ".join(builtin_aircraft_ids())
                raise AircraftError(
                    [Problem(str(ref), "", f"unknown aircraft {ref!r} (built-in: {known}; "
                             "or openap:<type>, for example openap:a320)")]
                )
            path = candidate
        try:
            raw = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as exc:
            raise AircraftError([Problem(str(path), "", f"cannot read aircraft file: {exc}")]
                                ) from exc
    try:
        return AircraftData.model_validate(raw)
    except ValidationError as exc:
        raise AircraftError(
            [
                Problem(str(path), ".".join(str(k) for k in e["loc"]), e["msg"])
                for e in exc.errors()
            ]
        ) from exc
