"""The dense scaling table's case: a city in reach, one PV in the model, certified."""

from avoidopt.experiments.dense import _city, case


def test_a_city_in_reach_leaves_all_but_the_dome_out():
    # a thousand: its record sums up the far PVs, and the row reads the record's own
    # certificate, on every PV (verifying the summarised record alone would fail)
    assert len(_city(1000)["prohibited_volumes"]) == 1001
    row = case("city-1000", 1)
    assert row["in_reach"] == 1001 and row["in_model"] == 1 and row["rounds"] == 0
    assert row["status"] == "optimal" and row["certified"]


def test_an_episode_low_through_a_city_places_new_sets_in_slots():
    from avoidopt.experiments.dense import city_episode

    # at 100 m over roofs of up to 80 m the active set changes along the track: the new
    # set takes the model's slots, and the model is never built again
    row = city_episode(1000, 100.0, 8.4, deadline="iterations")
    assert row["cycles"] == 7 and row["slots"] == 4
    assert row["placements"] >= 1 and row["rebuilds"] == 0
