"""Recordings in and estimates out: CSV files with a header row.

`read_recording` validates what it reads once, at the boundary: a missing
file, missing columns, unparsable or non-finite values (named by row),
unequal lengths and a non-uniform time column all raise ``ValueError`` with
a message that names the problem.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ._validation import check_uniform_grid

__all__ = ["read_recording", "write_columns"]


def read_recording(path, columns=("t", "u", "y")) -> dict:
    """Read named columns of a CSV file with a header row.

    Parameters
    ----------
    path : str or Path
        CSV file; the first row names the columns.
    columns : sequence of str
        Columns to return; the first is the time column and must be a
        uniform grid.

    Returns
    -------
    dict of ndarray
        One float array per requested column.

    Raises
    ------
    ValueError
        If the file is missing or empty, a column is missing, a value is
        not a finite number (the message names column and row), or the time
        column is not uniform.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"data file not found: {str(path)!r}")
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"data file {str(path)!r} is empty")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise ValueError(
            f"data file {str(path)!r} lacks column(s) {', '.join(missing)}; "
            f"it has {', '.join(header)}"
        )
    idx = [header.index(c) for c in columns]
    out = {c: np.empty(len(rows) - 1) for c in columns}
    for r, row in enumerate(rows[1:], start=1):
        if len(row) < len(header):
            raise ValueError(
                f"data row {r} has {len(row)} values; the header has {len(header)}")
        for c, i in zip(columns, idx):
            try:
                v = float(row[i])
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise ValueError(
                    f"data column {c} must be finite numbers; got {row[i]!r} "
                    f"in data row {r}"
                )
            out[c][r - 1] = v
    check_uniform_grid(columns[0], out[columns[0]], row_offset=1)
    return out


def write_columns(path, data: dict) -> None:
    """Write equal-length arrays as CSV columns, in the order of `data`."""
    names = list(data)
    table = np.column_stack([np.asarray(data[k], float) for k in names])
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in table:
            w.writerow([repr(float(v)) for v in row])
