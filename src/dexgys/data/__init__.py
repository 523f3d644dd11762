"""DexGYSNet data: the record format (reading, validation, writing) and the dataset loader (`dexgys.data.dataset`)."""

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

__all__ = [
    "ACTIONS",
    "Record",
    "RecordError",
    "atomic_write_json",
    "read_records",
    "read_records_lenient",
    "validate_record",
    "write_records",
]
