"""Each device's latest session's poses, and the watchers that get them live.

Every session (WebSocket or HTTP-fed) is attached when it opens, so
`GET /v1/devices/{id}/poses` and `/v1/watch` work for any device. The log is bounded (an hour
of poses) and so is the number of devices remembered; what falls off is counted.
"""

from __future__ import annotations

import json
import time
from array import array
from bisect import bisect_right
from collections import OrderedDict

from ionet.api.errors import ApiError
from ionet.api.sessions.outbox import Close, Outbox
from ionet.api.sessions.read_pace import ReadPace
from ionet.api.sessions.session import Session
from ionet.api.wire import messages
from ionet.core.tracker import Pose

LOG_POSES = 36_000  # an hour at 10 Hz
LOG_DEVICES = 1_000  # devices whose last session is remembered
WATCH_QUEUE = 600  # poses queued per watcher (a minute) before the oldest is dropped


class PoseLog:
    """One session's poses, oldest first; `evicted` counts those that fell off the bound.

    Kept as columns (8 bytes per value; an attachment index, a moving and a frame flag per
    pose), not as Pose objects: about 67 bytes a pose instead of ~330, so an hour of 200
    devices is 480 MB, not 2.4 GB.
    """

    def __init__(self, session: str) -> None:
        self.session = session
        # t, x, y, psi, cxx, cxy, cyy, sigma_heading
        self.columns = tuple(array("d") for _ in range(8))
        self.kinds = bytearray()  # index into self.attachments, per pose
        self.moving = bytearray()  # 1 moving, 0 held still by the motion detector, per pose
        self.world = bytearray()  # 1 in the world frame (after a fix), 0 local, per pose
        self.attachments: list[str] = []
        self.evicted = 0

    def __len__(self) -> int:
        return len(self.kinds)

    def extend(self, poses: list[Pose]) -> None:
        t, x, y, psi, cxx, cxy, cyy, sh = self.columns
        for p in poses:
            if p.attachment not in self.attachments:
                self.attachments.append(p.attachment)
            t.append(p.t)
            x.append(p.x)
            y.append(p.y)
            psi.append(p.psi)
            cxx.append(p.cov[0])
            cxy.append(p.cov[1])
            cyy.append(p.cov[2])
            sh.append(p.sigma_heading)
            self.kinds.append(self.attachments.index(p.attachment))
            self.moving.append(1 if p.moving else 0)
            self.world.append(1 if p.frame == "world" else 0)
        # Trim in blocks of a tenth of the bound, so trimming costs O(1) per pose.
        excess = len(self) - LOG_POSES
        if excess >= LOG_POSES // 10:
            for col in self.columns:
                del col[:excess]
            del self.kinds[:excess]
            del self.moving[:excess]
            del self.world[:excess]
            self.evicted += excess

    @property
    def last_t(self) -> float | None:
        return self.columns[0][-1] if len(self) else None

    def span(self, after: float | None, limit: int, until: float | None = None) -> range:
        """The indices of up to `limit` poses after device time `after` (from the first with
        None) and up to `until` (to the last with None). Served in pages so that no reader
        holds the event loop for an hour of poses at once."""
        ts = self.columns[0]
        start = 0 if after is None else bisect_right(ts, after)  # times only increase
        end = len(self) if until is None else bisect_right(ts, until)
        return range(start, min(start + limit, end))

    def page(
        self, after: float | None, limit: int, until: float | None = None
    ) -> tuple[list[Pose], bool]:
        """The poses of `span`, and whether more follow up to `until`."""
        ts, xs, ys, psis, cxx, cxy, cyy, sh = self.columns
        span = self.span(after, limit, until)
        end = len(self) if until is None else bisect_right(ts, until)
        frames = ("local", "world")
        poses = [
            Pose(
                ts[i],
                xs[i],
                ys[i],
                psis[i],
                self.attachments[self.kinds[i]],
                self.moving[i] == 1,
                (cxx[i], cxy[i], cyy[i]),
                sh[i],
                frames[self.world[i]],
            )
            for i in span
        ]
        return poses, span.stop < end

    def json_of(self, span: range) -> str:
        """The poses of `span` as the JSON array of GET /v1/devices/{id}/poses: the text of
        json.dumps([pose_dict(p) ...]) (floats repr'd alike), written straight from the
        columns, a fraction of the cost."""
        ts, xs, ys, psis, cxx, cxy, cyy, sh = self.columns
        names = [json.dumps(a) for a in self.attachments]
        moving, frames = ("false", "true"), ('"local"', '"world"')
        return (
            "["
            + ", ".join(
                f'{{"t": {ts[i]!r}, "x": {xs[i]!r}, "y": {ys[i]!r}, "psi": {psis[i]!r}, '
                f'"attachment": {names[self.kinds[i]]}, "moving": {moving[self.moving[i]]}, '
                f'"cov": [{cxx[i]!r}, {cxy[i]!r}, {cyy[i]!r}], "sigma_heading": {sh[i]!r}, '
                f'"frame": {frames[self.world[i]]}}}'
                for i in span
            )
            + "]"
        )


class DevicePoses:
    def __init__(self, pace: ReadPace) -> None:
        self.logs: OrderedDict[str, PoseLog] = OrderedDict()
        self.watchers: dict[str, set[Outbox]] = {}
        # Every read of the logs (pages, watchers' first fills) at one pace: 30 readers of an
        # hour's log take a bounded share of the loop between them, whatever they ask for.
        self.pace = pace

    def attach(self, session: Session) -> None:
        """Make `session` its device's current one; its poses are logged and sent to watchers."""
        device = session.device_id
        log = PoseLog(session.id)
        self.logs[device] = log
        self.logs.move_to_end(device)
        while len(self.logs) > LOG_DEVICES:
            self.logs.popitem(last=False)
        session.listeners.append(lambda poses: self._on_poses(device, log, poses))
        self._tell(device, messages.session(session.id))

    def _on_poses(self, device: str, log: PoseLog, poses: list[Pose]) -> None:
        log.extend(poses)
        if self.logs.get(device) is log:
            now = time.monotonic()
            for outbox in self.watchers.get(device, ()):
                outbox.put_poses(poses, now)

    def _tell(self, device: str, message: dict[str, object]) -> None:
        for outbox in self.watchers.get(device, ()):
            try:
                outbox.put_control(message)
            except ApiError as err:  # a watcher that never reads: let it go
                outbox.close(Close(err.close_code, err.close_reason))

    def watch(self, device: str) -> tuple[Outbox, PoseLog | None, float | None]:
        """A watcher's send queue of new poses (primed with the `watching` message), the
        current session's log and the time of its last pose: what the watcher is sent from
        the log first, page by page as its socket takes them."""
        outbox = Outbox(WATCH_QUEUE)
        log = self.logs.get(device)
        outbox.put_control(messages.watching(device, log.session if log else None))
        self.watchers.setdefault(device, set()).add(outbox)
        return outbox, log, log.last_t if log else None

    def unwatch(self, device: str, outbox: Outbox) -> None:
        watchers = self.watchers.get(device)
        if watchers is not None:
            watchers.discard(outbox)
            if not watchers:
                del self.watchers[device]
