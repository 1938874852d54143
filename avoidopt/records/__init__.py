"""Result records: ``result.json`` (self-describing) and the columnar trajectory table.

``load_trajectory``, ``load_flown`` and ``load_cycles`` (in ``avoidopt.records.tables``)
return pandas DataFrames. ``build_record`` and ``write_result`` load on first use (they
need the verifier and the solver stack), so that the atomic writers of
``avoidopt.records.io`` come without them.
"""

from __future__ import annotations

from typing import Any

from avoidopt.records.io import atomic_write_bytes, write_json, write_parquet

_RESULT = ("SCHEMA_VERSION", "build_record", "package_versions", "write_result")

__all__ = [
    "SCHEMA_VERSION",
    "atomic_write_bytes",
    "build_record",
    "package_versions",
    "write_json",
    "write_parquet",
    "write_result",
]


def __getattr__(name: str) -> Any:
    if name in _RESULT:
        from avoidopt.records import result

        return getattr(result, name)
    raise AttributeError(f"module 'avoidopt.records' has no attribute {name!r}")
