"""A stream's protocol, whatever carries it: its opening (admission), the hello or the resume
from a checkpoint, each client message, and its close. The /v1/stream route turns WebSocket
frames into the messages of `wire.protocol` and pumps them through here; what to do with
each is decided here once (after MLServer's DataPlane: one face under every transport)."""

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
)
from ionet.api.wire.protocol import Message as ClientMessage

log = logging.getLogger(__name__)

HELLO_FIRST = "a hello is only allowed as the first frame"


async def open_stream(service: Service, device_id: str, client: str) -> Session:
    """The device's new session, if the service admits it now (else its ApiError)."""
    refusal = service.refusal(device_id, client)
    if refusal is not None:
        raise refusal
    return await service.open_session(device_id, client)


async def handle(session: Session, service: Service, msg: ClientMessage | FrameError) -> None:
    """Act on one client message, or a frame that did not parse; errors are reported or end
    the session, never raised (but `overloaded`, which the caller ends the session with)."""
    if session.outbox.closing or session.draining:
        return  # past the checkpoint the client resumes from: it resends these samples
    if isinstance(msg, FrameError) and msg.code is Code.BAD_HELLO:
        session.fail(ApiError(Code.HELLO_AFTER_START, HELLO_FIRST) if session.started else msg)
        return
    if isinstance(msg, Hello):
        await _hello(session, service, msg)
        return
    if not session.started:  # a stream without a hello runs on the defaults
        session.start(None, service.ready_info)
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
