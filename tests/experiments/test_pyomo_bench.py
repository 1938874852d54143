import pyomo.environ as pyo

from avoidopt.experiments.pyomo_bench import control_model, pyomo_report


def test_control_model_has_two_rows_per_step():
    m = control_model(20)
    rows = list(m.component_data_objects(pyo.Constraint, active=True))
    assert len(rows) == 40


def test_pyomo_report_rows():
    (row,) = pyomo_report(sizes=(40,), repeat=2)
    assert row["constraints"] == 80 and row["variables"] == 80  # x[0] is fixed
    assert row["termination"] == "optimal"
    assert row["resolve_iterations"] > 0 and row["compile_s"] > 0 and row["nl_write_s"] > 0
