"""`ionet serve`'s warning when it serves beyond this machine without authentication."""

from __future__ import annotations

import pytest

from ionet.api.serve_command import exposure_warning, is_loopback
from ionet.api.settings import Settings

SECRET = "s" * 32


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.0.0.2", True),
        ("::1", True),
        ("localhost", True),
        ("0.0.0.0", False),
        ("::", False),
        ("192.168.1.20", False),
        ("ionet.example", False),
    ],
)
def test_loopback_hosts(host: str, loopback: bool) -> None:
    assert is_loopback(host) is loopback


def test_only_an_exposed_bind_without_a_secret_is_warned_of() -> None:
    warning = exposure_warning(Settings(host="0.0.0.0"))
    assert warning is not None and "IONET_AUTH_SECRET" in warning and "0.0.0.0" in warning
    assert exposure_warning(Settings(host="0.0.0.0", auth_secret=SECRET)) is None
    assert exposure_warning(Settings(host="127.0.0.1")) is None
