"""Python client of the ionet service: WebSocket streaming, watching and REST, sync and async.

Docs and examples: docs/client.md. Depends on websockets and httpx only.
"""

from ionet_client.backoff import NO_RETRY, Backoff
from ionet_client.errors import (
    IonetError,
    ServiceUnavailable,
    StreamClosed,
    StreamRefused,
    TrajectoryError,
)
from ionet_client.messages import (
    Anchor,
    DevicePoses,
    Dropped,
    End,
    Error,
    FrameAnchor,
    ModelInfo,
    Pose,
    PoseMessage,
    Ready,
    Segment,
    ServerMessage,
    SessionStarted,
    Trajectory,
    Watching,
    WatchMessage,
)
from ionet_client.rest import AsyncRestClient, RestClient, trajectory
from ionet_client.resume import ResumingStream
from ionet_client.stream import StreamClient, connect
from ionet_client.sync_stream import SyncStreamClient, connect_sync
from ionet_client.watch import SyncWatcher, Watcher, watch, watch_sync
from ionet_client.wire import binary_frame, json_frame

__version__ = "0.1.0"
__all__ = [
    "NO_RETRY",
    "Anchor",
    "AsyncRestClient",
    "Backoff",
    "DevicePoses",
    "Dropped",
    "End",
    "Error",
    "FrameAnchor",
    "IonetError",
    "ModelInfo",
    "Pose",
    "PoseMessage",
    "Ready",
    "RestClient",
    "ResumingStream",
    "Segment",
    "ServerMessage",
    "ServiceUnavailable",
    "SessionStarted",
    "StreamClient",
    "StreamClosed",
    "StreamRefused",
    "SyncStreamClient",
    "SyncWatcher",
    "Trajectory",
    "TrajectoryError",
    "WatchMessage",
    "Watcher",
    "Watching",
    "binary_frame",
    "connect",
    "connect_sync",
    "json_frame",
    "trajectory",
    "watch",
    "watch_sync",
]
