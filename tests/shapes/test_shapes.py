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
