"""The per-device pose log behind GET /v1/devices/{id}/poses: bounded, compact, exact."""

from __future__ import annotations

import json
from array import array

from ionet.api.sessions import pose_log
from ionet.api.sessions.pose_log import LOG_POSES, PoseLog
from ionet.api.wire.messages import pose_dict
from ionet.core.tracker import Pose

ATTACHMENTS = ("handheld", "pocket")


def poses(n: int, start: int = 0) -> list[Pose]:
    return [
        Pose(0.1 * i + 0.123456789, i * 1e-3, -i * 2e-3, i / 7, ATTACHMENTS[i % 3 > 0], i % 5 > 0)
        for i in range(start, start + n)
    ]


def test_poses_come_back_exactly_and_after_t() -> None:
    log = PoseLog("s")
    sent = poses(50)
    for i in range(0, 50, 3):
        log.extend(sent[i : i + 3])
    assert log.page(None, 100) == (sent, False)  # float64 columns: bit-identical, `moving` kept
    assert [p.moving for p in log.page(None, 6)[0]] == [False, True, True, True, True, False]
    assert log.page(sent[19].t, 100) == (sent[20:], False)
    assert log.page(sent[-1].t, 100) == ([], False) and log.evicted == 0


def test_pages_cover_the_log_once_each() -> None:
    log = PoseLog("s")
    sent = poses(50)
    log.extend(sent)
    got, after, more = [], None, True
    while more:
        page, more = log.page(after, 7)
        got += page
        after = page[-1].t
    assert got == sent
    assert log.page(None, 7, until=sent[9].t) == (sent[:7], True)
    assert log.page(sent[6].t, 7, until=sent[9].t) == (sent[7:10], False)


def test_the_log_is_bounded_and_counts_what_fell_off(monkeypatch) -> None:
    monkeypatch.setattr(pose_log, "LOG_POSES", 100)
    log = PoseLog("s")
    for k in range(0, 1000, 10):
        log.extend(poses(10, k))
    assert 100 <= len(log) <= 110
    assert log.evicted == 1000 - len(log)
    assert log.page(None, 1000) == (poses(len(log), 1000 - len(log)), False)


def test_a_pose_costs_about_67_bytes() -> None:
    log = PoseLog("s")
    log.extend(poses(10_000))
    size = sum(c.buffer_info()[1] * c.itemsize for c in log.columns if isinstance(c, array))
    size += len(log.kinds) + len(log.moving) + len(log.world)
    assert len(log.moving) == len(log.world) == len(log)
    assert size / len(log) <= 67.0
    assert LOG_POSES == 36_000  # an hour at 10 Hz


def test_a_page_as_json_is_the_text_json_dumps_writes() -> None:
    log = PoseLog("s")
    sent = poses(50)
    log.extend(sent)
    span = log.span(sent[9].t, 20)
    assert log.json_of(span) == json.dumps([pose_dict(p) for p in sent[10:30]])
    assert log.json_of(log.span(sent[-1].t, 20)) == "[]"
