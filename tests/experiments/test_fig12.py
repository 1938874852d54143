"""The paper's Fig. 12: the shift chain solves a state the reference does not, and the map."""

import io
import json

from rich.console import Console
from typer.testing import CliRunner

from avoidopt import render, render_experiments
from avoidopt.campaign.run import run_case
from avoidopt.campaign.summary import summarise, wilson
from avoidopt.cli import app
from avoidopt.experiments.fig12 import PAPER_SETTINGS

runner = CliRunner()


def check_phenomenon(out: dict) -> None:
    """What ``reproduce fig12`` must show (its ``to_json``): the chain solves a state that
    neither the reference nor zero does. Notebook 04 runs that reproduction (the user's
    own, with its figure), and ``tests/test_notebooks.py`` holds it to this."""
    rows = out["rows"]
    last = rows[-1]  # the run stops at the first state where only the shift chain solved
    assert out["shows_fig12"]
    assert last["shift_solved"] and not last["reference_solved"] and not last["zero_solved"]
    assert last["reference_status"] in ("infeasible", "iteration_limit")
    # the chain: each link shifts from the previous one, which lies further from the trap
    assert rows[0]["shift_from_s"] is None
    assert [r["shift_from_s"] for r in rows[1:]] == [r["t0_s"] for r in rows[:-1]]
    clearance = [r["clearance_m"] for r in rows]
    assert clearance == sorted(clearance, reverse=True) and len(set(clearance)) == len(rows)
    assert all(r["reference_solved"] and r["shift_solved"] for r in rows[:-1])
    assert "shift solves where reference fails at 1" in out["title"]
    assert {s["setting"] for s in out["settings"]} == set(PAPER_SETTINGS)


def test_fig12_with_the_papers_constraint_is_not_converged_after_500_iterations(tmp_path):
    fig = tmp_path / "fig12.png"
    res = runner.invoke(app, ["reproduce", "fig12", "--paper", "--json", "--plot", str(fig)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    last = out["rows"][-1]
    assert (last["reference_status"], last["reference_iterations"]) == ("iteration_limit", 500)
    assert last["shift_solved"] and out["shows_fig12"]
    here = {s["setting"]: s["here"] for s in out["settings"]}
    assert here["margin_m"] == 0.0 and here["between_nodes"] is False
    assert fig.stat().st_size > 20_000 and f"Figure: {fig}" in out["finding"]


def test_fig12_map_marks_each_guess_per_setting():
    res = runner.invoke(app, ["reproduce", "fig12-map", "--until", "1.2", "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)["rows"]
    settings = {(r["margin_m"], r["between_nodes"]) for r in rows}
    assert len(settings) == 6 and {r["t0_s"] for r in rows} == {0.0, 1.2}
    assert all(r["reference_solved"] for r in rows)  # the trap is open this early
    buf = io.StringIO()
    render.show(Console(file=buf), render_experiments.fig12_map_table(rows))
    lines = buf.getvalue().splitlines()
    assert sum(" rsz " in f"{line} " for line in lines) == 6  # one line per setting


def test_fig12_plot_folder_checked_first(tmp_path):
    res = runner.invoke(app, ["reproduce", "fig12", "--plot", str(tmp_path / "no" / "f.png")])
    assert res.exit_code == 2 and "no such folder" in res.output
    res = runner.invoke(app, ["reproduce", "fig12", "--plot", str(tmp_path / "f")])
    assert res.exit_code == 2 and "give a file name ending in one of" in res.output
    res = runner.invoke(app, ["reproduce", "fig12-map", "--paper"])
    assert res.exit_code == 2 and "is for fig12, not fig12-map" in res.output


def test_fig12_states_stop_at_until_and_a_scene_without_pvs_prints(tmp_path):
    """--cycle 0.7 --until 1.2 solved 0, 0.7 and 1.4 s; a scene with no PV crashed the table."""
    empty = tmp_path / "empty.yaml"
    empty.write_text("initial_state: {zc_m: 300, V_mps: 130}\n")
    res = runner.invoke(app, ["reproduce", "fig12", "--scenario", str(empty), "--cycle", "0.7",
                              "--until", "1.2"])
    assert res.exit_code == 0, res.output
    assert "0.7 " in res.output and "1.4 " not in res.output and "no state" in res.output


def test_approach_campaign_row_and_summary():
    # flying away from the trap: every state solves from the reference and the shift
    row = run_case("four-cylinders-trap", {"initial_state.chi_deg": 180.0}, 0, "k",
                   mode="approach")
    assert row["status"] == "agree", row
    assert row["states"] == 11 and row["shift_only"] == row["reference_only"] == 0
    assert row["reference_fails_at_s"] is None and row["shift_fails_at_s"] is None
    other = {**row, "case": 1, "shift_only": 1, "status": "shift_only"}
    (s,) = summarise([row, other], [])
    lo, hi = wilson(1, 2)
    assert s["traps"] == 2 and s["traps_shift_only"] == 1
    assert s["traps_shift_only_ci95"] == f"{lo:.3f}-{hi:.3f}"
    assert s["traps_reference_only"] == 0 and s["states_shift_only"] == 1
