"""A dense scene's record sums up the PVs far from its plan: what the verifier makes of that.

A record that summarises PVs (``pv_summary``, or the traces a summary leaves in its
certificate and culling) cannot be checked from itself: :func:`alone` fails it. With the
scenario every PV is rebuilt and checked; :func:`against_scenario` then requires that the
names the record does not list are exactly the summarised ones (count and SHA-256 of their
sorted names, JSON-encoded) and that the summary's claims hold by the verifier's own
distances: each summarised PV farther than the clearance plus ``near_m``, and
``closest_m`` no more than the least of them.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

CLAIM_TOL_M = 1e-3
"""Slack (m) on the summary's distance claims (two conic programs agree to far less)."""


def names_digest(names: list[str]) -> str:
    """SHA-256 (hex) of the sorted names as a JSON list (UTF-8): unambiguous for any name."""
    return hashlib.sha256(json.dumps(sorted(names), ensure_ascii=False).encode()).hexdigest()


def summarises(record: dict[str, Any]) -> bool:
    """Whether ``record`` says, anywhere, that it leaves PVs out (a summary or its traces)."""
    cert, culling = record.get("certificate"), record.get("culling")
    return ("pv_summary" in record
            or (isinstance(cert, dict) and bool(cert.get("summarised")))
            or (isinstance(culling, dict) and bool(culling.get("dropped_summarised"))))


def alone(record: dict[str, Any]) -> dict[str, Any]:
    """The ``summary`` part of a record checked without its scenario: it fails."""
    summary = record.get("pv_summary")
    count = summary.get("count") if isinstance(summary, dict) else None
    return {"pvs": count, "passed": False,
            "reason": "the record summarises PVs it does not hold: verify it with "
                      "--scenario, which checks every PV of the scene"}


def against_scenario(record: dict[str, Any], unlisted: list[str],
                     distance_m: dict[str, float], margin_m: float) -> dict[str, Any]:
    """The ``summary`` part with the scenario: ``unlisted`` are its PVs the record omits.

    ``distance_m``: the verifier's least distance (m) of each scenario PV to the plan.
    """
    summary = record.get("pv_summary")
    if not isinstance(summary, dict):
        return {"pvs": len(unlisted), "passed": not unlisted and not summarises(record),
                "reason": "" if not unlisted else "PVs missing from the record"}
    count = summary.get("count")
    same = (type(count) is int and count == len(unlisted)
            and summary.get("names_sha256") == names_digest(unlisted))
    near = summary.get("near_m")
    far = [n for n in unlisted if not (isinstance(near, int | float)
                                       and distance_m[n] >= margin_m + near - CLAIM_TOL_M)]
    closest = summary.get("closest_m")
    least = min((distance_m[n] for n in unlisted), default=float("inf"))
    closest_ok = isinstance(closest, int | float) and closest <= least + CLAIM_TOL_M
    why = [w for w, bad in (("the names or their count are not the scenario's", not same),
                            (f"{len(far)} summarised PV(s) nearer than claimed", far),
                            ("closest_m is more than the least distance", not closest_ok))
           if bad]
    return {"pvs": len(unlisted), "names_match": same, "nearer_than_claimed": far[:20],
            "passed": not why, "reason": "; ".join(why)}
