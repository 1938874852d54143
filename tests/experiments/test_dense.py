"""The dense scaling table's case: a city in reach, one PV in the model, certified."""

from avoidopt.experiments.dense import _city, case


def test_a_city_of_a_hundred_in_reach_leaves_all_but_the_dome_out():
    assert len(_city(100)["prohibited_volumes"]) == 101
    row = case("city-100", 1)
    assert row["in_reach"] == 101 and row["in_model"] == 1 and row["rounds"] == 0
    assert row["status"] == "optimal" and row["certified"]
