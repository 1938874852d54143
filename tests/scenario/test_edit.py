"""One spelling of an edit, in Python and in campaigns: nested, dotted, by index or by name."""

import pytest

from avoidopt.campaign.spec import changes_for
from avoidopt.errors import ScenarioError
from avoidopt.scenario import load_scenario, parse_scenario, scenario_with


def test_dotted_paths_by_index_and_by_name():
    sc = load_scenario("hemisphere")
    by_index = scenario_with(sc, {"prohibited_volumes.0.radius_m": 300.0})
    by_name = scenario_with(sc, {"prohibited_volumes.dome.radius_m": 300.0})
    assert by_index.prohibited_volumes[0].radius_m == by_name.prohibited_volumes[0].radius_m
    assert by_name.prohibited_volumes[0].radius_m == 300.0
    assert by_name.pvs[0].radius_m == pytest.approx(300.0)  # lowered again, not only the spec
    assert sc.prohibited_volumes[0].radius_m == 250.0  # the original is untouched


def test_nested_and_dotted_changes_mix():
    sc = scenario_with(load_scenario("hemisphere"),
                       {"horizon": {"N": 40}, "horizon.tf_s": 16.0,
                        "initial_state.V_mps": 120.0})
    assert (sc.horizon.N, sc.horizon.tf_s, sc.initial_state.V_mps) == (40, 16.0, 120.0)
    assert sc.horizon.integrator == "rk2"  # a nested change merges


@pytest.mark.parametrize(("change", "where", "why"), [
    ({"prohibited_volumes.tower.radius_m": 1.0}, "prohibited_volumes.tower",
     "no element named 'tower'"),
    ({"prohibited_volumes.2.radius_m": 1.0}, "prohibited_volumes.2", "the list has 1"),
    ({"horizon.N.x": 1}, "horizon.N", "not a mapping or list"),
    ({"prohibited_volumes.dome.radius": 1.0}, "prohibited_volumes", "radius"),
])
def test_a_path_that_names_nothing_is_an_input_error(change, where, why):
    with pytest.raises(ScenarioError) as err:
        scenario_with(load_scenario("hemisphere"), change)
    text = str(err.value)
    assert "hemisphere.yaml" in text and where in text and why in text


def test_campaigns_name_elements_the_same_way():
    base = load_scenario("four-cylinders-trap").model_dump(mode="json", exclude_none=True)
    data = changes_for({"prohibited_volumes.beyond.radius_m": 111.0,
                        "prohibited_volumes.0.radius_m": 99.0}, base)
    radii = {pv["name"]: pv["radius_m"] for pv in data["prohibited_volumes"]}
    assert radii["beyond"] == 111.0 and radii["ahead"] == 99.0
    assert base["prohibited_volumes"][3]["radius_m"] == 250.0  # a copy


def test_a_name_that_reads_as_another_index_is_ambiguous_and_odd_digits_are_names():
    sc = load_scenario("urban")
    names = [pv.name for pv in sc.prohibited_volumes]
    renamed = scenario_with(sc, {"prohibited_volumes.0.name": "1"})  # a PV named "1"
    with pytest.raises(ScenarioError, match="ambiguous"):
        scenario_with(renamed, {"prohibited_volumes.1.radius_m": 50.0})
    with pytest.raises(ScenarioError, match="no element named '²'"):
        scenario_with(sc, {"prohibited_volumes.².radius_m": 1.0})
    # the campaigns' field paths take the names the shipped scenarios use
    from avoidopt.campaign.spec import CampaignSpec

    mast = next(n for n in names if "-" in n)
    spec = CampaignSpec.model_validate({"base": "urban",
                                        "grid": {f"prohibited_volumes.{mast}.radius_m": [9.0]}})
    data = changes_for({f"prohibited_volumes.{mast}.radius_m": 9.0},
                       sc.model_dump(mode="json", exclude_none=True))
    assert list(spec.grid) == [f"prohibited_volumes.{mast}.radius_m"]
    assert next(p for p in data["prohibited_volumes"] if p["name"] == mast)["radius_m"] == 9.0


def test_an_edit_keeps_what_the_file_left_unset(tmp_path):
    """A terrain's reach counts the episode's duration only where the scenario has a
    simulation section: an edit wrote every default out, the section read as set, and the
    edited scene of a 2 km reach had the cells of 7 km (the ridge: 7,712 PVs -> 47,873)."""
    import numpy as np

    from tests.scenario.test_terrain import write_raster

    write_raster(tmp_path / "flat.tif", np.zeros((60, 60)), cell_m=300.0, west=-9000.0,
                 north=9000.0)
    (tmp_path / "flat.yaml").write_text(
        "initial_state: {zc_m: 60.0, V_mps: 130.0}\nterrain: {file: flat.tif}\n")
    sc = load_scenario(tmp_path / "flat.yaml")
    edited = scenario_with(sc, {"culling.rows_near_m": 40.0})
    assert edited.culling.rows_near_m == 40.0
    assert [pv.name for pv in edited.pvs] == [pv.name for pv in sc.pvs]
    assert "simulation" not in edited.model_fields_set
    longer = scenario_with(sc, {"simulation.duration_s": 30.0})
    assert len(longer.pvs) > len(sc.pvs)  # a section the edit sets is set


def test_an_episode_gets_the_terrain_of_its_whole_flight(tmp_path):
    """Without a simulation section a terrain is loaded for one horizon's flight; an
    episode (40 s by default) would fly on past them, over the coarse tiles only, and past
    the raster's edge (checked for the horizon's reach) over nothing. The loop refuses
    such a scenario with one line naming the key; ``for_episode`` loads the cells it
    needs."""
    import numpy as np

    import avoidopt
    from avoidopt.control.loop import Simulator
    from avoidopt.scenario import for_episode
    from tests.scenario.test_terrain import write_raster

    write_raster(tmp_path / "flat.tif", np.zeros((60, 60)), cell_m=300.0, west=-9000.0,
                 north=9000.0)
    (tmp_path / "flat.yaml").write_text(
        "initial_state: {zc_m: 60.0, V_mps: 130.0}\n"
        "terrain: {file: flat.tif, outside: {height_m: 0.0}}\n")
    sc = load_scenario(tmp_path / "flat.yaml")
    assert sc.terrain_flight_s == sc.horizon.tf_s
    with pytest.raises(ScenarioError, match=r"simulation\.duration_s: the terrain's cells "
                                            r"cover 20 s of flight, the episode and its last "
                                            r"horizon need 60 s"):
        Simulator(avoidopt.compile(sc))
    episode = for_episode(sc)
    assert episode.terrain_flight_s == 60.0 and len(episode.pvs) > len(sc.pvs)
    assert for_episode(episode) is episode
    assert load_scenario("hemisphere").terrain_flight_s == float("inf")
    # a reach of the user's is not reloaded: the episode is refused, naming it; read in
    # another folder than the raster's, an edit still finds the raster
    text = (tmp_path / "flat.yaml").read_text().replace("outside:", "reach_m: 3000.0, outside:")
    fixed = parse_scenario(text, "<text>", base_dir=tmp_path)
    assert fixed.terrain_flight_s == pytest.approx((3000.0 - 23.785) / (1.2 * 130.0))
    assert for_episode(fixed) is fixed
    with pytest.raises(ScenarioError, match=r"terrain\.reach_m: the terrain's cells cover "
                                            r"19\.07\d* s of flight.*: raise it"):
        Simulator(avoidopt.compile(fixed))
    wider = scenario_with(fixed, {"terrain.reach_m": 9500.0})
    assert wider.terrain_flight_s > 60.0 and len(wider.pvs) > len(fixed.pvs)
