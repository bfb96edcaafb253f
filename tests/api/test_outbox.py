"""The pose message is hand-formatted for speed: it must be exactly json.dumps of its dict."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np

from ionet.api.sessions.outbox import pose_text
from ionet.core.tracker import Pose


def test_pose_text_is_the_json_of_the_pose() -> None:
    rng = np.random.default_rng(0)
    values = np.concatenate([rng.normal(0, 1e3, 300), rng.normal(0, 1e-7, 300), [0.0, -0.0]])
    for k, v in enumerate(values):
        pose = Pose(float(v) * 7, float(v), -float(v) / 3, float(v) * 1e5, ("pocket", 'x"y')[k % 2])
        assert pose_text(pose) == json.dumps({"type": "pose", **asdict(pose)})
