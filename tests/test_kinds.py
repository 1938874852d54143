"""The checklist for a PV kind, as a test (issue 50, item 6).

Every member of the scenario schema's PV union must have, in every room of the house:

* an example here (:data:`EXAMPLES`), loaded and solved with the others in one scene;
* a verifier part: the verifier's own region from the scenario text, made of
  :class:`~avoidopt.verify.parts.Part` objects, holding the same points as the
  optimiser's canonical PV;
* a record round trip: the record's atoms rebuild the same atoms (``make_atom``, with
  their params) and the verifier reads the same set from them;
* a polar-row proof case: each of its atom types in ``tests/ocp/test_polar.py``;
* a plot radius that holds the PV, and a figure that draws and names it.

``docs/guide/extending.md`` walks through the files a new kind touches.
"""

from __future__ import annotations

import json
from typing import get_args

import numpy as np
import pytest
import yaml
from pydantic import TypeAdapter

import avoidopt
from avoidopt.records import build_record
from avoidopt.scenario.volumes import PVSpec
from avoidopt.shapes import make_atom
from avoidopt.verify.parts import Part
from avoidopt.verify.regions import from_record, regions_of
from tests.ocp.test_polar import KINDS as POLAR_CASES

EXAMPLES = {
    "hemisphere": ["{name: dome, kind: hemisphere, center_m: [800, 260, 0], radius_m: 150}"],
    "ball": ["{name: ball, kind: ball, center_m: [1200, -260, 200], radii_m: [100, 80, 60], "
             "p: 3, yaw_deg: 20}"],
    "ellipsoid": ["{name: egg, kind: ellipsoid, center_m: [1600, 260, 200], "
                  "semi_axes_m: [120, 60, 40], yaw_deg: 30, pitch_deg: 10}"],
    "box": ["{name: box, kind: box, center_m: [2000, -260, 150], size_m: [80, 60, 100], "
            "yaw_deg: 30}"],
    "polytope": ["{name: rock, kind: polytope, vertices_m: [[2350, 200, 0], [2470, 220, 0], "
                 "[2400, 330, 0], [2410, 260, 160]]}"],
    "cylinder": ["{name: tank, kind: cylinder, center_xy_m: [400, -260], radius_m: 60, "
                 "height_m: 300}",
                 "{name: column, kind: cylinder, center_xy_m: [2800, 260], radius_m: 50}"],
    "prism": ["{name: hall, kind: prism, footprint_xy_m: [[2900, -350], [3050, -370], "
              "[3040, -230], [2920, -220]], height_m: 90}"],
    "capsule": ["{name: wire, kind: capsule, start_m: [1000, 170, 300], end_m: [1400, 450, 0], "
                "radius_m: 10}"],
}
"""One PV of each kind (two for the cylinder: finite and infinite), 100 m or more off the
path: in the scene and the figure's view, not in the way."""


def _union_kinds() -> set[str]:
    members = get_args(get_args(PVSpec)[0])
    return {get_args(m.model_fields["kind"].annotation)[0] for m in members}


def test_every_kind_of_the_schema_has_an_example():
    assert set(EXAMPLES) == _union_kinds()


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """Every example in one scenario, solved by the product: (scenario, record)."""
    path = tmp_path_factory.mktemp("kinds") / "kinds.yaml"
    pvs = "".join(f"  - {text}\n" for texts in EXAMPLES.values() for text in texts)
    path.write_text("name: kinds\ninitial_state: {xc_m: 0, zc_m: 150, V_mps: 130}\n"
                    "horizon: {N: 20, tf_s: 20}\nprohibited_volumes:\n" + pvs)
    sc = avoidopt.load_scenario(path)
    sol = avoidopt.compile(path).solve()
    assert sol.status == "optimal"
    return sc, json.loads(json.dumps(build_record(sol)))


def _names(kind: str) -> list[str]:
    return [yaml.safe_load(text)["name"] for text in EXAMPLES[kind]]


def _samples(pv, n: int = 3000) -> np.ndarray:
    """Points about the PV (within twice its radius, 300 m for an unbounded one), above ground."""
    scale = pv.radius_m if np.isfinite(pv.radius_m) else 300.0
    p = pv.center + np.random.default_rng(4).normal(scale=0.8 * scale, size=(n, 3))
    return p[p[:, 2] >= 0.0]


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_a_kind_has_a_verifier_part_that_holds_the_same_set(kind, scene):
    sc, _ = scene
    regions = {r.name: r for r in regions_of(sc)}
    for name in _names(kind):
        pv, region = {p.name: p for p in sc.pvs}[name], regions[name]
        assert region.parts and all(isinstance(part, Part) for part in region.parts)
        p = _samples(pv)
        excess = region.excess(p - region.ref)
        clear = np.abs(excess) > 1e-6 * max(1.0, float(np.abs(excess).max()))
        assert np.array_equal((excess < 0)[clear], pv.contains(p)[clear]), name


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_a_kind_round_trips_through_its_record(kind, scene):
    sc, rec = scene
    recorded = {pv["name"]: pv for pv in rec["prohibited_volumes"]}
    for name in _names(kind):
        pv, entry = {p.name: p for p in sc.pvs}[name], recorded[name]
        again = [make_atom(a["norm"], np.asarray(a["H"]), a.get("params")) for a in entry["atoms"]]
        assert [a.structure for a in again] == [a.structure for a in pv.atoms]
        p = _samples(pv)
        d = p - pv.center
        for a, b in zip(again, pv.atoms, strict=True):
            assert np.allclose(a.gauge(d), b.gauge(d), rtol=1e-12, atol=1e-15)
        region = from_record(entry)
        excess = region.excess(p - region.ref)
        clear = np.abs(excess) > 1e-6 * max(1.0, float(np.abs(excess).max()))
        assert np.array_equal((excess < 0)[clear], pv.contains(p)[clear]), name


def test_every_atom_type_has_a_polar_row_proof_case(scene):
    sc, _ = scene
    adapter = TypeAdapter(PVSpec)
    proven = {type(a) for text in POLAR_CASES.values()
              for a in adapter.validate_python(yaml.safe_load(text)).shape().canonical("s").atoms}
    for kind in EXAMPLES:
        for name in _names(kind):
            missing = {type(a) for a in {p.name: p for p in sc.pvs}[name].atoms} - proven
            assert not missing, f"{kind}: no polar-row proof case for {missing}"


@pytest.mark.parametrize("kind", sorted(EXAMPLES))
def test_a_kind_has_a_plot_radius_that_holds_it(kind, scene):
    """The record's radius_m is at least the farthest boundary point in any direction.

    Boundary distances ``1 / gauge(c + u)`` from the record's atoms (the verifier's gauge,
    which the figures draw with) along 20,000 random directions and along each atom
    row's own (a thin capsule's tip lies within 2 degrees of its axis, between the rows
    of any coarse grid); None only for an unbounded PV.
    """
    from avoidopt.verify import pv_gauge

    _, rec = scene
    recorded = {pv["name"]: pv for pv in rec["prohibited_volumes"]}
    u = np.random.default_rng(9).normal(size=(20000, 3))
    for name in _names(kind):
        entry = recorded[name]
        rows = np.vstack([np.asarray(a["H"], float) for a in entry["atoms"]])
        free = np.linalg.svd(rows)[2][np.linalg.matrix_rank(rows):]  # directions no row sees
        dirs = np.vstack([u, rows, -rows, free, -free])
        dirs /= np.linalg.norm(dirs, axis=1)[:, None]
        c = np.asarray(entry["center"])
        g = pv_gauge(entry, c + dirs)
        if entry["radius_m"] is None:
            assert np.any(g == 0.0), name  # some direction runs out to infinity
            continue
        assert np.all(g > 0.0) and (1.0 / g).max() <= entry["radius_m"] * (1 + 1e-9), name


def test_every_kind_is_drawn_and_named_in_a_figure(scene):
    from avoidopt.plot import plot_result, pv_surface
    from avoidopt.verify import pv_gauge

    _, rec = scene
    fig = plot_result(rec)
    labels = {t.get_text() for t in fig.axes[0].texts}
    assert labels == {name for kind in EXAMPLES for name in _names(kind)}
    for entry in rec["prohibited_volumes"]:  # each surface drawn on its PV's boundary
        c = np.asarray(entry["center"])
        lo, hi = c - 2e3, c + 2e3
        pts = np.column_stack([a.ravel() for a in pv_surface(entry, lo, hi)])
        free = np.all((pts > lo + 1e-6) & (pts < hi - 1e-6), axis=1)
        assert free.any() and np.allclose(pv_gauge(entry, pts[free]), 1.0, atol=1e-6)
