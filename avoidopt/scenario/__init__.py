"""Scenario files: YAML loading (safe loader), pydantic schema, provenance of every problem."""

from pathlib import Path

from avoidopt._resources import data_dir
from avoidopt.scenario.loader import (
    for_episode,
    load_scenario,
    parse_scenario,
    portable,
    resolve_path,
    scenario_hash,
    scenario_with,
    validate_scenario,
)
from avoidopt.scenario.schema import Scenario


def scenarios_dir() -> Path:
    """The folder of the built-in scenarios (``hemisphere.yaml``, ``campaigns/``, ...)."""
    return data_dir("scenarios")


__all__ = [
    "Scenario",
    "for_episode",
    "load_scenario",
    "parse_scenario",
    "portable",
    "resolve_path",
    "scenario_hash",
    "scenario_with",
    "scenarios_dir",
    "validate_scenario",
]
