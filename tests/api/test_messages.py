"""The server's messages: the pose is hand-formatted for speed and must be exactly json.dumps
of its dict; every other message has the fields docs/protocol.md gives it."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np

from ionet.api.errors import ApiError, Code, draining
from ionet.api.wire import messages
from ionet.api.wire.messages import pose_dict, pose_text
from ionet.core.tracker import Pose


def test_pose_text_is_the_json_of_the_pose() -> None:
    rng = np.random.default_rng(0)
    values = np.concatenate([rng.normal(0, 1e3, 300), rng.normal(0, 1e-7, 300), [0.0, -0.0]])
    for k, v in enumerate(values):
        name, moving = ("pocket", 'x"y')[k % 2], k % 3 != 0
        pose = Pose(float(v) * 7, float(v), -float(v) / 3, float(v) * 1e5, name, moving)
        assert pose_text(pose) == json.dumps({"type": "pose", **asdict(pose)})
        assert pose_text(pose) == json.dumps({"type": "pose", **pose_dict(pose)})


def test_moving_is_a_json_boolean_last() -> None:
    still = json.loads(pose_text(Pose(1.0, 2.0, 3.0, 0.5, "handheld", moving=False)))
    assert list(still) == [
        "type",
        "t",
        "x",
        "y",
        "psi",
        "attachment",
        "moving",
        "cov",
        "sigma_heading",
        "frame",
    ]
    assert still["moving"] is False
    assert json.loads(pose_text(Pose(1.0, 2.0, 3.0, 0.5, "handheld")))["moving"] is True


def test_pose_dict_makes_a_plain_bool_of_any_truth_value() -> None:
    # A flag the tracker took from numpy must still be JSON (json.dumps refuses np.bool_).
    pose = Pose(1.0, 0.0, 0.0, 0.0, "pocket", moving=np.bool_(False))  # type: ignore[arg-type]
    assert pose_dict(pose)["moving"] is False
    assert pose_text(pose) == json.dumps({"type": "pose", **pose_dict(pose)})


def test_each_message_has_its_type_first_and_its_fields() -> None:
    info = {"models": {"handheld": "joint-stride"}}
    assert messages.ready("s1", info) == {
        "type": "ready",
        "session": "s1",
        **info,
        "resumed": False,
    }
    again = messages.resumed("s1", info, 12.5)
    assert next(iter(again)) == "type" and (again["resumed"], again["resume_t"]) == (True, 12.5)
    bad = messages.error(ApiError(Code.BAD_FRAME, "no"), seq=7)
    assert bad == {"type": "error", "code": "bad_frame", "message": "no", "seq": 7}
    last = json.loads(messages.error_text(draining()))
    assert last["type"] == "error" and last["code"] == Code.DRAINING
    assert json.loads(messages.dropped(3, 10)) == {"type": "dropped", "poses": 3, "total": 10}
    end = messages.end({"windows": 40, "samples": 400}, 2)
    assert (end["type"], end["poses"], end["dropped_poses"]) == ("end", 40, 2)
    assert messages.frame_anchor((51.75, -1.25)) == {
        "type": "frame_anchor",
        "lat": 51.75,
        "lon": -1.25,
    }
    assert messages.watching("d", None) == {"type": "watching", "device_id": "d", "session": None}
    assert messages.session("s2") == {"type": "session", "session": "s2"}
