"""Records of dense scenes: the PVs near the plan in full, the rest summarised.

A record of a district lists thousands of buildings the plan passes kilometres from
(a 5,114-prism district: 11 MB, most of it their shapes and their entries in the
certificate). Above :data:`FULL_PVS` PVs in the scene, a record keeps in full the PVs in
the model and those the plan's nodes, chords or terminal ray come within the clearance
plus :data:`NEAR_M` of (:func:`~avoidopt.ocp.culling.near_misses`, a lower bound on the
distance: none nearer is left out). Of the others it keeps a summary (``pv_summary``):
their count, the SHA-256 of their sorted names (a JSON list; terrain cells are only
counted, in ``terrain_cells``), their least node gauge and
the least distance the certificate found to any of them (``closest_m``).
Every per-PV table of the certificate (computed before, on every PV) keeps the listed PVs;
``certificate.summarised`` sums up the others, table by table (count, least value,
whether all passed).

The record alone no longer holds every PV, so ``avoidopt verify`` of it alone does not
pass: it says so and asks for the scenario. ``verify --scenario`` rebuilds every PV from
the scenario file, checks each against the plan, and checks that the names it does not
find listed are exactly the summarised ones (count and hash), and that the summary's
claims hold by its own distances (:mod:`avoidopt.verify.summary`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from typing import Any

from avoidopt.scenario.terrain import PREFIX  # terrain cells: counted, the raster judges them

FULL_PVS = 500
"""Scenes with at most this many PVs are recorded in full."""
NEAR_M = 100.0
"""PVs within the clearance plus this (m) of the plan are listed in full."""


def names_sha256(names: Iterable[str]) -> str:
    """SHA-256 (hex) of the sorted names as a JSON list (UTF-8): unambiguous for any name."""
    return hashlib.sha256(json.dumps(sorted(names), ensure_ascii=False).encode()).hexdigest()


def _split(table: dict[str, Any], keep: set[str], value: str
           ) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """``table``'s entries of ``keep`` (``name #k`` too), and a sum of the rest.

    ``value``: the entries' number whose least the sum keeps (``min_m``, ``min_gauge``).
    """
    # a namesake's result is kept as "name #2" (a name may hold " #" itself)
    listed = {k: v for k, v in table.items() if k in keep or k.rsplit(" #", 1)[0] in keep}
    rest = [v for k, v in table.items() if k not in listed]
    if not rest:
        return listed, None
    return listed, {"count": len(rest), value: min(float(v[value]) for v in rest),
                    "passed": all(bool(v.get("passed", True)) for v in rest)}


def summarise(record: dict[str, Any], keep: set[str]) -> dict[str, Any]:
    """``record`` with only the PVs named in ``keep`` in full (in place; returned).

    Its certificate must have been computed on every PV already.
    """
    pvs = record["prohibited_volumes"]
    left = [pv for pv in pvs if pv["name"] not in keep]
    if not left:
        return record
    record["prohibited_volumes"] = [pv for pv in pvs if pv["name"] in keep]
    # terrain cells are the terrain part's to judge (from the raster): counted apart
    cells = [pv for pv in left if pv["name"].startswith(PREFIX)]
    named = [pv for pv in left if not pv["name"].startswith(PREFIX)]
    record["pv_summary"] = {
        "count": len(named), "names_sha256": names_sha256(pv["name"] for pv in named),
        "terrain_cells": len(cells),
        "near_m": NEAR_M,
        "min_gauge": min(float(pv["min_gauge"]) for pv in left),
        "why": (f"farther than the clearance plus {NEAR_M:g} m from the plan's nodes, chords "
                "and terminal ray (a lower bound); every one was certified, and "
                "`avoidopt verify --scenario` checks every one again")}
    culling = record.get("culling")
    if culling:
        dropped = culling["dropped"]
        culling["dropped"] = [d for d in dropped if d["name"] in keep]
        culling["dropped_summarised"] = len(dropped) - len(culling["dropped"])
    cert = record.get("certificate") or {}
    summed: dict[str, Any] = {}
    for part, value in (("nodes", "min_gauge"), ("terminal_ray", "min_gauge"),
                        ("clearance", "min_m"), ("between_nodes", "min_gauge")):
        whole = part in ("clearance", "between_nodes")  # their per-PV table is "pvs"
        table = (cert.get(part) or {}).get("pvs") if whole else cert.get(part)
        if table is None:
            continue
        listed, summed[part] = _split(table, keep, value)
        if whole:
            cert[part]["pvs"] = listed
        else:
            cert[part] = listed
    if cert:
        cert["summarised"] = summed
    if summed.get("clearance"):  # the certificate's least distance to any of them
        record["pv_summary"]["closest_m"] = summed["clearance"]["min_m"]
    return record
