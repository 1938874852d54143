"""Campaign files: a base scenario plus a grid and seeded random samples over named fields.

```yaml
name: urban-headings
base: ../urban.yaml                 # relative to this file, or a built-in name
grid:                               # every combination
  initial_state.chi_deg: [-10, 0, 10]
  initial_state.V_mps: [120, 140]
samples:                            # and, for each grid point, seeded random draws
  count: 10
  seed: 1
  fields:
    initial_state.yc_m: {uniform: [-100, 100]}
    prohibited_volumes.0.center_m: {uniform: [[1400, -50, 0], [1600, 50, 0]]}
```

A field is a dotted path into the scenario (list items by index); values replace what
the base scenario holds there.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import Field, ValidationError, field_validator

from avoidopt.errors import Problem, ScenarioError
from avoidopt.scenario.edit import with_changes
from avoidopt.scenario.fields import Frozen
from avoidopt.scenario.loader import StrictLoader, check_size, format_path

FieldPath = Annotated[str, Field(pattern=r"^[A-Za-z_][\w]*(\.[^.\s][^.]*)*$")]
"""A dotted field: a key, then keys, indices or element names (``prohibited_volumes.
radio-mast.radius_m``, ``prohibited_volumes.l-block/1.center_m``; a name may not hold a dot)."""


class Uniform(Frozen):
    """A uniform draw between two bounds (scalars, or vectors drawn per component)."""

    uniform: list[Any] = Field(min_length=2, max_length=2)
    """``[low, high]``: finite numbers, or vectors of one length, ``low <= high``."""

    @field_validator("uniform")
    @classmethod
    def _bounds(cls, v: list[Any]) -> list[Any]:
        lo, hi = v
        if isinstance(lo, list) != isinstance(hi, list) or (
                isinstance(lo, list) and len(lo) != len(hi)):
            raise ValueError(f"low and high must be two numbers or two vectors of one "
                             f"length, got {lo!r} and {hi!r}")
        flat_lo = lo if isinstance(lo, list) else [lo]
        flat_hi = hi if isinstance(hi, list) else [hi]
        for a, b in zip(flat_lo, flat_hi, strict=True):
            if not all(isinstance(x, int | float) and not isinstance(x, bool)
                       and math.isfinite(x) for x in (a, b)):
                raise ValueError(f"bounds must be finite numbers, got {a!r} and {b!r}")
            if a > b:
                raise ValueError(f"low ({a}) is above high ({b})")
        return v


class Samples(Frozen):
    """Seeded random samples."""

    count: int = Field(1, ge=1, le=1_000_000)
    """Draws per grid point."""
    seed: int = 0
    """Seed of the generator (numpy's default), so the campaign is reproducible."""
    fields: dict[FieldPath, Uniform] = Field(default_factory=dict)
    """Field -> distribution."""
    shared: bool = False
    """The same draws at every grid point (paired cases: a grid over ``simulation.init``
    then compares initialisations on the same encounters); default fresh draws each."""


class CampaignSpec(Frozen):
    """A campaign: base scenario, grid and samples."""

    name: str | None = None
    """Campaign name; default the file stem."""
    base: str
    """Base scenario: a path relative to the campaign file, or a built-in name."""
    grid: dict[FieldPath, list[Any]] = Field(default_factory=dict)
    """Field -> values; every combination is a case."""
    samples: Samples = Field(default_factory=Samples)
    """Random draws per grid point."""
    mode: Literal["solve", "simulate", "approach"] = "solve"
    """``solve``: one solve per case; ``simulate``: one closed-loop episode per case;
    ``approach``: the paper's Fig. 12 comparison along the case's approach
    (:func:`avoidopt.experiments.fig12.approach_row`)."""

    @field_validator("grid")
    @classmethod
    def _non_empty(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        empty = [k for k, vals in v.items() if not vals]
        if empty:
            raise ValueError(f"grid fields without values: {', '.join(empty)}")
        return v


@dataclass(frozen=True)
class Case:
    """One case: its index, its field values, and a key that identifies it for resuming."""

    index: int
    params: dict[str, Any]

    @property
    def key(self) -> str:
        """Hash of the field values."""
        blob = json.dumps(self.params, sort_keys=True, default=float)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Campaign:
    """A loaded campaign: its spec, where it came from, and its cases."""

    spec: CampaignSpec
    source: Path
    base_path: str
    cases: tuple[Case, ...]

    @property
    def label(self) -> str:
        """Campaign name or file stem."""
        return self.spec.name or self.source.stem

    @property
    def hash(self) -> str:
        """Hash of the spec: an output folder belongs to one campaign."""
        blob = json.dumps(self.spec.model_dump(mode="json"), sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _draw(rng: np.random.Generator, dist: Uniform) -> Any:
    lo, hi = (np.asarray(b, float) for b in dist.uniform)
    value = np.asarray(rng.uniform(lo, hi))
    return value.tolist() if value.ndim else float(value)


def expand(spec: CampaignSpec) -> tuple[Case, ...]:
    """All cases: the grid's product, each with ``samples.count`` seeded draws."""
    keys = list(spec.grid)
    rng = np.random.default_rng(spec.samples.seed)
    shared = [{k: _draw(rng, d) for k, d in spec.samples.fields.items()}
              for _ in range(spec.samples.count)] if spec.samples.shared else None
    cases = []
    for combo in itertools.product(*(spec.grid[k] for k in keys)):
        for n in range(spec.samples.count):
            params = dict(zip(keys, combo, strict=True))
            params.update(shared[n] if shared is not None else
                          {k: _draw(rng, d) for k, d in spec.samples.fields.items()})
            cases.append(Case(len(cases), params))
    return tuple(cases)


def changes_for(params: dict[str, Any], base: dict[str, Any],
                file: str = "<input>") -> dict[str, Any]:
    """The scenario dict with each dotted field replaced (a copy; :func:`with_changes`).

    ``file``: the base scenario's, named by a path that names nothing.
    """
    return with_changes(base, params, file)


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file; every problem names the file and key path."""
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8")
        data = yaml.load(text, Loader=StrictLoader)  # noqa: S506
    except OSError as exc:
        raise ScenarioError([Problem(file, "", f"cannot read: {exc.strerror}")]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        msg = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise ScenarioError([Problem(file, "", f"invalid YAML: {msg}",
                                     mark.line + 1 if mark is not None else None)]) from None
    if not isinstance(data, dict):
        raise ScenarioError([Problem(file, "", "a campaign must be a mapping")])
    check_size(data, file, text)
    try:
        spec = CampaignSpec.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError([Problem(file, format_path(e["loc"]),
                                     e["msg"].removeprefix("Value error, "))
                             for e in exc.errors()]) from None
    base = Path(spec.base)
    base_path = str(path.parent / base) if not base.is_absolute() and (
        path.parent / base).exists() else spec.base
    return Campaign(spec, path, base_path, expand(spec))
