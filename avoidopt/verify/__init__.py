"""Independent verification of result records (shares no code with the optimiser)."""

from avoidopt.verify.certificate import GAUGE_TOL, check_record, pv_gauge, ray_min_gauge

__all__ = ["GAUGE_TOL", "check_record", "pv_gauge", "ray_min_gauge"]
