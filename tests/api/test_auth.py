"""Authentication, origins, idle timeout and the per-client cap, on a real server with
IONET_AUTH_SECRET set, driven by real websockets and httpx clients."""

from __future__ import annotations

import asyncio
import contextlib
import json
import subprocess
import sys
import time
from collections.abc import Iterator
from urllib.parse import urlencode

import httpx
import numpy as np
import pytest
from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import ConnectionClosed

from conftest import Server, closing, serve, walk
from ionet.api.auth import Scope, issue
from ionet_client import connect
from ionet_client.wire import binary_frame
from server_process import ROOT, child_env

SECRET = "test-secret-of-at-least-thirty-two-characters"
ORIGIN = "https://phone.example"
CAP, IDLE_S = 3, 2.0
ENV = {
    "IONET_AUTH_SECRET": SECRET,
    "IONET_ALLOWED_ORIGINS": f"{ORIGIN}, https://other.example",
    "IONET_MAX_SESSIONS_PER_CLIENT": str(CAP),
    "IONET_IDLE_TIMEOUT_S": str(IDLE_S),
    "IONET_LOG_LEVEL": "info",  # uvicorn then logs each WebSocket's URL
}
SAMPLES = walk("handheld", 3.0, seed=4)
HELLO = json.dumps({"type": "hello", "attachment": "handheld"})


def token(device: str, scopes: tuple[Scope, ...] = (Scope.STREAM,), ttl_s: float = 600) -> str:
    return issue(SECRET, device, ttl_s, scopes)


def bearer(device: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token(device)}"}


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with serve(tmp_path_factory.mktemp("auth") / "ionet.log", env=ENV) as srv:
        yield srv
    assert "Traceback" not in srv.log.read_text(), srv.log.read_text()


def url(server: Server, device: str, tok: str | None = None) -> str:
    query = {"device_id": device} | ({"token": tok} if tok else {})
    return f"{server.ws}/v1/stream?{urlencode(query)}"


async def refused(target: str, headers: dict[str, str]) -> tuple[list[dict], int, str]:
    """What the server sends a client it refuses, and its close code and reason."""
    got = []
    async with ws_connect(target, additional_headers=headers) as ws:
        with contextlib.suppress(ConnectionClosed):  # the refusal may come before the hello
            await ws.send(HELLO)
        with contextlib.suppress(ConnectionClosed):
            while True:
                got.append(json.loads(await ws.recv()))
    return got, ws.close_code or 0, ws.close_reason or ""


# case -> (token given as ?token=, extra handshake headers, the documented error code)
REFUSED = {
    "no_token": (None, {}, "no_token"),
    "garbage": ("not.a.jwt", {}, "bad_token"),
    "other_secret": (issue("x" * 40, "dev-a", 600, [Scope.STREAM]), {}, "bad_token"),
    "expired": (token("dev-a", ttl_s=-30), {}, "token_expired"),
    "wrong_device": (token("dev-b"), {}, "wrong_device"),
    "wrong_scope": (token("dev-a", (Scope.WATCH, Scope.REST)), {}, "wrong_scope"),
    "foreign_origin": (token("dev-a"), {"Origin": "https://evil.example"}, "bad_origin"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_stream_refused_with_its_code(secured: Server, case: str) -> None:
    tok, headers, code = REFUSED[case]
    before = secured.metric("ionet_errors_total", code=code)

    got, close, reason = asyncio.run(refused(url(secured, "dev-a", tok), headers))
    assert [m.get("code") for m in got] == [code] and got[0]["message"]
    assert close == 1008 and reason
    assert secured.metric("ionet_errors_total", code=code) == before + 1


@pytest.mark.parametrize("how", ["query", "header", "allowed_origin", "own_origin"])
def test_the_right_token_streams(secured: Server, how: str) -> None:
    device = f"ok-{how}"
    tok = token(device)
    headers = {
        "query": {},
        "header": {"Authorization": f"Bearer {tok}"},
        "allowed_origin": {"Origin": ORIGIN},
        "own_origin": {"Origin": secured.http},
    }[how]

    async def go() -> list[dict]:
        target = url(secured, device, None if how == "header" else tok)
        async with ws_connect(target, additional_headers=headers) as ws:
            await ws.send(HELLO)
            for lo in range(0, 201, 10):
                await ws.send(
                    json.dumps(
                        {"type": "imu", "seq": lo // 10, "samples": SAMPLES[lo : lo + 10].tolist()}
                    )
                )
            await ws.send('{"type": "end"}')
            return [json.loads(m) async for m in ws]

    msgs = asyncio.run(go())
    assert msgs[0]["type"] == "ready" and msgs[-1]["type"] == "end"
    assert sum(m["type"] == "pose" for m in msgs) == 20
    assert tok not in secured.log.read_text()  # uvicorn logs the URL, redacted


def test_a_token_for_b_cannot_evict_a(secured: Server) -> None:
    async def go() -> tuple[list[str], list[dict], int]:
        a = await connect(secured.ws, "victim", "handheld", additional_headers=bearer("victim"))
        await a.send(SAMPLES[:101])
        first = [(await a.recv())["type"] for _ in range(10)]
        # The attacker holds a valid token, for its own device: it may not take over A's.
        got, close, _ = await refused(url(secured, "victim", token("attacker")), {})
        await a.send(SAMPLES[101:201])
        await a.end()
        rest = [m async for m in a]
        return first + [m["type"] for m in rest], got, close

    kinds, got, close = asyncio.run(go())
    assert [m["code"] for m in got] == ["wrong_device"] and close == 1008
    assert kinds.count("pose") == 20 and kinds[-1] == "end" and "error" not in kinds


def test_rest_needs_a_rest_token(secured: Server) -> None:
    body = {"samples": SAMPLES[:300].tolist(), "attachment": "handheld"}

    def get(tok: str | None, **params: str) -> httpx.Response:
        headers = {"Authorization": f"Bearer {tok}"} if tok else {}
        return httpx.get(
            secured.http + "/v1/models", headers=headers, params=params, timeout=10, trust_env=False
        )

    r = get(None)
    assert (r.status_code, r.json()["code"]) == (401, "no_token")
    assert r.headers["www-authenticate"] == "Bearer"
    # REST takes the token from the header only: a query token would end up in access logs.
    assert get(None, token=token("dev", (Scope.REST,))).json()["code"] == "no_token"
    assert get(token("dev", (Scope.REST,), ttl_s=-1)).json()["code"] == "token_expired"
    r = get(token("dev", (Scope.STREAM,)))
    assert (r.status_code, r.json()["code"]) == (403, "wrong_scope")
    assert get(token("dev", (Scope.REST,))).status_code == 200
    r = secured.post("/v1/trajectory", json=body)
    assert (r.status_code, r.json()["code"]) == (401, "no_token")
    auth = {"Authorization": f"Bearer {token('dev', (Scope.REST,))}"}
    r = secured.post("/v1/trajectory", json=body, headers=auth)
    assert r.status_code == 200 and len(r.json()["poses"]) == 29
    # Probes and metrics stay open: kubelet and Prometheus carry no tokens.
    assert [secured.get(p).status_code for p in ("/healthz", "/readyz", "/metrics")] == [200] * 3


def test_ionet_token_command(secured: Server) -> None:
    def run(*args: str, secret: str | None = SECRET) -> subprocess.CompletedProcess[str]:
        env = child_env({"IONET_AUTH_SECRET": secret} if secret else {})
        if secret is None:
            env.pop("IONET_AUTH_SECRET", None)
        return subprocess.run(
            [sys.executable, "-m", "ionet.cli", "token", *args],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )

    done = run("--device", "cli-dev", "--ttl", "60", "--scope", "stream,rest")
    assert done.returncode == 0, done.stderr
    tok = done.stdout.strip()
    r = httpx.get(
        secured.http + "/v1/models",
        headers={"Authorization": f"Bearer {tok}"},
        timeout=10,
        trust_env=False,
    )
    assert r.status_code == 200

    async def ready() -> dict:
        async with ws_connect(url(secured, "cli-dev", tok)) as ws:
            await ws.send(HELLO)
            return dict(json.loads(await ws.recv()))

    assert asyncio.run(ready())["type"] == "ready"
    # Mistakes are one line in the style of every command: "ionet token: error: ...", exit 1.
    bad = run("--device", "x", secret=None)
    assert bad.returncode == 1 and bad.stderr.startswith("ionet token: error: set IONET_AUTH")
    bad = run("--device", "x", "--scope", "stream,admin")
    assert bad.returncode == 1 and "admin" in bad.stderr
    bad = run("--device", "a/b")
    assert bad.returncode == 1 and "--device" in bad.stderr
    bad = run("--device", "x", secret="too-short")
    assert bad.returncode == 1 and "IONET_AUTH_SECRET" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def no_sessions_open(server: Server) -> None:
    """Wait for earlier tests' sessions (all from this address) to be closed."""
    deadline = time.monotonic() + 20
    while server.metric("ionet_sessions") > 0:
        assert time.monotonic() < deadline, "sessions of earlier tests still open"
        time.sleep(0.1)


def test_sessions_per_client_are_capped(secured: Server) -> None:
    no_sessions_open(secured)

    async def go() -> tuple[list[dict], int, str]:
        clients = []
        for k in range(CAP):
            device = f"cap-{k}"
            clients.append(await connect(secured.ws, device, additional_headers=bearer(device)))
        got, close, _ = await refused(url(secured, "cap-x", token("cap-x")), {})
        # A device reconnecting replaces its own session: that is not one more.
        again = await connect(secured.ws, "cap-0", additional_headers=bearer("cap-0"))
        kind = (await clients[0].recv())["code"]
        for c in [again, *clients[1:]]:
            await c.close()
        return got, close, kind

    got, close, replaced = asyncio.run(go())
    assert [m["code"] for m in got] == ["too_many_sessions"] and close == 1013
    assert replaced == "replaced"


def test_a_stream_without_samples_times_out(secured: Server) -> None:
    no_sessions_open(secured)

    async def go() -> tuple[list[dict], int, float]:
        start = time.monotonic()
        got, close, _ = await closing(url(secured, "idle", token("idle")), HELLO, '{"type": "x"}')
        return got, close, time.monotonic() - start

    got, close, waited = asyncio.run(go())
    assert [m["type"] for m in got] == ["ready", "error", "error"]
    assert [m["code"] for m in got[1:]] == ["unknown_type", "idle_timeout"] and close == 1008
    assert waited >= IDLE_S  # other frames than samples do not keep a stream open


def test_frames_of_no_samples_do_not_keep_a_stream_open(secured: Server) -> None:
    no_sessions_open(secured)

    async def go() -> tuple[list[dict], int | None]:
        async with ws_connect(url(secured, "empty", token("empty"))) as ws:
            await ws.send(HELLO)
            got, seq = [json.loads(await ws.recv())], 0
            with pytest.raises(ConnectionClosed):
                while True:  # an empty binary frame four times per idle timeout
                    await ws.send(binary_frame(seq, np.empty((0, 7))))
                    seq += 1
                    with contextlib.suppress(TimeoutError):
                        got.append(json.loads(await asyncio.wait_for(ws.recv(), IDLE_S / 4)))
            return got, ws.close_code

    got, close = asyncio.run(go())
    assert [m["type"] for m in got] == ["ready", "error"]
    assert got[-1]["code"] == "idle_timeout" and close == 1008
