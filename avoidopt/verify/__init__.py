"""Independent verification of result records (shares no code with the optimiser)."""

from avoidopt.verify.certificate import certify, check_episode, check_record, flown_clearance_m
from avoidopt.verify.continuous import between_nodes
from avoidopt.verify.gauge import GAUGE_TOL, pv_gauge, ray_min_gauge

__all__ = ["GAUGE_TOL", "between_nodes", "certify", "check_episode", "check_record",
           "flown_clearance_m", "pv_gauge",
           "ray_min_gauge"]
