"""Load a scenario YAML file (safe loader only), validate it and lower its PVs.

All problems found are gathered and raised at once as a :class:`ScenarioError`, each naming
the file, the key path and, where the YAML node is known, the line.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any, get_args

import numpy as np
import yaml
from pydantic import ValidationError

from avoidopt._resources import builtin_scenario, data_dir
from avoidopt.aircraft.data import AircraftData, load_aircraft
from avoidopt.errors import AircraftError, Problem, ScenarioError, ShapeError
from avoidopt.scenario.edit import with_changes
from avoidopt.scenario.footprints import geojson_path, import_footprints
from avoidopt.scenario.schema import Scenario
from avoidopt.scenario.simulation import PilotSpec
from avoidopt.scenario.terrain import REACH_SPEED_FACTOR, import_terrain
from avoidopt.scenario.volumes import PVSpec


def _key_path(loc: tuple[Any, ...], data: Any) -> tuple[tuple[Any, ...], str]:
    """Map a pydantic error location onto the raw data, skipping union tags."""
    keys: list[Any] = []
    node = data
    for part in loc:
        in_dict = isinstance(node, dict) and part in node
        in_list = isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node)
        if in_dict or in_list:
            node = node[part]
            keys.append(part)
        elif isinstance(node, dict | list) and not (isinstance(part, str) and part in _TAG_NAMES):
            keys.append(part)
            node = None
    return tuple(keys), format_path(keys)


# pydantic puts union tags (PV and pilot kinds) and validator names into error locations
_TAG_NAMES = {get_args(spec.model_fields["kind"].annotation)[0]
              for union in (PVSpec, PilotSpec) for spec in get_args(get_args(union)[0])} | {
    "function-after", "function-before", "function-plain", "list[float]"}


def format_path(keys: list[Any] | tuple[Any, ...]) -> str:
    """``('a', 2, 'b')`` -> ``a[2].b``; a key that is not a plain word is quoted: ``a["x y"]``."""
    out = ""
    for k in keys:
        if isinstance(k, int):
            out += f"[{k}]"
        elif isinstance(k, str) and k and k.isprintable() and not any(c in k for c in ' .[]"'):
            out += f".{k}" if out else k
        else:
            out += f"[{json.dumps(str(k))}]"
    return out


class StrictLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """PyYAML's safe loader that refuses a key given twice in one mapping.

    Its parser is in C (libyaml) where the wheel has it: a 10,000-PV file parses in 1.2 s
    instead of 4.4 s. YAML says keys are unique; PyYAML keeps the last silently (two
    ``initial_state:`` blocks were solved from the second).
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        """The mapping, or an error at the second of two equal keys (merge keys aside)."""
        seen: set[tuple[str, str]] = set()
        for key, _ in node.value:
            if isinstance(key, yaml.ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
                ident = (key.tag, key.value)
                if ident in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key.value!r}", key.start_mark)
                seen.add(ident)
        return super().construct_mapping(node, deep=deep)


_SAFE_LOADER = StrictLoader

MAX_VALUES = 1_000_000
"""Most values a YAML document may stand for, its aliases expanded (a 10,000-PV scene is
about 200,000): a few hundred bytes of nested aliases stand for 10^7 and took 25 s and
2 GB to validate."""


def expanded_size(data: Any, limit: int = MAX_VALUES) -> int:
    """Values ``data`` stands for with every alias expanded (each use of a shared object).

    Counting stops past ``limit``; a recursive document counts as past it. Linear in the
    distinct objects.
    """
    memo: dict[int, int] = {}
    visiting: set[int] = set()
    stack: list[tuple[Any, bool]] = [(data, False)]
    while stack:
        obj, done = stack.pop()
        key = id(obj)
        children = list(obj.values()) if isinstance(obj, dict) else obj
        nested = [c for c in children if isinstance(c, dict | list)]
        if done:
            visiting.discard(key)
            memo[key] = min(limit + 1, 1 + len(children) - len(nested)
                            + sum(memo[id(c)] for c in nested))
            continue
        if key in memo:
            continue
        if any(id(c) in visiting for c in nested) or key in visiting:
            return limit + 1  # an alias inside itself
        visiting.add(key)
        stack.append((obj, True))
        stack.extend((c, False) for c in nested if id(c) not in memo)
    return memo.get(id(data), 1)


def check_size(data: Any, file: str, text: str) -> None:
    """Refuse a document that stands for more than :data:`MAX_VALUES` values.

    Only a document with an anchor (``&``) can share an object, so only such a one is
    counted (0.34 s for a 10,000-PV scene, otherwise nothing).
    """
    if "&" in text and isinstance(data, dict | list) and expanded_size(data) > MAX_VALUES:
        raise ScenarioError([Problem(file, "", f"the YAML stands for more than {MAX_VALUES:,} "
                                               "values once its aliases are expanded")])


def _line_index(text: str) -> dict[tuple[Any, ...], int]:
    """Line (1-based) of every key and list item in a YAML document, by key path."""
    index: dict[tuple[Any, ...], int] = {}
    try:
        root = yaml.compose(text, Loader=_SAFE_LOADER)
    except yaml.YAMLError:
        return index

    def walk(node: yaml.Node, path: tuple[Any, ...]) -> None:
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                key = k.value
                index[path + (key,)] = k.start_mark.line + 1
                walk(v, path + (key,))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                index[path + (i,)] = v.start_mark.line + 1
                walk(v, path + (i,))

    if root is not None:
        walk(root, ())
    return index


class _Lines(Mapping):
    """The line index of a document, built on the first lookup: only errors need it."""

    def __init__(self, text: str) -> None:
        self._text = text
        self._index: dict[tuple[Any, ...], int] | None = None

    def _get(self) -> dict[tuple[Any, ...], int]:
        if self._index is None:
            self._index = _line_index(self._text)
        return self._index

    def __getitem__(self, key: tuple[Any, ...]) -> int:
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())


def _line_for(index: Mapping[tuple[Any, ...], int], keys: tuple[Any, ...]) -> int | None:
    for n in range(len(keys), 0, -1):
        if keys[:n] in index:
            return index[keys[:n]]
    return None


def resolve_path(ref: str | Path) -> Path:
    """A scenario file path, or the built-in scenario of that name."""
    path = Path(ref)
    if path.is_file():
        return path
    builtin = builtin_scenario(str(ref))
    return builtin if builtin is not None else path


def load_scenario(ref: str | Path) -> Scenario:
    """Read, validate and lower a scenario.

    Args:
        ref: Path of a YAML file, or the name of a built-in scenario (``hemisphere``).

    Raises:
        ScenarioError: With every problem found in the file.
    """
    path = resolve_path(ref)
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        names = sorted(p.stem for p in data_dir("scenarios").glob("*.yaml"))
        raise ScenarioError([Problem(file, "", "file not found, and no built-in scenario of "
                                     f"that name (built-in: {', '.join(names)})")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError([Problem(file, "", f"cannot read file: {exc}")]) from None
    return parse_scenario(text, file, base_dir=path.parent, default_name=path.stem)


def parse_scenario(text: str, file: str = "<input>", base_dir: Path | None = None,
                   default_name: str | None = None) -> Scenario:
    """Validate scenario YAML text; see :func:`load_scenario`."""
    try:
        data = yaml.load(text, Loader=_SAFE_LOADER)  # noqa: S506 (the safe loader, in C)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        msg = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise ScenarioError([Problem(file, "", f"invalid YAML: {msg}", line)]) from None
    if data is None:
        raise ScenarioError([Problem(file, "", "file is empty")])
    check_size(data, file, text)
    return validate_scenario(data, file, base_dir, default_name, _Lines(text))


def scenario_with(scenario: Scenario, changes: dict[str, Any]) -> Scenario:
    """A validated copy of ``scenario`` with ``changes`` applied (:mod:`avoidopt.scenario.edit`).

    Nested changes are merged, dotted ones replace one field; a list element is named by
    index or by name, as campaigns name them. Examples:
    ``scenario_with(sc, {"horizon": {"integrator": "rk4"}})``,
    ``scenario_with(sc, {"prohibited_volumes.dome.radius_m": 300.0})``.

    Raises:
        ScenarioError: A path that names nothing, or a result that does not validate.
    """
    # only what the file set: a default written out reads as set (terrain's reach counts
    # the episode's duration only where the scenario has a simulation section)
    data = with_changes(scenario.model_dump(mode="json", exclude_none=True, exclude_unset=True),
                        changes, scenario.source)
    base = scenario._base_dir  # where its relative files were read from
    if base is None and scenario.source != "<input>":
        base = Path(scenario.source).parent
    return validate_scenario(data, scenario.source, base, scenario.label)


def validate_scenario(data: Any, file: str = "<input>", base_dir: Path | None = None,
                      default_name: str | None = None,
                      lines: Mapping[tuple[Any, ...], int] | None = None) -> Scenario:
    """Validate already-parsed scenario data and lower its PVs; see :func:`load_scenario`."""
    lines = {} if lines is None else lines
    if not isinstance(data, dict):
        raise ScenarioError([Problem(file, "", f"top level must be a mapping, got "
                                     f"{type(data).__name__}")])
    problems: list[Problem] = []
    warnings: list[Problem] = []
    imported: set[str] = set()
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        for err in exc.errors():
            keys, where = _key_path(err["loc"], data)
            msg = err["msg"].removeprefix("Value error, ")
            problems.append(Problem(file, where, msg, _line_for(lines, keys)))
        scenario = None
    aircraft: AircraftData | None = None
    try:
        ref = data.get("aircraft", "b767-300")
        aircraft = load_aircraft(ref if isinstance(ref, dict) else str(ref), base_dir)
    except AircraftError as exc:
        problems += [Problem(file, "aircraft", p.message if not p.path else str(p),
                             _line_for(lines, ("aircraft",))) for p in exc.problems]
    if scenario is not None:
        pvs = []
        names: dict[str, int] = {}
        for i, spec in enumerate(scenario.prohibited_volumes):
            keys = ("prohibited_volumes", i)
            name = spec.name or f"{spec.kind}-{i}"
            if name in names:
                problems.append(Problem(file, format_path(keys) + ".name",
                                        f"duplicate PV name {name!r} (also item {names[name]})",
                                        _line_for(lines, keys + ("name",))))
            names[name] = i
            try:
                pv = spec.shape().canonical(name)
                velocity = np.asarray(spec.velocity_mps, dtype=float)
                if np.any(velocity != 0.0):  # NaN too: replace() rejects it
                    pv = replace(pv, velocity=velocity)
                pvs.append(pv)
            except (ShapeError, ValueError) as exc:
                problems.append(Problem(file, format_path(keys), str(exc), _line_for(lines, keys)))
        taken = set(names)
        for i, imp in enumerate(scenario.footprints):
            new, bad, warn = import_footprints(imp, f"footprints[{i}]", file, base_dir, taken)
            pvs += new
            imported |= {pv.name for pv in new}
            problems += bad
            warnings += warn
        if scenario.terrain is not None and aircraft is not None:
            new, bad = _terrain(scenario, aircraft, file, base_dir)
            pvs += new
            imported |= {pv.name for pv in new}
            problems += bad
        problems += _clashes(pvs, file)
    problems += _target_problems(data, file, lines, imported)
    if problems:
        raise ScenarioError(problems)
    assert scenario is not None and aircraft is not None
    if scenario.bounds.terminal_gamma_min_deg < 0.0:  # allowed, but not safe forever
        keys = ("bounds", "terminal_gamma_min_deg")
        warnings.append(Problem(file, format_path(keys), "below 0: a plan may end descending, "
                                "and its terminal ray then reaches the ground; such a plan "
                                "is safe over its horizon only, and its certificate fails",
                                _line_for(lines, keys)))
    scenario._pvs = tuple(pvs)
    scenario._warnings = tuple(warnings)
    scenario._source = file
    scenario._base_dir = base_dir
    scenario._aircraft = aircraft
    scenario._name = scenario.name or default_name or "scenario"
    return scenario


def _terrain(scenario: Scenario, aircraft: AircraftData, file: str, base_dir: Path | None
             ) -> tuple[list, list[Problem]]:
    """The terrain's cells near the flight (:mod:`avoidopt.scenario.terrain`)."""
    margin = scenario.safety.margin_m
    clearance = 0.5 * aircraft.wing_span_m if margin is None else float(margin)
    sim = scenario.simulation.duration_s if "simulation" in scenario.model_fields_set else 0.0
    scenario._terrain_s = _covered_s(scenario, clearance, scenario.horizon.tf_s + sim)
    return import_terrain(scenario.terrain, file, base_dir, scenario.initial_state.as_array(),
                          scenario.horizon.tf_s + sim, clearance, float(scenario.bounds.z_min_m))


def _covered_s(scenario: Scenario, clearance_m: float, flight_s: float) -> float:
    """Flight time (s) from x(t0) a scenario's terrain cells cover.

    By default the cells are loaded for ``flight_s``: the horizon, plus the episode's
    duration where the file has a simulation section (a single solve needs no more). An
    explicit ``terrain.reach_m`` covers what the default reach would at that length.
    """
    spec = scenario.terrain
    if spec.reach_m is None:
        return float(flight_s)
    clearance = clearance_m if spec.clearance_m is None else float(spec.clearance_m)
    return max(spec.reach_m - clearance, 0.0) / (
        REACH_SPEED_FACTOR * float(scenario.initial_state.V_mps))


def for_episode(scenario: Scenario, duration_s: float | None = None) -> Scenario:
    """The scenario with its terrain loaded for an episode and the horizon beyond it.

    The episode lasts ``duration_s`` (default: the scenario's ``simulation.duration_s``);
    the copy's ``simulation.duration_s`` is set to it. Where the terrain already covers
    it, or its ``terrain.reach_m`` is the user's (the loop then refuses the episode,
    naming it), the same scenario.

    Without a simulation section a scenario's terrain has cells for one horizon's flight
    only. An episode flown on it goes on past them, where the ground stands only as the
    coarse tiles (conservative: a valley is filled to its tile's hull), and the raster's
    edge was checked for that reach only: past the edge, with no ``outside``, nothing
    stands at all. Here a reach beyond the edge is the usual input error.
    """
    duration = scenario.simulation.duration_s if duration_s is None else float(duration_s)
    if (scenario.terrain_flight_s >= scenario.horizon.tf_s + duration - 1e-9
            or scenario.terrain.reach_m is not None):
        return scenario
    return scenario_with(scenario, {"simulation.duration_s": duration})


def _clashes(pvs: list, file: str) -> list[Problem]:
    """Two PVs of one name, whatever made them (records and certificates go by name)."""
    seen: set[str] = set()
    twice = sorted({pv.name for pv in pvs if pv.name in seen or seen.add(pv.name)})
    return [Problem(file, "footprints", f"two prohibited volumes are named {n!r}; rename one")
            for n in twice]


def _target_problems(data: dict, file: str, lines: Mapping,
                     imported: set[str] = frozenset()) -> list[Problem]:
    """A pursuit pilot's target must name a PV.

    Checked on the raw data, so that it is reported beside any other problem.
    """
    sim = data.get("simulation")
    pilot = sim.get("pilot") if isinstance(sim, dict) else None
    if not isinstance(pilot, dict) or pilot.get("kind") != "pursuit":
        return []
    target = pilot.get("target")
    raw = data.get("prohibited_volumes") or []
    names = {(pv.get("name") or f"{pv.get('kind')}-{i}") for i, pv in enumerate(raw)
             if isinstance(pv, dict)} if isinstance(raw, list) else set()
    if not isinstance(target, str) or target in names or target in imported:
        return []
    keys = ("simulation", "pilot", "target")
    return [Problem(file, format_path(keys), f"no PV named {target!r}", _line_for(lines, keys))]


def portable(scenario: Scenario) -> dict[str, Any]:
    """The scenario as data that validates anywhere: every file it references inlined.

    A Dask worker on another machine shares no files with the client: the aircraft model
    is carried as data and each footprint import's GeoJSON as ``geojson``, so that
    ``validate_scenario(portable(sc), sc.source)`` gives the same scenario with no file
    read. (``init``, a previous ``result.json``, stays a path: campaigns do not read it.)
    """
    data = scenario.model_dump(mode="json", exclude_none=True)
    data["aircraft"] = scenario.aircraft_data.model_dump(mode="json")
    src = Path(scenario.source)
    base_dir = src.parent if src.is_file() else None
    for i, imp in enumerate(data.get("footprints", [])):
        if "geojson" in imp:
            continue
        path = geojson_path(imp["file"], base_dir)
        try:
            imp["geojson"] = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ScenarioError([Problem(scenario.source, f"footprints[{i}].file",
                                         f"cannot read {path}: {exc}")]) from None
    return data


def scenario_hash(scenario: Scenario) -> str:
    """SHA-256 of the validated scenario's canonical JSON."""
    blob = json.dumps(scenario.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()
