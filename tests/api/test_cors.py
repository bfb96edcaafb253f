"""IONET_CORS_ORIGINS: a web app on another origin may call the HTTP endpoints; others not."""

from __future__ import annotations

from pathlib import Path

import httpx

from conftest import serve

APP = "https://app.example"


def test_a_listed_origin_gets_its_preflight_and_answers(tmp_path: Path) -> None:
    with serve(
        tmp_path / "ionet.log", env={"IONET_CORS_ORIGINS": f"{APP}, https://b.example"}
    ) as srv:
        asked = {
            "Origin": APP,
            "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "content-type",
        }
        preflight = httpx.options(f"{srv.http}/v1/trajectory", headers=asked, trust_env=False)
        answer = httpx.get(f"{srv.http}/v1/models", headers={"Origin": APP}, trust_env=False)
        other = httpx.get(
            f"{srv.http}/v1/models", headers={"Origin": "https://evil.example"}, trust_env=False
        )
    assert preflight.status_code == 200
    assert preflight.headers["access-control-allow-origin"] == APP
    assert "POST" in preflight.headers["access-control-allow-methods"]
    assert answer.status_code == 200 and answer.headers["access-control-allow-origin"] == APP
    assert "access-control-allow-origin" not in other.headers
