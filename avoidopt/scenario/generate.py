"""Generated scenes for benchmarks and tests (plain scenario data, validated like a file)."""

from __future__ import annotations

from typing import Any

import numpy as np


def city_grid(nx: int, ny: int, spacing_m: float = 150.0,
              origin_m: tuple[float, float] = (0.0, 0.0),
              size_m: tuple[float, float] = (60.0, 60.0),
              height_m: tuple[float, float] = (40.0, 160.0),
              seed: int = 0) -> list[dict[str, Any]]:
    """A grid of ``nx * ny`` box buildings with seeded random heights and yaw.

    Args:
        nx: Buildings along x.
        ny: Buildings along y.
        spacing_m: Distance between neighbouring building centres (m).
        origin_m: Centre of the first building (m).
        size_m: Footprint edge lengths (m).
        height_m: Range of building heights (m).
        seed: Random seed.

    Returns:
        A list of PV entries for a scenario's ``prohibited_volumes``.
    """
    rng = np.random.default_rng(seed)
    pvs = []
    for i in range(nx):
        for j in range(ny):
            h = float(rng.uniform(*height_m))
            pvs.append({
                "name": f"b{i:03d}-{j:03d}",
                "kind": "box",
                "center_m": [origin_m[0] + i * spacing_m, origin_m[1] + j * spacing_m, h / 2],
                "size_m": [size_m[0], size_m[1], h],
                "yaw_deg": float(rng.uniform(0.0, 90.0)),
            })
    return pvs
