"""solve_nlp's fixed variables and free rows: what cyipopt sees is the rest (nlp.reduced)."""

import numpy as np
import pyomo.environ as pyo

from avoidopt.nlp import compile_model, solve_nlp


def _model(with_all: bool = True) -> pyo.ConcreteModel:
    """min (x-1)^2 + (y-2)^2 + z^2 + w^2 s.t. x + y >= 4, x y z >= -3, z + w >= -1 (scaled)."""
    m = pyo.ConcreteModel()
    m.x = pyo.Var(initialize=0.5, bounds=(-5, 5))
    m.y = pyo.Var(initialize=0.5)
    m.z = pyo.Var(initialize=0.3, bounds=(0, None))
    m.w = pyo.Var(initialize=0.2)
    m.o = pyo.Objective(expr=(m.x - 1) ** 2 + (m.y - 2) ** 2 + m.z ** 2 + m.w ** 2)
    m.sum = pyo.Constraint(expr=m.x + m.y >= 4)
    if with_all:  # the rows the reduced solve frees: z's two
        m.prod = pyo.Constraint(expr=m.x * m.y * m.z >= -3)
        m.zw = pyo.Constraint(expr=m.z + m.w >= -1)
    m.scaling_factor = pyo.Suffix(direction=pyo.Suffix.EXPORT)
    m.scaling_factor[m.sum] = 0.5
    m.scaling_factor[m.x] = 2.0
    return m


def test_fixed_variables_and_free_rows_are_the_smaller_nlp():
    """z held at 0 and the rows holding z freed: the same iterates as the NLP without them
    (same iterations, same point), the answer in the whole NLP's order, multipliers 0 at
    the fixed variable and the free rows."""
    full = compile_model(_model())
    names = [v.name for v in full.variables]
    rows = [c.name for c in full.constraints]
    z = names.index("z")
    free = np.array([rows.index("prod"), rows.index("zw")])
    res = solve_nlp(full, fixed=np.array([z]), free=free, frontend="cyipopt")
    small = _model(with_all=False)
    small.z.fix(0.0)
    ref = solve_nlp(compile_model(small), frontend="cyipopt")
    assert res.status == ref.status == "optimal"
    assert res.iterations == ref.iterations
    kept = [k for k in range(len(names)) if k != z]
    small_names = [v.name for v in compile_model(small).variables]
    assert np.array_equal(res.x[kept], ref.x[[small_names.index(names[k]) for k in kept]])
    assert res.x[z] == 0.0 and res.mult_x_L[z] == res.mult_x_U[z] == 0.0
    assert np.all(res.mult_g[free] == 0.0) and res.mult_g[rows.index("sum")] != 0.0
    assert abs(res.objective - ref.objective) <= 1e-12


def test_a_warm_start_is_reduced_too():
    """Multipliers in the whole NLP's order, given to a reduced solve: the same iterates as
    the smaller NLP warm-started with its own entries of them."""
    full = compile_model(_model())
    names = [v.name for v in full.variables]
    rows = [c.name for c in full.constraints]
    z = np.array([names.index("z")])
    free = np.array([rows.index("prod"), rows.index("zw")])
    first = solve_nlp(full, fixed=z, free=free, frontend="cyipopt")
    x0 = first.x + 0.05  # off the optimum: the warm start has steps to take
    opts = {"warm_start_init_point": "yes", "mu_init": 1e-4, "warm_start_bound_push": 1e-6,
            "warm_start_mult_bound_push": 1e-6}
    warm = solve_nlp(full, x0=x0, fixed=z, free=free, frontend="cyipopt", options=opts,
                     mult_g=first.mult_g, mult_x_L=first.mult_x_L, mult_x_U=first.mult_x_U)
    small = _model(with_all=False)
    small.z.fix(0.0)
    nlp = compile_model(small)
    at = [names.index(v.name) for v in nlp.variables]
    ref = solve_nlp(nlp, x0=x0[at], frontend="cyipopt", options=opts,
                    mult_g=first.mult_g[[rows.index("sum")]], mult_x_L=first.mult_x_L[at],
                    mult_x_U=first.mult_x_U[at])
    assert warm.status == ref.status == "optimal" and warm.iterations == ref.iterations
    assert np.array_equal(warm.x[at], ref.x)
