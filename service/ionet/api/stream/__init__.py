"""The WebSocket transport: /v1/stream's route and uvicorn's protocol class."""
