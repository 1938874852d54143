"""An interactive 3-D view for notebooks (plotly): rotate, zoom, hover the PV names.

Optional: ``pip install "avoidopt[interactive]"`` (plotly).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from avoidopt.plot.figures import _box, _radii, _ray
from avoidopt.plot.surfaces import pv_surface


def view3d(record: dict[str, Any]):
    """A plotly figure of a result or episode record: PVs, paths and the terminal ray."""
    import plotly.graph_objects as go

    episode = record.get("kind") == "episode"
    if episode:
        f = record["flown"]
        x = np.column_stack([f[k] for k in ("xc", "yc", "zc", "gamma", "chi", "V")])
        paths = [("flown", x[:, :3], "royalblue", "solid")]
        t0 = record.get("trigger_time_s") or 0.0
    else:
        tr, ref = record["trajectory"], record["reference"]
        x = np.column_stack([tr[k] for k in ("xc", "yc", "zc", "gamma", "chi", "V")])
        xr = np.column_stack([ref[k] for k in ("xc", "yc", "zc")])
        paths = [("reference", xr, "grey", "solid"), ("avoidance", x[:, :3], "royalblue",
                                                      "solid"),
                 ("terminal ray", _ray(x[-1]), "royalblue", "dash")]
        t0 = 0.0
    pvs = record["prohibited_volumes"]
    lo, hi = _box(np.vstack([p for _, p, _, _ in paths]), pvs, _radii(pvs))
    fig = go.Figure()
    for pv in record["prohibited_volumes"]:
        X, Y, Z = pv_surface(pv, lo, hi, t0)
        fig.add_trace(go.Surface(x=X, y=Y, z=Z, opacity=0.35, showscale=False, name=pv["name"],
                                 colorscale=[[0, "firebrick"], [1, "firebrick"]],
                                 hovertemplate=pv["name"] + "<extra></extra>"))
    for name, p, color, dash in paths:
        fig.add_trace(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines", name=name,
                                   line={"color": color, "width": 5, "dash": dash}))
    fig.update_layout(scene={"xaxis_title": "x_c (m)", "yaxis_title": "y_c (m)",
                             "zaxis_title": "z_c (m)", "aspectmode": "data",
                             "xaxis": {"range": [lo[0], hi[0]]},
                             "yaxis": {"range": [lo[1], hi[1]]},
                             "zaxis": {"range": [lo[2], hi[2]]}},
                      title=record["scenario"]["name"], margin={"l": 0, "r": 0, "t": 40, "b": 0})
    return fig
