"""DexGYSNet data: record reading, validation and writing."""

from dexgys.data.records import (
    ACTIONS,
    Record,
    RecordError,
    atomic_write_json,
    read_records,
    read_records_lenient,
    validate_record,
    write_records,
)

__all__ = ["ACTIONS", "Record", "RecordError", "atomic_write_json", "read_records", "read_records_lenient",
           "validate_record", "write_records"]
