"""Campaigns: expansion, resumable runs on a process pool and on Dask, bad cases as rows."""

import json

import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from avoidopt.campaign import expand, load_campaign, run_campaign
from avoidopt.campaign.run import Base, crowded_helpers
from avoidopt.campaign.spec import CampaignSpec, changes_for
from avoidopt.cli import app
from avoidopt.errors import ScenarioError
from tests.conftest import ROOT

runner = CliRunner()


def _campaign(tmp_path, **extra):
    spec = {"name": "tiny", "base": str(ROOT / "scenarios" / "hemisphere.yaml"),
            "grid": {"initial_state.chi_deg": [-2.0, 2.0]},
            "samples": {"count": 2, "seed": 3,
                        "fields": {"initial_state.yc_m": {"uniform": [-20.0, 20.0]}}}}
    spec.update(extra)
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def test_expansion_is_the_grid_times_the_seeded_samples():
    spec = CampaignSpec(base="hemisphere", grid={"a.b": [1, 2, 3], "c": [0, 1]},
                        samples={"count": 4, "seed": 7,
                                 "fields": {"d": {"uniform": [[0, 0], [1, 10]]}}})
    cases = expand(spec)
    assert len(cases) == 3 * 2 * 4 and len({c.key for c in cases}) == len(cases)
    assert [c.params for c in expand(spec)] == [c.params for c in cases]  # reproducible
    d = [c.params["d"] for c in cases]
    assert all(0 <= x <= 1 and 0 <= y <= 10 for x, y in d)


def test_fields_reach_into_lists():
    base = {"prohibited_volumes": [{"center_m": [0, 0, 0]}, {"center_m": [1, 1, 1]}]}
    out = changes_for({"prohibited_volumes.1.center_m": [5, 5, 5], "initial_state.V_mps": 9},
                      base)
    assert out["prohibited_volumes"][1]["center_m"] == [5, 5, 5]
    assert out["initial_state"]["V_mps"] == 9
    assert base["prohibited_volumes"][1]["center_m"] == [1, 1, 1]  # the base is not changed


def test_bad_campaign_files(tmp_path):
    with pytest.raises(ScenarioError) as exc:
        load_campaign(_campaign(tmp_path, grid={"initial_state.chi_deg": []}, colour="red"))
    paths = {p.path for p in exc.value.problems}
    assert "grid" in paths and "colour" in paths


def test_pool_run_resumes_without_redoing_cases(tmp_path):
    camp = load_campaign(_campaign(tmp_path))
    out = tmp_path / "out"
    first = run_campaign(camp, out, workers=2, limit=3)  # "interrupted" after 3 cases
    assert first.ran == 3 and len(first.rows) == 3
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "parts").iterdir()}
    second = run_campaign(camp, out, workers=2)
    assert second.skipped == 3 and second.ran == 1
    assert {p.name: p.stat().st_mtime_ns for p in (out / "parts").iterdir()
            if p.name in stamps} == stamps  # finished rows untouched
    df = pd.read_parquet(out / "results.parquet")
    assert list(df["case"]) == [0, 1, 2, 3]
    assert (df["status"] == "optimal").all() and df["certificate_passed"].all()
    assert df["iterations"].gt(0).all()


def test_dask_local_cluster_and_a_bad_case(tmp_path):
    path = _campaign(tmp_path, grid={"initial_state.V_mps": [130.0, -5.0]},
                     samples={"count": 1})
    res = runner.invoke(app, ["batch", str(path), "-o", str(tmp_path / "out"), "--workers", "2",
                              "--scheduler", "local", "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["ran"] == 2 and info["statuses"] == {"optimal": 1, "input_error": 1}
    # the workers that ran the cases (row 16: not those the scheduler had at submission)
    assert 1 <= info["workers"] <= 2
    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert "_worker" not in df.columns
    bad = df[df["status"] == "input_error"].iloc[0]
    assert "V_mps" in bad["message"]


def test_moved_pvs_are_solved_where_they_are(tmp_path):
    """Cases that move a PV share the compiled structure but not the PV's position."""
    from avoidopt.campaign import run_case

    base = str(ROOT / "scenarios" / "hemisphere.yaml")
    rows = [run_case(base, {"prohibited_volumes.0.center_m": c}, i, f"k{i}")
            for i, c in enumerate(([1500.0, 150.0, 0.0], [1500.0, -400.0, 0.0]))]
    assert [r["status"] for r in rows] == ["optimal", "optimal"]
    # moved out of the way, the dome no longer forces a deviation: a smaller cost
    assert rows[1]["objective"] < 0.5 * rows[0]["objective"]
    # the dome binds at its clearance: half the 767's span plus sagitta and RK2 defect
    # bounds (1.40 m, 0.08 m), 1 + 25.26 m / 250 m in gauge units
    assert rows[0]["min_gauge"] == pytest.approx(1.0 + 25.264 / 250.0, abs=1e-3)


def test_an_output_folder_belongs_to_one_campaign(tmp_path):
    out = tmp_path / "out"
    run_campaign(load_campaign(_campaign(tmp_path)), out, limit=1)
    other = load_campaign(_campaign(tmp_path, grid={"initial_state.chi_deg": [5.0]}))
    with pytest.raises(ScenarioError, match="not this one"):
        run_campaign(other, out)


def test_shared_samples_pair_the_grid_points():
    spec = CampaignSpec(base="hemisphere", grid={"simulation.init": ["zero", "shift"]},
                        samples={"count": 3, "seed": 1, "shared": True,
                                 "fields": {"initial_state.yc_m": {"uniform": [-9, 9]}}})
    cases = expand(spec)
    draws = [c.params["initial_state.yc_m"] for c in cases]
    assert draws[:3] == draws[3:] and len(set(draws)) == 3
    assert len({c.key for c in cases}) == 6


def test_episode_campaign_rows_and_summary(tmp_path):
    """mode: simulate: each case one closed-loop episode; the summary per initialisation."""
    path = _campaign(tmp_path, name="episodes", mode="simulate",
                     base=str(ROOT / "scenarios" / "four-cylinders-trap.yaml"),
                     grid={"simulation.init": ["reference", "shift"],
                           "simulation.duration_s": [6.0],
                           "simulation.deadline": ["iterations"]},
                     samples={"count": 1, "seed": 5, "shared": True,
                              "fields": {"initial_state.yc_m": {"uniform": [-30.0, 30.0]}}})
    res = runner.invoke(app, ["batch", str(path), "-o", str(tmp_path / "out"), "--summary",
                              "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    rows = pd.read_parquet(tmp_path / "out" / "results.parquet").to_dict("records")
    assert len(rows) == 2
    for r in rows:
        # 6 s is too short to reach the trap: safe whatever the solves did
        assert r["status"] == "safe" and r["safe"] and r["certificate_passed"]
        assert r["solves"] == 5 and 0 <= r["deadline_misses"] <= r["solves"]
        assert r["second_guess"] == "none"  # auto: an iteration budget is raced by nobody
        assert r["solve_s_p50"] <= r["solve_s_p95"] <= r["solve_s_max"]
        assert r["cycle_s_p50"] <= r["cycle_s_p95"] <= r["cycle_s_max"]
        # the process's CPU time in each cycle, and no miss counted starved that was not one
        assert len(r["cycle_cpu_s"]) == r["solves"] and min(r["cycle_cpu_s"]) > 0.0
        assert 0 <= r["deadline_misses_starved"] <= r["deadline_misses"]
        # a cycle's time is its solve's plus its probe's
        assert all(c >= s for c, s in zip(r["cycle_wall_s"], r["solve_wall_s"], strict=True))
        # the listed times are rounded to the microsecond
        assert r["solve_s_max"] == pytest.approx(max(r["solve_wall_s"]), rel=0, abs=5e-7)
        assert 0 < r["iterations_max"] <= 150  # the iteration budget of a cycle
        assert r["min_clearance_m"] > 0.0 and r["min_gauge"] > 1.0
        # what the first trigger flew: the cycle's own plan, here always found
        triggered = not pd.isna(r["trigger_time_s"])
        assert r["trigger_plan"] == ("solve: optimal" if triggered else None)
    groups = {g["simulation.init"]: g for g in info["summary"]}
    assert set(groups) == {"reference", "shift"}
    assert all(g["cases"] == 1 and g["safe_rate"] == 1.0 for g in groups.values())
    for g in groups.values():
        assert 0 <= g["deadline_misses_starved"] <= g["deadline_misses"]
        assert 0.0 < g["cycle_s_p50"] <= g["cycle_s_p95"] <= g["cycle_s_max"]
        assert 0.0 < g["solve_s_p50"] <= g["solve_s_p95"] <= g["solve_s_max"] <= g["cycle_s_max"]
    # the campaign figure from the same rows: one safe-share point, one CDF and one
    # clearance histogram per initialisation
    res = runner.invoke(app, ["plot", str(tmp_path / "out" / "results.parquet")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "out" / "campaign.png").stat().st_size > 10_000
    from avoidopt.plot.campaign import campaign_figure

    fig = campaign_figure(rows)
    safe_ax, cdf_ax, hist_ax = fig.axes
    assert [t.get_text() for t in safe_ax.get_xticklabels()] == ["reference", "shift"]
    cdfs = [line for line in cdf_ax.get_lines() if len(line.get_xdata()) > 2]
    # per initialisation: the cycles' solves and the same with their probes
    assert len(cdfs) == 4 and all(line.get_ydata()[-1] == 1.0 for line in cdfs)
    assert len(hist_ax.patches) == 2
    with pytest.raises(ValueError, match="episode rows"):
        campaign_figure([{"status": "optimal"}])


def test_wilson_interval():
    from avoidopt.campaign.summary import wilson

    lo, hi = wilson(45, 50)
    assert 0.78 < lo < 0.80 and 0.95 < hi < 0.97  # 0.786-0.956 by the textbook formula
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios" / "campaigns").glob("*.yaml")),
                         ids=lambda p: p.stem)
def test_shipped_campaigns_load_and_their_cases_validate(path):
    from avoidopt.scenario import load_scenario, validate_scenario

    campaign = load_campaign(path)
    assert campaign.cases
    base = load_scenario(campaign.base_path)
    for case in campaign.cases[:3]:  # the first cases are valid scenarios
        data = changes_for(case.params, base.model_dump(mode="json", exclude_none=True))
        validate_scenario(data, base.source, None, base.label)


def test_the_summary_table_has_short_headings_that_stay_distinct():
    from rich.console import Console

    from avoidopt.render import campaign_summary_table

    groups = [{"simulation.init": "shift", "tracking.init": "x", "simulation.duration_s": 6.0,
               "cases": 2, "safe": 2, "deadline_misses": 1, "deadline_misses_starved": 0,
               "solve_s_p95": 0.25, "min_clearance_m": None}]
    table = campaign_summary_table("t", groups)
    heads = [c.header for c in table.columns]
    # a grid field by its last part unless another shares it; the counts by short names;
    # the starved misses (like the p50s and maxima) left to --wide
    assert heads == ["simulation.init", "tracking.init", "duration_s", "cases", "safe", "late",
                     "solve_p95", "clear_m"]
    wide = [c.header for c in campaign_summary_table("t", groups, wide=True).columns]
    assert wide == ["simulation.init", "tracking.init", "duration_s", "cases", "safe", "late",
                    "starved", "solve_p95", "clear_m"]
    console = Console(width=200, record=True)
    console.print(table)
    text = console.export_text()
    assert "0.250" in text and "-" in text  # floats to 3 places, None as -


def test_second_guess_helpers_without_a_core_of_their_own_are_named(tmp_path):
    trap = str(ROOT / "scenarios" / "four-cylinders-trap.yaml")
    racing = load_campaign(_campaign(tmp_path, mode="simulate", base=trap,
                                     grid={"simulation.second_guess": ["none", "process"]}))
    base = Base.load(racing.base_path)
    cases = list(racing.cases)
    msg = crowded_helpers(racing, base, cases, workers=2, cores=2)
    assert msg is not None and "2 workers on 2 cores" in msg and "--workers 1" in msg
    assert crowded_helpers(racing, base, cases, workers=1, cores=2) is None
    assert crowded_helpers(racing, base, cases, workers=2, cores=4) is None
    sequential = [c for c in cases if c.params["simulation.second_guess"] == "none"]
    assert crowded_helpers(racing, base, sequential, workers=2, cores=2) is None
    solves = load_campaign(_campaign(tmp_path, base=trap,
                                     grid={"simulation.second_guess": ["process"]}))
    assert crowded_helpers(solves, base, list(solves.cases), workers=2, cores=2) is None
    # auto (the default) never crowds: it races only where each episode has a core spare
    default = load_campaign(_campaign(tmp_path, mode="simulate", base=trap,
                                      grid={"simulation.init": ["zero"]}))
    assert crowded_helpers(default, base, list(default.cases), workers=2, cores=2) is None


def test_a_case_is_told_how_many_episodes_share_its_machine():
    """run_case passes the run's episodes at once on to second_guess: auto."""
    from avoidopt.campaign.run import run_case
    from avoidopt.control.second import cores

    base = Base.load(str(ROOT / "scenarios" / "four-cylinders-trap.yaml"))
    params = {"horizon.N": 10, "simulation.duration_s": 2.4, "simulation.init": "zero"}
    full = run_case(base, params, 0, "k", "simulate", episodes_at_once=cores())
    assert full["status"] == "safe", full.get("message")
    assert full["second_guess"] == "none"  # the run fills every core: no helper
    if cores() >= 2:
        alone = run_case(base, params, 1, "k1", "simulate", episodes_at_once=1)
        assert alone["status"] == "safe" and alone["second_guess"] == "process"


def test_a_grid_key_with_values_of_two_types_still_gathers(tmp_path):
    """``name: [tiny-a, 5]``: the parameter column is text in one case and an int in the
    other, which Arrow cannot merge; the results table holds both, as text."""
    path = _campaign(tmp_path, grid={"name": ["tiny-a", 5]}, samples={"count": 1})
    res = runner.invoke(app, ["batch", str(path), "-o", str(tmp_path / "out"), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["statuses"] == {"optimal": 1, "input_error": 1}
    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert sorted(df["param:name"]) == ["5", "tiny-a"]


@pytest.mark.parametrize("address", ["nonsense", "tcp://host", "host:port"])
def test_a_bad_scheduler_address_is_one_line_before_anything_runs(tmp_path, address):
    path = _campaign(tmp_path, grid={"initial_state.V_mps": [130.0]}, samples={"count": 1})
    out = tmp_path / "out"
    res = runner.invoke(app, ["batch", str(path), "-o", str(out), "--scheduler", address])
    assert res.exit_code == 2 and "--scheduler" in res.output and "Traceback" not in res.output
    assert len(res.output.strip().splitlines()) == 1 and not out.exists()


def test_a_key_given_twice_in_a_campaign_is_an_error(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("base: hemisphere\nbase: urban\n")
    res = runner.invoke(app, ["batch", str(path), "-o", str(tmp_path / "out")])
    assert res.exit_code == 2 and "c.yaml:2" in res.output and "duplicate key 'base'" in res.output


def test_resume_after_the_base_changed_is_refused_and_a_missing_base_leaves_nothing(tmp_path):
    """Rows of a 250 m dome and a 600 m dome silently mixed in one table (issue 35, 7, 14)."""
    base = tmp_path / "base.yaml"
    base.write_text((ROOT / "scenarios" / "hemisphere.yaml").read_text())
    path = _campaign(tmp_path, base=str(base))
    out = tmp_path / "out"
    assert run_campaign(load_campaign(path), out, limit=1).ran == 1
    base.write_text(base.read_text().replace("radius_m: 250.0", "radius_m: 600.0"))
    with pytest.raises(ScenarioError, match="has changed since this folder's rows were run"):
        run_campaign(load_campaign(path), out)
    assert len(list((out / "parts").iterdir())) == 1  # nothing run, nothing mixed
    # a base that is not there: no campaign.json, no parts/
    gone = tmp_path / "gone"
    res = runner.invoke(app, ["batch", str(_campaign(tmp_path, base=str(tmp_path / "nope.yaml"))),
                              "-o", str(gone)])
    assert res.exit_code == 2 and not gone.exists()


@pytest.mark.parametrize("bounds, why", [(["a", "b"], "finite numbers"),
                                         ([[0.0, 0.0], [1.0, 1.0, 1.0]], "one length"),
                                         ([float("-inf"), float("inf")], "finite numbers"),
                                         ([5.0, 1.0], "above high")],
                         ids=["text", "shapes", "infinite", "reversed"])
def test_bad_sample_ranges_are_one_line_errors(tmp_path, bounds, why):
    """They were exit 3, internal error, after the run had started (issue 35, row 12)."""
    path = _campaign(tmp_path, samples={"count": 1, "fields": {
        "initial_state.yc_m": {"uniform": bounds}}})
    out = tmp_path / "out"
    res = runner.invoke(app, ["batch", str(path), "-o", str(out)])
    assert res.exit_code == 2 and why in res.output and "samples.fields" in res.output
    assert not out.exists()
