"""A phone that survives its server: it keeps what it sent, reconnects with back-off,
resumes, and resends the samples after `resume_t`."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import numpy as np
from websockets.exceptions import ConnectionClosed

from conftest import Server
from ionet_client import ServiceUnavailable, StreamClient, StreamClosed, connect, trajectory


class Phone:
    """A client that keeps what it sent, and on reconnecting resumes and resends the samples
    after `resume_t`. Poses repeated across a reconnect must be identical; one per t is kept."""

    def __init__(self, device: str, rows: np.ndarray, attachment: str = "handheld") -> None:
        self.device = device
        self.rows = rows
        self.attachment = attachment
        self.poses: dict[float, dict[str, Any]] = {}
        self.repeats = 0
        self.closes: list[tuple[int | None, dict[str, Any] | None]] = []
        self.readies: list[dict[str, Any]] = []

    def take(self, msg: dict[str, Any]) -> None:
        if msg["type"] != "pose":
            return
        old = self.poses.setdefault(msg["t"], msg)
        if old is not msg:
            assert old == msg, "a repeated pose differs"
            self.repeats += 1

    async def open(self, server: Server) -> StreamClient:
        client = await connect(server.ws, self.device, attachment=self.attachment, resume=True)
        self.readies.append(client.ready)
        return client

    async def run(
        self,
        client: StreamClient,
        rows: np.ndarray,
        paced: bool,
        end: bool,
        until: Callable[[], bool] = lambda: False,
    ) -> bool:
        """Send `rows` in frames of 10 (paced: each once the poses before it came) and read;
        True if the connection lasted to the end."""
        last: dict[str, Any] | None = None

        async def read() -> None:
            nonlocal last
            async for msg in client:
                last = msg
                self.take(msg)

        reader = asyncio.create_task(read())
        try:
            for lo in range(0, len(rows), 10):
                if until() or reader.done():
                    break
                await client.send(rows[lo : lo + 10])
                if paced:
                    want = len(self.poses) + (1 if lo + 10 < len(rows) else 0)
                    for _ in range(200):
                        if len(self.poses) >= want or reader.done():
                            break
                        await asyncio.sleep(0.01)
            if end and not reader.done():
                await client.end()
            await asyncio.wait_for(reader, 60)
            self.closes.append((client.ws.close_code, last))
            return True
        except (ConnectionClosed, StreamClosed):
            self.closes.append((client.ws.close_code, last))
            reader.cancel()
            return False

    async def resume_on(self, server: Server) -> StreamClient:
        """Reconnect with resume (retrying briefly, as a phone with back-off would)."""
        for delay in (0.1, 0.2, 0.4, 0.8, 1.6):
            try:
                return await self.open(server)
            except (OSError, ConnectionError, ServiceUnavailable):
                await asyncio.sleep(delay)
        return await self.open(server)

    def rest_after(self, resume_t: float | None) -> np.ndarray:
        return self.rows if resume_t is None else self.rows[self.rows[:, 0] > resume_t]


def assert_equals_rest(phone: Phone, server: Server, atol: float = 1e-9) -> None:
    """The phone's track is REST's on the same samples: every stride, within `atol` m."""
    expected = trajectory(server.http, phone.rows, attachment=phone.attachment)["poses"]
    got = [phone.poses[t] for t in sorted(phone.poses)]
    assert [p["t"] for p in got] == [p["t"] for p in expected]  # no stride missing
    for key in ("x", "y", "psi"):
        np.testing.assert_allclose(
            [p[key] for p in got], [p[key] for p in expected], rtol=0, atol=atol
        )
