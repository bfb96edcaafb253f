"""Users' own recordings in the wire layout."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ionet.core.readers import read_user_file
from ionet.core.readers.user import RecordingFormatError, parse_csv, parse_json


def rows(n: int = 5) -> np.ndarray:
    t = np.arange(n) / 100.0
    return np.column_stack([t, np.zeros(n), np.zeros(n), np.full(n, 9.81), np.zeros((n, 3))])


def test_csv_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "walk.csv"
    body = "\n".join(",".join(f"{v:.6f}" for v in r) for r in rows())
    path.write_text("t,ax,ay,az,gx,gy,gz\n" + body)
    rec = read_user_file(path)
    assert rec.name == "user/walk"
    np.testing.assert_allclose(rec.acc[:, 2], 9.81)
    assert len(rec.t) == 5


def test_csv_columns_in_any_order() -> None:
    r = rows(3)
    text = "gz,gy,gx,az,ay,ax,t\n" + "\n".join(",".join(map(str, x[::-1])) for x in r)
    np.testing.assert_allclose(parse_csv(text).t, r[:, 0])


def test_json_with_attachment() -> None:
    rec = parse_json(json.dumps({"samples": rows().tolist(), "attachment": "pocket"}))
    assert rec.attachment == "pocket"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,ax\n1,2", "header lacks"),
        ("t,ax,ay,az,gx,gy,gz\n", "no rows"),
    ],
)
def test_bad_csv_says_what_is_wrong(text: str, message: str) -> None:
    with pytest.raises(RecordingFormatError, match=message):
        parse_csv(text)


HEADER = "t,ax,ay,az,gx,gy,gz\n"
GOOD_ROW = "0,0,0,9.81,0,0,0\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (HEADER + GOOD_ROW + "1,2,x,4,5,6,7\n", "row 3, column 3 (ay): 'x' is not a number"),
        # A blank line is a row of the file, as a spreadsheet shows it.
        (HEADER + "\n" + GOOD_ROW + "0.01,1,2,3,4,5,nan", "row 4, column 7 (gz) is not finite"),
        (HEADER + GOOD_ROW + GOOD_ROW + "0.02,1,2\n", "row 4 has 3 values, the header 7"),
        ("gz,t,ax,ay,az,gx,gy,extra\n" + GOOD_ROW, "row 2 has 7 values, the header 8"),
        # Columns in another order are numbered as they stand in the file.
        ("gz,t,ax,ay,az,gx,gy\n0,0,0,0,9.81,0,inf\n", "row 2, column 7 (gy) is not finite"),
        ("gz,t,ax,ay,az,gx,gy\n0,soon,0,0,9.81,0,0\n", "row 2, column 2 (t): 'soon'"),
    ],
)
def test_bad_csv_values_are_placed_as_a_spreadsheet_shows_them(text: str, message: str) -> None:
    with pytest.raises(RecordingFormatError) as err:
        parse_csv(text)
    assert str(err.value).startswith(message), str(err.value)


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ("{", "invalid JSON"),
        ('{"samples": 3}', "samples"),
        ('{"samples": [[1, 2]]}', "rows of 7"),
        ('{"samples": [[0,0,0,9.8,0,0,0], [0,0,0,NaN,0,0,0]]}', r"samples\[1\] holds a non"),
        ('{"samples": [[0,0,0,9.8,0,0,0]], "attachment": "car"}', "unknown attachment"),
    ],
)
def test_bad_json_says_what_is_wrong(doc: str, message: str) -> None:
    with pytest.raises(RecordingFormatError, match=message):
        parse_json(doc)
