"""Edits of scenario data by field path: one spelling for Python and campaigns alike.

A change is either nested (``{"horizon": {"integrator": "rk4"}}``, merged into what is
there) or dotted (``{"prohibited_volumes.0.radius_m": 300.0}``, one field replaced). A
dotted path names a list's element by its index or, where the elements have names (PVs,
footprint imports), by name: ``"prohibited_volumes.dome.radius_m"``.
"""

from __future__ import annotations

import json
import re
from typing import Any

from avoidopt.errors import Problem, ScenarioError


def _merge(base: Any, changes: Any) -> Any:
    if isinstance(base, dict) and isinstance(changes, dict):
        return {**base, **{k: _merge(base.get(k), v) for k, v in changes.items()}}
    return changes


def _element(node: list[Any], part: str, path: str, file: str) -> int:
    """The index in ``node`` that ``part`` (an index or a name) of ``path`` stands for.

    An element named like an index (a PV named ``"1"``) that is not that element makes
    the path ambiguous: an error, not a silent choice.
    """
    named = [i for i, e in enumerate(node) if isinstance(e, dict) and e.get("name") == part]
    if re.fullmatch(r"-?[0-9]+", part):
        k = int(part)
        if not -len(node) <= k < len(node):
            raise ScenarioError([Problem(file, path, f"no element {k}: the list has "
                                         f"{len(node)}")])
        if named and named != [k % len(node)]:
            raise ScenarioError([Problem(file, path, f"ambiguous: element {k}, or the "
                                         f"element named {part!r}")])
        return k
    if len(named) != 1:
        why = "no element" if not named else f"{len(named)} elements"
        raise ScenarioError([Problem(file, path, f"{why} named {part!r}")])
    return named[0]


def set_field(data: dict[str, Any], path: str, value: Any, file: str = "<input>") -> None:
    """Replace the field at dotted ``path`` of ``data`` (in place) by ``value``.

    Missing mappings on the way are made; a list element is named by index or name.

    Raises:
        ScenarioError: An index out of range, a name no element (or several) has, or a
            path through a value that is neither a mapping nor a list.
    """
    parts = path.split(".")
    node: Any = data
    for i, p in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            k = _element(node, p, ".".join(parts[:i + 1]), file)
            if last:
                node[k] = value
            else:
                node = node[k]
        elif isinstance(node, dict):
            if last:
                node[p] = value
            else:
                node = node.setdefault(p, {})
        else:
            raise ScenarioError([Problem(file, ".".join(parts[:i]),
                                         f"is {type(node).__name__}, not a mapping or list")])


def with_changes(data: dict[str, Any], changes: dict[str, Any],
                 file: str = "<input>") -> dict[str, Any]:
    """A copy of ``data`` with ``changes`` applied in order: nested ones merged, dotted ones set.

    In order: a dotted change after a nested one to the same field wins, and the reverse.
    """
    out = json.loads(json.dumps(data))
    for key, value in changes.items():
        if "." in key:
            set_field(out, key, value, file)
        else:
            out[key] = _merge(out.get(key), value)
    return out
