"""How `ionet serve` and its REST workers log: uvicorn's configuration, with the service's own
loggers (ionet.*) beside uvicorn's at the same level, `?token=` values redacted, and lines of
text (uvicorn's) or, with IONET_LOG_FORMAT=json, one JSON object each."""

from __future__ import annotations

import copy
import datetime as dt
import json
import logging
from typing import Any

from uvicorn.config import LOGGING_CONFIG

from ionet.api.settings import Settings


class JsonFormatter(logging.Formatter):
    """A record as one line of JSON: time (UTC, ISO 8601), level, logger, message, and the
    exception's traceback as text where there is one."""

    def format(self, record: logging.LogRecord) -> str:
        line: dict[str, str] = {
            "time": dt.datetime.fromtimestamp(record.created, dt.UTC).isoformat(
                timespec="milliseconds"
            ),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
        }
        if record.exc_info:
            line["exception"] = self.formatException(record.exc_info)
        if record.stack_info:
            line["stack"] = self.formatStack(record.stack_info)
        return json.dumps(line, ensure_ascii=False)


def log_config(settings: Settings) -> dict[str, Any]:
    """A `logging.config.dictConfig` configuration for `settings` (log level and format)."""
    config = copy.deepcopy(LOGGING_CONFIG)
    config["loggers"]["ionet"] = {
        "handlers": ["default"],
        "level": settings.log_level.upper(),
        "propagate": False,
    }
    # uvicorn logs every WebSocket's URL, which may carry a ?token=.
    config["filters"] = {"redact_tokens": {"()": "ionet.api.auth.RedactTokens"}}
    for handler in config["handlers"].values():
        handler["filters"] = ["redact_tokens"]
    if settings.log_format == "json":
        formatter = {"()": "ionet.api.logs.JsonFormatter"}
        config["formatters"] = {"default": formatter, "access": formatter}
        # Any other library's warnings too (asyncio's, a REST worker's concurrent.futures),
        # which would otherwise be printed as plain text.
        config["root"] = {"handlers": ["default"], "level": "WARNING"}
    return config
