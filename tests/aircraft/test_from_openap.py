"""Aircraft built from OpenAP: every type loads, trims, flies the hemisphere and certifies."""

import warnings

import numpy as np
import pytest
import yaml
from openap import Thrust, prop

import avoidopt
from avoidopt.aircraft import trim_level
from avoidopt.aircraft.backend import numpy_backend
from avoidopt.aircraft.data import load_aircraft
from avoidopt.aircraft.dynamics import max_thrust_n
from avoidopt.aircraft.from_openap import openap_model
from avoidopt.errors import AircraftError
from avoidopt.records import build_record
from avoidopt.scenario import load_scenario, scenario_with
from avoidopt.verify import certify
from tests.conftest import ROOT

TYPES = prop.available_aircraft()
NO_VMO = {"glf6": 340.0}
"""Types OpenAP gives no VMO for, with the VMO (kt CAS) a user must supply."""


def _ref(code: str):
    return {"openap": code, "vmo_kt": NO_VMO[code]} if code in NO_VMO else f"openap:{code}"


def test_openap_knows_37_types_and_one_needs_its_vmo_given():
    assert len(TYPES) == 37
    with pytest.raises(AircraftError, match="gives no VMO"):
        load_aircraft("openap:glf6")
    with pytest.raises(AircraftError, match="OpenAP has no aircraft 'zz99'"):
        load_aircraft("openap:zz99")
    with pytest.raises(AircraftError, match="the type's options: .*CFM56-5B4"):
        load_aircraft("openap:a320/NOPE")


@pytest.mark.parametrize("code", TYPES)
def test_every_type_trims_and_flies_the_hemisphere_safely(code):
    ac = load_aircraft(_ref(code))
    alpha, throttle = trim_level(ac, 150.0, 130.0)
    assert ac.limits.alpha_min_deg < np.degrees(alpha) < ac.limits.alpha_max_deg
    assert 0.0 < throttle < 1.0
    sc = scenario_with(load_scenario("hemisphere"), {"aircraft": _ref(code)})
    sol = avoidopt.compile(sc).solve()
    assert sol.status == "optimal"
    cert = certify(build_record(sol))
    assert cert["passed"]
    # the clearance asked is half the wingspan (safety.margin_m default), and kept
    assert cert["clearance"]["pvs"]["dome"]["min_m"] >= ac.wing_span_m / 2 - 1e-3


def test_the_lapse_model_is_openaps_take_off_thrust_within_1_5_percent():
    """The paper's maximum-thrust lapse against OpenAP's own ``Thrust.takeoff``, every type,
    0-3,000 m and 60-200 m/s; against ``Thrust.climb`` it is 1.4-1.8 times larger (the
    take-off rating, as the paper's model is)."""
    bk = numpy_backend()
    Z, V = np.meshgrid(np.linspace(0.0, 3000.0, 7), np.linspace(60.0, 200.0, 8))
    worst = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for code in TYPES:
            ac = load_aircraft(_ref(code))
            theirs = Thrust(code, eng=ac.engine.model).takeoff(tas=V / 0.514444, alt=Z / 0.3048)
            worst = max(worst, float(np.max(np.abs(max_thrust_n(ac, Z, V, bk) - theirs)
                                            / theirs)))
    assert worst <= 0.015


def test_the_b767_from_openap_is_the_shipped_file_but_for_two_estimates():
    shipped = load_aircraft("b767-300").model_dump()
    built = load_aircraft("openap:b763/PW4056").model_dump()
    for group in ("aerodynamics", "engine", "limits"):
        for key, value in shipped[group].items():
            if (group, key) != ("aerodynamics", "cl_alpha_per_rad"):
                assert built[group][key] == value, (group, key)
    assert built["wing_area_m2"] == shipped["wing_area_m2"]
    assert built["wing_span_m"] == shipped["wing_span_m"]
    # the file's two estimates: mass 0.73 of the way from OEW to MTOW, not half way, and
    # a DATCOM slope of 4.7 where the formula here (span efficiency 0.95) gives 4.50
    assert built["mass_kg"] == 124350.0 and shipped["mass_kg"] == 140000.0
    assert abs(built["aerodynamics"]["cl_alpha_per_rad"] - 4.499) < 1e-3


def test_flaps_and_gear_add_drag_and_let_it_trim_slower():
    clean, _ = openap_model("a320")
    approach, _ = openap_model("a320", configuration="approach")
    landing, prov = openap_model("a320", configuration="landing")
    cd0 = [d["aerodynamics"]["cd0"] for d in (clean, approach, landing)]
    assert cd0[0] < cd0[1] < cd0[2] and "gear" in prov["aerodynamics.cd0"]
    assert landing["limits"]["vmo_kt"] == 170.0 and "VFE" in prov["limits.vmo_kt"]
    # at 75 m/s the clean wing needs more angle of attack than its limit; flaps do not
    alpha, _ = trim_level(load_aircraft(clean), 150.0, 75.0)
    assert np.degrees(alpha) > clean["limits"]["alpha_max_deg"]
    alpha, _ = trim_level(load_aircraft(landing), 150.0, 75.0)
    assert np.degrees(alpha) < landing["limits"]["alpha_max_deg"]


def test_the_printed_model_loads_back_as_itself(tmp_path):
    from typer.testing import CliRunner

    from avoidopt.cli import app

    res = CliRunner().invoke(app, ["aircraft", "openap:e190"])
    assert res.exit_code == 0 and "# OpenAP e190.yml wing.area" in res.output
    path = tmp_path / "e190.yaml"
    path.write_text(res.output)
    assert load_aircraft(str(path)) == load_aircraft("openap:e190")
    assert yaml.safe_load(res.output)["engine"]["model"] == "CF34-10E5"


def test_verify_with_the_scenario_recomputes_the_openap_aircraft(tmp_path):
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    path = tmp_path / "a320.yaml"
    path.write_text(text.replace("aircraft: b767-300", "aircraft: openap:a320"))
    record = build_record(avoidopt.compile(path).solve())
    assert certify(record, scenario=str(path))["passed"]
    # the B767's plan passed off as the A320's, the record's aircraft data doctored to
    # the A320's: the verifier's own A320 does not fly it (its discrete dynamics, every
    # state to 1e-6; over an interval of 0.4 s the positions alone stay within 6.3 cm)
    doctored = build_record(avoidopt.compile("hemisphere").solve())
    doctored["aircraft"] = record["aircraft"]
    cert = certify(doctored, scenario=str(path))
    assert not cert["passed"] and not cert["limits"]["dynamics"]["passed"]
