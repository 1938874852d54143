"""``bench --backstop``'s rows come from the backstop the loop runs (no timing asserted)."""

from avoidopt.experiments.backstop_bench import _city, case
from avoidopt.scenario import validate_scenario


def test_a_city_row_counts_every_cycle_and_its_percentiles_are_ordered():
    sc = validate_scenario(_city(100), "<city-100>")
    row = case("city-100", sc, repeat=1)
    assert row["pvs"] == 100 and row["escapes"] == 8 and row["cycles"] == 17
    assert 0 < row["cycle_ms_p50"] <= row["cycle_ms_p95"] <= row["cycle_ms_max"]
    clears, of = row["cycles_with_a_clearing_escape"].split(" of ")
    assert int(of) == 17 and 0 <= int(clears) <= 17
