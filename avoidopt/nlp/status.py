"""Why Ipopt stopped: its return codes mapped to a :class:`Termination`.

This is one axis of a solve's outcome; whether the plan is safe is the other
(:class:`avoidopt.solution.Safety`).
"""

from __future__ import annotations

from enum import StrEnum


class Termination(StrEnum):
    """Why the solver stopped (a string: ``Termination.OPTIMAL == "optimal"``)."""

    OPTIMAL = "optimal"
    ACCEPTABLE = "acceptable"
    """Converged to the looser ``acceptable_*`` tolerances."""
    ITERATION_LIMIT = "iteration_limit"
    TIME_LIMIT = "time_limit"
    INFEASIBLE = "infeasible"
    """Locally infeasible (or restoration failed)."""
    STOPPED = "stopped"
    """Stopped by its caller (another guess of the same cycle found a plan first)."""
    ERROR = "error"

    @property
    def converged(self) -> bool:
        """Whether the point satisfies the constraints to the solver's tolerance."""
        return self in (Termination.OPTIMAL, Termination.ACCEPTABLE)


OPTIMAL, ACCEPTABLE = Termination.OPTIMAL, Termination.ACCEPTABLE
INFEASIBLE, ERROR = Termination.INFEASIBLE, Termination.ERROR
ITERATION_LIMIT, TIME_LIMIT = Termination.ITERATION_LIMIT, Termination.TIME_LIMIT
STOPPED = Termination.STOPPED

IPOPT_STATUS: dict[int, Termination] = {
    0: OPTIMAL,  # Solve_Succeeded
    1: ACCEPTABLE,  # Solved_To_Acceptable_Level
    2: INFEASIBLE,  # Infeasible_Problem_Detected
    3: ERROR,  # Search_Direction_Becomes_Too_Small
    4: ERROR,  # Diverging_Iterates
    5: STOPPED,  # User_Requested_Stop
    6: ACCEPTABLE,  # Feasible_Point_Found
    -1: ITERATION_LIMIT,  # Maximum_Iterations_Exceeded
    -2: INFEASIBLE,  # Restoration_Failed
    -3: ERROR,  # Error_In_Step_Computation
    -4: TIME_LIMIT,  # Maximum_CpuTime_Exceeded
    -5: TIME_LIMIT,  # Maximum_WallTime_Exceeded
    -10: ERROR,  # Not_Enough_Degrees_Of_Freedom
    -11: ERROR,  # Invalid_Problem_Definition
    -12: ERROR,  # Invalid_Option
    -13: ERROR,  # Invalid_Number_Detected
    -100: ERROR,  # Unrecoverable_Exception
    -101: ERROR,  # NonIpopt_Exception_Thrown
    -102: ERROR,  # Insufficient_Memory
    -199: ERROR,  # Internal_Error
}


def from_ipopt(code: int) -> Termination:
    """The termination of an Ipopt return code (``error`` for codes we do not know)."""
    return IPOPT_STATUS.get(int(code), ERROR)
