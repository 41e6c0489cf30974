"""The rows a parked run keeps of the output it leaves out (comparisons.parking): named rows, each a dict of
scalars and of tables (column -> array), in one npz file of the run folder, read back to the same bits. An
adapter's `park_state` writes them and its tables read them in place of the writes or frames left out."""
from __future__ import annotations

from pathlib import Path

import numpy as np

PARKED_ROWS = "parked_rows.npz"


def save_rows(path: Path, rows: dict[str, dict]) -> None:
    """Each row's scalars under `<row>|<name>|` and its tables' columns under `<row>|<table>|<column>`."""
    arrays = {}
    for key, row in rows.items():
        for name, value in row.items():
            if isinstance(value, dict):
                arrays.update({f"{key}|{name}|{column}": np.asarray(v) for column, v in value.items()})
            else:
                arrays[f"{key}|{name}|"] = np.asarray(value)
    np.savez(path, **arrays)


def load_rows(path: Path) -> dict[str, dict]:
    """`save_rows`'s rows back ({} when the file is not there)."""
    if not Path(path).exists():
        return {}
    rows: dict[str, dict] = {}
    with np.load(path) as data:
        for name in data.files:
            key, field, column = name.rsplit("|", 2)
            row = rows.setdefault(key, {})
            if column:
                row.setdefault(field, {})[column] = data[name]
            else:
                row[field] = data[name][()]
    return rows
