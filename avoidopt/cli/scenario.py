"""Commands on one scenario: ``solve``, ``validate``, ``show``."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from avoidopt import render
from avoidopt.cli._app import (
    EXIT_NOT_OPTIMAL,
    EXIT_OK,
    STARTED,
    AsJson,
    Debug,
    ScenarioArg,
    app,
    err,
    out,
    run,
    warn,
)
from avoidopt.errors import InputError
from avoidopt.errors import Problem as InputProblem


@app.command()
def solve(
    scenario: ScenarioArg,
    outdir: Annotated[Path | None, typer.Option("-o", "--outdir",
                                                help="Folder for result.json (default "
                                                     "results/<scenario>).")] = None,
    init: Annotated[str | None,
                    typer.Option(help="reference, separating, zero, turn:1, turn:-1, escape, "
                                      "detour, or a result.json path.")] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace the default folder's record even when it came from another "
                        "scenario file.")] = False,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Solve one scenario and write OUTDIR/result.json and OUTDIR/trajectory.parquet."""

    def body() -> int:
        from avoidopt.scenario import load_scenario

        sc = load_scenario(scenario)  # bad input is answered before the solver stack loads
        from avoidopt.records.guess import NAMED, looks_like_path
        from avoidopt.records.io import default_folder, writable_folder

        if init is not None and init not in NAMED and not looks_like_path(init):
            raise InputError([InputProblem("<command line>", "--init", f"unknown guess "
                                           f"{init!r}: one of {', '.join(NAMED)}, or the "
                                           "path of a result.json")])

        # before the solve; the default folder is not another scenario file's
        folder = writable_folder(outdir or default_folder(sc.label, sc.source, "result.json",
                                                          force))
        from avoidopt.verify.service import claim

        with claim() as certifier:  # imports the verifier while this process solves
            import avoidopt
            from avoidopt.records import build_record, write_result

            problem = avoidopt.compile(sc)
            warn(problem.scenario)
            start = (str(Path(init).resolve()) if init is not None and looks_like_path(init)
                     else init)  # a name, or a misspelt one answered by as_guess
            sol = problem.solve(init=start)
            record = build_record(sol, certifier)
        if certifier.note and debug:
            err.print(f"note: certificate computed in this process: {certifier.note}",
                      markup=False, highlight=False)
        paths = write_result(record, folder)
        wall = time.perf_counter() - STARTED
        if as_json:
            print(json.dumps(render.solve_summary(record, paths, wall), indent=1))
        else:
            render.show(out, render.solve_table(record, paths, wall))
        # an optimal status is not a safe plan: exit 0 needs the certificate as well
        safe = record["status"] == "optimal" and record["certificate"]["passed"]
        return EXIT_OK if safe else EXIT_NOT_OPTIMAL

    run(debug, body, as_json)


@app.command()
def validate(scenario: ScenarioArg, as_json: AsJson = False, debug: Debug = False) -> None:
    """Load and check a scenario; report what it holds."""

    def body() -> int:
        from avoidopt.scenario import load_scenario

        sc = load_scenario(scenario)  # bad input is answered before the solver stack loads
        warn(sc)
        from avoidopt.ocp import resolve

        data = resolve(sc)
        given = sc.initial_input
        trimmed = [k for k in ("alpha_deg", "throttle") if getattr(given, k) is None]
        u0 = {"alpha_deg": float(np.degrees(data.u0[0])), "mu_deg": float(np.degrees(data.u0[1])),
              "throttle": float(data.u0[2]), "trimmed": trimmed}
        info = {"scenario": sc.label, "file": sc.source, "aircraft": data.aircraft.id,
                "N": data.N, "tf_s": data.N * data.dt_s, "integrator": data.integrator,
                "initial_input": u0,
                "prohibited_volumes": [{"name": pv.name, "kind": pv.kind} for pv in sc.pvs]}
        if as_json:
            print(json.dumps(info, indent=1))
        else:
            out.print(f"ok: {sc.source}: aircraft {data.aircraft.id}, N={data.N}, "
                      f"tf={data.N * data.dt_s:g} s, {data.integrator}; PVs: "
                      f"{render.pv_list(sc.pvs)}", markup=False, highlight=False)
            out.print(render.initial_input(u0), markup=False, highlight=False)
        return EXIT_OK

    run(debug, body, as_json)


@app.command()
def show(scenario: ScenarioArg, as_json: AsJson = False, debug: Debug = False) -> None:
    """Build the Pyomo model and summarise it: sizes per block."""

    def body() -> int:
        from avoidopt.scenario import load_scenario

        sc = load_scenario(scenario)  # bad input is answered before Pyomo loads
        import pyomo.environ as pyo

        from avoidopt.ocp import build_model, resolve

        m = build_model(resolve(sc), name=sc.label)
        rows = []
        for kind in (pyo.Var, pyo.Constraint, pyo.Expression, pyo.Param):
            for comp in m.component_objects(kind, descend_into=True):
                rows.append({"component": comp.name, "type": kind.__name__, "size": len(comp),
                             "doc": (comp.doc or "")})
        if as_json:
            print(json.dumps({"scenario": sc.label, "components": rows}, indent=1))
        else:
            render.show(out, render.model_table(sc.label, rows))
        return EXIT_OK

    run(debug, body, as_json)

