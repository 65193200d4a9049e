"""Recordings of real devices: `load_recording` for CSV and MATLAB files."""

import re

import numpy as np
import pytest
import scipy.io

from rtcontrol.io import load_recording, read_recording, write_columns


def signals(n=50, dt=1e-3):
    t = np.arange(n) * dt
    return t, np.sin(2 * np.pi * 7 * t), 0.3 * np.cos(2 * np.pi * 7 * t) + 1e-9


def check(data, t, u, y):
    assert set(data) == {"t", "u", "y"}
    for key, want in zip("tuy", (t, u, y)):
        assert data[key].dtype == np.float64 and data[key].ndim == 1, key
        np.testing.assert_array_equal(data[key], want, err_msg=key)


# --- CSV ---------------------------------------------------------------------

def test_csv_round_trip_default_columns(tmp_path):
    t, u, y = signals()
    path = tmp_path / "rec.csv"
    write_columns(path, {"t": t, "u": u, "y": y, "extra": 2 * u})
    check(load_recording(path), t, u, y)
    check(load_recording(str(path)), t, u, y)


@pytest.mark.parametrize(
    "columns",
    ["time,force,x", " time , force , x ", {"t": "time", "u": "force", "y": "x"},
     ("time", "force", "x")],
    ids=["string", "string-spaces", "mapping", "tuple"],
)
def test_csv_round_trip_renamed_columns(tmp_path, columns):
    t, u, y = signals()
    path = tmp_path / "rec.csv"
    write_columns(path, {"x": y, "note": 0 * t, "force": u, "time": t})
    check(load_recording(path, columns=columns), t, u, y)


def test_one_column_for_two_signals_is_refused(tmp_path):
    t, u, _ = signals()
    path = tmp_path / "rec.csv"
    write_columns(path, {"t": t, "u": u})
    with pytest.raises(ValueError, match="columns must name different columns"):
        load_recording(path, columns="t,u,u")


@pytest.mark.parametrize(
    "columns, header",
    [(None, ("u", "y")), ("F,X", ("F", "X")), ({"u": "F", "y": "X"}, ("F", "X"))],
    ids=["default", "string", "mapping"],
)
def test_csv_without_time_column_uses_fs(tmp_path, columns, header):
    _, u, y = signals(n=40)
    path = tmp_path / "rec.csv"
    write_columns(path, dict(zip(header, (u, y))))
    data = load_recording(path, columns=columns, fs=2500.0)
    check(data, np.arange(40) / 2500.0, u, y)
    np.testing.assert_allclose(np.diff(data["t"]), 4e-4, rtol=1e-12)


def test_csv_with_byte_order_mark_and_trailing_blank_lines(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_text("t,u,y\n0,1,2\n0.5,3,4\n1,5,6\n\n\n", encoding="utf-8-sig")
    check(load_recording(path), [0, 0.5, 1], [1, 3, 5], [2, 4, 6])


def test_read_recording_keeps_its_contract(tmp_path):
    t, u, y = signals()
    path = tmp_path / "rec.csv"
    write_columns(path, {"t": t, "u": u, "y": y})
    data = read_recording(path, ("t", "y"))
    assert list(data) == ["t", "y"]
    np.testing.assert_array_equal(data["y"], y)


def test_csv_rows_count_data_rows_from_1(tmp_path):
    # data row 3 is file line 4 (after the header, row 0) in both checks
    bad_value, bad_step = tmp_path / "nan.csv", tmp_path / "step.csv"
    bad_value.write_text("t,u,y\n0,0,0\n1,0,0\n2,x,0\n3,0,0\n")
    bad_step.write_text("t,u,y\n0,0,0\n1,0,0\n2.5,0,0\n3.5,0,0\n4.5,0,0\n")
    with pytest.raises(ValueError, match=r"in data row 3$"):
        load_recording(bad_value)
    with pytest.raises(ValueError, match=r"between rows 2 and 3$"):
        load_recording(bad_step)
    lines = bad_step.read_text().splitlines()
    assert lines[2].startswith("1,") and lines[3].startswith("2.5,")


# --- MATLAB ------------------------------------------------------------------

@pytest.mark.parametrize(
    "shape", [lambda a: a[:, None], lambda a: a[None, :], lambda a: a],
    ids=["column", "row", "1-d"],
)
def test_mat_round_trip(tmp_path, shape):
    t, u, y = signals()
    path = tmp_path / "rec.mat"
    scipy.io.savemat(path, {"t": shape(t), "u": shape(u), "y": shape(y)})
    check(load_recording(path), t, u, y)


def test_mat_mixed_shapes_renamed_variables_and_integer_data(tmp_path):
    t, u, _ = signals()
    counts = np.arange(50, dtype=np.int16) - 25  # raw ADC counts
    path = tmp_path / "REC.MAT"
    scipy.io.savemat(path, {"time": t[None, :], "force": u[:, None], "adc": counts,
                            "info": np.eye(3)})
    data = load_recording(path, columns={"t": "time", "u": "force", "y": "adc"})
    check(data, t, u, counts.astype(float))
    check(load_recording(path, columns="time,force,adc"), t, u, counts)


@pytest.mark.parametrize("columns", [None, "F,X"], ids=["default", "renamed"])
def test_mat_without_time_uses_fs(tmp_path, columns):
    _, u, y = signals(n=30)
    names = ("u", "y") if columns is None else ("F", "X")
    path = tmp_path / "rec.mat"
    scipy.io.savemat(path, {names[0]: u[None, :], names[1]: y[:, None]})
    check(load_recording(path, columns=columns, fs=1e4), np.arange(30) / 1e4, u, y)


# --- errors ------------------------------------------------------------------

def csv(text):
    return lambda path: path.write_text(text)


def mat(**variables):
    return lambda path: scipy.io.savemat(path, variables)


def raw(data):
    return lambda path: path.write_bytes(data)


GOOD_CSV = "t,u,y\n0,0,0\n1,0,0\n2,0,0\n"
UY_CSV = "u,y\n0,0\n1,1\n2,2\n"
V = np.arange(4.0)
GOOD_MAT = mat(t=V, u=V, y=V)

ERRORS = [
    # (id, file name, writer or None, keyword arguments, message)
    ("missing-file", "rec.csv", None, {}, r"data file not found: '.*rec\.csv'"),
    ("missing-mat-file", "rec.mat", None, {}, r"data file not found: '.*rec\.mat'"),
    ("empty", "rec.csv", csv(""), {}, r"data file '.*' is empty"),
    ("not-utf8", "rec.csv", raw(b"t,u,y\n0,0,\xff\n"), {},
     r"data file '.*' is not a text CSV file \(invalid start byte at byte 10\)"),
    ("missing-column", "rec.csv", csv("t,u\n0,1\n1,2\n"), {},
     r"data file '.*' lacks column\(s\) y; it has t, u$"),
    ("missing-renamed-column", "rec.csv", csv(GOOD_CSV), {"columns": "time,u,x"},
     r"lacks column\(s\) time, x; it has t, u, y$"),
    ("missing-column-with-fs", "rec.csv", csv(GOOD_CSV), {"columns": "F,y", "fs": 1},
     r"lacks column\(s\) F; it has t, u, y$"),
    ("nan", "rec.csv", csv("t,u,y\n0,0,0\n1,0,nan\n2,0,0\n"), {},
     r"^data column y must be finite numbers; got 'nan' in data row 2$"),
    ("inf", "rec.csv", csv("t,u,y\n0,0,0\n1,-inf,0\n2,0,0\n"), {},
     r"^data column u must be finite numbers; got '-inf' in data row 2$"),
    ("text", "rec.csv", csv("t,u,y\n0,0,0\n1,0,0\n2,0,1.2.3\n"), {},
     r"^data column y must be finite numbers; got '1\.2\.3' in data row 3$"),
    ("empty-value", "rec.csv", csv("t,u,y\n0,0,0\n1,,0\n2,0,0\n"), {},
     r"^data column u must be finite numbers; got '' in data row 2$"),
    ("nan-renamed", "rec.csv", csv("F,X\n0,0\n1,nan\n"), {"columns": "F,X", "fs": 1},
     r"^data column X must be finite numbers; got 'nan' in data row 2$"),
    ("unequal-lengths", "rec.csv", csv("t,u,y\n0,0,0\n1,0,0\n2,0\n3,0,\n"), {},
     r"^data columns must have equal lengths; got len\(t\)=4, len\(u\)=4, "
     r"len\(y\)=2 in data file '.*'$"),
    ("short-row", "rec.csv", csv("t,u,y\n0,0,0\n1,0\n2,0,0\n"), {},
     r"^data row 2 has 2 values; the header has 3$"),
    ("non-uniform", "rec.csv", csv("t,u,y\n0,0,0\n1,0,0\n2,0,0\n4,0,0\n5,0,0\n"), {},
     r"^data column t must be a uniform grid \(step 1 within rtol 0.01\); "
     r"got step 2 between rows 3 and 4$"),
    ("non-uniform-renamed", "rec.csv",
     csv("s,u,y\n0,0,0\n1,0,0\n3,0,0\n4,0,0\n"), {"columns": "s,u,y"},
     r"^data column s must be a uniform grid .* between rows 2 and 3$"),
    ("decreasing", "rec.csv", csv("t,u,y\n2,0,0\n1,0,0\n0,0,0\n"), {},
     r"^data column t must be increasing; got step -1\.0$"),
    ("one-sample", "rec.csv", csv("t,u,y\n0,0,0\n"), {},
     r"^recording '.*' must have at least 2 samples; got 1$"),
    ("header-only", "rec.csv", csv("t,u,y\n"), {},
     r"^recording '.*' must have at least 2 samples; got 0$"),
    ("one-sample-fs", "rec.csv", csv("u,y\n0,0\n"), {"fs": 10},
     r"^recording '.*' must have at least 2 samples; got 1$"),
    ("time-and-fs", "rec.csv", csv(GOOD_CSV), {"columns": "t,u,y", "fs": 1e3},
     r"^columns must not name a time column when fs is given; "
     r"got columns='t,u,y'$"),
    ("time-and-fs-mapping", "rec.csv", csv(GOOD_CSV),
     {"columns": {"t": "t", "u": "u", "y": "y"}, "fs": 1e3},
     r"^columns must not name a time column when fs is given; got columns=\{"),
    ("fs-zero", "rec.csv", csv(UY_CSV), {"fs": 0},
     r"^fs must be positive and finite; got fs=0$"),
    ("fs-negative", "rec.csv", csv(UY_CSV), {"fs": -100.0},
     r"^fs must be positive and finite; got fs=-100\.0$"),
    ("fs-nan", "rec.csv", csv(UY_CSV), {"fs": float("nan")},
     r"^fs must be positive and finite; got fs=nan$"),
    ("fs-inf", "mat.mat", mat(u=V, y=V), {"fs": float("inf")},
     r"^fs must be positive and finite; got fs=inf$"),
    ("two-columns-no-fs", "rec.csv", csv(UY_CSV), {"columns": "u,y"},
     r"^columns must name 'T,U,Y' \(or 'U,Y' with fs\); got columns='u,y'$"),
    ("four-columns", "rec.csv", csv(GOOD_CSV), {"columns": "t,u,y,x"},
     r"^columns must name 'T,U,Y' \(or 'U,Y' with fs\); got columns='t,u,y,x'$"),
    ("one-column-fs", "rec.csv", csv(UY_CSV), {"columns": "u", "fs": 1},
     r"^columns must name 'U,Y' with fs; got columns='u'$"),
    ("empty-column-name", "rec.csv", csv(GOOD_CSV), {"columns": "t,,y"},
     r"^columns must not hold empty names; got columns='t,,y'$"),
    ("mapping-unknown-key", "rec.csv", csv(GOOD_CSV),
     {"columns": {"t": "t", "u": "u", "y": "y", "x": "x"}},
     r"^columns must map only 't', 'u' and 'y'; got columns=\{"),
    ("mapping-missing-key", "rec.csv", csv(GOOD_CSV), {"columns": {"u": "u"}},
     r"^columns must name 't', 'u', 'y'; got columns=\{'u': 'u'\}$"),
    ("unreadable-mat", "rec.mat", raw(b"not a MATLAB file" * 20), {},
     r"^cannot read MATLAB file '.*rec\.mat': Unknown mat file type"),
    ("truncated-mat", "rec.mat", raw(b""), {},
     r"^cannot read MATLAB file '.*': Mat file appears to be truncated$"),
    ("missing-variable", "rec.mat", mat(t=V, u=V, info=np.eye(2)), {},
     r"^MATLAB file '.*' lacks variable\(s\) y; it has t, u, info$"),
    ("missing-renamed-variables", "rec.mat", GOOD_MAT,
     {"columns": {"u": "force", "y": "x"}, "fs": 5},
     r"lacks variable\(s\) force, x; it has t, u, y$"),
    ("header-is-not-a-variable", "rec.mat", GOOD_MAT, {"columns": "__header__,u,y"},
     r"lacks variable\(s\) __header__; it has t, u, y$"),
    ("matrix-variable", "rec.mat", mat(t=V, u=V, y=np.ones((4, 2))), {},
     r"^MATLAB variable y must be a vector \(n x 1 or 1 x n\); got shape \(4, 2\)$"),
    ("3-d-variable", "rec.mat", mat(t=V, u=np.ones((1, 4, 1)), y=V), {},
     r"^MATLAB variable u must be a vector .*; got shape \(1, 4, 1\)$"),
    ("text-variable", "rec.mat", mat(t=V, u=V, y="abcd"), {},
     r"^MATLAB variable y must be a real numeric vector; got dtype <U4$"),
    ("complex-variable", "rec.mat", mat(t=V, u=V + 1j, y=V), {},
     r"^MATLAB variable u must be a real numeric vector; got dtype complex128$"),
    ("unequal-variables", "rec.mat", mat(t=V, u=V[:, None], y=V[:3]), {},
     r"^MATLAB variables must have equal lengths; got len\(t\)=4, len\(u\)=4, "
     r"len\(y\)=3 in MATLAB file '.*'$"),
    ("nan-variable", "rec.mat", mat(t=V, u=[[0, 1, np.nan, 3]], y=V), {},
     r"^MATLAB variable u must be finite numbers; got nan at index 2$"),
    ("inf-variable", "rec.mat", mat(t=V, u=V, y=[[0], [np.inf], [2], [3]]), {},
     r"^MATLAB variable y must be finite numbers; got inf at index 1$"),
    ("nan-time", "rec.mat", mat(t=[0, np.nan, 2, 3], u=V, y=V), {},
     r"^MATLAB variable t must be finite numbers; got nan at index 1$"),
    ("non-uniform-variable", "rec.mat",
     mat(t=[0, 1, 2, 4, 5], u=np.ones(5), y=np.ones(5)), {},
     r"^MATLAB variable t must be a uniform grid \(step 1 within rtol 0.01\); "
     r"got step 2 between rows 2 and 3$"),
    ("one-sample-mat", "rec.mat", mat(t=[1.0], u=[2.0], y=[3.0]), {},
     r"^recording '.*' must have at least 2 samples; got 1$"),
    ("empty-mat-variables", "rec.mat", mat(u=np.array([]), y=np.array([])),
     {"fs": 1}, r"must have at least 2 samples; got 0$"),
    ("time-and-fs-mat", "rec.mat", GOOD_MAT, {"columns": "t,u,y", "fs": 10},
     r"^columns must not name a time column when fs is given"),
]


@pytest.mark.parametrize("name, writer, kwargs, message",
                         [case[1:] for case in ERRORS], ids=[c[0] for c in ERRORS])
def test_bad_recordings_raise_value_error_naming_the_problem(
        tmp_path, name, writer, kwargs, message):
    path = tmp_path / name
    if writer is not None:
        writer(path)
    with pytest.raises(ValueError) as info:
        load_recording(path, **kwargs)
    assert re.search(message, str(info.value)), str(info.value)


@pytest.mark.parametrize(
    "kwargs, message",
    [({"fs": "1000"}, r"fs must be a real number; got fs='1000'"),
     ({"fs": True}, r"fs must be a real number; got fs=True"),
     ({"columns": 3}, r"columns must be a mapping or a 'T,U,Y' string"),
     ({"columns": {"t": "t", "u": 1, "y": "y"}}, r"columns must name columns by")],
    ids=["fs-string", "fs-bool", "columns-int", "columns-mapping-int"],
)
def test_wrong_types_raise_type_error(tmp_path, kwargs, message):
    path = tmp_path / "rec.csv"
    path.write_text(GOOD_CSV)
    with pytest.raises(TypeError, match=message):
        load_recording(path, **kwargs)


def test_csv_and_mat_share_the_value_message(tmp_path):
    messages = []
    for name, writer in [("a.csv", csv("t,u,y\n0,0,0\n1,0,nan\n")),
                         ("a.mat", mat(t=[0, 1], u=[0, 0], y=[0, np.nan]))]:
        writer(tmp_path / name)
        with pytest.raises(ValueError) as info:
            load_recording(tmp_path / name)
        messages.append(str(info.value))
    pattern = r"^(data column|MATLAB variable) y must be finite numbers; got .+ (in|at)"
    assert all(re.match(pattern, m) for m in messages), messages
