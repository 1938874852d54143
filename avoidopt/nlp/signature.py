"""What a compiled NLP was compiled from: a signature of the Pyomo model's structure.

A user may change a model after it was compiled: add or deactivate constraints, replace
an objective or a constraint's expression, add variables, fix or free them. Each of those
changes the NLP, and solving the old one would silently ignore it. :func:`signature`
records the identity of every active objective, constraint and named expression and of
their expressions, and the fixed variables; :func:`changes` says in words what differs.
(Parameter values and variable bounds are read at every solve: changing them needs no
recompilation.) It costs about 1 ms per 1,000 rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pyomo.environ as pyo


@dataclass(frozen=True)
class Signature:
    """A model's structure: its components and their expressions, keyed by name.

    The objects themselves are held (compared by identity), so that a replaced
    expression cannot be mistaken for a freed one whose ``id`` was reused.
    """

    objectives: dict[str, tuple[Any, ...]]
    constraints: dict[str, tuple[Any, ...]]
    expressions: dict[str, tuple[Any, ...]]
    variables: int
    fixed: frozenset[str]


def signature(model: pyo.ConcreteModel) -> Signature:
    """The structure of ``model`` now."""
    objectives = {o.name: (o, o.expr, int(o.sense))
                  for o in model.component_data_objects(pyo.Objective, active=True)}
    constraints = {c.name: (c, c.expr)
                   for c in model.component_data_objects(pyo.Constraint, active=True)}
    expressions = {e.name: (e, e.expr)
                   for e in model.component_data_objects(pyo.Expression, active=True)}
    variables = list(model.component_data_objects(pyo.Var))
    return Signature(objectives, constraints, expressions, len(variables),
                     frozenset(v.name for v in variables if v.fixed))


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
        added = [n for n in b if n not in a]
        removed = [n for n in a if n not in b]
        changed = [n for n in b if n in a
                   and any(x is not y for x, y in zip(a[n], b[n], strict=True))]
        if added:
            out.append(f"added {label} {_names(added)}")
        if removed:
            out.append(f"removed or deactivated {label} {_names(removed)}")
        if changed:
            out.append(f"changed {label} {_names(changed)}")
    if new.variables != old.variables:
        out.append(f"{new.variables - old.variables:+d} variables")
    if new.fixed != old.fixed:
        now, before = new.fixed - old.fixed, old.fixed - new.fixed
        if now:
            out.append(f"fixed {_names(list(now))}")
        if before:
            out.append(f"freed {_names(list(before))}")
    return out
