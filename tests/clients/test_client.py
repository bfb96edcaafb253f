"""The client's pure parts: frame encoding, stream URLs, device ids from recording names."""

from __future__ import annotations

import json

import httpx
import numpy as np
import pytest

from ionet.api.wire.layout import HEADER, RECORD
from ionet.replay_command import device_id
from ionet_client import RestClient
from ionet_client.messages import parse
from ionet_client.stream import stream_url
from ionet_client.wire import MAX_RECORDS, binary_frame, json_frame

ROWS = np.array([[10.0, 0.5, -0.25, 9.81, 0.1, 0.2, 0.3]] * 3) + np.arange(3)[:, None] * 0.01


def test_binary_frame_decodes_with_the_documented_dtypes() -> None:
    frame = binary_frame(2**32 + 5, ROWS)  # seq wraps modulo 2^32
    head = np.frombuffer(frame, HEADER, count=1)[0]
    assert (int(head["seq"]), int(head["count"]), int(head["flags"])) == (5, 3, 0)
    rec = np.frombuffer(frame, RECORD, offset=HEADER.itemsize)
    assert RECORD.itemsize == 32 and len(frame) == 8 + 3 * 32
    np.testing.assert_array_equal(rec["t"], ROWS[:, 0])  # times stay float64
    np.testing.assert_array_equal(rec["imu"], ROWS[:, 1:].astype(np.float32))


def test_json_frame() -> None:
    msg = json.loads(json_frame(4, ROWS))
    assert msg["type"] == "imu" and msg["seq"] == 4 and msg["samples"] == ROWS.tolist()


def test_frames_take_plain_lists_as_numpy_rows() -> None:
    assert binary_frame(1, ROWS.tolist()) == binary_frame(1, ROWS)
    assert json_frame(1, ROWS.tolist()) == json_frame(1, ROWS)


@pytest.mark.parametrize("bad", [np.zeros((3, 6)), np.zeros(7), np.zeros((MAX_RECORDS + 1, 7))])
def test_frames_refuse_bad_shapes(bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"samples|at most"):
        binary_frame(0, bad)


def test_stream_url_refuses_http() -> None:
    with pytest.raises(ValueError, match="ws://"):
        stream_url("http://h:1", "p")


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("ws://h:1", "ws://h:1/v1/stream?device_id=p%2F1"),
        ("ws://h:1/", "ws://h:1/v1/stream?device_id=p%2F1"),
        ("wss://h/v1/stream", "wss://h/v1/stream?device_id=p%2F1"),
        ("ws://h/proxy/v1/stream?old=1", "ws://h/proxy/v1/stream?device_id=p%2F1"),
    ],
)
def test_stream_url(url: str, expected: str) -> None:
    assert stream_url(url, "p/1") == expected


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("oxiod/handheld/data1/4", "oxiod_handheld_data1_4"),
        ("oxiod/multi users/user2/4", "oxiod_multi_users_user2_4"),
        ("///", "replay"),
        ("a" * 70, "a" * 64),
    ],
)
def test_device_id_from_name(name: str, expected: str) -> None:
    assert device_id(name) == expected


OLD_POSE = {"t": 0.1, "x": 0.0, "y": 0.0, "psi": 0.0, "attachment": "handheld"}  # no `moving`


def test_parse_reads_a_pose_without_moving_as_moving() -> None:
    old = parse(json.dumps({"type": "pose", **OLD_POSE}))
    assert old["type"] == "pose" and old["moving"] is True
    still = parse(json.dumps({"type": "pose", **OLD_POSE, "moving": False}))
    assert still["type"] == "pose" and still["moving"] is False
    assert "moving" not in parse(json.dumps({"type": "dropped", "poses": 1, "total": 1}))


def test_rest_answers_of_an_older_server_get_moving() -> None:
    poses = [OLD_POSE, {**OLD_POSE, "t": 0.2, "moving": False}]

    def answer(request: httpx.Request) -> httpx.Response:
        if request.url.path == "/v1/trajectory":
            return httpx.Response(
                200, json={"poses": poses, "segments": [], "model": {}, "counters": {}}
            )
        return httpx.Response(
            200, json={"device_id": "d", "session": "s", "poses": poses, "evicted": 0}
        )

    with RestClient("http://ionet.test") as rest:
        rest._http = httpx.Client(
            base_url="http://ionet.test", transport=httpx.MockTransport(answer)
        )
        got = rest.trajectory([[0.0] * 7])["poses"]
        assert [p["moving"] for p in got] == [True, False]
        assert [p["moving"] for p in rest.device_poses("d")["poses"]] == [True, False]
