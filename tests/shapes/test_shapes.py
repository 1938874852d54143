import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from avoidopt.errors import ShapeError
from avoidopt.shapes import (
    Box,
    Cylinder,
    NormBall,
    Polytope,
    rotation,
    support,
)
from avoidopt.shapes.kinds import MIN_INRADIUS_M, chebyshev_center

angles = st.floats(-np.pi, np.pi)
sizes = st.floats(20.0, 400.0)
coords = st.floats(-800.0, 800.0)
# millimetre resolution: no denormal components that make a ray "nearly parallel" to 1e-116
mm = st.floats(-800.0, 800.0).map(lambda c: round(c, 3))
vec3 = st.tuples(mm, mm, mm).map(np.array)


@st.composite
def shapes(draw):
    kind = draw(st.sampled_from(["ball2", "ball1", "ballinf", "ballp", "box", "cyl", "fcyl",
                                 "poly"]))
    c = np.array(draw(st.tuples(coords, coords, st.floats(0, 300))))
    R = rotation(draw(angles), draw(angles), draw(angles))
    radii = np.array(draw(st.tuples(sizes, sizes, sizes)))
    if kind.startswith("ball"):
        p = {"ball2": 2.0, "ball1": 1.0, "ballinf": np.inf,
             "ballp": draw(st.floats(1.2, 6.0))}[kind]
        return NormBall(c, radii, p, R).canonical(kind)
    if kind == "box":
        return Box(c, radii, R).canonical(kind)
    if kind == "cyl":
        return Cylinder(c[:2], radii[0]).canonical(kind)
    if kind == "fcyl":
        return Cylinder(c[:2], radii[0], c[2], radii[1]).canonical(kind)
    n = draw(st.integers(5, 12))
    pts = np.array(draw(st.lists(st.tuples(coords, coords, coords), min_size=n, max_size=n)))
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(pts)
    except QhullError:
        return Box(c, radii, R).canonical("box")
    if hull.volume < 1e4:
        return Box(c, radii, R).canonical("box")
    return Polytope.from_vertices(pts[hull.vertices]).canonical(kind)


def test_hemisphere_gauge_and_support():
    pv = NormBall(np.array([0.0, 0.0, 0.0]), np.full(3, 250.0), kind="hemisphere").canonical("h")
    assert pv.gauge(np.array([250.0, 0, 0])) == pytest.approx(1.0)
    assert pv.gauge(np.array([0.0, 125.0, 0])) == pytest.approx(0.5)
    assert support(pv, np.array([0.0, 0.0, 2.0])) == pytest.approx(500.0)


def test_rotated_box_corners_on_boundary():
    R = rotation(np.radians(30), np.radians(10), np.radians(-5))
    size = np.array([120.0, 80.0, 300.0])
    c = np.array([100.0, 50.0, 150.0])
    pv = Box(c, size, R).canonical("b")
    for sx in (-1, 1):
        for sy in (-1, 1):
            corner = c + R @ (np.array([sx, sy, 1]) * size / 2)
            assert pv.gauge(corner) == pytest.approx(1.0)
    assert pv.gauge(c + R @ np.array([0, 0, 151.0])) > 1.0


def test_polytope_from_vertices_and_halfspaces_agree():
    V = np.array([[x, y, z] for x in (0, 100) for y in (0, 50) for z in (0, 200)], float)
    a = Polytope.from_vertices(V).canonical("a")
    A = np.vstack([np.eye(3), -np.eye(3)])
    b = np.array([100, 50, 200, 0, 0, 0], float)
    h = Polytope.from_halfspaces(A, b).canonical("h")
    rng = np.random.default_rng(1)
    pts = rng.uniform(-50, 250, (200, 3))
    assert np.array_equal(a.contains(pts), h.contains(pts))
    assert np.all(np.isclose(a.gauge(V), 1.0))


def test_finite_cylinder_is_disc_and_slab():
    pv = Cylinder(np.array([0.0, 0.0]), 100.0, 20.0, 300.0).canonical("c")
    assert [at.norm for at in pv.atoms] == ["2", "inf"]
    assert pv.center[2] == pytest.approx(170.0)
    assert pv.contains(np.array([50.0, 0, 100]))
    assert not pv.contains(np.array([50.0, 0, 330]))
    assert not pv.contains(np.array([50.0, 0, 10]))
    assert not pv.contains(np.array([101.0, 0, 100]))


def test_infinite_cylinder_is_unbounded_upwards():
    pv = Cylinder(np.array([0.0, 0.0]), 100.0).canonical("c")
    assert pv.contains(np.array([0.0, 0.0, 1e6]))
    assert support(pv, np.array([0.0, 0.0, 1.0])) == float("inf")


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: Polytope.from_vertices(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]])),
         "degenerate"),
        (lambda: Polytope.from_vertices(np.array(
            [[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10], [1, 1, 1.0]])), "not convex"),
        (lambda: Polytope.from_halfspaces(np.vstack([np.eye(3), -np.eye(3)]),
                                          np.ones(6), center_m=[5, 0, 0]), "not interior"),
        (lambda: Polytope.from_halfspaces(np.vstack([np.eye(3), -np.eye(3)]),
                                          np.array([1, 1, 1, -2, 0, 0.0])), "interior"),
        (lambda: NormBall(np.zeros(3), np.array([1.0, -1.0, 1.0])).canonical("x"), "> 0"),
        (lambda: Cylinder(np.zeros(2), 0.0).canonical("x"), "> 0"),
    ],
)
def test_bad_shapes_are_rejected(build, match):
    with pytest.raises(ShapeError, match=match):
        build()


@given(angles, angles, angles)
def test_rotation_is_yaw_after_pitch_after_roll(yaw, pitch, roll):
    def about(axis, a):
        c, s = np.cos(a), np.sin(a)
        i, j = [k for k in range(3) if k != axis]
        R = np.eye(3)
        R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        return R if axis != 1 else R.T  # about y the sine terms swap
    expected = about(2, yaw) @ about(1, pitch) @ about(0, roll)
    R = rotation(yaw, pitch, roll)
    assert np.allclose(R, expected, atol=1e-14)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-14)


@st.composite
def footprints(draw):
    """A convex footprint (its hull's vertices), at any aspect ratio, with a base and height."""
    from scipy.spatial import ConvexHull

    n = draw(st.integers(3, 12))
    scale = np.array(draw(st.tuples(st.floats(0.5, 300.0), st.floats(0.5, 300.0))))
    pts = np.array(draw(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
                                 min_size=n, max_size=n))) * scale
    try:
        hull = ConvexHull(pts)
    except Exception:  # collinear draws
        pts = np.array([[0.0, 0.0], [scale[0], 0.0], [0.0, scale[1]]])
        hull = ConvexHull(pts)
    return pts[hull.vertices], draw(st.floats(-10.0, 80.0)), draw(st.floats(1.0, 400.0))


@given(footprints())
def test_prism_built_in_the_plane_is_the_hull_of_its_corners(fp):
    # Polytope.extruded builds its faces from the 2-D hull; the 3-D hull of the prism's
    # corners (what it was built from before) must give the same faces, centre and radius
    F, base, h = fp
    V = np.vstack([np.column_stack([F, np.full(len(F), base)]),
                   np.column_stack([F, np.full(len(F), base + h)])])
    try:
        hull3 = Polytope.from_vertices(V, kind="prism")
    except ShapeError:
        try:
            prism = Polytope.extruded(F, base, h)
        except ShapeError:
            return  # both refuse
        # the 3-D hull refused what the plane construction keeps (Qhull's precision on a
        # thin or nearly collinear corner set): it must be a real prism, not a sliver
        _, inradius = chebyshev_center(prism.A, prism.b)
        assert inradius >= max(MIN_INRADIUS_M, 1e-6 * prism.radius_m)
        assert np.all(prism.b[:, None] + 1e-9 * (1.0 + np.abs(V).max()) >= prism.A @ V.T)
        return
    prism = Polytope.extruded(F, base, h)

    def planes(p):
        return sorted(map(tuple, np.round(np.hstack([p.A, p.b[:, None]]), 6)))

    assert planes(prism) == planes(hull3)
    assert np.allclose(prism.center_m, hull3.center_m)
    assert prism.radius_m == pytest.approx(hull3.radius_m, rel=1e-12)
    assert prism.top_m == pytest.approx(base + h)
    pts = np.random.default_rng(0).uniform(V.min(0) - 5, V.max(0) + 5, (100, 3))
    assert np.array_equal(prism.canonical("a").contains(pts), hull3.canonical("b").contains(pts))


def test_thin_prism_is_refused_and_a_collinear_footprint_too():
    sliver = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 1e-4], [0.0, 1e-4]])
    with pytest.raises(ShapeError, match="coplanar"):
        Polytope.extruded(sliver, 0.0, 50.0)
    with pytest.raises(ShapeError, match="degenerate"):
        Polytope.extruded(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), 0.0, 10.0)
    # a long thin (1 m x 400 m) but honest footprint is kept: its centre is 0.5 m deep
    long = np.array([[0.0, 0.0], [400.0, 0.0], [400.0, 1.0], [0.0, 1.0]])
    assert Polytope.extruded(long, 0.0, 30.0).radius_m > 200.0


def test_a_corner_on_an_edge_to_rounding_is_kept_and_one_inside_refused():
    # Qhull drops a corner on an edge (exactly, or 1e-13 m inside it after a rotation):
    # collinear, not a dent; the prism is the square's. A corner 0.1 mm in is a dent.
    a = 0.3
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    square = np.array([[0.0, 0.0], [40.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]])
    inward = R @ np.array([0.0, 1.0])
    plain = Polytope.extruded(square[[0, 2, 3, 4]], 0.0, 30.0)
    for F in (square, 1e5 + square @ R.T, 1e5 + square @ R.T + np.outer([0, 1, 0, 0, 0],
                                                                       1e-13 * inward)):
        prism = Polytope.extruded(F, 0.0, 30.0)
        assert len(prism.A) == 6  # four sides, roof and base
        if F is square:
            assert np.allclose(prism.A, plain.A) and np.allclose(prism.b, plain.b)
    dent = 1e5 + square @ R.T + np.outer([0, 1, 0, 0, 0], 1e-4 * inward)
    with pytest.raises(ShapeError, match=r"not convex: vertices \[1\] lie inside"):
        Polytope.extruded(dent, 0.0, 30.0)


def _outline(kind: str, t: float, s: float) -> list[tuple[float, float]]:
    """A unit-square building outline (counter-clockwise): arms ``t`` and bars ``s`` thick."""
    lo, hi = 0.5 - s / 2.0, 0.5 + s / 2.0
    xl, xr = 0.5 - t / 2.0, 0.5 + t / 2.0
    return {
        "H": [(0, 0), (t, 0), (t, lo), (1 - t, lo), (1 - t, 0), (1, 0), (1, 1), (1 - t, 1),
              (1 - t, hi), (t, hi), (t, 1), (0, 1)],
        "T": [(xl, 0), (xr, 0), (xr, 1 - s), (1, 1 - s), (1, 1), (0, 1), (0, 1 - s),
              (xl, 1 - s)],
        "E": [(0, 0), (1, 0), (1, s / 2), (t, s / 2), (t, lo), (1, lo), (1, hi), (t, hi),
              (t, 1 - s / 2), (1, 1 - s / 2), (1, 1), (0, 1)],
        "+": [(xl, 0), (xr, 0), (xr, lo), (1, lo), (1, hi), (xr, hi), (xr, 1), (xl, 1),
              (xl, hi), (0, hi), (0, lo), (xl, lo)],
        "L": [(0, 0), (1, 0), (1, s), (t, s), (t, 1), (0, 1)],
        "U": [(0, 0), (1, 0), (1, 1), (1 - t, 1), (1 - t, s), (t, s), (t, 1), (0, 1)],
    }[kind]


@st.composite
def buildings(draw):
    """An H, T, E, +, L or U footprint at any angle, 1 m to 500 m, up to 1e5 m out.

    Some edges carry extra corners along them (as OSM ways often do): after the rotation
    those are collinear only to rounding, as the T-junctions of the split are.
    """
    kind = draw(st.sampled_from("HTE+LU"))
    t, s = draw(st.floats(0.1, 0.4)), draw(st.floats(0.1, 0.3))
    size = draw(st.floats(1.0, 500.0))
    aspect = draw(st.floats(0.4, 2.5))
    a = draw(st.floats(0.0, 2 * np.pi))
    offset = np.array(draw(st.tuples(st.floats(-1e5, 1e5), st.floats(-1e5, 1e5))))
    uv = np.array(_outline(kind, t, s), float)
    ring = []
    for k, p in enumerate(uv):
        ring.append(p)
        q = uv[(k + 1) % len(uv)]
        if draw(st.booleans()):  # a corner part-way along the edge
            ring.append(p + draw(st.floats(0.1, 0.9)) * (q - p))
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    xy = offset + (np.array(ring) * [size, size * aspect]) @ R.T
    if np.all(np.abs(xy) <= [180.0, 90.0]):  # a small one there reads as degrees: moved
        xy = xy + [1e3, 0.0]
    return kind, xy


def _prism_outline(pv):
    """The footprint (shapely polygon) of a loaded prism, from its halfspace rows."""
    from scipy.spatial import ConvexHull, HalfspaceIntersection
    from shapely.geometry import Polygon

    (atom,) = pv.atoms
    side = atom.H[np.abs(atom.H[:, 2]) == 0.0, :2]  # H (p - c) <= 1 on the side faces
    d = HalfspaceIntersection(np.column_stack([side, -np.ones(len(side))]),
                              np.zeros(2)).intersections
    return Polygon(pv.center[:2] + d[ConvexHull(d).vertices])


@given(buildings())
def test_rotated_nonconvex_footprints_load_as_prisms_that_tile_them(building):
    # A T-junction of the convex split (or a corner along an edge) of a rotated footprint
    # lies on its piece's edge only to rounding: shapely's hull keeps it, Qhull's drops
    # it 1e-13 m inside; the prism must be built, not refused, and cover its piece
    import json
    import tempfile
    from pathlib import Path

    import shapely
    from shapely.geometry import Polygon

    from avoidopt.scenario import load_scenario
    from avoidopt.scenario.footprints import convex_pieces

    kind, xy = building
    ring = [list(map(float, p)) for p in xy] + [list(map(float, xy[0]))]
    feat = {"type": "Feature", "properties": {"name": "B", "height": 30},
            "geometry": {"type": "Polygon", "coordinates": [ring]}}
    scene = (Path(__file__).resolve().parents[2] / "scenarios" / "hemisphere.yaml").read_text()
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "b.geojson").write_text(json.dumps({"type": "FeatureCollection",
                                                      "features": [feat]}))
        Path(tmp, "s.yaml").write_text(scene + "footprints:\n  - {file: b.geojson, "
                                       "coordinates: local}\n")
        sc = load_scenario(Path(tmp, "s.yaml"))  # refused before: "vertex set is not convex"
    prisms = [pv for pv in sc.pvs if pv.name == "B" or pv.name.startswith("B/")]
    pieces = convex_pieces(Polygon(ring))  # as the loader splits it
    assert len(prisms) == len(pieces) and all(pv.kind == "prism" for pv in prisms)
    # shapely's overlays in a frame at the first corner on a grid of 1e-12 of the size:
    # GEOS's floating overlay of two outlines equal to rounding can lose one (area 0)
    o, grid = xy[0], 1e-12 * float(np.ptp(xy, axis=0).max())

    def local(geom):
        return shapely.transform(geom, lambda c: c - o)

    poly = local(Polygon(ring))
    outlines = [local(_prism_outline(pv)) for pv in prisms]
    for piece, outline in zip(map(local, pieces), outlines, strict=True):
        # the prism covers its piece: no shrinking beyond rounding
        assert shapely.difference(piece, outline, grid_size=grid).area <= 1e-9 * piece.area
    union = shapely.union_all(outlines, grid_size=grid)
    assert shapely.symmetric_difference(union, poly, grid_size=grid).area < 1e-9 * poly.area
    # and they do not overlap
    assert abs(sum(x.area for x in outlines) - poly.area) < 1e-9 * poly.area
