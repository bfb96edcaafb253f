"""The one error table: every code has an HTTP status and a close code, and the docs list it."""

from __future__ import annotations

import re
from http import HTTPStatus
from pathlib import Path

from starlette import status

from ionet.api.errors import TABLE, ApiError, Code

ROOT = Path(__file__).resolve().parents[2]
# Close codes a server may send (RFC 6455 7.4.1); 1000 is no error, 1005/1006/1015 never sent.
WS_CLOSES = {v for k, v in vars(status).items() if k.startswith("WS_")} - {1000, 1005, 1006, 1015}


def test_every_code_has_an_http_error_status_and_a_close_code() -> None:
    assert set(TABLE) == set(Code)
    for code, row in TABLE.items():
        assert 400 <= HTTPStatus(row.status) < 600, code
        assert row.close in WS_CLOSES, code


def test_refusals_that_pass_with_time_close_try_again_later() -> None:
    later = {c for c, row in TABLE.items() if row.close == status.WS_1013_TRY_AGAIN_LATER}
    assert later == {Code.OVERLOADED, Code.TOO_MANY_SESSIONS, Code.NOT_READY}
    assert TABLE[Code.DRAINING].close == status.WS_1012_SERVICE_RESTART
    assert TABLE[Code.INTERNAL].close == status.WS_1011_INTERNAL_ERROR


def test_an_error_is_answered_from_its_row() -> None:
    err = ApiError(Code.OVERLOADED, "é" * 100)  # 200 bytes of UTF-8
    assert (err.status, err.close_code) == (503, 1013)
    assert len(err.close_reason.encode()) <= 123 and err.message.startswith(err.close_reason)


def test_the_protocol_docs_list_the_table() -> None:
    text = (ROOT / "docs" / "protocol.md").read_text()
    section = text.split("\n## Error codes\n")[1].split("\n## ")[0]
    rows = re.findall(r"^\| `(\w+)` \| (\d+) \| (\d+) \|$", section, flags=re.M)
    documented = {code: (int(http), int(close)) for code, http, close in rows}
    assert documented == {str(c): (row.status, row.close) for c, row in TABLE.items()}
