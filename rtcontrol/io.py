"""Recordings in and estimates out: CSV files with a header row, MATLAB files.

`read_recording` and `load_recording` validate what they read once, at the
boundary: a missing or unreadable file, missing columns or variables,
unparsable or non-finite values (named by row or index), unequal lengths and
a non-uniform time vector all raise ``ValueError`` with a message that names
the problem.

Rows in messages about CSV files count data rows from 1 (the header is row
0); indices in messages about MATLAB files count from 0.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ._validation import check_positive, check_uniform_grid

__all__ = ["atomic_write", "load_recording", "read_recording", "write_columns"]


def _not_finite(what: str, value, where: str) -> ValueError:
    """The one message for a value that is not a finite number."""
    return ValueError(f"{what} must be finite numbers; got {value!r} {where}")


def _parse_value(what: str, text: str, where: str) -> float:
    """Return `text` as a finite float; raise `_not_finite` otherwise (a
    number as CSV writes one: Python's digit separators, ``1_0``, are not)."""
    try:
        v = float(text) if "_" not in text else math.nan
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise _not_finite(what, text, where)
    return v


def _check_finite_values(what: str, values: np.ndarray) -> None:
    """Raise `_not_finite` for the first NaN/inf of `values`, by index."""
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        i = int(bad[0])
        raise _not_finite(what, float(values[i]), f"at index {i}")


def _check_file(path: Path) -> None:
    """Raise unless `path` is a regular file (a directory, a device or a
    named pipe is named as such)."""
    import stat

    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise ValueError(f"data file not found: {str(path)!r}") from None
    except OSError as exc:
        raise ValueError(f"cannot read data file {str(path)!r}: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        kind = ("a directory" if stat.S_ISDIR(mode) else
                "a named pipe" if stat.S_ISFIFO(mode) else
                "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "not a file")
        raise ValueError(f"data file {str(path)!r} is not a regular file ({kind})")


def _read_csv_columns(path: Path, columns) -> dict:
    """Parse the named columns of a CSV file with a header row.

    Trailing rows that are empty in all requested columns are ignored; a
    column that ends before the others is reported as unequal lengths.
    """
    _check_file(path)
    try:
        raw = path.read_bytes()
        if b"\0" in raw[:4096]:
            raise UnicodeDecodeError("utf-8", raw, raw.index(b"\0"),
                                     raw.index(b"\0") + 1, "a NUL byte")
        text = raw.decode("utf-8-sig")  # Excel writes a BOM
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except UnicodeDecodeError as exc:
        hint = ("; a MATLAB file is read by estimate --model" if raw[:6] == b"MATLAB"
                else "")
        raise ValueError(
            f"data file {str(path)!r} is not a text CSV file "
            f"({exc.reason} at byte {exc.start}){hint}") from None
    except (OSError, csv.Error) as exc:
        raise ValueError(f"cannot read data file {str(path)!r}: {exc}") from None
    if not rows:
        raise ValueError(f"data file {str(path)!r} is empty")
    header = [h.strip() for h in rows[0]]
    twice = sorted({h for h in header if header.count(h) > 1 and h})
    if twice:
        raise ValueError(f"data file {str(path)!r} names the column(s) "
                         f"{', '.join(twice)} more than once")
    if len(set(columns)) != len(columns):
        raise ValueError(f"columns must differ; got {', '.join(columns)}")
    missing = [c for c in columns if c not in header]
    if missing:
        raise ValueError(
            f"data file {str(path)!r} lacks column(s) {', '.join(missing)}; "
            f"it has {', '.join(header)}"
        )
    idx = [header.index(c) for c in columns]
    data = rows[1:]

    # length of a column: up to its last non-empty value
    lengths = dict.fromkeys(columns, 0)
    for r, row in enumerate(data, start=1):
        for c, i in zip(columns, idx):
            if i < len(row) and row[i].strip():
                lengths[c] = r
    if len(set(lengths.values())) > 1:
        listed = ", ".join(f"len({c})={n}" for c, n in lengths.items())
        raise ValueError(
            f"data columns must have equal lengths; got {listed} "
            f"in data file {str(path)!r}"
        )
    n = lengths[columns[0]]

    out = {c: np.empty(n) for c in columns}
    for r, row in enumerate(data[:n], start=1):
        if len(row) <= max(idx) or any(f.strip() for f in row[len(header):]):
            raise ValueError(
                f"data row {r} has {len(row)} values; the header has {len(header)}")
        for c, i in zip(columns, idx):
            out[c][r - 1] = _parse_value(f"data column {c}", row[i], f"in data row {r}")
    return out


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
        not a finite number (the message names column and row), columns
        have unequal lengths, or the time column is not uniform.
    """
    columns = tuple(columns)
    out = _read_csv_columns(Path(path), columns)
    check_uniform_grid(f"data column {columns[0]}", out[columns[0]], row_offset=1)
    return out


def _column_names(columns, timed: bool) -> dict:
    """Map 't', 'u', 'y' (or 'u', 'y' without time) to the names in the file."""
    keys = ("t", "u", "y") if timed else ("u", "y")
    if columns is None:
        return {k: k for k in keys}
    shown = f"columns={columns!r}"
    if isinstance(columns, Mapping):
        names = dict(columns)
        unknown = [k for k in names if k not in ("t", "u", "y")]
        if unknown:
            raise ValueError(
                f"columns must map only 't', 'u' and 'y'; got {shown}")
        if not timed and "t" in names:
            raise ValueError(
                f"columns must not name a time column when fs is given; got {shown}")
    else:
        if isinstance(columns, str):
            parts = [p.strip() for p in columns.split(",")]
        elif isinstance(columns, (list, tuple)):
            parts = list(columns)
        else:
            raise TypeError(
                f"columns must be a mapping or a 'T,U,Y' string; got {shown}")
        if not timed and len(parts) == 3:
            raise ValueError(
                f"columns must not name a time column when fs is given; got {shown}")
        if len(parts) != len(keys):
            form = "'T,U,Y' (or 'U,Y' with fs)" if timed else "'U,Y' with fs"
            raise ValueError(f"columns must name {form}; got {shown}")
        names = dict(zip(keys, parts))
    absent = [k for k in keys if k not in names]
    if absent:
        raise ValueError(
            f"columns must name {', '.join(repr(k) for k in keys)}; got {shown}")
    for k in keys:
        if not isinstance(names[k], str):
            raise TypeError(f"columns must name columns by strings; got {shown}")
        names[k] = names[k].strip()
        if not names[k]:
            raise ValueError(f"columns must not hold empty names; got {shown}")
    if len({names[k] for k in keys}) != len(keys):
        raise ValueError(f"columns must name different columns; got {shown}")
    return {k: names[k] for k in keys}


def _read_mat_variables(path: Path, names: dict) -> dict:
    """Read the variables `names` (key -> variable) of a MATLAB file as vectors."""
    import scipy.io

    _check_file(path)
    try:
        content = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises many types for corrupt files
        raise ValueError(
            f"cannot read MATLAB file {str(path)!r}: {exc}") from None
    present = [k for k in content if not k.startswith("__")]
    missing = [v for v in names.values() if v not in content or v.startswith("__")]
    if missing:
        raise ValueError(
            f"MATLAB file {str(path)!r} lacks variable(s) {', '.join(missing)}; "
            f"it has {', '.join(present) if present else 'none'}"
        )
    out = {}
    for key, var in names.items():
        a = np.asarray(content[var])
        if a.dtype.kind not in "biuf":
            raise ValueError(
                f"MATLAB variable {var} must be a real numeric vector; "
                f"got dtype {a.dtype}")
        if a.size and not (a.ndim <= 1 or (a.ndim == 2 and 1 in a.shape)):
            raise ValueError(
                f"MATLAB variable {var} must be a vector (n x 1 or 1 x n); "
                f"got shape {a.shape}")
        out[key] = a.astype(float).ravel()
    lengths = {var: out[key].size for key, var in names.items()}
    if len(set(lengths.values())) > 1:
        listed = ", ".join(f"len({v})={n}" for v, n in lengths.items())
        raise ValueError(
            f"MATLAB variables must have equal lengths; got {listed} "
            f"in MATLAB file {str(path)!r}"
        )
    for key, var in names.items():
        _check_finite_values(f"MATLAB variable {var}", out[key])
    return out


def load_recording(path, *, columns=None, fs=None) -> dict:
    """Load a recording of a real device as arrays ``t``, ``u`` and ``y``.

    Parameters
    ----------
    path : str or Path
        A CSV file with a header row, or a MATLAB file (suffix ``.mat``,
        read with `scipy.io.loadmat`; variables may be row or column
        vectors).
    columns : mapping or str, optional
        The columns (CSV) or variables (MATLAB) holding t, u and y: a
        mapping such as ``{'t': 'time', 'u': 'force', 'y': 'x'}`` or a
        string ``'time,force,x'``. Default ``'t,u,y'``; with `fs`, only u
        and y are named (``'U,Y'``, default ``'u,y'``).
    fs : float, optional
        Sample rate in Hz for recordings without a time vector; then
        ``t = arange(n) / fs``.

    Returns
    -------
    dict
        ``{'t': ..., 'u': ..., 'y': ...}``, 1-D float arrays of equal length.

    Raises
    ------
    ValueError
        If the file is missing or unreadable, a column or variable is
        missing, a value is not a finite number (named by data row, counted
        from 1 after the header, or by 0-based index into a MATLAB
        variable), lengths differ, a MATLAB variable is not a vector, the
        time vector is not a uniform grid, `columns` names a time column
        while `fs` is given, `fs` is not positive, or there are fewer than
        2 samples.
    TypeError
        If `fs` is not a real number or `columns` is neither a mapping nor
        a string.
    """
    timed = fs is None
    if not timed:
        fs = check_positive("fs", fs)
    names = _column_names(columns, timed)
    path = Path(path)
    if path.suffix.lower() == ".mat":
        data = _read_mat_variables(path, names)
        kind, row_offset = "MATLAB variable", 0
    else:
        if not timed and columns is None and path.is_file():
            with open(path, newline="", encoding="utf-8-sig", errors="replace") as f:
                header = [h.strip() for h in next(csv.reader(f), [])]
            if "t" in header:
                raise ValueError(
                    f"data file {str(path)!r} has a time column t and fs was given; "
                    "use one of them (drop fs, or name the columns 'u,y')")
        read = _read_csv_columns(path, tuple(dict.fromkeys(names.values())))
        data = {k: read[v].copy() for k, v in names.items()}
        kind, row_offset = "data column", 1
    n = data["u"].size
    if n < 2:
        raise ValueError(
            f"recording {str(path)!r} must have at least 2 samples; got {n}")
    if timed:
        t = data["t"]
        check_uniform_grid(f"{kind} {names['t']}", t, row_offset=row_offset)
    else:
        t = np.arange(n) / fs
    return {"t": t, "u": data["u"], "y": data["y"]}


#: Temporary files `atomic_write` has open: what a process that must end at
#: once (SIGTERM) removes first (`remove_pending`).
PENDING: set = set()


def remove_pending() -> None:
    """Remove the temporary files of the writes in progress."""
    for tmp in list(PENDING):
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        PENDING.discard(tmp)


@contextlib.contextmanager
def atomic_write(path, mode: str = "w", **kwargs):
    """Open a temporary file beside `path` for writing; on success it
    replaces `path` (``os.replace``: the file appears whole or not at all),
    on an error or an interrupt it is removed and `path` is left as it was.
    A full disk or an unwritable folder raises OSError naming `path`."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".part",
                               dir=folder)
    PENDING.add(tmp)
    try:
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
            f.flush()
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename is None:
            raise OSError(exc.errno, exc.strerror, path) from None
        raise
    finally:
        PENDING.discard(tmp)


def write_columns(path, data: dict) -> None:
    """Write equal-length arrays as CSV columns, in the order of `data`
    (`atomic_write`)."""
    names = list(data)
    table = np.column_stack([np.asarray(data[k], float) for k in names])
    with atomic_write(path, newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in table:
            w.writerow([repr(float(v)) for v in row])
