"""The figure of an encounter campaign: success rates, solve-time tails and clearances.

One panel each, per group of a grid field (``simulation.init`` by default):

* the share of safe episodes with its 95 % Wilson interval;
* the empirical CDFs of every cycle's solve wall time and of the same with its probe, on
  a log axis, with the deadline, so that the tail, not the median, is what the eye meets;
* the histogram of each episode's smallest clearance from the PVs (the verifier's lower
  bound on the flown samples' distance; below zero: inside).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from avoidopt.campaign.summary import cycle_walls, wilson
from avoidopt.plot.figures import pyplot


def _groups(rows: list[dict[str, Any]], field: str) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        out.setdefault(str(r.get(f"param:{field}")), []).append(r)
    return out


def campaign_figure(rows: list[dict[str, Any]], field: str = "simulation.init",
                    deadline_s: float | None = None, title: str = "") -> Any:
    """A matplotlib figure of episode rows (``mode: simulate``), grouped by ``field``."""
    plt = pyplot()
    if not rows or "safe" not in rows[0]:
        raise ValueError("not episode rows: campaign_figure needs a mode: simulate campaign")
    groups = _groups(rows, field)
    if deadline_s is None:
        deadline_s = rows[0].get("deadline_s")
    fig, (ax_safe, ax_cdf, ax_hist) = plt.subplots(1, 3, figsize=(16, 4.8),
                                                   layout="constrained")
    names = list(groups)
    lows = []
    for k, name in enumerate(names):
        rs = groups[name]
        safe = sum(bool(r.get("safe")) for r in rs)
        lo, hi = wilson(safe, len(rs))
        lows.append(lo)
        p = safe / len(rs)
        ax_safe.errorbar([k], [p], yerr=[[p - lo], [hi - p]], fmt="o", capsize=6, color=f"C{k}")
        ax_safe.annotate(f"{safe}/{len(rs)}", (k, p), textcoords="offset points",
                         xytext=(8, -4))
        for key, style, what in (("cycle_wall_s", "-", "cycle"), ("solve_wall_s", ":", "solve")):
            walls = np.sort([w for r in rs for w in cycle_walls(r, key)])
            if walls.size:
                ax_cdf.step(walls, np.arange(1, walls.size + 1) / walls.size, where="post",
                            color=f"C{k}", ls=style,
                            label=f"{name} {what} (p95 {np.percentile(walls, 95):.2f} s)")
        clear = [r["min_clearance_m"] for r in rs if r.get("min_clearance_m") is not None]
        if clear:
            ax_hist.hist(clear, bins=20, histtype="step", color=f"C{k}", label=name)
    ax_safe.set_xticks(range(len(names)), names)
    ax_safe.set_xlim(-0.5, len(names) - 0.5)  # room for the counts beside the points
    ax_safe.set_ylim(max(0.0, min(lows) - 0.05), 1.02)
    ax_safe.set_ylabel("safe episodes (95 % Wilson interval)")
    ax_safe.set_xlabel(field)
    ax_cdf.set_xscale("log")
    ax_cdf.set_xlabel("wall time (s): the cycle's solve (dotted), with its probe (solid)")
    ax_cdf.set_ylabel("share of cycles")
    ax_cdf.axhline(0.95, color="0.7", lw=0.8, ls=":")
    if deadline_s is not None:
        ax_cdf.axvline(deadline_s, color="k", lw=1, ls="--", label=f"deadline {deadline_s} s")
    ax_cdf.legend(fontsize=8, loc="lower right")
    ax_hist.axvline(0.0, color="r", lw=1, label="PV boundary")
    ax_hist.set_xlabel("smallest clearance of an episode (m)")
    ax_hist.set_ylabel("episodes")
    from matplotlib.ticker import MaxNLocator

    ax_hist.yaxis.set_major_locator(MaxNLocator(integer=True))  # whole episodes
    ax_hist.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def plot_campaign(results: str | Path, output: str | Path, field: str = "simulation.init",
                  deadline_s: float | None = None) -> Path:
    """Draw a campaign's ``results.parquet`` into ``output``; returns the image path."""
    import pyarrow.parquet as pq

    table = pq.read_table(results)
    meta = Path(results).with_name("campaign.json")  # the campaign's name, not the folder's
    try:
        spec = json.loads(meta.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        spec = {}
    if "safe" not in table.column_names:  # before --by: its default is an episodes' field
        mode = (spec.get("spec") or {}).get("mode", "solve") if isinstance(spec, dict) else "?"
        raise ValueError(f"{results}: the results of a mode: {mode} campaign; plot draws "
                         "episode campaigns (mode: simulate); avoidopt batch ... --summary "
                         "gives the others' answer")
    grid = sorted(c.removeprefix("param:") for c in table.column_names if c.startswith("param:"))
    if f"param:{field}" not in table.column_names:
        raise ValueError(f"--by {field}: not a field of this campaign's grid (it has "
                         f"{', '.join(grid) or 'none'})")
    rows = table.to_pylist()
    title = str(spec.get("name") or Path(results).parent.name) if isinstance(spec, dict) \
        else Path(results).parent.name
    fig = campaign_figure(rows, field, deadline_s, title=title)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    pyplot().close(fig)
    return output
