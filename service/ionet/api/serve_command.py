"""`ionet serve`: the service under uvicorn, one worker per process (scale out with replicas
sharing IONET_STATE_URL), drained on SIGTERM."""

from __future__ import annotations

import argparse
import errno
import ipaddress
import logging
import logging.config
import socket
from pathlib import Path

import onnxruntime
from pydantic import ValidationError

from ionet.api.app import create_app
from ionet.api.drain import serve
from ionet.api.logs import log_config
from ionet.api.settings import Settings
from ionet.api.stream.socket import with_send_buffer
from ionet.cli_errors import CommandError
from ionet.core.registry import MANIFEST

log = logging.getLogger(__name__)


def port(text: str) -> int:
    """--port: 0..65535 (0: any free port)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{value} is not a TCP port; use 1-65535 (e.g. 8000)")
    return value


def is_loopback(host: str) -> bool:
    """Whether binding `host` serves this machine only ("localhost" or a loopback address)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to any interface
        return False


def check_port(host: str, port: int) -> None:
    """Bind the address once before the models load (seconds), so that a port in use fails
    at once, in one line, with what to do."""
    if port == 0:
        return
    try:
        family, _, _, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as err:
        raise CommandError(f"--host {host}: {err.strerror}; give an address here") from None
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
        try:
            probe.bind(address)
        except OSError as err:
            if err.errno == errno.EADDRINUSE:
                raise CommandError(
                    f"port {port} on {host} is in use (another ionet serve?): stop that, or "
                    "pass --port N (--port 0 takes any free one)"
                ) from None
            raise CommandError(f"cannot serve on {host}:{port}: {err.strerror}") from None


def exposure_warning(settings: Settings) -> str | None:
    """What to tell someone serving beyond this machine without authentication."""
    if settings.auth_secret is not None or is_loopback(settings.host):
        return None
    return (
        f"serving {settings.host} without IONET_AUTH_SECRET: anyone who can "
        "reach it may stream and read every device's poses (docs/operations.md, "
        "authentication)"
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="run the streaming and REST service",
        description="Run the service. Every setting can also be given as IONET_<NAME> in the "
        "environment (e.g. IONET_BATCH_SIZE=64); see ionet/api/settings.py.",
    )
    parser.add_argument("--host", help="bind address (default: IONET_HOST, else 127.0.0.1)")
    parser.add_argument("--port", type=port, help="TCP port (default: IONET_PORT, else 8000)")
    parser.add_argument(
        "--models",
        type=Path,
        help="model directory holding manifest.json (default: IONET_MODELS, else the "
        "shipped models)",
    )
    # Browsers give motion sensors only to secure pages: a phone's page needs https/wss.
    parser.add_argument("--ssl-certfile", type=Path, help="TLS certificate (PEM): serve https/wss")
    parser.add_argument("--ssl-keyfile", type=Path, help="the certificate's private key (PEM)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if (args.ssl_certfile is None) != (args.ssl_keyfile is None):
        raise CommandError("give both --ssl-certfile and --ssl-keyfile, or neither")
    for path in (args.ssl_certfile, args.ssl_keyfile):
        if path is not None and not path.is_file():
            raise CommandError(f"{path} is not a file; pass a PEM file")
    given = {k: getattr(args, k) for k in ("host", "port", "models")}
    given = {k: v for k, v in given.items() if v is not None}
    if args.models is not None and not (args.models / MANIFEST).is_file():
        raise CommandError(
            f"--models {args.models}: no {MANIFEST} there; pass a folder "
            "written by `ionet export`, or leave --models out"
        )
    try:
        settings = Settings(**given)
    except ValidationError as err:  # an IONET_* variable out of range or of the wrong type
        problems = "; ".join(
            f"IONET_{'_'.join(map(str, e['loc'])).upper()}: {e['msg']}" for e in err.errors()
        )
        raise CommandError(f"invalid setting: {problems} (see docs/operations.md)") from None
    check_port(settings.host, settings.port)
    logs = log_config(settings)
    logging.config.dictConfig(logs)  # already here: the warning is a line like uvicorn's
    if (warning := exposure_warning(settings)) is not None:
        log.warning(warning)
    # Nothing leaves the process: onnxruntime's telemetry events are off (where it has them).
    onnxruntime.disable_telemetry_events()
    started = serve(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level,
        log_config=logs,
        ws=with_send_buffer(settings.ws_send_buffer_bytes),
        ws_ping_interval=settings.ws_ping_interval_s,
        ws_ping_timeout=settings.ws_ping_timeout_s,
        # The app answers oversized frames itself (frame_too_big, 1009); this hard cap only
        # keeps a runaway frame from being buffered whole.
        ws_max_size=2 * settings.max_frame_bytes,
        # No permessage-deflate: inflating a client's big frame runs inside the socket's
        # read callback, so 60 compressed 1 MiB frames arriving together held the event loop
        # ~150 ms (benchmarks.neighbours, vanish); a pose message is ~150 bytes anyway.
        ws_per_message_deflate=False,
        ssl_certfile=args.ssl_certfile,
        ssl_keyfile=args.ssl_keyfile,
    )
    return 0 if started else 3  # uvicorn's exit status when it could not start
