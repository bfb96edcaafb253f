"""What one server process holds: settings, metrics, models, the batcher, open sessions and
the REST pool. The transports (REST routes, the stream socket) translate HTTP and WebSocket
to and from its calls: admission (`refusal`, `open_session`), streams, `trajectory`."""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
from typing import Any

from ionet.api.batching import Batcher, workers_of
from ionet.api.checkpoint_store import StateStore, open_store
from ionet.api.drops import DROP_REASONS, count_drops
from ionet.api.errors import ApiError, Code, draining
from ionet.api.jobs.pool import RestPool
from ionet.api.prometheus import Metrics
from ionet.api.sessions.admission import Admission, LoopLoad
from ionet.api.sessions.checkpoints import CheckpointWriter
from ionet.api.sessions.fairness import WindowBucket
from ionet.api.sessions.openings import Openings
from ionet.api.sessions.pose_log import DevicePoses
from ionet.api.sessions.read_pace import ReadPace
from ionet.api.sessions.session import Session, SessionConfig
from ionet.api.settings import Settings
from ionet.core.registry import ModelRegistry
from ionet.core.tracker import Drops

log = logging.getLogger(__name__)


def attachments(registry: ModelRegistry) -> tuple[str, ...]:
    """What a client may ask for and the detector may pick: the classifier's classes (any
    without a model of its own goes to the manifest's fallback), else those with models."""
    return registry.classifier.classes if registry.classifier else registry.attachments


class Service:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.session_config = SessionConfig(
            settings.send_queue, settings.max_inflight_windows, settings.checkpoint_strides
        )
        self.metrics = Metrics()
        self.registry: ModelRegistry | None = None
        self.batcher: Batcher | None = None
        self.ready = False
        self.failure: str | None = None  # why loading failed: the process is then unhealthy
        self.sessions: dict[str, Session] = {}
        # Each device's latest poses, for GET and watchers, read at one pace.
        self.devices = DevicePoses(ReadPace(settings.log_read_rate))
        # Attachment -> model name, as announced in `ready` and REST responses.
        self.models: list[dict[str, str]] = []
        self.store: StateStore = open_store(settings.state_url, settings.state_ttl_s)
        self.checkpoints = CheckpointWriter(self.store, settings.state_timeout_s, self.metrics)
        self.draining = False  # SIGTERM: no new sessions
        self.capacity = settings.capacity  # streams admitted at once, at most
        self.metrics.capacity.set(self.capacity)
        self.loop_load = LoopLoad()
        self.admission = (
            Admission(self.loop_load, settings.admit_load, settings.sessions_per_core)
            if settings.admit_load > 0
            else None
        )
        self.rest = RestPool(settings)  # processes of their own; started beside `load`
        self.openings = Openings()  # streams between their handshake and first frame

    async def watch_load(self) -> None:
        """Read the event loop's load for good: each reading published, and each stream's
        share measured; run on the loop it measures."""
        async for occupancy in self.loop_load.readings():
            self.metrics.loop_occupancy.set(occupancy)
            if self.admission is not None:
                self.admission.observe(len(self.sessions))

    def load(self) -> None:
        """Load and warm every model, start the batcher; blocking, so run it off the loop."""
        s = self.settings
        try:
            registry = ModelRegistry.load(s.models, s.precision, s.intra_threads)
            models = {a: registry.odometry(a) for a in attachments(registry)}
            # Every batch size the batcher can form, so no request pays for a first run.
            registry.warmup(list(range(1, s.batch_size + 1)))
        except Exception as err:
            log.exception("loading models failed")
            self.failure = f"loading models failed: {err}"
            return
        deadline_s = s.batch_deadline_ms / 1e3
        self.batcher = Batcher(workers_of(registry), s.batch_size, deadline_s, self.metrics)
        self.batcher.start()
        self.metrics.declare(self.batcher.workers, DROP_REASONS, list(Code))
        self.metrics.loaded(registry.files())
        self.models = [{"attachment": a, "model": m.name} for a, m in models.items()]
        self.registry = registry
        # Everything loaded so far (frameworks, models) lives as long as the process: out of
        # the collector's sight, a full collection scans only what streams allocate (it took
        # 40-80 ms with them, a pause every stream felt).
        gc.freeze()
        self.ready = True
        log.info("ready: %s", ", ".join(f"{a}={m.name}" for a, m in models.items()))

    @property
    def ready_info(self) -> dict[str, object]:
        """What every `ready` message says about the server: models, capacity and whether
        checkpoints are being saved (`state_store`: "up" or "down")."""
        store = "up" if self.checkpoints.up else "down"
        return {"models": self.models, "capacity": self.capacity, "state_store": store}

    def stop(self) -> None:
        self.ready = False
        if self.batcher is not None:
            self.batcher.stop()

    def sessions_from(self, client: str, other_than: str) -> int:
        """Open sessions of `client` (an address), not counting device `other_than`'s."""
        return sum(s.client == client and s.device_id != other_than for s in self.sessions.values())

    def refusal(self, device_id: str, client: str) -> ApiError | None:
        """Why `device_id` (from address `client`) may not open a stream now, if it may not.
        A device reconnecting replaces its own session, so it is never refused for capacity."""
        s = self.settings
        if self.draining:
            return draining()
        if not self.ready:
            return ApiError(Code.NOT_READY, self.failure or "models loading", s.retry_after_s)
        cap = s.max_sessions_per_client
        if self.sessions_from(client, device_id) >= cap:
            return ApiError(
                Code.TOO_MANY_SESSIONS, f"{cap} sessions open from {client}, the maximum"
            )
        if device_id in self.sessions:
            return None
        if len(self.sessions) >= self.capacity:
            return ApiError(
                Code.OVERLOADED,
                f"{len(self.sessions)} streams open, this server's capacity; try again later",
                s.retry_after_s,
            )
        if self.admission is not None and not self.admission.admits(len(self.sessions)):
            busy = round(100 * self.loop_load.occupancy)
            return ApiError(
                Code.OVERLOADED,
                f"this server is busy ({len(self.sessions)} streams, its event loop at {busy} %"
                " of a core); try again later",
                s.retry_after_s,
            )
        return None

    async def trajectory(self, body: bytes, content_type: str, query: dict[str, str]) -> bytes:
        """`POST /v1/trajectory`'s JSON answer, counted in the metrics as a stream would be.
        Parsing, the cost check and inference all run in a REST worker process."""
        assert self.registry is not None
        model = {"precision": self.registry.precision, "models": self.models}
        answer = await self.rest.compute(body, content_type, query, model)
        m, c = self.metrics, answer.counters
        m.samples.inc(c["samples"] + sum(v for k, v in c.items() if k.startswith("dropped_")))
        count_drops(m, Drops.of(c))
        for name, n in answer.windows.items():
            m.windows.labels(model=name).inc(n)
        m.poses.inc(answer.poses)
        return answer.body

    async def open_session(self, device_id: str, client: str, rate: float | None = None) -> Session:
        """A new session for `device_id`, from now on its owner in the state store, worked at
        `rate` times real time (default IONET_STREAM_RATE). An older connection of the device
        is closed (`replaced`) after a last checkpoint, which is what the new one resumes
        from."""
        assert self.registry is not None and self.batcher is not None
        s = self.settings
        rate = s.stream_rate if rate is None else rate
        per_s = self.registry.stream_shape().strides_per_s
        bucket = WindowBucket(rate * per_s, s.stream_burst_windows)
        session = Session(
            device_id,
            self.registry,
            self.batcher,
            self.metrics,
            self.checkpoints,
            self.session_config,
            client,
            bucket,
        )
        previous = self.sessions.get(device_id)
        self.sessions[device_id] = session
        self.devices.attach(session)
        self.metrics.sessions.inc()
        if previous is not None:
            previous.replaced()
            await previous.checkpoint(wait=True)
            previous.retired = True
        self.checkpoints.claim(device_id, session.id)  # written after that checkpoint
        return session

    def on_claim(self, device_id: str, session_id: str) -> None:
        """A connection of `device_id` opened on another replica: close ours (`replaced`)."""
        session = self.sessions.get(device_id)
        if session is not None and session.id != session_id and not session.retired:
            session.retired = True
            session.replaced()

    async def load_state(self, device_id: str) -> dict[str, Any] | None:
        """The device's checkpoint, once the writes queued for it have landed; None where
        there is none or the store does not answer within IONET_STATE_TIMEOUT_S."""

        async def load() -> dict[str, Any] | None:
            if (pending := self.checkpoints.pending(device_id)) is not None:
                with contextlib.suppress(asyncio.CancelledError):
                    await asyncio.shield(pending)
            return await self.store.load(device_id)

        try:
            return await asyncio.wait_for(load(), self.settings.state_timeout_s)
        except Exception as err:
            log.warning("device %s: checkpoint not loaded: %r", device_id, err)
            return None

    async def close_session(self, session: Session) -> None:
        """Checkpoint (once its windows are done) and forget a session whose socket is gone."""
        try:
            await session.checkpoint()
        finally:
            session.cancel()
            self.metrics.sessions.dec()
            if self.sessions.get(session.device_id) is session:
                del self.sessions[session.device_id]
            session.done.set()

    async def drain(self) -> None:
        """SIGTERM: admit no one; every session finishes its windows, sends its poses,
        checkpoints and closes with 1012 (reconnect and resume)."""
        self.draining = True
        sessions = list(self.sessions.values())
        await asyncio.gather(*(s.drain() for s in sessions))
        with contextlib.suppress(TimeoutError):
            waits = (s.done.wait() for s in sessions)
            await asyncio.wait_for(asyncio.gather(*waits), self.settings.drain_timeout_s)
        log.info("drained %d session(s)", len(sessions))

    async def aclose(self) -> None:
        with contextlib.suppress(Exception):
            await self.store.close()
