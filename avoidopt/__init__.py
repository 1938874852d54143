"""avoidopt: aircraft avoidance trajectories by online optimisation.

Direct multiple shooting over a 3-DOF point-mass model, prohibited volumes handled through
dual variables in their polar sets, a terminal ray condition for infinite-horizon safety,
Ipopt through cyipopt.
"""

from avoidopt.problem import AvoidanceProblem, Solution, compile
from avoidopt.scenario import Scenario, load_scenario

__version__ = "0.1.0"

__all__ = ["AvoidanceProblem", "Scenario", "Solution", "__version__", "compile", "load_scenario"]
