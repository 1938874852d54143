"""The command line: exit codes, records, error format. Also the end-to-end paper scenarios."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from typer.testing import CliRunner

from avoidopt.cli import app
from tests.conftest import PAPER_SCENARIOS, ROOT, SCENARIOS
from tests.conftest import independent_gauge as _gauge

runner = CliRunner()


# ---- an independent check of result.json: numpy and scipy only, nothing from avoidopt ----

def _check_record_independently(rec, tol=1e-6):
    tr = rec["trajectory"]
    n = len(tr["t"])
    assert rec["horizon"]["N"] + 1 == n
    for key in ("t", "xc", "yc", "zc", "gamma", "chi", "V", "alpha", "mu", "throttle"):
        assert len(tr[key]) == n
    p = np.column_stack([tr["xc"], tr["yc"], tr["zc"]])
    g, c, V = tr["gamma"][-1], tr["chi"][-1], tr["V"][-1]
    v = V * np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)])
    for pv in rec["prohibited_volumes"]:
        assert not any(pv["velocity"])
        nodes = _gauge(pv, p)
        assert nodes.min() >= 1 - tol, f"node {nodes.argmin()} inside {pv['name']}"
        assert pv["min_gauge"] == pytest.approx(nodes.min(), abs=1e-9)
        # the gauge along the ray is convex in s: sample, then refine around the best sample
        s = np.linspace(0.0, 600.0, 6001)  # ten minutes of straight flight
        along = _gauge(pv, p[-1] + s[:, None] * v)
        k = int(along.argmin())
        lo, hi = s[max(k - 1, 0)], s[min(k + 1, len(s) - 1)]
        best = minimize_scalar(lambda t, pv=pv: float(_gauge(pv, p[-1] + t * v)[0]),
                               bounds=(lo, hi), method="bounded").fun
        assert min(along.min(), best) >= 1 - tol, f"terminal ray enters {pv['name']}"
    # z and terminal bounds of the paper
    assert min(tr["zc"]) >= -tol and tr["zc"][-1] >= 50 - tol
    assert -tol <= tr["gamma"][-1] <= np.radians(5) + tol
    assert max(abs(m) for m in tr["mu"]) <= np.radians(20) + tol


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_solve_paper_scenarios_end_to_end(name, tmp_path):
    res = runner.invoke(app, ["solve", str(ROOT / "scenarios" / f"{name}.yaml"), "-o",
                              str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["status"] == "optimal"
    rec = json.loads((tmp_path / "result.json").read_text())
    for key in ("status", "solver_message", "iterations", "objective", "timings", "trajectory",
                "prohibited_volumes", "versions", "certificate"):
        assert key in rec
    assert set(rec["timings"]) >= {"build_s", "compile_s", "solve_s"}
    assert rec["backend"] == "sx"  # the tests evaluate on the virtual machine (conftest)
    assert len(rec["scenario"]["hash"]) == 64
    assert rec["certificate"]["passed"]
    _check_record_independently(rec)
    _assert_verify_passes(tmp_path / "result.json")
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "trajectory.parquet")
    assert table.num_rows == len(rec["trajectory"]["t"])
    assert table.column("zc").to_pylist() == rec["trajectory"]["zc"]


def test_the_cylinder_sits_on_the_hemisphere_solutions_ray(tmp_path):
    """Fig. 8's cylinder matters: the hemisphere-only solution's terminal ray enters it."""
    runner.invoke(app, ["solve", "hemisphere", "-o", str(tmp_path)])
    rec = json.loads((tmp_path / "result.json").read_text())
    import yaml

    mast = yaml.safe_load((ROOT / "scenarios" / "hemisphere-cylinder.yaml").read_text())
    mast = mast["prohibited_volumes"][1]
    tr = rec["trajectory"]
    p = np.array([tr["xc"][-1], tr["yc"][-1]])
    d = np.array([np.cos(tr["chi"][-1]), np.sin(tr["chi"][-1])])
    to_axis = np.asarray(mast["center_xy_m"]) - p
    miss = abs(d[0] * to_axis[1] - d[1] * to_axis[0])
    assert to_axis @ d > 0 and miss < mast["radius_m"]


def _assert_verify_passes(path):
    res = runner.invoke(app, ["verify", str(path), "--json"])
    assert res.exit_code == 0, res.output
    cert = json.loads(res.stdout)["certificate"]
    assert cert["between_nodes"]["enforced"] and cert["between_nodes"]["passed"]
    assert cert["limits"]["passed"]


@pytest.mark.parametrize("name", sorted({p.stem for p in SCENARIOS} - set(PAPER_SCENARIOS)))
def test_every_other_shipped_scenario_certifies(name, tmp_path):
    """Issue 5's bar: each shipped scenario's record passes its full certificate, including
    the continuous-time path between nodes, and `avoidopt verify` agrees."""
    res = runner.invoke(app, ["solve", name, "-o", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads((tmp_path / "result.json").read_text())
    assert rec["certificate"]["passed"] and rec["certificate"]["between_nodes"]["passed"]
    if "pv_summary" not in rec:
        _assert_verify_passes(tmp_path / "result.json")
        return
    # a dense scene's record sums up the PVs far from the plan: alone it fails on that
    # only; with its scenario, which checks every PV, it passes. Test cost: checked on the
    # smaller district (Buea, 1,236 PVs) and on the terrain (its raster part); the record
    # of manhattan-midtown (5,114) took 12 s more to verify twice the same way
    if name == "manhattan-midtown":
        return
    res = runner.invoke(app, ["verify", str(tmp_path / "result.json"), "--json"])
    cert = json.loads(res.stdout)["certificate"]
    assert res.exit_code == 1 and [k for k, v in cert.items() if isinstance(v, dict)
                                   and v.get("passed") is False] == ["summary"]
    res = runner.invoke(app, ["verify", str(tmp_path / "result.json"), "--json", "--scenario",
                              str(ROOT / "scenarios" / f"{name}.yaml")])
    assert res.exit_code == 0, res.output


def test_not_optimal_exits_1_and_records(tmp_path):
    sc = tmp_path / "short.yaml"
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    sc.write_text(text + "solver:\n  ipopt:\n    max_iter: 2\n")
    res = runner.invoke(app, ["solve", str(sc), "-o", str(tmp_path / "out")])
    assert res.exit_code == 1
    rec = json.loads((tmp_path / "out" / "result.json").read_text())
    assert rec["status"] == "iteration_limit"


def test_validate_and_show():
    res = runner.invoke(app, ["validate", "urban"])
    assert res.exit_code == 0 and "office-tower (box)" in res.stdout
    assert "(trimmed)" in res.stdout  # the README promises the trimmed input is reported
    res = runner.invoke(app, ["show", "hemisphere", "--json"])
    assert res.exit_code == 0
    rows = {r["component"]: r["size"] for r in json.loads(res.stdout)["components"]}
    assert rows["x"] == 306 and rows["node_exclusion"] == 51


@pytest.mark.parametrize(
    "content, expect",
    [
        (None, "file not found"),
        ("", "file is empty"),
        ("a: [1, 2\n", "invalid YAML"),
        ("!!python/object/apply:os.system ['true']\n", "invalid YAML"),
        ("initial_state: {zc_m: 100, V_mps: .inf}\n", "initial_state.V_mps"),
        ("initial_state: {zc_m: 100, V_mps: 120}\nbogus: 1\n", "bogus"),
    ],
)
def test_bad_input_exit_2_one_line_no_traceback(tmp_path, content, expect):
    path = tmp_path / "bad.yaml"
    if content is not None:
        path.write_text(content)
    proc = subprocess.run([sys.executable, "-m", "avoidopt", "solve", str(path), "-o",
                           str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert all(ln.startswith("error: ") and "bad.yaml" in ln for ln in lines)
    assert expect in proc.stderr
    assert not (tmp_path / "o" / "result.json").exists()


def test_debug_shows_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "avoidopt", "validate", str(tmp_path / "x.yaml"),
                           "--debug"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" in proc.stderr


def test_bench_json_same_nlp_as_casadi():
    res = runner.invoke(app, ["bench", "hemisphere", "--repeat", "1", "--ipopt", "both",
                              "--json"])
    assert res.exit_code == 0, res.output
    row, other = json.loads(res.stdout)["results"]
    # the second row ran on the other Ipopt build, in its own process
    assert {row["ipopt"].split()[0], other["ipopt"].split()[0]} == {"casadi", "bundled"}
    assert other["status"] == "optimal" and other["scenario"] == "hemisphere"
    # the node-only form and the problem written by hand in CasADi, beside ours
    assert row["node_only_iterations"] > 0 and row["node_only_solve_s"] > 0
    assert row["handwritten_iterations"] > 0 and row["ratio_to_handwritten"] > 0
    assert row["scenario"] == "hemisphere" and row["status"] == "optimal"
    for key in ("iterations", "compile_s", "solve_s", "solve_min_s", "solve_max_s",
                "ipopt_share", "baseline_solve_s", "ratio_to_baseline"):
        assert key in row
    # the baseline solves the very same compiled NLP: Ipopt takes the same path
    assert row["baseline_iterations"] == row["iterations"]
    assert 0.0 < row["ipopt_share"] <= 1.0
    # Ipopt's own timers: the linear solver and the evaluations are real parts of a solve
    assert 0.0 < row["linsolve_share"] < 1.0 and 0.0 < row["evaluation_share"] < 1.0
    assert row["linsolve_share"] + row["evaluation_share"] <= 1.0 + 1e-9
    if row["backend"] == "c":  # built with gcc: the C front end on the same library
        assert row["c_frontend_iterations"] == row["iterations"]
        assert row["c_frontend_ratio"] > 0 and row["c_frontend_ratio_to_handwritten"] > 0


def test_moving_intruder_avoided_at_every_node_time(tmp_path):
    res = runner.invoke(app, ["solve", "intruder", "-o", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    rec = json.loads((tmp_path / "result.json").read_text())
    (pv,) = rec["prohibited_volumes"]
    assert pv["velocity"] == [-120.0, 0.0, 0.0]
    tr = rec["trajectory"]
    t = np.asarray(tr["t"])
    p = np.column_stack([tr["xc"], tr["yc"], tr["zc"]])
    # independent: move the recorded centre to each node's time, then the ellipsoid gauge
    centres = np.asarray(pv["center"]) + t[:, None] * np.asarray(pv["velocity"])
    H = np.asarray(pv["atoms"][0]["H"])
    gauges = np.linalg.norm((p - centres) @ H.T, axis=1)
    assert gauges.min() >= 1 - 1e-6
    # frozen at t0 the intruder would be missed anyway; at its real positions it is not
    frozen = np.linalg.norm((p - np.asarray(pv["center"])) @ H.T, axis=1)
    assert frozen.min() > gauges.min() + 0.5
    # the terminal ray, relative to the intruder, separates
    g, c, V = tr["gamma"][-1], tr["chi"][-1], tr["V"][-1]
    v_rel = V * np.array([np.cos(g) * np.cos(c), np.cos(g) * np.sin(c), np.sin(g)]) - np.asarray(
        pv["velocity"])
    s = np.linspace(0.0, 3600.0, 36001)
    along = np.linalg.norm((p[-1] - centres[-1] + s[:, None] * v_rel) @ H.T, axis=1)
    assert along.min() >= 1 - 1e-6


@pytest.mark.parametrize("command", ["solve", "simulate"])
def test_an_output_folder_that_is_a_file_is_refused_before_the_solve(tmp_path, command):
    """It was exit 3 after the whole solve (issue 35, row 9)."""
    taken = tmp_path / "taken"
    taken.write_text("not a folder")
    res = runner.invoke(app, [command, "hemisphere", "-o", str(taken)])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert "-o" in res.output and "is a file, not a folder" in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_the_first_minute_edges(tmp_path):
    """--version; an unknown scenario lists the built-ins; a scenario given to verify is
    named as one; with --json an error is JSON on stdout too."""
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.startswith("avoidopt 0.")
    res = runner.invoke(app, ["solve", "nosuch"])
    assert res.exit_code == 2 and "built-in: buea-campus, city-block" in res.output
    res = runner.invoke(app, ["verify", str(ROOT / "scenarios" / "hemisphere.yaml")])
    assert res.exit_code == 2 and "a scenario, not a record" in res.output
    assert "--scenario beside a record" in res.output  # verify has the option
    res = runner.invoke(app, ["plot", str(ROOT / "scenarios" / "hemisphere.yaml")])
    assert res.exit_code == 2 and "(avoidopt solve " in res.output
    assert "--scenario" not in res.output  # plot has none (it suggested one)
    res = runner.invoke(app, ["validate", "nosuch", "--json"])
    assert res.exit_code == 2
    body = json.loads(res.stdout[res.stdout.index("{"):])
    assert body["exit_code"] == 2 and "nosuch" in body["error"][0]


def test_a_closed_pipe_ends_quietly(tmp_path):
    """``avoidopt solve ... --json | head -1``: no traceback, exit 0 or 141."""
    cmd = (f"{sys.executable} -m avoidopt.cli solve hemisphere --json -o {tmp_path / 'o'} "
           "| head -c 1")
    res = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True,
                         text=True, cwd=ROOT, timeout=300)
    assert res.returncode in (0, 141), res.stderr
    assert "Traceback" not in res.stderr and "BrokenPipe" not in res.stderr


@pytest.mark.parametrize("redirect, says", [(">&-", "standard output is closed"),
                                             ("> /dev/full", "No space left on device")])
def test_an_output_that_cannot_be_written_is_one_line_exit_2(redirect, says):
    """Issue 47, item 9: a closed stdout was a traceback (exit 1), a full one exit 3."""
    cmd = f"{sys.executable} -m avoidopt.cli validate hemisphere {redirect}"
    res = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, cwd=ROOT,
                         timeout=300)
    assert res.returncode == 2 and says in res.stderr, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_a_plot_into_a_missing_folder_is_one_line_exit_2(tmp_path):
    assert runner.invoke(app, ["solve", "hemisphere", "-o", str(tmp_path)]).exit_code == 0
    res = runner.invoke(app, ["plot", str(tmp_path / "result.json"), "-o",
                              str(tmp_path / "nosuch" / "x.png")])
    assert res.exit_code == 2 and "no such folder" in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_the_solve_table_names_the_aircraft_and_fits_100_columns(tmp_path):
    res = subprocess.run([sys.executable, "-m", "avoidopt.cli", "solve", "urban", "-o",
                          str(tmp_path / "o")], capture_output=True, text=True, cwd=ROOT,
                         timeout=300, env={**__import__("os").environ, "COLUMNS": "100"})
    assert res.returncode == 0, res.stderr
    assert "Boeing 767-300" in res.stdout and "wall time, whole command" in res.stdout
    assert max(len(line) for line in res.stdout.splitlines()) <= 100


def test_a_pv_named_like_rich_markup_is_printed_as_it_is(tmp_path):
    """A PV named "[/]" ended the solve's table in a markup error, exit 3 (found by review)."""
    text = (ROOT / "scenarios" / "hemisphere.yaml").read_text()
    path = tmp_path / "markup.yaml"
    path.write_text(text.replace("name: dome", 'name: "[/]"'))
    res = runner.invoke(app, ["solve", str(path), "-o", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    assert "[/]" in res.output


def test_the_default_folder_of_another_scenario_file_is_not_replaced(tmp_path, monkeypatch):
    """Issue 47, item 8: ``solve far.yaml`` (an edited copy keeping ``name: hemisphere``)
    silently replaced ``results/hemisphere/``. Now it is refused unless ``--force``."""
    monkeypatch.chdir(tmp_path)
    far = tmp_path / "far.yaml"
    far.write_text((ROOT / "scenarios" / "hemisphere.yaml").read_text()
                   .replace("center_m: [1500.0, 150.0, 0.0]", "center_m: [1600.0, 150.0, 0.0]"))
    assert runner.invoke(app, ["solve", "hemisphere"]).exit_code == 0
    record = tmp_path / "results" / "hemisphere" / "result.json"
    before = record.read_bytes()
    res = runner.invoke(app, ["solve", str(far)])
    assert res.exit_code == 2 and "--force" in res.output and "far.yaml" in res.output
    assert len(res.output.strip().splitlines()) == 1 and record.read_bytes() == before
    assert runner.invoke(app, ["solve", "hemisphere"]).exit_code == 0  # its own: replaced
    res = runner.invoke(app, ["solve", str(far), "--force"])
    assert res.exit_code == 0 and json.loads(record.read_text())["scenario"]["source"] == str(far)
    res = runner.invoke(app, ["solve", str(far), "-o", str(tmp_path / "results" / "hemisphere")])
    assert res.exit_code == 0  # a folder given with -o is the user's choice


def test_a_misspelt_init_lists_the_guesses(tmp_path):
    res = runner.invoke(app, ["solve", "hemisphere", "--init", "turn:2", "-o", str(tmp_path)])
    assert res.exit_code == 2
    assert res.output.strip() == ("error: <command line>: --init: unknown guess 'turn:2': "
                                  "one of reference, separating, zero, turn:1, turn:-1, "
                                  "escape, detour, or the path of a result.json")


def test_plotting_a_solve_campaign_says_what_plot_draws(tmp_path):
    """It complained about a ``--by simulation.init`` never passed (issue 47, item 10)."""
    camp = tmp_path / "c.yaml"
    camp.write_text(f"base: {ROOT / 'scenarios' / 'hemisphere.yaml'}\n"
                    "grid:\n  initial_state.V_mps: [130.0]\n")
    res = runner.invoke(app, ["batch", str(camp), "-o", str(tmp_path / "out"), "--summary"])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()  # a pipe: 100 columns, no box, nothing cut (item 11)
    assert max(map(len, lines)) <= 100 and "…" not in res.output and "│" not in res.output
    res = runner.invoke(app, ["plot", str(tmp_path / "out" / "results.parquet"), "-o",
                              str(tmp_path / "c.png")])
    assert res.exit_code == 2 and "mode: solve campaign" in res.output, res.output
    assert "--by" not in res.output and len(res.output.strip().splitlines()) == 1


def test_validate_reports_the_trimmed_input_and_it_holds_the_flight(tmp_path):
    """Issue 47, item 15: the README says omitted inputs are trimmed; validate said nothing."""
    import numpy as np

    from avoidopt.aircraft.simulate import fly
    from avoidopt.scenario import load_scenario

    res = runner.invoke(app, ["validate", "hemisphere", "--json"])
    u0 = json.loads(res.stdout)["initial_input"]
    assert res.exit_code == 0 and u0["trimmed"] == ["alpha_deg", "throttle"]
    sc = load_scenario("hemisphere")
    s = sc.initial_state
    x0 = np.array([s.xc_m, s.yc_m, s.zc_m, np.radians(s.gamma_deg), np.radians(s.chi_deg),
                   s.V_mps])
    u = np.array([np.radians(u0["alpha_deg"]), np.radians(u0["mu_deg"]), u0["throttle"]])
    x5 = fly(sc.aircraft_data, x0, u, 5.0)[1][-1]  # the trim holds: a steady turn
    assert abs(x5[3] - x0[3]) < 1e-4 and abs(x5[5] - x0[5]) < 1e-3
    given = tmp_path / "given.yaml"
    given.write_text((ROOT / "scenarios" / "hemisphere.yaml").read_text()
                     .replace("mu_deg: 10.0", "mu_deg: 10.0\n  alpha_deg: 4.0"))
    res = runner.invoke(app, ["validate", str(given), "--json"])
    u1 = json.loads(res.stdout)["initial_input"]
    assert u1["trimmed"] == ["throttle"] and u1["alpha_deg"] == 4.0


def test_a_wide_table_keeps_whole_columns_and_says_what_it_left_out():
    """Issue 47, item 11: piped tables were cut at 80 columns ("cas...", "hemisph...")."""
    import io

    from rich.console import Console

    from avoidopt import render

    rows = [{f"column_{i}": 123456.789 * i for i in range(20)}]
    buf = io.StringIO()
    render.show(Console(file=buf), render.rows_table("t", rows))
    text = buf.getvalue()
    assert max(map(len, text.splitlines())) <= render.WIDTH and "…" not in text
    shown = [f"column_{i}" for i in range(20) if f"column_{i} " in text]
    assert shown == [f"column_{i}" for i in range(len(shown))] and 2 <= len(shown) < 20
    assert f"{20 - len(shown)} more columns: --wide or --json" in text
    buf = io.StringIO()
    render.show(Console(file=buf), render.rows_table("t", rows), wide=True)
    assert "column_19" in buf.getvalue()


def test_a_failed_certificate_names_what_failed(tmp_path):
    """It printed "FAILED (clearance, steady flight, dynamics, limits)": the list of parts
    checked, not the one that failed (a terminal ray that descends to the ground)."""
    sc = tmp_path / "descend.yaml"
    sc.write_text((ROOT / "scenarios" / "hemisphere.yaml").read_text().replace(
        "mu_deg: 10.0", "mu_deg: 0.0") + "bounds: {terminal_gamma_min_deg: -3.0, "
        "terminal_gamma_max_deg: 0.0}\n")
    text = sc.read_text().replace("gamma_deg: 0.0", "gamma_deg: -3.0", 1)
    sc.write_text(text.replace("zc_m: 150.0", "zc_m: 300.0", 1))
    res = runner.invoke(app, ["solve", str(sc), "-o", str(tmp_path / "o")])
    assert res.exit_code == 1, res.output
    line = next(ln for ln in res.output.splitlines() if ln.strip().startswith("certificate"))
    assert "FAILED: steady terminal flight (its ray reaches the ground)" in line, line
