"""Surfaces of prohibited volumes for drawing, from their canonical record alone.

Every PV is convex with its centre inside, so its boundary in direction ``d`` from the
centre is at distance ``1 / gauge(c + d)`` (unit ``d``); directions in which the PV is
unbounded (gauge 0) are cut at the box being drawn.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from avoidopt.verify.gauge import pv_gauge


def pv_surface(pv: dict[str, Any], box_lo: np.ndarray, box_hi: np.ndarray, t_s: float = 0.0,
               n_theta: int = 36, n_phi: int = 60) -> tuple[np.ndarray, ...]:
    """Mesh ``(X, Y, Z)`` (n_theta x n_phi) of a recorded PV's boundary, cut at the box.

    Args:
        pv: A PV of ``result.json`` (``center``, ``velocity``, ``atoms``).
        box_lo: Lower corner of the drawn box (m).
        box_hi: Upper corner of the drawn box (m).
        t_s: Time (s) at which a moving PV is drawn.
        n_theta: Polar-angle samples.
        n_phi: Azimuth samples.
    """
    c = np.asarray(pv["center"], float) + t_s * np.asarray(pv.get("velocity", [0, 0, 0]), float)
    theta = np.linspace(0.0, np.pi, n_theta)
    phi = np.linspace(0.0, 2 * np.pi, n_phi)
    T, P = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1)
    g = pv_gauge(pv, c + d.reshape(-1, 3), t_s).reshape(T.shape)
    with np.errstate(divide="ignore"):
        r = np.where(g > 0, 1.0 / g, np.inf)
    # the largest r that keeps c + r d inside the box, per direction
    lo, hi = np.asarray(box_lo, float), np.asarray(box_hi, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        to_hi = np.where(d > 0, (hi - c) / d, np.inf)
        to_lo = np.where(d < 0, (lo - c) / d, np.inf)
    r_box = np.maximum(np.min(np.minimum(to_hi, to_lo), axis=-1), 0.0)
    r = np.minimum(r, r_box)
    pts = c + r[..., None] * d
    return pts[..., 0], pts[..., 1], pts[..., 2]
