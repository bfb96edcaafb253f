"""Typed service configuration: defaults here, overridden by `IONET_*` environment variables."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict

from ionet.api.cpus import usable_cpus


class Settings(BaseSettings):
    """Everything `ionet serve` can be tuned with, e.g. `IONET_BATCH_SIZE=64`."""

    model_config = SettingsConfigDict(env_prefix="IONET_", frozen=True)

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    # None: IONET_MODELS if set (the registry reads it), else the shipped models/.
    models: Path | None = None
    # None: the manifest's default precision.
    precision: str | None = None
    # onnxruntime intra-op threads per model session.
    intra_threads: int = Field(default=1, ge=1)

    # B: a micro-batch closes at B windows ...
    batch_size: int = Field(default=32, ge=1, le=128)
    # ... or D ms after its first window was queued.
    batch_deadline_ms: float = Field(default=5.0, ge=0.0)
    # Messages queued per connection; beyond it the oldest pose is dropped.
    send_queue: int = Field(default=64, ge=1)
    # Bytes a connection may buffer in its transport and in the kernel (each) before its
    # poses wait in the send queue, where the oldest can be dropped.
    ws_send_buffer_bytes: int = Field(default=32768, ge=4096)
    # Windows a session may have queued for inference before its reads pause (backpressure).
    max_inflight_windows: int = Field(default=64, ge=1)
    # Concurrent streams; more are refused at once with `overloaded` (1013) and a retry hint.
    # Unset: `sessions_per_core` for each CPU this process may use (api/cpus.py).
    max_sessions: int | None = Field(default=None, ge=1)
    # Streams one core sustains at p99 <= 50 ms (measured: docs/benchmarks.md); also what a
    # fresh process admits at once before it has measured its streams (api/sessions/admission.py).
    sessions_per_core: int = Field(default=40, ge=1)
    # Admission by measured load: a new stream is admitted while the event loop's occupancy
    # (the share of wall time its thread ran or waited for a CPU), with the new stream's
    # measured share, stays under this. 0: the hard cap alone.
    admit_load: float = Field(default=0.7, ge=0.0, le=1.0)
    # What a refused stream is told to wait before it tries again [s].
    retry_after_s: float = Field(default=5.0, gt=0.0)
    # Fairness: windows a stream may have inferred, as a multiple of real time (10 a second);
    # a faster sender is slowed by not reading its socket (TCP back-pressure). 0: no limit.
    stream_rate: float = Field(default=1.5, ge=0.0)
    # ... after a burst of this many windows (a reconnecting phone resending a few seconds).
    stream_burst_windows: int = Field(default=50, ge=1)
    # The same for devices pushing over HTTP (Sensor Logger): their pushes are often a backlog
    # (a phone after a dead spot), worked off at this multiple of real time. 0: no limit.
    ingest_rate: float = Field(default=10.0, ge=0.0)
    # Device time [s] of pushed samples one device may have waiting (a backlog after a dead
    # spot, whatever its batches); beyond it a push gets 503 with a Retry-After.
    ingest_queue_s: float = Field(default=600.0, gt=0.0)
    # Poses a second the pose logs give all their readers together (GET pages and watchers'
    # first fills, a watched pose counting 4): reads wait for their turn, so that they take a
    # bounded share of the event loop. An hour's log (36,000) takes one reader 0.9 s. 0: no pace.
    log_read_rate: float = Field(default=40_000.0, ge=0.0)
    # Largest WebSocket message [bytes]; larger ones close the stream with 1009.
    max_frame_bytes: int = Field(default=1 << 20, ge=1024)
    # Largest JSON text message [bytes] (at most max_frame_bytes): parsing JSON samples costs
    # the event loop ~70 us a sample, so 128 KiB (~1,000 samples) holds it ~10 ms; larger
    # batches go in binary frames, which cost next to nothing to read.
    max_json_frame_bytes: int = Field(default=1 << 17, ge=1024)
    # Largest REST body [bytes] and most samples per REST request (1 h at 100 Hz); else 413.
    max_body_bytes: int = Field(default=64 << 20, ge=1024)
    max_rest_samples: int = Field(default=360_000, ge=1)
    # REST trajectories parsed and computed at once (each holds a core meanwhile), in
    # `rest_workers` processes of their own; `rest_queue` more may wait, beyond that 503.
    rest_concurrency: int = Field(default=1, ge=1)
    rest_workers: int = Field(default=1, ge=1)
    rest_queue: int = Field(default=4, ge=0)
    log_level: str = "info"
    # "text": uvicorn's lines; "json": one JSON object a line (api/logs.py), for collectors.
    log_format: Literal["text", "json"] = "text"

    # Authentication (docs/operations.md): unset, no token is needed (`make run` on loopback).
    # Set, every /v1 endpoint needs a token from `ionet token` signed with it.
    auth_secret: SecretStr | None = Field(default=None, min_length=32)
    # Browser origins allowed to open streams, comma-separated (a page's own origin always
    # is); empty: the Origin header is not checked.
    allowed_origins: str = ""
    # Web origins whose pages may call the HTTP endpoints (CORS), comma-separated, or "*";
    # empty: no CORS headers (a page on another origin cannot read the answers).
    cors_origins: str = ""
    # Keep-alive: a ping every this many seconds; a peer that is read from and sends nothing
    # for the timeout after one is closed (1011). See api/stream/socket.py.
    ws_ping_interval_s: float = Field(default=20.0, gt=0.0)
    ws_ping_timeout_s: float = Field(default=20.0, gt=0.0)
    # A stream that sends no samples for this long is closed (`idle_timeout`); 0: never.
    idle_timeout_s: float = Field(default=60.0, ge=0.0)
    # Concurrent streams from one client address (behind a proxy: X-Forwarded-For).
    max_sessions_per_client: int = Field(default=64, ge=1)

    # Where session checkpoints live: redis://host:port/db, or unset for this process's memory.
    state_url: str | None = None
    # A session is checkpointed every this many strides (3 s: a checkpoint costs a stream about
    # 0.2 ms of the event loop, docs/benchmarks.md), and when it closes.
    checkpoint_strides: int = Field(default=30, ge=1)
    # How long a checkpoint outlives its session [s].
    state_ttl_s: int = Field(default=3600, ge=1)
    # Longest wait for one state-store call [s]; a store slower than that is reported down
    # and its checkpoints wait (api/sessions/checkpoints.py): streams never wait for it.
    state_timeout_s: float = Field(default=1.0, gt=0.0)
    # SIGTERM: how long open sessions get to finish their windows and checkpoint [s].
    drain_timeout_s: float = Field(default=20.0, gt=0.0)

    @property
    def capacity(self) -> int:
        """Streams admitted at once: `max_sessions`, else `sessions_per_core` per usable CPU
        (the affinity, capped by a container's CPU quota)."""
        if self.max_sessions is not None:
            return self.max_sessions
        return max(1, int(self.sessions_per_core * usable_cpus()))

    @property
    def cors(self) -> list[str]:
        return [o.strip().rstrip("/") for o in self.cors_origins.split(",") if o.strip()]

    @property
    def origins(self) -> frozenset[str]:
        names = (o.strip().rstrip("/") for o in self.allowed_origins.split(","))
        return frozenset(n for n in names if n)
