"""The episode record: every cycle's solve and what the loop did with it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from avoidopt.control.plan import Flown, Plan
from avoidopt.scenario.simulation import Simulation
from avoidopt.solution import state_frame
from avoidopt.verify.clearance import Clearance, Segments

CLOSEST_LISTED = 12
"""PVs listed by name in an episode's clearance; the rest are one line (count, nearest)."""
VERDICT_TOL_M = 0.05
"""The flown path is safe when it keeps the clearance asked less this (m): Ipopt's
constraint tolerance on the plans flown, in metres."""
VERDICT_REACH_M = 200.0
"""PVs within the clearance plus this (m) of the flown path are measured exactly."""

if TYPE_CHECKING:
    from avoidopt.problem import AvoidanceProblem


@dataclass
class Cycle:
    """One solve of the loop (times in s on the scene's clock)."""

    t: float
    plan_t0_s: float
    phase: str
    status: str
    iterations: int
    solve_s: float
    init: str
    time_to_entry_s: float | None = None
    threat_pv: str | None = None
    probe: dict[str, Any] | None = None
    action: str = ""
    message: str = ""
    """Ipopt's message when the solve did not give a feasible plan."""
    wall_s: float = 0.0
    """Wall time (s) of the cycle's solve, set-up and retry included."""
    cpu_s: float = 0.0
    """CPU time (s) the process had in that wall time, all its threads together, and the
    second-guess helper's where the loop waited for it: well below ``wall_s``, the
    machine gave the processor to something else (the cycle's lateness is then not the
    solve's). A Dask worker running several tasks at once in threads over-counts it."""
    late: bool = False
    """The cycle's solve had no answer (a plan, or a converged "no") before its deadline:
    nothing it found is flown."""
    adopted: bool = False
    """Its plan became the plan flown."""
    backstop: dict[str, Any] | None = None
    """The backstop's library from this cycle's plan start: the best escape, its
    clearance (m) and PV, how many escapes clear now and one cycle on, its wall time (s);
    ``engaged`` and ``why`` when it was flown."""

    def to_record(self) -> dict[str, Any]:
        """JSON form."""
        return dict(self.__dict__)


@dataclass
class Episode:
    """A simulated episode: what was flown, every solve, the triggers."""

    problem: AvoidanceProblem
    settings: Simulation
    init: str
    flown: Flown
    cycles: list[Cycle]
    triggers: list[dict[str, Any]]
    plans: list[Plan]
    wall_s: float
    second_guess: str = "none"
    """``process`` if a helper raced a second guess from the start, else ``none``."""
    second_guess_why: str = ""
    """Why (``simulation.second_guess``, or what :func:`~avoidopt.control.second.racing`
    found for ``auto``)."""
    clearance: dict[str, Any] | None = None
    """The flown path's clearance (m) from every PV, on its chords
    (:func:`flown_clearance`)."""
    startups: list[dict[str, Any]] = field(default_factory=list)
    """The start-up solves (``simulation.startup: helper``), as
    :attr:`~avoidopt.control.solves.CycleSolver.startups`."""
    pvs: tuple = ()
    """Every PV of the scene the episode was flown against (an edit from Python after it
    is not this episode's scene); empty: the problem's."""

    @property
    def scene_pvs(self) -> tuple:
        """The PVs the episode was flown against."""
        return self.pvs or self.problem.scene.pvs

    @property
    def trigger_time_s(self) -> float | None:
        """Time of the first trigger (s), or None."""
        return self.triggers[0]["t_s"] if self.triggers else None

    def to_dataframe(self, angles: str = "rad") -> Any:
        """The flown path as a pandas DataFrame, one row per sample, units in the names.

        The columns of :func:`~avoidopt.solution.state_frame` (``t_s`` on the scene's
        clock, the input flown), then ``mode`` (``pilot`` or ``override``) and
        ``tracking_error_m``.
        """
        frame = state_frame(self.flown.t, self.flown.x, self.flown.u, angles)
        frame["mode"] = self.flown.mode
        frame["tracking_error_m"] = self.flown.tracking_error_m
        return frame


def flown_clearance(clearance: Clearance, flown: Flown, margin_m: float) -> dict[str, Any]:
    """How close the flown path came to the PVs, in metres, on the chords between samples.

    Returns ``{"margin_m", "min_m", "pv", "t_s", "exact", "safe", "closest": [{"pv",
    "min_m", "t_s", "exact"}] (the :data:`CLOSEST_LISTED` nearest), "others": {"count",
    "min_m"}}``; ``safe`` when ``min_m >= margin_m - VERDICT_TOL_M``. A PV farther than
    the clearance plus :data:`VERDICT_REACH_M` is counted with that as its distance.
    """
    p = np.array(flown.x, float)[:, :3]
    t = np.asarray(flown.t, float)
    seg = Segments.path(p, t)
    reach = margin_m + VERDICT_REACH_M
    rows = [{"pv": clearance.names[r], "min_m": d, "t_s": float(seg.t_a[i]), "exact": ex}
            for r, d, i, ex in clearance.per_region(seg, reach)]
    top = rows[0] if rows else {"pv": None, "min_m": reach, "t_s": None, "exact": True}
    rest = rows[CLOSEST_LISTED:]
    return {"margin_m": float(margin_m), "min_m": float(top["min_m"]), "pv": top["pv"],
            "t_s": top["t_s"], "exact": bool(top["exact"]),
            "safe": bool(top["min_m"] >= margin_m - VERDICT_TOL_M),
            "closest": rows[:CLOSEST_LISTED],
            "others": {"count": len(clearance) - min(len(rows), CLOSEST_LISTED),
                       "min_m": float(rest[0]["min_m"]) if rest else float(reach)}}
