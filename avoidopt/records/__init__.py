"""Result records: ``result.json`` (self-describing) and the columnar trajectory table.

``load_trajectory``, ``load_flown`` and ``load_cycles`` (in ``avoidopt.records.tables``)
return pandas DataFrames.
"""

from avoidopt.records.io import atomic_write_bytes, write_json, write_parquet
from avoidopt.records.result import SCHEMA_VERSION, build_record, package_versions, write_result

__all__ = [
    "SCHEMA_VERSION",
    "atomic_write_bytes",
    "build_record",
    "package_versions",
    "write_json",
    "write_parquet",
    "write_result",
]
