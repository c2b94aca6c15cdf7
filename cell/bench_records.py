"""The bench's run records under their old module path (`benchmarks/` imports it); they live in
`cell.bench.records`."""

from cell.bench.records import (
    RECORDS_FILE,
    append_record,
    code_version,
    conditions,
    differences,
    platform_description,
    read_records,
    reusable,
    run_key,
)

__all__ = [
    "RECORDS_FILE",
    "append_record",
    "code_version",
    "conditions",
    "differences",
    "platform_description",
    "read_records",
    "reusable",
    "run_key",
]
