"""The WebSocket streaming API: wire protocol, per-device session, route."""
