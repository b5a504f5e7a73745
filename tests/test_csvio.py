"""The one CSV reader and writer: exact floats, positions in every error, whole files without NaN."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from spinaxis import csvio
from spinaxis.controllers.feedback.io import read_run
from spinaxis.errors import InputFileError, ModelError
from spinaxis.estimators.io import read_estimates

#: Floats whose shortest text is long, tiny, huge or negative zero.
AWKWARD = [0.1 + 0.2, 1.0 / 3.0, 5e-324, 1.7976931348623157e308, -0.0, 6.283185307179586]


def _read(path, names):
    with contextlib.closing(csvio.csv_rows(path)) as table:
        csvio.read_header(table, str(path), names)
        return list(csvio.numeric_rows(table, str(path), names))


def test_a_table_reads_back_to_the_identical_floats(tmp_path) -> None:
    rng = np.random.default_rng(7)
    data = np.column_stack([np.arange(6.0), AWKWARD, rng.standard_normal(6) * 10.0 ** rng.integers(-300, 300, 6)])
    path = csvio.write_table(tmp_path / "t.csv", ["t", "a", "b"], data)
    rows = _read(path, ["t", "a", "b"])
    assert [line for line, _ in rows] == [2, 3, 4, 5, 6, 7]
    back = np.array([values for _, values in rows])
    assert back.tobytes() == data.tobytes()  # bit for bit, the sign of -0.0 included
    assert path.read_text(encoding="utf-8").splitlines()[0] == "t,a,b"


def test_a_nan_is_an_empty_field_only_where_it_means_no_value(tmp_path) -> None:
    path = tmp_path / "m.csv"
    csvio.write_table(path, ["t", "x", "y"], [[0.0, 1.0, np.nan], [0.5, np.nan, 2.0]], empty=("x", "y"))
    assert path.read_text(encoding="utf-8") == "t,x,y\n0.0,1.0,\n0.5,,2.0\n"
    with pytest.raises(ModelError) as info:
        csvio.write_table(path, ["t", "x", "y"], [[0.0, 1.0, 2.0], [0.5, np.inf, 2.0]], empty=("x", "y"))
    assert str(info.value) == (
        f"{path}: x = inf at t = 0.5 s (row 2) is not a finite number, so the file was not written"
    )
    assert path.read_text(encoding="utf-8") == "t,x,y\n0.0,1.0,\n0.5,,2.0\n"  # the old file is untouched


def test_a_refused_piece_leaves_no_file_and_counts_rows_across_pieces(tmp_path) -> None:
    path = tmp_path / "long.csv"
    with (
        pytest.raises(ModelError, match=r"b = nan at t = 3\.0 s \(row 4\)"),
        csvio.table_writer(path, ["t", "b"]) as write,
    ):
        write([[0.0, 1.0], [1.0, 1.0]])
        write([[2.0, 1.0], [3.0, np.nan]])
    assert list(tmp_path.iterdir()) == []  # neither the file nor a temporary one


@pytest.mark.parametrize(
    ("text", "line", "column", "reason"),
    [
        ("t,b\n", None, None, None),
        ("", 1, None, "header must be t,b"),
        ("t,c\n0,1\n", 1, None, "header must be t,b"),
        ("t,b\n0,1\n1\n", 3, None, "expected 2 columns, got 1"),
        ("t,b\n0,1\n1,x\n", 3, 2, "b: 'x' is not a number"),
        ("t,b\n0,1\n\n, \n1,nan\n", 5, 2, "b: must be a finite number, got 'nan'"),
        ("t,b\n0,1\n1,2\xe9\n", 3, None, "not UTF-8 text (byte 4 of the line)"),
    ],
)
def test_bad_fields_are_refused_naming_file_line_and_column(tmp_path, text, line, column, reason) -> None:
    path = tmp_path / "bad.csv"
    path.write_bytes(text.encode("latin-1"))
    if reason is None:
        assert _read(path, ["t", "b"]) == []
        return
    with pytest.raises(InputFileError) as info:
        _read(path, ["t", "b"])
    assert (info.value.path, info.value.line, info.value.column, info.value.reason) == (str(path), line, column, reason)


def test_blank_rows_are_skipped_and_a_long_field_is_cut_in_the_message(tmp_path) -> None:
    path = tmp_path / "t.csv"
    path.write_text("t,b\r\n\r\n,\r\n 1 , 2 \r\n", encoding="utf-8")
    assert _read(path, ["t", "b"]) == [(4, [1.0, 2.0])]
    with pytest.raises(InputFileError) as info:
        csvio.number("9" * 100 + "x", str(path), 7, 2, "b")
    assert info.value.reason == f"b: '{'9' * 40}...' is not a number"


def test_run_files_refuse_ragged_rows_and_empty_files(tmp_path) -> None:
    path = tmp_path / "run.csv"
    path.write_text("t,p,cmd_M1\n0.0,0.1,2.0\n0.5,0.1\n", encoding="utf-8")
    with pytest.raises(InputFileError, match=r"run\.csv:3: expected 3 columns, got 2$"):
        read_run(path)
    path.write_text("t,p,cmd_M1\n0.0,0.1,2.0\n0.5,0.1,inf\n", encoding="utf-8")
    with pytest.raises(InputFileError, match=r"run\.csv:3:3: cmd_M1: must be a finite number, got 'inf'$"):
        read_run(path)
    path.write_text("", encoding="utf-8")
    with pytest.raises(InputFileError, match=r"run\.csv:1: empty file: expected the header t,p,q"):
        read_run(path)
    path.write_text("t,p,cmd_M1\n0.0,0.1,2.0\n", encoding="utf-8")
    assert {k: v.tolist() for k, v in read_run(path).items()} == {"t": [0.0], "p": [0.1], "cmd_M1": [2.0]}


def test_estimate_files_keep_empty_fields_and_refuse_non_finite_ones(tmp_path) -> None:
    path = tmp_path / "est.csv"
    path.write_text("t,p,sd_p,nis\n0.0,0.1,0.01,\n0.5,0.1,0.01,1.5\n", encoding="utf-8")
    back = read_estimates(path)
    assert back["nis"][0] != back["nis"][0] and back["nis"][1] == 1.5  # empty: NaN, "no update"
    path.write_text("t,p,sd_p,nis\n0.0,0.1,inf,\n", encoding="utf-8")
    with pytest.raises(InputFileError, match=r"est\.csv:2:3: sd_p: must be a finite number, got 'inf'$"):
        read_estimates(path)


def test_a_trajectory_with_a_nan_is_not_written(tmp_path) -> None:
    from spinaxis.trajectory import Trajectory

    states = np.zeros((3, 12))
    states[1, 4] = np.nan
    with pytest.raises(ModelError, match=r"phi = nan at t = 1\.0 s \(row 2\)"):
        Trajectory.from_states(np.arange(3.0), states).to_csv(tmp_path / "t.csv")
    assert list(tmp_path.iterdir()) == []
