"""What a compiled NLP was compiled from: a signature of the Pyomo model's structure.

A user may change a model after it was compiled: add or deactivate constraints, replace
an objective or a constraint's expression, add variables, fix or free them. Each of those
changes the NLP, and solving the old one would silently ignore it. :func:`signature`
records the identity of every active objective, constraint and named expression and of
their expressions, and the fixed variables; :func:`changes` says in words what differs.
(Parameter values and variable bounds are read at every solve: changing them needs no
recompilation.) It costs about 1 ms per 1,000 rows and variables.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pyomo.environ as pyo
from pyomo.core.base.constraint import ConstraintData


@dataclass(frozen=True)
class Signature:
    """A model's structure: its components and their expressions.

    Keyed by ``id``; the objects themselves are held (first in each entry), so that no id
    is reused while the signature lives and a replaced expression cannot be mistaken for
    a freed one. Names are looked up only to report a change.
    """

    objectives: dict[int, tuple[Any, ...]]
    constraints: dict[int, tuple[Any, ...]]
    expressions: dict[int, tuple[Any, ...]]
    variables: int
    fixed: dict[int, Any]


def signature(model: pyo.ConcreteModel) -> Signature:
    """The structure of ``model`` now."""
    objectives = {id(o): (o, o.expr, int(o.sense))
                  for o in model.component_data_objects(pyo.Objective, active=True)}
    constraints = {id(c): (c, *_expression(c))
                   for c in model.component_data_objects(pyo.Constraint, active=True)}
    expressions = {id(e): (e, e.expr)
                   for e in model.component_data_objects(pyo.Expression, active=True)}
    variables = list(model.component_data_objects(pyo.Var))
    return Signature(objectives, constraints, expressions, len(variables),
                     {id(v): v for v in variables if v.fixed})


def _expression(con: Any) -> tuple[Any, ...]:
    """The objects a constraint's expression is made of, compared by identity.

    ``expr`` for a ``pyomo.environ`` constraint; body and bounds for a ``pyomo.kernel``
    one (whose ``expr`` is built anew at each call); nothing for a row of a
    ``pyomo.repn.beta.matrix`` block (compared as the row itself).
    """
    if isinstance(con, ConstraintData):
        try:
            return (con.expr,)
        except AttributeError:
            return ()
    return (con.body, con.lower, con.upper)


def _names(names: list[str], limit: int = 3) -> str:
    """``end_alt``, ``corridor (51 entries)``: entries of one indexed component together."""
    counts: dict[str, int] = {}
    for n in names:
        base = n.split("[", 1)[0]
        counts[base] = counts.get(base, 0) + 1
    items = [name if counts[name.split("[", 1)[0]] == 1 else f"{name.split('[', 1)[0]} "
             f"({counts[name.split('[', 1)[0]]} entries)" for name in sorted(names)]
    unique = list(dict.fromkeys(items))
    shown = ", ".join(unique[:limit])
    return shown + (f" and {len(unique) - limit} more" if len(unique) > limit else "")


def changes(old: Signature, new: Signature) -> list[str]:
    """What differs between two signatures, one phrase each (empty: the same structure)."""
    out = []
    for label, a, b in (("objective", old.objectives, new.objectives),
                        ("constraint", old.constraints, new.constraints),
                        ("expression", old.expressions, new.expressions)):
        if a.keys() == b.keys() and all(
                x is y for k in b for x, y in zip(a[k], b[k], strict=True)):
            continue
        added = [b[k][0].name for k in b if k not in a]
        removed = [a[k][0].name for k in a if k not in b]
        changed = [b[k][0].name for k in b if k in a
                   and any(x is not y for x, y in zip(a[k], b[k], strict=True))]
        if added:
            out.append(f"added {label} {_names(added)}")
        if removed:
            out.append(f"removed or deactivated {label} {_names(removed)}")
        if changed:
            out.append(f"changed {label} {_names(changed)}")
    if new.variables != old.variables:
        out.append(f"{new.variables - old.variables:+d} variables")
    if new.fixed.keys() != old.fixed.keys():
        now = [v.name for k, v in new.fixed.items() if k not in old.fixed]
        before = [v.name for k, v in old.fixed.items() if k not in new.fixed]
        if now:
            out.append(f"fixed {_names(now)}")
        if before:
            out.append(f"freed {_names(before)}")
    return out
