"""The dense scaling table's case: a city in reach, one PV in the model, certified."""

from avoidopt.experiments.dense import _city, case


def test_a_city_of_a_hundred_in_reach_leaves_all_but_the_dome_out():
    assert len(_city(100)["prohibited_volumes"]) == 101
    row = case("city-100", 1)
    assert row["in_reach"] == 101 and row["in_model"] == 1 and row["rounds"] == 0
    assert row["status"] == "optimal" and row["certified"]


def test_an_episode_low_through_a_city_places_new_sets_in_slots():
    from avoidopt.experiments.dense import city_episode

    # at 100 m over roofs of up to 80 m the active set changes along the track: the new
    # set takes the model's slots, and the model is never built again
    row = city_episode(1000, 100.0, 8.4, deadline="iterations")
    assert row["cycles"] == 7 and row["slots"] == 4
    assert row["placements"] >= 1 and row["rebuilds"] == 0
