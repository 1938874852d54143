"""The episode record: every cycle's solve and what the loop did with it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from avoidopt.control.plan import Flown, Plan
from avoidopt.scenario.simulation import Simulation
from avoidopt.solution import state_frame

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
