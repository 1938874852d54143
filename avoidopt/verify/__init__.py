"""Independent verification of result records (shares no code with the optimiser)."""

from avoidopt.verify.certificate import (
    GAUGE_TOL,
    certify,
    check_episode,
    check_record,
    pv_gauge,
    ray_min_gauge,
)
from avoidopt.verify.continuous import between_nodes

__all__ = ["GAUGE_TOL", "between_nodes", "certify", "check_episode", "check_record", "pv_gauge",
           "ray_min_gauge"]
