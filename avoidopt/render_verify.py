"""The tables ``avoidopt verify`` prints: one row per check, a few per PV in a dense scene."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rich.markup import escape
from rich.table import Table

from avoidopt.render import PV_ROWS

Row = Callable[[str, str, bool], None]


def _pv_rows(row: Row, label: str, table: dict[str, Any], value: str,
             figure: Callable[[dict[str, Any]], str], unit: str = "") -> None:
    """One row per PV of ``table``, failures first, then by least ``value``.

    Past :data:`PV_ROWS` rows, one row for the rest (``figure``: an entry's text).
    """
    ranked = sorted(table.items(), key=lambda kv: (bool(kv[1]["passed"]), float(kv[1][value])))
    for name, v in ranked[:PV_ROWS]:
        row(f"{label} {name}", figure(v), v["passed"])
    rest = [v for _, v in ranked[PV_ROWS:]]
    if rest:
        failed = sum(not v["passed"] for v in rest)
        row(f"{label}, {len(rest)} more PVs", f"each at least "
            f"{min(float(v[value]) for v in rest):.2f}{unit}"
            + (f"; {failed} of them fail" if failed else "") + " (--json lists them)",
            not failed)


def _placement_row(row, placement: dict[str, Any] | None) -> None:
    """Imported buildings where their raw footprints put them (the verifier's projection)."""
    if placement and placement["imports"]:
        bad = placement["misplaced"]
        worst = max(i.get("worst_m", float("inf")) for i in placement["imports"])
        row("buildings where their footprints are", f"worst {worst:.2f} m" + (
            f"; misplaced {', '.join(bad[:5])}" + (f" and {len(bad) - 5} more"
                                                   if len(bad) > 5 else "") if bad else ""),
            placement["passed"])


def _terrain_row(row, tr: dict[str, Any] | None) -> None:
    """The raster part (:mod:`avoidopt.verify.terrain`), when the scenario has terrain."""
    if tr is None:
        return
    beyond = (f"beyond it {tr['outside_m']:.0f} m" + (" (assumed: the raster's highest)"
                                                      if tr["outside_assumed"] else ""))
    row("terrain, from the raster", tr.get("reason") or f"{tr['min_m']:.1f} m at "
        f"{tr['where']} (asked {tr['clearance_m']:.1f}); {tr['cells']} cells, {beyond}",
        tr["passed"])


def _verify_result_rows(row, cert: dict[str, Any]) -> None:
    sc = cert.get("scenario")
    if sc is not None:
        listed = sc["pvs"] - len(sc["missing_from_record"]) - sc.get("summarised", 0)
        row("scenario PVs in the record", f"{listed} of {sc['pvs']}" + (
            f", {sc['summarised']} summarised (names and count match)"
            if sc.get("summarised") else "") + (
            f"; missing {', '.join(sc['missing_from_record'])}"
            if sc["missing_from_record"] else ""), not sc["missing_from_record"])
        row("initial state and horizon as in the scenario", "",
            sc["initial_state_matches"] and sc["horizon_matches"])
        _placement_row(row, sc.get("placement"))
    if "summary" in cert:
        row("PVs the record summarises", f"{cert['summary']['pvs']}: {cert['summary']['reason']}",
            cert["summary"]["passed"])
    _terrain_row(row, cert.get("terrain"))
    for part in ("nodes", "terminal_ray"):
        _pv_rows(row, part.replace("_", " "), cert.get(part, {}), "min_gauge",
                 lambda v: f"min gauge {v['min_gauge']:.6f}")
    cl = cert["clearance"]
    _pv_rows(row, "clearance", cl["pvs"], "min_m",
             lambda v: f"{'' if v['exact'] else '>= '}{v['min_m']:.2f} m at {v['where']} "
             f"(asked {cl['margin_m']:.2f} m)", " m")
    st = cert["steady"]
    worst = max(abs(st["gamma_dot_rps"]), abs(st["chi_dot_rps"]), abs(st["V_dot_mps2"]))
    ground = st.get("reaches_ground_s")
    why = ("; not a flight state (V <= 0 or |gamma| >= 90 deg)" if st.get("flying") is False
           else "; x_N below the ground" if st.get("above_ground") is False
           else f"; sinks at {-st['climb_mps']:.2f} m/s: reaches the ground {ground:.0f} s "
           "after the horizon" if ground is not None else "")
    row("steady terminal flight (Eq. 21)", f"|rates| {worst:.1e}{why}", st["passed"])
    df = cert["defect"]
    row("integrator defect", f"{df['max_node_defect_m']:.4f} m (bound "
        f"{df['bound_m'] if df['bound_m'] is None else round(df['bound_m'], 4)} m)",
        df["passed"])
    bn = cert.get("between_nodes")
    if bn is not None:
        _pv_rows(row, "between nodes" + ("" if bn["enforced"] else " (not enforced)"),
                 bn["pvs"], "min_gauge", lambda v: f"min gauge {v['min_gauge']:.6f}")
    lim = cert.get("limits", {})
    if "reason" in lim:
        row("limits", lim["reason"], lim["passed"])
    for name, v in lim.items():
        if isinstance(v, dict):
            row(name.replace("_", " "), f"max violation {v['max_violation']:.2e} "
                f"{v['where']}", v["passed"])
    rc = cert.get("record")
    if rc is not None:
        why = []
        if rc["duplicate_pv_names"]:
            why.append(f"duplicate {', '.join(map(str, rc['duplicate_pv_names']))}")
        if not rc["terminal_input_is_last_input"]:
            why.append("terminal input differs")
        if rc["ragged_columns"]:
            why.append(f"columns of other lengths: {', '.join(rc['ragged_columns'])}")
        row("one PV per name, terminal input = last input", ", ".join(why), rc["passed"])
    if "margin" in cert:
        row("clearance asked for", f"margin_m {cert['margin']['margin_m']!r}",
            cert["margin"]["passed"])


def verify_table(label: str, cert: dict[str, Any], episode: bool) -> Table:
    """The table ``avoidopt verify`` prints."""
    t = Table(title=f"avoidopt verify {label}")
    for c in ("check", "figure", "result"):
        t.add_column(c)

    def row(check: str, figure: str, passed: bool) -> None:
        # names come from the record: printed as they are, never read as Rich markup
        t.add_row(escape(check), escape(figure), "pass" if passed else "FAIL")

    if episode:
        if cert.get("duplicate_pv_names"):
            row("one PV per name", ", ".join(map(str, cert["duplicate_pv_names"])), False)
        _pv_rows(row, "flown", cert["flown"], "min_gauge",
                 lambda v: f"min gauge {v['min_gauge']:.6f}")
        tm, dy = cert["timing"], cert["dynamics"]
        row("samples from 0 s to the end, no gaps", f"{tm['samples']} samples, largest gap "
            f"{tm['largest_gap_s']:.3f} s (step {tm['sample_s']:g} s)", tm["passed"])
        row("samples follow the dynamics", f"{dy['max_mismatch_m']:.4f} m at {dy['where']}",
            dy["passed"])
        if "start" in cert:
            row("start as in the scenario", f"{cert['start']['max_difference']:.2e}",
                cert["start"]["passed"])
        _placement_row(row, cert.get("placement"))
        _terrain_row(row, cert.get("terrain"))
        cl = cert["clearance"]
        asked = "none given" if cl["margin_m"] is None else f"{cl['margin_m']:.2f} m"
        _pv_rows(row, "clearance", cl["pvs"], "min_m",
                 lambda v: f"{'' if v['exact'] else '>= '}{v['min_m']:.2f} m at "
                 f"t = {v['t_s']:.2f} s (asked {asked})", " m")
    else:
        _verify_result_rows(row, cert)
    t.add_row("all", "", "PASSED" if cert["passed"] else "FAILED")
    return t
