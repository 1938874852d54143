"""Prohibited-volume shapes, their canonical form, gauge, support function and polar set."""

from avoidopt.shapes.atoms import (
    Atom,
    HalfspaceAtom,
    HalfspacePolar,
    InfNormAtom,
    InfNormPolar,
    OneNormAtom,
    OneNormPolar,
    PNormAtom,
    PNormPolar,
    PolarBlock,
    TwoNormAtom,
    TwoNormPolar,
    dual_order,
    make_atom,
    norm_atom,
)
from avoidopt.shapes.canonical import CanonicalPV
from avoidopt.shapes.capsule import Capsule, CapsuleAtom, CapsulePolar
from avoidopt.shapes.kinds import Box, Cylinder, NormBall, Polytope, rotation
from avoidopt.shapes.polar import polar_blocks, polar_max, ray_min_gauge, support

__all__ = [
    "Atom",
    "Box",
    "CanonicalPV",
    "Capsule",
    "CapsuleAtom",
    "CapsulePolar",
    "Cylinder",
    "HalfspaceAtom",
    "HalfspacePolar",
    "InfNormAtom",
    "InfNormPolar",
    "NormBall",
    "OneNormAtom",
    "OneNormPolar",
    "PNormAtom",
    "PNormPolar",
    "PolarBlock",
    "Polytope",
    "TwoNormAtom",
    "TwoNormPolar",
    "dual_order",
    "make_atom",
    "norm_atom",
    "polar_blocks",
    "polar_max",
    "ray_min_gauge",
    "rotation",
    "support",
]
