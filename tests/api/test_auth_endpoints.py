"""With IONET_AUTH_SECRET set, the endpoints besides /v1/stream and REST need a token too:
/v1/watch (`watch`), GET /v1/devices/{id}/poses (`watch` or `rest`), POST
/v1/ingest/sensor-logger (`stream`, for the device it feeds; `?token=` taken). And the
shipped clients (Python stream and REST, `ionet replay`) get in when given one.

A server of this module's own: pushed sessions stay open (5 min without a push), which
test_auth.py's checks that every session closed must not see.
"""

from __future__ import annotations

import asyncio
import csv
import itertools
import json
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlencode

import httpx
import numpy as np
import pytest
from websockets.asyncio.client import connect as ws_connect

from conftest import Server, closing, collect, serve, walk
from conftest import replay as replay_to
from ionet.api.auth import Scope, issue
from ionet_client import (
    AsyncRestClient,
    RestClient,
    ResumingStream,
    StreamRefused,
    TrajectoryError,
    connect,
    connect_sync,
    watch,
    watch_sync,
)

SECRET = "another-test-secret-of-thirty-two-or-more"
ENV = {"IONET_AUTH_SECRET": SECRET, "IONET_LOG_LEVEL": "info"}  # info: uvicorn logs URLs
SAMPLES = walk("handheld", 3.0, seed=5)
EPOCH_NS = 1_765_900_000_000_000_000
STREAMED = "walker"  # the device the `streamed` fixture streams


def token(device: str, *scopes: Scope, ttl_s: float = 600) -> str:
    return issue(SECRET, device, ttl_s, scopes)


def bearer(tok: str | None) -> dict[str, str]:
    return {"Authorization": f"Bearer {tok}"} if tok else {}


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with serve(tmp_path_factory.mktemp("auth-endpoints") / "ionet.log", env=ENV) as srv:
        yield srv
    assert "Traceback" not in srv.log.read_text(), srv.log.read_text()


@pytest.fixture(scope="module")
def streamed(secured: Server) -> list[dict[str, Any]]:
    """Poses of STREAMED, streamed by the Python client with a `stream` token."""

    async def go() -> list[dict[str, Any]]:
        tok = token(STREAMED, Scope.STREAM)
        client = await connect(secured.ws, STREAMED, "handheld", token=tok)
        async with client:
            await client.send(SAMPLES)
            await client.end()
            poses, _, end = await collect(client)
        assert end["poses"] == len(poses) == (len(SAMPLES) - 1) // 10
        return poses

    return asyncio.run(go())


def watch_url(server: Server, device: str, tok: str | None = None) -> str:
    query = {"device_id": device} | ({"token": tok} if tok else {})
    return f"{server.ws}/v1/watch?{urlencode(query)}"


# case -> (the ?token= given, the documented error code)
WATCH_REFUSED = {
    "no_token": (None, "no_token"),
    "wrong_device": (token("someone-else", Scope.WATCH), "wrong_device"),
    "stream_scope_only": (token(STREAMED, Scope.STREAM, Scope.REST), "wrong_scope"),
    "expired": (token(STREAMED, Scope.WATCH, ttl_s=-30), "token_expired"),
}


@pytest.mark.parametrize("case", list(WATCH_REFUSED))
def test_watch_refused_without_a_watch_token_for_the_device(secured: Server, case: str) -> None:
    tok, code = WATCH_REFUSED[case]
    before = secured.metric("ionet_errors_total", code=code)
    got, close, reason = asyncio.run(closing(watch_url(secured, STREAMED, tok)))
    assert [m["type"] for m in got] == ["error"] and got[0]["code"] == code
    assert close == 1008 and reason
    assert secured.metric("ionet_errors_total", code=code) == before + 1


@pytest.mark.parametrize("how", ["query", "header"])
def test_watch_with_a_watch_token_sees_the_streamed_poses(
    secured: Server, streamed: list[dict[str, Any]], how: str
) -> None:
    tok = token(STREAMED, Scope.WATCH)

    async def go() -> list[dict[str, Any]]:
        target = watch_url(secured, STREAMED, tok if how == "query" else None)
        headers = bearer(tok) if how == "header" else {}
        got = []
        async with ws_connect(target, additional_headers=headers) as ws:
            while len(got) < 1 + len(streamed):
                got.append(json.loads(await ws.recv()))
        return got

    got = asyncio.run(go())
    assert got[0]["type"] == "watching" and got[0]["device_id"] == STREAMED
    assert [(m["t"], m["x"], m["y"]) for m in got[1:]] == [
        (p["t"], p["x"], p["y"]) for p in streamed
    ]
    assert tok not in secured.log.read_text()


def test_the_python_watch_takes_a_token(secured: Server, streamed: list[dict[str, Any]]) -> None:
    tok = token(STREAMED, Scope.WATCH)
    with watch_sync(secured.ws, STREAMED, token=tok) as watcher:
        seen = list(itertools.islice(watcher, len(streamed)))
    assert [(p["t"], p["x"], p["y"]) for p in seen] == [(p["t"], p["x"], p["y"]) for p in streamed]
    for tok, code in ((None, "no_token"), (token(STREAMED, Scope.STREAM), "wrong_scope")):
        with pytest.raises(StreamRefused) as refused:
            asyncio.run(watch(secured.ws, STREAMED, token=tok))
        assert refused.value.code == code


def test_device_poses_need_a_watch_or_rest_token_for_the_device(
    secured: Server, streamed: list[dict[str, Any]]
) -> None:
    def get(tok: str | None, device: str = STREAMED, **params: str) -> httpx.Response:
        return httpx.get(
            f"{secured.http}/v1/devices/{device}/poses",
            headers=bearer(tok),
            params=params,
            timeout=10,
            trust_env=False,
        )

    def refusal(r: httpx.Response) -> tuple[int, str]:
        return r.status_code, r.json()["code"]

    r = get(None)
    assert refusal(r) == (401, "no_token") and r.headers["www-authenticate"] == "Bearer"
    # An HTTP GET takes the header only, as REST does.
    assert refusal(get(None, token=token(STREAMED, Scope.WATCH))) == (401, "no_token")
    assert refusal(get(token("someone-else", Scope.WATCH, Scope.REST))) == (403, "wrong_device")
    assert refusal(get(token(STREAMED, Scope.STREAM))) == (403, "wrong_scope")
    for scope in (Scope.WATCH, Scope.REST):
        r = get(token(STREAMED, scope))
        assert r.status_code == 200, r.text
        assert [p["t"] for p in r.json()["poses"]] == [p["t"] for p in streamed]
    # Only past the token check does the server say whether it knows the device.
    assert refusal(get(None, "nobody")) == (401, "no_token")
    assert refusal(get(token("nobody", Scope.WATCH), "nobody")) == (404, "unknown_device")


def push(device: str | None, seconds: float = 2.0, message_id: int = 0) -> dict[str, Any]:
    """One Sensor Logger push (Android: total acceleration, m/s^2) of `seconds` of a walk."""
    rows = SAMPLES[: round(seconds * 100)]
    ns = EPOCH_NS + np.round((rows[:, 0] - rows[0, 0]) * 1e9).astype(np.int64)
    payload = [
        {"name": name, "time": int(t), "values": dict(zip("xyz", v, strict=True))}
        for name, cols in (("totalacceleration", slice(1, 4)), ("gyroscope", slice(4, 7)))
        for t, v in zip(ns.tolist(), rows[:, cols].tolist(), strict=True)
    ]
    body: dict[str, Any] = {"messageId": message_id, "sessionId": "s1", "payload": payload}
    return body | ({"deviceId": device} if device else {})


def ingest(
    server: Server, body: Any, tok: str | None = None, header: bool = False, **query: str
) -> httpx.Response:
    params = query | ({"token": tok} if tok and not header else {})
    headers = bearer(tok) if header else {}
    return httpx.post(
        f"{server.http}/v1/ingest/sensor-logger",
        json=body,
        params=params,
        headers=headers,
        timeout=30,
        trust_env=False,
    )


def test_ingest_refused_without_a_stream_token_for_the_device_it_feeds(secured: Server) -> None:
    def refusal(r: httpx.Response) -> tuple[int, str]:
        return r.status_code, r.json()["code"]

    r = ingest(secured, push("app-1"))
    assert refusal(r) == (401, "no_token") and r.headers["www-authenticate"] == "Bearer"
    # The token is checked before the body is read: garbage without one is still no_token.
    assert refusal(ingest(secured, "not a push")) == (401, "no_token")
    # The app's test message (its "Tap to Test Pushing") tells a URL without a token too.
    test_message = {"messageId": 0, "sessionId": "s1", "payload": [{"name": "test"}]}
    assert refusal(ingest(secured, test_message)) == (401, "no_token")
    assert ingest(secured, test_message, token("app-1", Scope.STREAM)).json()["test"] is True
    assert refusal(ingest(secured, push("app-1"), token("app-1", Scope.WATCH, Scope.REST))) == (
        403,
        "wrong_scope",
    )
    assert refusal(ingest(secured, push("app-1"), token("app-2", Scope.STREAM))) == (
        403,
        "wrong_device",
    )
    # ?device_id= is the device fed, whatever the body's deviceId: the token must be for it.
    r = ingest(secured, push("app-1"), token("app-1", Scope.STREAM), device_id="other")
    assert refusal(r) == (403, "wrong_device")
    # Nothing was fed: the device has no session.
    watcher = bearer(token("app-1", Scope.WATCH))
    r = httpx.get(
        f"{secured.http}/v1/devices/app-1/poses", headers=watcher, timeout=10, trust_env=False
    )
    assert refusal(r) == (404, "unknown_device")


@pytest.mark.parametrize(
    ("device", "body_device", "query", "header"),
    [
        ("pushed-body", "pushed-body", {}, False),
        ("pushed-query", "app-uuid", {"device_id": "pushed-query"}, False),
        ("pushed-header", "pushed-header", {}, True),
    ],
    ids=["body-device-query-token", "query-device", "bearer-header"],
)
def test_ingest_with_a_stream_token_feeds_the_device(
    secured: Server, device: str, body_device: str, query: dict[str, str], header: bool
) -> None:
    tok = token(device, Scope.STREAM)
    r = ingest(secured, push(body_device), tok, header, **query)
    assert r.status_code == 200 and r.json()["status"] == "ok", r.text
    assert r.json()["samples"] == 200
    # Held samples are released after 1.5 s without a push; the poses are then readable.
    poses = asyncio.run(watched_poses(secured, device, 19))
    assert len(poses) == 19
    assert tok not in secured.log.read_text()  # the access log's URL is redacted


async def watched_poses(server: Server, device: str, count: int) -> list[dict[str, Any]]:
    got: list[dict[str, Any]] = []
    async with ws_connect(watch_url(server, device, token(device, Scope.WATCH))) as ws:
        assert json.loads(await ws.recv())["type"] == "watching"
        while len(got) < count:
            msg = json.loads(await asyncio.wait_for(ws.recv(), 30))
            if msg["type"] == "pose":
                got.append(msg)
    return got


def test_python_clients_without_a_token_are_refused(secured: Server) -> None:
    async def stream() -> str:
        try:
            await connect(secured.ws, "py-none")
        except StreamRefused as err:
            return err.code
        raise AssertionError("streamed without a token")

    assert asyncio.run(stream()) == "no_token"
    with RestClient(secured.http) as rest, pytest.raises(TrajectoryError) as err:
        rest.models()
    assert (err.value.status, err.value.code) == (401, "no_token")
    with pytest.raises(ValueError, match="not both"):
        asyncio.run(connect(secured.ws, "py", token="t", additional_headers=bearer("u")))


def test_python_clients_with_a_token(secured: Server) -> None:
    rows = SAMPLES[:201]
    with RestClient(secured.http, token=token("py-rest", Scope.REST)) as rest:
        assert rest.models()["models"]
        want = rest.trajectory(rows, attachment="handheld")["poses"]
    assert len(want) == 20

    async def rest_async() -> int:
        async with AsyncRestClient(secured.http, token=token("py-rest", Scope.REST)) as rest:
            return len((await rest.trajectory(rows, attachment="handheld"))["poses"])

    assert asyncio.run(rest_async()) == 20

    with connect_sync(secured.ws, "py-sync", "handheld", token=token("py-sync", Scope.STREAM)) as c:
        c.send(rows)
        c.end()
        sync_poses = [m for m in c if m["type"] == "pose"]

    async def resuming() -> list[dict[str, Any]]:
        stream = ResumingStream(
            secured.ws, "py-resume", "handheld", token=token("py-resume", Scope.STREAM)
        )
        assert (await stream.open())["type"] == "ready"
        await stream.send(rows)
        await stream.end()
        return [m async for m in stream if m["type"] == "pose"]

    resumed = asyncio.run(resuming())
    for got in (sync_poses, resumed):
        assert [(p["t"], p["x"], p["y"]) for p in got] == [(p["t"], p["x"], p["y"]) for p in want]


def test_ionet_replay_with_a_token(secured: Server, tmp_path: Path) -> None:
    def replay(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
        return replay_to(secured.ws, SAMPLES, tmp_path, *args, env=env)

    done = replay()
    assert done.returncode == 1 and "no_token" in done.stderr and "--token" in done.stderr
    done = replay("--token", token("replayer", Scope.STREAM))
    assert done.returncode == 1 and "wrong_device" in done.stderr, done.stderr
    assert "--device-id" in done.stderr
    out = tmp_path / "poses.csv"
    done = replay(
        "--device-id",
        "replayer",
        "--out",
        str(out),
        env={"IONET_TOKEN": token("replayer", Scope.STREAM)},
    )
    assert done.returncode == 0, done.stderr
    strides = (len(SAMPLES) - 1) // 10
    assert f"user/walk: {strides} poses, 0 dropped" in done.stderr
    with out.open() as f:
        assert len(list(csv.DictReader(f))) == strides
