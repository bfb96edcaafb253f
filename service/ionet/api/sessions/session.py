"""One device's stream: its Tracker, windows in flight, in-order completion and send queue.

A checkpoint (`checkpoint_state`: the Tracker's state, the poses not yet sent, the drop count
and `resume_t`, the time of the last sample it covers) is taken whenever none of the
session's windows is open: every `checkpoint_every` strides (a frame then waits for the
windows before it) and when the session closes. The state store is written by the
CheckpointWriter, never on this path. A client that resumes from it resends its samples
after `resume_t` and the track carries on as if the connection had never dropped.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
import uuid
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from math import isfinite
from typing import Any

import numpy as np
from starlette.status import WS_1000_NORMAL_CLOSURE

from ionet.api.batching import Batcher
from ionet.api.drops import MALFORMED, OUT_OF_RANGE, count_drops
from ionet.api.errors import ApiError, Code, draining
from ionet.api.prometheus import Metrics
from ionet.api.sessions.checkpoints import CheckpointWriter, Write
from ionet.api.sessions.fairness import RealTime, WindowBucket
from ionet.api.sessions.outbox import Close, Outbox
from ionet.api.wire import messages
from ionet.api.wire.protocol import SEQ_MOD, FrameError, Hello, Imu, out_of_range, range_text
from ionet.core.filter import Fix
from ionet.core.geodetic import GeoFix, MixedFixes
from ionet.core.registry import ModelRegistry
from ionet.core.resample import MIN_RATE_HZ
from ionet.core.tracker import Pose, Tracker, WindowJob

log = logging.getLogger(__name__)
# Longest wait for a session's windows in flight before a checkpoint is given up.
SETTLE_TIMEOUT_S = 10.0
# Samples of a frame pushed through the tracker at a time (20 strides at 100 Hz).
SLICE = 200
# Windows a stream may run ahead of real time and still count as live (2 s: a phone's frames
# bunched by the network), ahead of backlogs in the batcher.
LIVE_SLACK = 20
STATE_VERSION = 1


@dataclass
class _Pending:
    jobs: list[WindowJob]
    futures: list[asyncio.Future[np.ndarray]]  # the model's per job, then the classifier's
    stamp: float  # when the samples completing these strides arrived


@dataclass(frozen=True)
class SessionConfig:
    """What every session of a service is set to (from its Settings)."""

    send_queue: int  # poses queued for the socket before the oldest are dropped
    max_inflight: int  # windows in the batcher before the next frame waits
    checkpoint_every: int  # strides between checkpoints


class Session:
    def __init__(
        self,
        device_id: str,
        registry: ModelRegistry,
        batcher: Batcher,
        metrics: Metrics,
        checkpoints: CheckpointWriter,
        config: SessionConfig,
        client: str = "",
        bucket: WindowBucket | None = None,
    ) -> None:
        self.id = uuid.uuid4().hex
        self.device_id = device_id
        self.client = client  # the peer's address, for the per-client session cap
        self.checkpoints = checkpoints
        self.checkpoint_every = config.checkpoint_every
        self.last_active = time.monotonic()  # when samples last arrived (idle timeout)
        self.retired = False  # replaced: its state is no longer the device's
        self.draining = False  # the server is stopping: frames are left for the resume
        self.done = asyncio.Event()  # set once closed and checkpointed
        self.gone = asyncio.Event()  # the client disconnected: stop work for it at once
        # Strides completed since the last checkpoint, started at a phase of the device's own
        # so that streams opened together do not all checkpoint in the same event-loop turn.
        self._since_checkpoint = zlib.crc32(device_id.encode()) % self.checkpoint_every
        self.saved_t: float | None = None  # resume_t of the last checkpoint saved
        self._final = False  # drained: the checkpoint the client was told of is the last
        self._abandoned = False  # windows dropped at a departure: no checkpoint after them
        self._broken = False  # inference failed: the state is not to be trusted
        self.registry = registry
        self.batcher = batcher
        self.metrics = metrics
        self.outbox = Outbox(config.send_queue)
        self.max_inflight = config.max_inflight
        self.bucket = bucket or WindowBucket(0.0, 1)  # no limit unless given one
        self._real_time = RealTime(LIVE_SLACK, registry.stream_shape().strides_per_s)
        self.tracker: Tracker | None = None
        self.next_seq: int | None = None
        self._pending: asyncio.Queue[_Pending] = asyncio.Queue()
        self._inflight = 0  # windows submitted and not completed (back-pressure)
        self._room = asyncio.Event()
        self._room.set()
        # Windows cut by the tracker and not yet completed, submitted or not (a throttled
        # push holds some): a checkpoint waits until there are none.
        self._open = 0
        self._settled = asyncio.Event()
        self._settled.set()
        self._completer: asyncio.Task[None] | None = None
        # Called with each batch of poses, in order (the device's pose log and watchers).
        self.listeners: list[Callable[[list[Pose]], None]] = []
        self._rejected = 0  # fixes the filter's gate rejected, as the client has been told
        # Called with each error message the session goes on after (a feed keeps them).
        self.error_listeners: list[Callable[[dict[str, Any]], None]] = []

    @property
    def started(self) -> bool:
        return self.tracker is not None

    def start(self, hello: Hello | None, info: dict[str, object]) -> None:
        """Create the tracker (from the hello, else defaults) and queue the `ready` message."""
        attachment, initial = (
            ("auto", (0.0, 0.0, 0.0))
            if hello is None
            else (hello.attachment, hello.initial.as_tuple())
        )
        try:
            self.tracker = Tracker(self.registry, attachment, initial)
        except ValueError as err:
            raise ApiError(Code.BAD_HELLO, str(err)) from None
        self.outbox.put_control(messages.ready(self.id, info))
        self._completer = asyncio.create_task(self._complete())

    def resume(self, state: dict[str, Any], info: dict[str, object]) -> None:
        """Carry on from a checkpoint: `ready` says so and gives `resume_t`, then the poses
        that were computed and not yet sent. Raises ValueError on a state it cannot use."""
        if state.get("v") != STATE_VERSION or state.get("device_id") != self.device_id:
            raise ValueError("checkpoint of another version or device")
        tracker = Tracker.from_state(state["tracker"], self.registry)
        # A checkpoint from before poses had `moving` (or the filter's fields) loads with the
        # fields' defaults.
        unsent = [
            Pose(**{**p, "cov": tuple(p.get("cov", (0.0, 0.0, 0.0)))}) for p in state["unsent"]
        ]
        self.tracker = tracker
        self._rejected = tracker.filter.rejected  # told before the checkpoint
        self.outbox.dropped = int(state["dropped_poses"])
        self.outbox.put_control(messages.resumed(self.id, info, state["resume_t"]))
        if tracker.anchor is not None:  # told again: the client may not have kept it
            self.outbox.put_control(messages.frame_anchor(tracker.anchor))
        self.outbox.put_poses(unsent, time.monotonic())
        self._completer = asyncio.create_task(self._complete())

    def report(self, err: ApiError) -> None:
        """Count an error and tell the client; the session goes on."""
        self.metrics.errors.labels(code=err.code).inc()
        seq = err.seq if isinstance(err, FrameError) else None
        if isinstance(err, FrameError):
            if err.seq is not None:
                self._check_seq(err.seq)
            if err.rows:
                self.metrics.samples.inc(err.rows)
                self.metrics.samples_dropped.labels(reason=MALFORMED).inc(err.rows)
        self._tell_error(messages.error(err) if seq is None else messages.error(err, seq=seq))

    def _tell_error(self, message: dict[str, Any]) -> None:
        for listener in self.error_listeners:
            listener(message)
        self.outbox.put_control(message)

    def fail(self, err: ApiError) -> None:
        """Report an error that ends the session, then close (with the code's close code)
        without sending queued poses."""
        self.metrics.errors.labels(code=err.code).inc()
        self.outbox.close(Close(err.close_code, err.close_reason, final=messages.error_text(err)))

    def replaced(self) -> None:
        """A newer connection of this device took over: end this one (`replaced`)."""
        self.fail(ApiError(Code.REPLACED, "a newer connection of this device"))

    def _check_seq(self, seq: int) -> None:
        expected, self.next_seq = self.next_seq, (seq + 1) % SEQ_MOD
        if expected is not None and seq != expected:
            self.report(ApiError(Code.SEQ_GAP, f"expected seq {expected}, got {seq}"))

    def set_attachment(self, value: str) -> None:
        assert self.tracker is not None
        try:
            self.tracker.set_attachment(value)
        except ValueError as err:
            self.report(ApiError(Code.BAD_ATTACHMENT, str(err)))

    def add_fix(self, fix: Fix | GeoFix) -> None:
        """A position fix (core.filter): applied at the first stride at or after its time,
        also if that stride's window is still being inferred. The session's first geodetic
        fix anchors its world frame: `frame_anchor` tells the client where."""
        assert self.tracker is not None
        anchored = self.tracker.anchor
        try:
            self.tracker.add_fix(fix)
        except MixedFixes as err:
            self.report(ApiError(Code.BAD_FIX, str(err)))
            return
        if anchored is None and self.tracker.anchor is not None:
            self.outbox.put_control(messages.frame_anchor(self.tracker.anchor))
        self._tell_rejected()  # a late fix is tried at once

    def _tell_rejected(self) -> None:
        """Report the fixes the filter's gate rejected since the last report: an app that
        placed one learns at once that it was not used."""
        assert self.tracker is not None
        if (rejected := self.tracker.filter.rejected) > self._rejected:
            n, self._rejected = rejected - self._rejected, rejected
            what = f"{n} fix(es) beyond the filter's gate (an outlier against the track): not used"
            try:
                self.report(ApiError(Code.FIX_REJECTED, what))
            except ApiError as err:  # `overloaded`: the client reads none of its messages
                self.fail(err)

    def new_segment(self) -> None:
        """The next sample starts a new segment (the pose carries on), whatever its time."""
        assert self.tracker is not None
        self.tracker.new_segment()

    async def push(self, imu: Imu) -> None:
        """Feed a frame's samples, `SLICE` at a time; waits while this session is over its
        share or has too many windows queued (its socket is not read meanwhile)."""
        assert self.tracker is not None
        if self._since_checkpoint >= self.checkpoint_every:
            await self.checkpoint()
        if len(imu.t):  # idle means no samples, not no frames
            self.last_active = time.monotonic()
        self._check_seq(imu.seq)
        self.metrics.samples.inc(len(imu.t))
        # The tracker is chunk-invariant, so slicing changes no pose; other devices' frames
        # get the loop between slices, so a big frame holds it for one slice at a time (its
        # range check too: 60 big frames arriving together were checked in one loop turn).
        beyond = 0
        for lo in range(0, len(imu.t), SLICE):
            if lo:
                await asyncio.sleep(0)
            if self.outbox.closing or self.draining or self.gone.is_set():
                break  # the rest is resent after `resume_t` or never wanted
            t, x = imu.t[lo : lo + SLICE], imu.x[lo : lo + SLICE]
            if (bad := out_of_range(t, x)) is not None:
                beyond += int(bad.sum())
                t, x = t[~bad], x[~bad]
            jobs = self.tracker.push(t, x)
            if jobs:
                self._open += len(jobs)
                self._settled.clear()
                await self._submit(jobs)
        if beyond:
            self.metrics.samples_dropped.labels(reason=OUT_OF_RANGE).inc(beyond)
            what = f"{beyond} sample(s) of seq {imu.seq} dropped: beyond {range_text()}"
            self.report(ApiError(Code.OUT_OF_RANGE, what))
        drops = self.tracker.take_drops()
        for code, n, what in count_drops(self.metrics, drops):
            self.report(ApiError(code, f"{n} sample(s) of seq {imu.seq} dropped: {what}"))
        if gaps := drops.gaps_sparse:  # counted by count_drops
            what = (
                f"{gaps} step(s) of seq {imu.seq} too long for the samples sent (under "
                f"{MIN_RATE_HZ:g} Hz): not bridged, a new segment starts at each"
            )
            self._tell_error(messages.error(ApiError(Code.SPARSE_GAP, what)))

    async def _submit(self, jobs: list[WindowJob]) -> None:
        wait = self.bucket.take(len(jobs))
        if wait:  # faster than its share: this socket is not read meanwhile
            self.metrics.throttled.inc(wait)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.gone.wait(), wait)  # a departure ends the wait
        if self.gone.is_set():
            self._abandoned = True  # nobody waits for these: never inferred, nor checkpointed
            for job in jobs:
                self.metrics.windows_abandoned.labels(model=job.model).inc()
            return
        stamp = time.monotonic()  # latency counts from here: the wait was the client's excess
        live = self._real_time.keeps_up(len(jobs))
        futures = [self.batcher.submit(j.model, j.window, live) for j in jobs]
        if classifier := self.registry.classifier:  # the votes the tracker names windows by
            futures += [
                self.batcher.submit(classifier.name, j.window, live) for j in jobs if j.classify
            ]
        self._pending.put_nowait(_Pending(jobs, futures, stamp))
        self._inflight += len(jobs)
        if self._inflight >= self.max_inflight:
            self._room.clear()
            await _first(self._room, self.gone)

    async def _complete(self) -> None:
        """Integrate model outputs in job order and queue the poses; the session's task."""
        assert self.tracker is not None
        try:
            while True:
                item = await self._pending.get()
                try:
                    done = [await future for future in item.futures]  # no gather task
                    k = len(item.jobs)
                    proba = np.stack(done[k:]) if len(done) > k else None
                    poses = self.tracker.complete(item.jobs, np.stack(done[:k]), proba)
                    if switched := self.tracker.take_switches():
                        self.metrics.attachment_switches.inc(switched)
                    self._tell_rejected()
                    if not all(isfinite(p.x) and isfinite(p.y) and isfinite(p.psi) for p in poses):
                        raise FloatingPointError("a non-finite pose")  # never sent: not JSON
                finally:
                    self._pending.task_done()
                self._open -= len(item.jobs)
                if not self._open:
                    self._settled.set()
                self._since_checkpoint += len(poses)
                self.metrics.poses.inc(len(poses))
                self.metrics.poses_dropped.inc(self.outbox.put_poses(poses, item.stamp))
                for listener in self.listeners:
                    listener(poses)
                self._inflight -= len(item.jobs)
                if self._inflight < self.max_inflight:
                    self._room.set()
                if self.outbox.half_full:
                    # Finished windows complete here back to back without a pause; the sender
                    # gets a turn before the bound pushes out poses a reading client would get.
                    await asyncio.sleep(0)
        except Exception:
            log.exception("session %s (device %s): inference failed", self.id, self.device_id)
            self._broken = True
            self._forget_pending()
            self._room.set()
            self.fail(ApiError(Code.INTERNAL, "inference failed; see the server log"))

    async def finish(self) -> None:
        """The client's `end`: complete every window, send all poses, a summary, then close."""
        await self._pending.join()
        await self.checkpoint()
        counters = self.tracker.counters if self.tracker else {}
        summary = json.dumps(messages.end(counters, self.outbox.dropped))
        end = Close(WS_1000_NORMAL_CLOSURE, "end of stream", drain=True, final=summary)
        self.outbox.close(end)

    def checkpoint_state(self) -> dict[str, Any]:
        """Plain JSON-able state of the stream; complete while no window is in flight."""
        assert self.tracker is not None
        return {
            "v": STATE_VERSION,
            "device_id": self.device_id,
            "session": self.id,
            "resume_t": self.tracker.resume_t,
            "dropped_poses": self.outbox.dropped,
            "unsent": [messages.pose_dict(p) for p in self.outbox.queued()],
            "tracker": self.tracker.state_dict(),
            "saved_at": time.time(),
        }

    async def checkpoint(self, wait: bool = False) -> None:
        """Hand the state to the writer once this session's windows are done; with `wait`,
        until it is written (at most the store's timeout). A session another connection of
        the device replaced (on any replica) finds out from the refused save and closes as
        `replaced`; a store that is down delays the checkpoint, nothing else."""
        self._since_checkpoint = 0
        if self.tracker is None or self.retired or self._broken or self._final:
            return
        if self._open and not self._abandoned:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._settled.wait(), SETTLE_TIMEOUT_S)
        if self._open or self.retired or self._broken or self._abandoned:
            return  # still busy, overtaken or abandoned: the previous checkpoint stands
        write = self.checkpoints.save(self.device_id, self.id, self.checkpoint_state())
        write.done.add_done_callback(lambda done: self._written(write, done))
        if wait:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(write.done), self.checkpoints.timeout_s)

    def _written(self, write: Write, done: asyncio.Future[bool]) -> None:
        if done.cancelled() or write.state is None:
            return
        if done.result():
            self.saved_t = write.state["resume_t"]
        elif not self.retired:
            self.retired = True
            self.replaced()

    async def drain(self) -> None:
        """The server is stopping: finish the windows, checkpoint, send every pose, then close
        (`draining`) with the `resume_t` of that checkpoint, the session's last, if it was
        saved in time (else of the last one saved; the resumed `ready` has it too, and is the
        one to go by)."""
        self.draining = True  # no sample enters the tracker from here on
        await self.checkpoint(wait=True)
        self._final = True
        err = draining()
        final = messages.error(err, resume_t=self.saved_t)
        self.metrics.errors.labels(code=err.code).inc()
        self.outbox.close(
            Close(err.close_code, "reconnect and resume", drain=True, final=json.dumps(final))
        )

    def _forget_pending(self) -> None:
        while not self._pending.empty():
            for future in self._pending.get_nowait().futures:
                future.cancel()
            self._pending.task_done()

    def depart(self) -> None:
        """The client disconnected: no more work for it, and its queued windows are dropped
        (the checkpoint before them stands)."""
        self.gone.set()
        if self._open:
            self._abandoned = True
            self._forget_pending()

    def cancel(self) -> None:
        """Stop (the connection is gone); the batcher skips results of windows in flight."""
        if self._completer is not None:
            self._completer.cancel()
        self._forget_pending()


async def _first(*events: asyncio.Event) -> None:
    """Wait until any of `events` is set."""
    waits = [asyncio.ensure_future(e.wait()) for e in events]
    try:
        await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for w in waits:
            w.cancel()
