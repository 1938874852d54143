"""The canonical form of a prohibited volume (ARCHITECTURE.md section 2).

A PV is a centre ``c`` (m) and a list of atoms; the set is their intersection

    C = { p : gamma_k(p - c) <= 1 for every atom k },

with ``gamma_k(d) = ||H_k d||_q`` for a norm atom (q in 1, 2, inf or a general p > 1) or
``gamma_k(d) = max(0, max_r (H_k d)_r)`` for a halfspace block ``H_k d <= 1``. Rows of ``H``
are in 1/m. The gauge of the intersection is the largest atom gauge; a point lies outside the
interior of the PV iff its gauge is at least 1.

The polar set is ``C° = { sum_k H_k^T w_k : sum_k t_k <= 1, t_k >= 0, ||w_k||_{q*} <= t_k }``
(for a halfspace block ``w_k >= 0, 1^T w_k <= t_k``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from avoidopt.shapes.atoms import Atom


@dataclass(frozen=True)
class CanonicalPV:
    """A prohibited volume in canonical form: centre plus intersection of atoms.

    Attributes:
        name: Unique name within the scenario.
        kind: The shape it was lowered from (``hemisphere``, ``box``, ...).
        center: Centre (3,), in m; an interior point of the set.
        atoms: The atoms whose intersection is the set.
        velocity: Constant velocity of the centre (3,), in m/s (zero for a fixed PV).
        radius_m: Radius (m) of a ball about the centre that contains the PV (inf when
            the PV is unbounded or no bound is known).
        top_above_center_m: Height (m) of the PV's highest point above its centre, where
            known (inf: the bounding ball's radius); a moved PV keeps it, :attr:`highest_m`.
    """

    name: str
    kind: str
    center: np.ndarray
    atoms: tuple[Atom, ...]
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    radius_m: float = float("inf")
    top_above_center_m: float = float("inf")

    def __post_init__(self) -> None:
        for attr in ("center", "velocity"):
            v = np.asarray(getattr(self, attr), dtype=float).reshape(3)
            if not np.isfinite(v).all():
                raise ValueError(f"PV {self.name!r}: {attr} has non-finite entries")
            v.setflags(write=False)
            object.__setattr__(self, attr, v)
        if not self.atoms:
            raise ValueError(f"PV {self.name!r} has no atoms")
        object.__setattr__(self, "atoms", tuple(self.atoms))

    @cached_property
    def is_moving(self) -> bool:
        """Whether the PV has a non-zero velocity."""
        return bool(np.any(self.velocity != 0.0))

    def at(self, t_s: float) -> CanonicalPV:
        """The same PV with its centre where it is at time ``t_s`` (s)."""
        if not self.is_moving or t_s == 0.0:
            return self
        return replace(self, center=self.center + t_s * self.velocity)

    def gauge(self, p: np.ndarray, t_s: float | np.ndarray = 0.0) -> np.ndarray:
        """Gauge of positions ``p`` (..., 3) in m at times ``t_s`` (s); < 1 means inside.

        ``t_s`` is one time, or one per position.
        """
        t = np.asarray(t_s, dtype=float)[..., None]
        d = np.asarray(p, dtype=float) - (self.center + t * self.velocity)
        return np.max([a.gauge(d) for a in self.atoms], axis=0)

    def contains(self, p: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """Whether positions lie in the interior of the PV."""
        return self.gauge(p, t_s) < 1.0

    @property
    def is_single_smooth(self) -> bool:
        """One differentiable atom: the primal form ``||H d||^2 >= 1`` also applies."""
        return len(self.atoms) == 1 and self.atoms[0].is_smooth

    @cached_property
    def lipschitz(self) -> float:
        """A Lipschitz constant (1/m) of the gauge: |gauge(p) - gauge(q)| <= L ||p - q||."""
        return max(a.lipschitz for a in self.atoms)

    @cached_property
    def highest_m(self) -> float:
        """An altitude (m) no point of the PV (at rest, centre at ``center``) lies above."""
        top = self.top_above_center_m if np.isfinite(self.top_above_center_m) else self.radius_m
        return float(self.center[2] + top)

    @property
    def gauge_is_distance(self) -> bool:
        """Whether ``gauge(p) - 1 = L dist(p, C)`` outside: one round atom (ball, round cylinder).

        For such a PV the gauge form of a clearance, ``gauge >= 1 + L m``, is exact;
        for any other it asks for more than ``m`` (up to the PV's aspect ratio).
        """
        return len(self.atoms) == 1 and self.atoms[0].is_round

    @property
    def is_polyhedral(self) -> bool:
        """Whether every atom is a polyhedron (the support function is then an LP)."""
        return all(a.polyhedron() is not None for a in self.atoms)

    def distance_lower_bound_m(self, p: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """A lower bound (m) on the distance from positions ``p`` (..., 3) to the PV.

        The larger of the bounding-ball bound ``|p - c| - radius`` and the gauge bound
        ``(gauge(p) - 1) / L``; zero or less means the point may be inside.
        """
        c = self.center + t_s * self.velocity
        ball = np.linalg.norm(np.asarray(p, float) - c, axis=-1) - self.radius_m
        gauge = (self.gauge(p, t_s) - 1.0) / self.lipschitz
        return np.maximum(ball, gauge)

    def to_record(self) -> dict[str, Any]:
        """JSON form used in ``result.json``."""
        return {
            "name": self.name,
            "kind": self.kind,
            "center": self.center.tolist(),
            "velocity": self.velocity.tolist(),
            "atoms": [a.to_record() for a in self.atoms],
            # for figures (the view, what is near); the verifier bounds each PV its own way
            "radius_m": float(self.radius_m) if np.isfinite(self.radius_m) else None,
        }
