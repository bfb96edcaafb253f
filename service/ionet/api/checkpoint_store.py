"""Session checkpoints by device id: in Redis (IONET_STATE_URL), else in this process's memory.

A checkpoint is the JSON of `Session.checkpoint_state()`. Each save names the session that
wrote it; a session that was replaced (here or on another replica) is no longer the device's
owner and its saves are refused, so a stale connection never overwrites a newer one's state.
Ownership is a lease: a save finding no owner at all (Redis restarted empty, or the claim
expired) takes it back, so only a real newer owner refuses one. With Redis, each claim is
also published, so that the replica holding the older connection closes it (`replaced`) at
once rather than at its next checkpoint. Only `sessions.checkpoints.CheckpointWriter` claims
and saves, off the streams' path.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
from collections.abc import Callable
from typing import Any, Protocol

import redis.asyncio as redis

PREFIX = "ionet:"
CLAIMS = f"{PREFIX}claims"  # pub/sub channel: {"device": …, "session": …} per new connection
log = logging.getLogger(__name__)
OnClaim = Callable[[str, str], None]

# KEYS: state key, owner key; ARGV: session id, state JSON, ttl. Saves for the owner, or for
# anyone where there is no owner (the lease is taken back).
_SAVE_IF_OWNER = """
local owner = redis.call('GET', KEYS[2])
if owner and owner ~= ARGV[1] then return 0 end
redis.call('SET', KEYS[2], ARGV[1], 'EX', ARGV[3])
redis.call('SET', KEYS[1], ARGV[2], 'EX', ARGV[3])
return 1
"""
# Devices whose owner and checkpoint one process keeps in memory; the oldest go first.
MEMORY_DEVICES = 10_000


class StateStore(Protocol):
    async def claim(self, device_id: str, session: str) -> None:
        """Make `session` the device's owner: from now on only it may save."""

    async def save(self, device_id: str, session: str, state: dict[str, Any]) -> bool:
        """Store `state` if `session` owns the device, or nobody does; whether it did."""

    async def load(self, device_id: str) -> dict[str, Any] | None: ...

    async def watch_claims(self, on_claim: OnClaim) -> None:
        """Call `on_claim(device_id, session)` for claims made elsewhere, until cancelled."""

    async def close(self) -> None: ...


class MemoryStore:
    """One process's checkpoints: they survive a reconnect, not the process. At most
    `devices` of each (owners, checkpoints), the least recently written going first."""

    def __init__(self, ttl_s: float, devices: int = MEMORY_DEVICES) -> None:
        self.ttl_s = ttl_s
        self.devices = devices
        self._owner: dict[str, str] = {}
        self._state: dict[str, tuple[float, str]] = {}

    async def claim(self, device_id: str, session: str) -> None:
        self._owner.pop(device_id, None)
        self._owner[device_id] = session
        if len(self._owner) > self.devices:
            del self._owner[next(iter(self._owner))]

    async def save(self, device_id: str, session: str, state: dict[str, Any]) -> bool:
        if self._owner.get(device_id, session) != session:
            return False
        await self.claim(device_id, session)  # taken back where it had gone
        now = time.monotonic()
        # Oldest expiry first (one ttl for all, and a save moves its device to the end), so
        # expiring is a look at the front, not a pass over every device at every save.
        self._state.pop(device_id, None)
        self._state[device_id] = (now + self.ttl_s, json.dumps(state))
        while self._state and (
            len(self._state) > self.devices or next(iter(self._state.values()))[0] <= now
        ):
            del self._state[next(iter(self._state))]
        return True

    async def load(self, device_id: str) -> dict[str, Any] | None:
        entry = self._state.get(device_id)
        if entry is None or entry[0] <= time.monotonic():
            return None
        doc: dict[str, Any] = json.loads(entry[1])
        return doc

    async def watch_claims(self, on_claim: OnClaim) -> None:
        return None  # one process: its sessions are all in Service.sessions

    async def close(self) -> None:
        return None


class RedisStore:
    """Checkpoints shared by every replica that points at the same Redis."""

    def __init__(self, url: str, ttl_s: int) -> None:
        self.ttl_s = ttl_s
        self.client = redis.Redis.from_url(url, socket_timeout=5.0, socket_connect_timeout=5.0)
        self._save = self.client.register_script(_SAVE_IF_OWNER)

    async def claim(self, device_id: str, session: str) -> None:
        async with self.client.pipeline(transaction=True) as pipe:
            pipe.set(f"{PREFIX}owner:{device_id}", session, ex=self.ttl_s)
            pipe.publish(CLAIMS, json.dumps({"device": device_id, "session": session}))
            await pipe.execute()

    async def save(self, device_id: str, session: str, state: dict[str, Any]) -> bool:
        keys = [f"{PREFIX}state:{device_id}", f"{PREFIX}owner:{device_id}"]
        done = await self._save(keys=keys, args=[session, json.dumps(state), self.ttl_s])
        return bool(done)

    async def load(self, device_id: str) -> dict[str, Any] | None:
        raw = await self.client.get(f"{PREFIX}state:{device_id}")
        if raw is None:
            return None
        doc: dict[str, Any] = json.loads(raw)
        return doc

    async def watch_claims(self, on_claim: OnClaim) -> None:
        while True:
            try:
                async with self.client.pubsub() as pubsub:
                    await pubsub.subscribe(CLAIMS)
                    async for message in pubsub.listen():
                        if message["type"] == "message":
                            claim = json.loads(message["data"])
                            on_claim(str(claim["device"]), str(claim["session"]))
            except (redis.RedisError, OSError) as err:  # Redis restarting: listen again
                log.warning("claims channel lost (%s); resubscribing", err)
                await asyncio.sleep(1.0)

    async def close(self) -> None:
        await self.client.aclose()


def open_store(url: str | None, ttl_s: int) -> StateStore:
    return RedisStore(url, ttl_s) if url else MemoryStore(ttl_s)
