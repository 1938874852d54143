"""Prohibited-volume shapes, their canonical form, gauge, support function and polar set."""

from avoidopt.shapes.canonical import Atom, CanonicalPV, dual_order, norm_order
from avoidopt.shapes.kinds import Box, Cylinder, NormBall, Polytope, rotation
from avoidopt.shapes.polar import polar_max, ray_min_gauge, support

__all__ = [
    "Atom",
    "Box",
    "CanonicalPV",
    "Cylinder",
    "NormBall",
    "Polytope",
    "dual_order",
    "norm_order",
    "polar_max",
    "ray_min_gauge",
    "rotation",
    "support",
]
