"""The pose message is hand-formatted for speed: it must be exactly json.dumps of its dict."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np

from ionet.api.sessions.outbox import pose_dict, pose_text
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
