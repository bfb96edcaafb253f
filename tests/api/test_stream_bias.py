"""The motion and gyro bias stages through a real server: stream == REST bit for bit, counted
the same, a rest held still with `moving: false`."""

from __future__ import annotations

import asyncio
import json
import shutil
from collections.abc import Iterator

import numpy as np
import pytest

from conftest import Server, serve, stream
from ionet.core.registry import DEFAULT_MODELS_DIR, MANIFEST
from ionet.core.stops import insert_rests
from ionet.core.synthetic import synthesize


@pytest.fixture(scope="module")
def biased_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A server whose manifest turns the at-rest gyro bias stage on for handheld."""
    root = tmp_path_factory.mktemp("bias")
    models = root / "models"
    shutil.copytree(DEFAULT_MODELS_DIR, models)
    manifest = json.loads((models / MANIFEST).read_text())
    manifest["gyro_bias"] = {"attachments": ["handheld"], "params": {"settle": 50}}
    (models / MANIFEST).write_text(json.dumps(manifest))
    with serve(root / "ionet.log", env={"IONET_MODELS": str(models)}) as srv:
        yield srv
    assert "Traceback" not in srv.log.read_text(), srv.log.read_text()


def test_stream_equals_rest_with_the_bias_stage(biased_server: Server) -> None:
    rec, (rest_span,) = insert_rests(synthesize("handheld", 20.0, seed=4), [5.0], 8.0, None)
    samples = np.column_stack([rec.t, rec.imu])
    samples[:, 6] += 0.02  # a gyro bias about z
    frames = np.random.default_rng(1).integers(1, 38, size=len(samples)).tolist()
    got = asyncio.run(stream(biased_server, samples, "bias-dev", "handheld", frames=frames))
    rest = biased_server.post(
        "/v1/trajectory", json={"samples": samples.tolist(), "attachment": "handheld"}
    ).json()
    assert got.poses and not got.errors
    s = [[p["t"], p["x"], p["y"], p["psi"], p["moving"]] for p in got.poses]
    assert s == [[p["t"], p["x"], p["y"], p["psi"], p["moving"]] for p in rest["poses"]]
    assert got.end["counters"]["bias_updates"] == rest["counters"]["bias_updates"] >= 1
    assert got.end["counters"]["still_strides"] == rest["counters"]["still_strides"] >= 70
    held = [p for p in got.poses if rest_span[0] + 1.0 < p["t"] < rest_span[1]]
    assert held and not any(p["moving"] for p in held)
    assert len({(p["x"], p["y"], p["attachment"]) for p in held}) == 1
