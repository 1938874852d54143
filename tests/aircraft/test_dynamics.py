import numpy as np
import pytest
from scipy.integrate import solve_ivp

from avoidopt.aircraft import atmosphere as isa
from avoidopt.aircraft import f, load_aircraft, simulate_held, trim, trim_level
from avoidopt.aircraft.backend import casadi_backend, numpy_backend, pyomo_backend
from avoidopt.aircraft.dynamics import lift_drag_n, max_thrust_n

AC = load_aircraft("b767-300")
NP = numpy_backend()


@pytest.mark.parametrize(
    "z, T, p, rho",
    [(0.0, 288.15, 101325.0, 1.2250), (1000.0, 281.65, 89874.6, 1.1117),
     (5000.0, 255.65, 54019.9, 0.7361), (11000.0, 216.65, 22632.1, 0.3639)],
)
def test_isa_table(z, T, p, rho):
    # values of the ICAO standard atmosphere table
    assert isa.temperature_K(z) == pytest.approx(T, abs=1e-6)
    assert isa.pressure_ratio(z) * isa.P0_PA == pytest.approx(p, rel=2e-4)
    assert isa.density_kgpm3(z) == pytest.approx(rho, rel=5e-4)


@pytest.mark.parametrize("z_m, V_mps", [(0.0, 100.0), (300.0, 140.0), (3000.0, 180.0)])
def test_thrust_matches_openap(z_m, V_mps):
    openap = pytest.importorskip("openap")
    # OpenAP's take-off rating takes the Mach number at sea level; ours uses the local speed
    # of sound, so hand OpenAP the airspeed with the same Mach number at sea level.
    mach = V_mps / isa.speed_of_sound_mps(z_m, np.sqrt)
    tas_kt = mach * isa.speed_of_sound_mps(0.0, np.sqrt) / 0.514444
    ref = openap.Thrust("B763", "PW4056").takeoff(tas=tas_kt, alt=z_m / 0.3048)
    assert max_thrust_n(AC, z_m, V_mps, NP) == pytest.approx(float(ref), rel=5e-3)


def test_static_thrust_is_two_engines():
    assert max_thrust_n(AC, 0.0, 0.0, NP) == pytest.approx(2 * 249100.0 * 0.9999, rel=1e-3)


def test_trim_point_is_steady_and_physical():
    alpha, throttle = trim_level(AC, 300.0, 140.0)
    x = np.array([0, 0, 300.0, 0, 0, 140.0])
    d = f(AC, x, [alpha, 0.0, throttle], NP)
    assert abs(d[3]) < 1e-9 and abs(d[5]) < 1e-9 and abs(d[4]) < 1e-12
    # hand check: lift carries the weight, thrust balances drag
    L, D = lift_drag_n(AC, 300.0, 140.0, alpha)
    T = throttle * max_thrust_n(AC, 300.0, 140.0, NP)
    W = AC.mass_kg * isa.G0_MPS2
    assert L + T * np.sin(alpha) == pytest.approx(W, rel=1e-9)
    assert T * np.cos(alpha) == pytest.approx(D, rel=1e-9)
    assert 0.0 < np.degrees(alpha) < 6.0 and 0.1 < throttle < 0.5


def test_banked_trim_needs_more_lift():
    a0, t0 = trim_level(AC, 300.0, 140.0)
    a1, t1 = trim(AC, np.array([0, 0, 300.0, 0, 0, 140.0]), np.radians(20.0))
    assert a1 > a0 and t1 > t0


def test_trim_agrees_with_scipys_root_finder_where_each_finds_one():
    from scipy.optimize import fsolve

    found, none = 0, 0
    for z_m in (0.0, 3000.0, 10000.0):
        for V_mps in (40.0, 90.0, 130.0, 260.0):
            for gamma_rad in (-0.1, 0.0, 0.1):
                for mu_deg in (0.0, 30.0, 80.0):
                    x = np.array([0.0, 0.0, z_m, gamma_rad, 0.0, V_mps])
                    mu = np.radians(mu_deg)
                    ref, _, ier, _ = fsolve(lambda v, x=x, mu=mu: [
                        f(AC, x, [v[0], mu, v[1]], NP)[i] for i in (3, 5)], [0.05, 0.3],
                        full_output=True, xtol=1e-13)
                    exists = ier == 1 and 0.0 <= ref[1] <= 1.0
                    if not exists:
                        with pytest.raises(ValueError, match="no trim"):
                            trim(AC, x, mu)
                        none += 1
                        continue
                    assert trim(AC, x, mu) == pytest.approx(tuple(ref), abs=1e-10)
                    found += 1
    assert found > 20 and none > 20  # both kinds of case were met


def test_trim_fails_loudly_when_impossible():
    with pytest.raises(ValueError):
        trim(AC, np.array([0, 0, 300.0, 0, 0, 60.0]), np.radians(60.0))


def test_rk4_matches_scipy_integration():
    x0 = np.array([0.0, 0.0, 500.0, 0.05, 0.1, 150.0])
    u = np.array([0.06, np.radians(15.0), 0.6])
    sol = solve_ivp(lambda t, x: f(AC, x, u, NP), (0, 20.0), x0, rtol=1e-11, atol=1e-9)
    xs = simulate_held(AC, x0, np.tile(u, (200, 1)), 0.1, "rk4")
    assert np.allclose(xs[-1], sol.y[:, -1], rtol=1e-7, atol=1e-4)


@pytest.mark.parametrize("method, order", [("euler", 1), ("rk2", 2), ("rk4", 4)])
def test_integrator_order(method, order):
    x0 = np.array([0.0, 0.0, 500.0, 0.05, 0.1, 150.0])
    u = np.array([0.08, np.radians(20.0), 0.8])
    exact = solve_ivp(lambda t, x: f(AC, x, u, NP), (0, 20.0), x0, rtol=1e-12, atol=1e-10).y[:, -1]
    errs = [np.abs(simulate_held(AC, x0, np.tile(u, (n, 1)), 20.0 / n, method)[-1] - exact).max()
            for n in (25, 50)]
    assert errs[0] / errs[1] == pytest.approx(2.0**order, rel=0.25)


def test_backends_agree():
    ca = pytest.importorskip("casadi")
    x = [10.0, 20.0, 400.0, 0.03, 0.2, 145.0]
    u = [0.05, 0.2, 0.5]
    ref = f(AC, x, u, NP)
    xs, us = ca.SX.sym("x", 6), ca.SX.sym("u", 3)
    fn = ca.Function("f", [xs, us], [ca.vertcat(*f(AC, ca.vertsplit(xs), ca.vertsplit(us),
                                                    casadi_backend()))])
    assert np.allclose(np.asarray(fn(x, u)).ravel(), ref, rtol=1e-12)
    import pyomo.environ as pyo

    got = [pyo.value(e) for e in f(AC, x, u, pyomo_backend())]
    assert np.allclose(got, ref, rtol=1e-12)
