"""Scenario files: YAML loading (safe loader), pydantic schema, provenance of every problem."""

from avoidopt.scenario.loader import (
    load_scenario,
    parse_scenario,
    portable,
    resolve_path,
    scenario_hash,
    scenario_with,
    validate_scenario,
)
from avoidopt.scenario.schema import Scenario

__all__ = [
    "Scenario",
    "load_scenario",
    "parse_scenario",
    "portable",
    "resolve_path",
    "scenario_hash",
    "scenario_with",
    "validate_scenario",
]
