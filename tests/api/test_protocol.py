"""Parsing of client frames: every accepted form and every rejection's code."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ionet.api.errors import Code
from ionet.api.wire.protocol import (
    DEVICE_ID,
    DEVICE_ID_RULE,
    End,
    FrameError,
    Hello,
    Imu,
    SetAttachment,
    device_id_error,
    out_of_range,
    parse_binary,
    parse_text,
)
from ionet_client.wire import binary_frame, json_frame

ROWS = np.array([[0.0, 0.1, 0.2, 9.8, 0.01, 0.02, 0.03], [0.01, 0.1, 0.2, 9.8, 0.0, 0.0, 0.0]])


def test_json_and_binary_frames_carry_the_same_samples() -> None:
    text = parse_text(json_frame(7, ROWS))
    binary = parse_binary(binary_frame(7, ROWS))
    assert isinstance(text, Imu) and isinstance(binary, Imu)
    assert text.seq == binary.seq == 7
    np.testing.assert_array_equal(text.t, binary.t)
    np.testing.assert_array_equal(text.x, ROWS[:, 1:])
    np.testing.assert_array_equal(binary.x, ROWS[:, 1:].astype(np.float32))


def test_binary_layout_is_32_bytes_per_record() -> None:
    frame = binary_frame(2**32 - 1, ROWS)
    assert len(frame) == 8 + 32 * len(ROWS)
    assert frame[:8] == (2**32 - 1).to_bytes(4, "little") + (2).to_bytes(2, "little") + b"\0\0"


def test_control_messages() -> None:
    hello = parse_text('{"type": "hello", "attachment": "pocket", "initial": {"x": 1, "psi": 2}}')
    assert isinstance(hello, Hello) and hello.attachment == "pocket"
    assert hello.initial.as_tuple() == (1.0, 0.0, 2.0)
    plain = parse_text('{"type": "hello"}')
    assert isinstance(plain, Hello) and plain.attachment == "auto"
    assert plain.initial.as_tuple() == (0.0, 0.0, 0.0)
    att = parse_text('{"type": "attachment", "value": "auto"}')
    assert isinstance(att, SetAttachment) and att.value == "auto"
    assert isinstance(parse_text('{"type": "end"}'), End)


def test_non_finite_values_pass_parsing() -> None:
    # They are the tracker's to drop and count, row by row, not the frame's to reject.
    msg = parse_text('{"type":"imu","seq":0,"samples":[[0,NaN,0,9.8,0,0,Infinity]]}')
    assert isinstance(msg, Imu) and np.isnan(msg.x[0, 0]) and np.isinf(msg.x[0, 5])


TEXT_ERRORS = [
    ("{nope", Code.BAD_JSON, None, 0),
    ("[1, 2]", Code.BAD_FRAME, None, 0),
    ('{"type": "teleport"}', Code.UNKNOWN_TYPE, None, 0),
    ('{"type": "imu", "seq": 3, "samples": [[0, 1, 2]]}', Code.BAD_FRAME, 3, 1),
    ('{"type": "imu", "seq": 3, "samples": [[0, 1, 2, 3, 4, 5, "6"]]}', Code.BAD_FRAME, 3, 1),
    ('{"type": "imu", "seq": -1, "samples": []}', Code.BAD_FRAME, None, 0),
    ('{"type": "imu", "samples": [[0, 1, 2, 3, 4, 5, 6], [1]]}', Code.BAD_FRAME, None, 2),
    ('{"type": "attachment"}', Code.BAD_FRAME, None, 0),
    ('{"type": "hello", "initial": {"x": NaN}}', Code.BAD_HELLO, None, 0),
    ('{"type": "hello", "initial": {"x": 1e308}}', Code.BAD_HELLO, None, 0),
    ('{"type": "hello", "initial": {"psi": -1e9}}', Code.BAD_HELLO, None, 0),
    ('{"type": "hello", "attachment": 3}', Code.BAD_HELLO, None, 0),
]


@pytest.mark.parametrize(("text", "code", "seq", "rows"), TEXT_ERRORS)
def test_text_rejections(text: str, code: Code, seq: int | None, rows: int) -> None:
    with pytest.raises(FrameError) as err:
        parse_text(text)
    assert (err.value.code, err.value.seq, err.value.rows) == (code, seq, rows)
    assert err.value.message


def test_binary_rejections() -> None:
    good = binary_frame(5, ROWS)
    for frame, seq in [(good[:5], None), (good[:-1], 5), (good + b"\0" * 32, 5)]:
        with pytest.raises(FrameError) as err:
            parse_binary(frame)
        assert (err.value.code, err.value.seq) == (Code.BAD_FRAME, seq)
    flagged = good[:6] + (1).to_bytes(2, "little") + good[8:]
    with pytest.raises(FrameError, match="flags must be 0"):
        parse_binary(flagged)


@pytest.mark.parametrize("good", ["a", "Phone-7_b.2", "x" * 64])
def test_device_id_accepts(good: str) -> None:
    assert DEVICE_ID.fullmatch(good) and device_id_error(good) is None


@pytest.mark.parametrize("bad", ["", "x" * 65, "a b", "ü", "a/b", "a\n"])
def test_device_id_rejects_with_the_rule(bad: str) -> None:
    assert not DEVICE_ID.fullmatch(bad)
    err = device_id_error(bad, "?device_id=")
    assert err is not None and err.code == "bad_device_id"
    assert err.message.startswith(f"?device_id= must be {DEVICE_ID_RULE}")


def test_json_frame_keeps_float64() -> None:
    t = 1.0 + 1e-12
    (row,) = json.loads(json_frame(0, np.array([[t, 1 / 3, 0, 0, 0, 0, 0]])))["samples"]
    assert row[0] == t and row[1] == 1 / 3


@pytest.mark.parametrize(
    ("row", "column", "value", "flagged"),
    [
        (None, 0, 0.0, None),  # every value within its limit
        (2, 3, np.nan, None),  # non-finite: the tracker's to count, not a range error
        (2, 4, -np.inf, None),
        (1, 0, 2e10, [1]),  # a time beyond T_MAX
        (3, 1, 1001.0, [3]),  # an acceleration beyond ACC_MAX
        (0, 6, -101.0, [0]),  # a rotation rate beyond GYRO_MAX
    ],
)
def test_out_of_range_flags_finite_values_beyond_the_limits(
    row: int | None, column: int, value: float, flagged: list[int] | None
) -> None:
    rows = np.tile(ROWS[0], (5, 1))
    rows[:, 0] = np.arange(5) / 100
    if row is not None:
        rows[row, column] = value
    rows[4, 5] = np.nan  # a NaN elsewhere neither hides a bad row nor makes one
    bad = out_of_range(rows[:, 0], rows[:, 1:])
    assert (None if bad is None else np.flatnonzero(bad).tolist()) == flagged
