"""A stream's protocol, whatever carries it: its opening (admission), the hello or the resume
from a checkpoint, each client message, and its close. The /v1/stream route hands its
WebSocket frames to `handle_frame`; the Sensor Logger feed calls `push`, `fix` and `end` with
what it converted from a push. What to do with each is decided here once (after MLServer's
DataPlane: one face under every transport)."""

from __future__ import annotations

import logging

from ionet.api.errors import ApiError, Code
from ionet.api.service import Service
from ionet.api.sessions.session import Session
from ionet.api.wire.protocol import (
    End,
    FixMessage,
    FrameError,
    Hello,
    Imu,
    NewSegment,
    SetAttachment,
    parse_binary,
    parse_text,
)
from ionet.api.wire.protocol import Message as ClientMessage
from ionet.core.filter import Fix
from ionet.core.geodetic import GeoFix

log = logging.getLogger(__name__)

HELLO_FIRST = "a hello is only allowed as the first frame"


async def open_stream(
    service: Service, device_id: str, client: str, rate: float | None = None
) -> Session:
    """The device's new session, if the service admits it now (else its ApiError), worked at
    `rate` times real time (the service's default for a live stream)."""
    refusal = service.refusal(device_id, client)
    if refusal is not None:
        raise refusal
    return await service.open_session(device_id, client, rate)


async def close(service: Service, session: Session) -> None:
    """The transport is gone: a last checkpoint, and the session is forgotten."""
    await service.close_session(session)


def _accepting(session: Session) -> bool:
    """Past the checkpoint the client resumes from, a message is dropped: it resends it."""
    return not (session.outbox.closing or session.draining)


async def handle_frame(
    session: Session, service: Service, data: bytes | None, text: str | None
) -> None:
    """One frame of a socket (binary `data` or `text`): refused by size, parsed, handled."""
    if not _accepting(session):
        return
    s = service.settings
    if data is not None and len(data) > s.max_frame_bytes:
        session.fail(ApiError(Code.FRAME_TOO_BIG, f"{len(data)} bytes over {s.max_frame_bytes}"))
        return
    size = len((text or "").encode()) if data is None else 0
    if size > (limit := min(s.max_json_frame_bytes, s.max_frame_bytes)):
        what = f"a JSON message of {size} bytes over {limit}; send samples in binary frames"
        session.fail(ApiError(Code.FRAME_TOO_BIG, f"{what} (up to {s.max_frame_bytes} bytes)"))
        return
    msg: ClientMessage | FrameError
    try:
        msg = parse_binary(data) if data is not None else parse_text(text or "")
    except FrameError as err:
        msg = err
    await handle(session, service, msg)


async def handle(session: Session, service: Service, msg: ClientMessage | FrameError) -> None:
    """Act on one client message, or a frame that did not parse; errors are reported or end
    the session, never raised (but `overloaded`, which the caller ends the session with)."""
    if not _accepting(session):
        return
    if isinstance(msg, FrameError) and msg.code is Code.BAD_HELLO:
        session.fail(ApiError(Code.HELLO_AFTER_START, HELLO_FIRST) if session.started else msg)
        return
    if isinstance(msg, Hello):
        await _hello(session, service, msg)
        return
    _start(session, service)
    if isinstance(msg, FrameError):
        session.report(msg)
    elif isinstance(msg, Imu):
        await session.push(msg)
    elif isinstance(msg, SetAttachment):
        session.set_attachment(msg.value)
    elif isinstance(msg, NewSegment):
        session.new_segment()
    elif isinstance(msg, FixMessage):
        session.add_fix(msg.as_fix())
    elif isinstance(msg, End):
        await session.finish()


async def push(session: Session, service: Service, imu: Imu) -> None:
    """Samples a transport converted itself (a Sensor Logger push), as an `imu` message."""
    await handle(session, service, imu)


def fix(session: Session, service: Service, f: Fix | GeoFix) -> None:
    """A fix a transport read itself (a Sensor Logger `location` entry), as a `fix` message."""
    if _accepting(session):
        _start(session, service)
        session.add_fix(f)


async def end(session: Session, service: Service) -> None:
    """The transport's end of the recording, as an `end` message."""
    await handle(session, service, End(type="end"))


def _start(session: Session, service: Service) -> None:
    """A stream without a hello runs on the defaults."""
    if not session.started:
        session.start(None, service.ready_info)


async def _hello(session: Session, service: Service, msg: Hello) -> None:
    """The first message: resume from the device's checkpoint where asked and usable, else
    start afresh with the hello's settings."""
    if session.started:
        session.fail(ApiError(Code.HELLO_AFTER_START, HELLO_FIRST))
        return
    state = await service.load_state(session.device_id) if msg.resume else None
    if state is not None:
        try:
            session.resume(state, service.ready_info)
            return
        except (KeyError, TypeError, ValueError) as err:
            log.warning("device %s: checkpoint unusable: %r", session.device_id, err)
    try:
        session.start(msg, service.ready_info)
    except ApiError as err:
        session.fail(err)
