"""`ionet` explains itself: one line on stderr per mistake, no traceback, a non-zero exit."""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from ionet import __version__
from ionet.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parents[1]
GOOD_CSV = "t,ax,ay,az,gx,gy,gz\n" + "".join(f"{i / 100},0,0,9.81,0,0,0\n" for i in range(300))


def ionet(*args: str, **env_extra: str) -> subprocess.CompletedProcess[str]:
    # pytest's pythonpath (service, clients/python) is in sys.path; children get it as env.
    env = {"PYTHONPATH": f"{ROOT / 'service'}:{ROOT / 'clients' / 'python'}", "PATH": "/usr/bin"}
    env.update(env_extra)
    return subprocess.run(
        [sys.executable, "-m", "ionet.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=ROOT,
    )


def assert_one_line_error(done: subprocess.CompletedProcess[str], *words: str) -> str:
    assert done.returncode != 0, done
    assert "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert all(w in lines[0] for w in words), lines[0]
    return lines[0]


@pytest.fixture
def bad_csv(tmp_path: Path) -> Path:
    path = tmp_path / "walk.csv"
    path.write_text("t,ax,ay\n0.0,1,2\n")
    return path


@pytest.fixture
def good_csv(tmp_path: Path) -> Path:
    path = tmp_path / "walk.csv"
    path.write_text(GOOD_CSV)
    return path


def closed_port() -> int:
    """A port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_replay_to_a_server_that_is_down(good_csv: Path) -> None:
    url = f"ws://127.0.0.1:{closed_port()}"
    done = ionet("replay", "--url", url, "--data", str(good_csv))
    assert_one_line_error(done, "cannot connect", "ionet serve", "--url")


def test_replay_to_an_http_url(good_csv: Path) -> None:
    done = ionet("replay", "--url", "http://127.0.0.1:8000", "--data", str(good_csv))
    assert_one_line_error(done, "--url", "ws://127.0.0.1:8000")
    assert done.returncode == 2


def test_replay_with_a_mistyped_attachment(good_csv: Path) -> None:
    done = ionet("replay", "--attachment", "handhold", "--data", str(good_csv))
    assert_one_line_error(done, "handhold", "handheld")


def test_replay_of_a_malformed_csv(bad_csv: Path) -> None:
    done = ionet("replay", "--data", str(bad_csv))
    assert_one_line_error(done, str(bad_csv), "t,ax,ay,az,gx,gy,gz")


def test_evaluate_of_a_malformed_csv(bad_csv: Path) -> None:
    done = ionet("evaluate", "--method", "still", "--data", str(bad_csv))
    assert_one_line_error(done, str(bad_csv), "t,ax,ay,az,gx,gy,gz")


def test_a_bad_value_is_placed_as_a_spreadsheet_shows_it(tmp_path: Path) -> None:
    path = tmp_path / "walk.csv"
    path.write_text(GOOD_CSV.replace("\n0.02,0,0,9.81", "\n0.02,zero,0,9.81"))
    done = ionet("evaluate", "--method", "still", "--data", str(path))
    line = assert_one_line_error(done, str(path))
    assert line.endswith("row 4, column 2 (ax): 'zero' is not a number"), line


def test_bridge_with_no_phone_listening_says_what_to_check(tmp_path: Path) -> None:
    out = tmp_path / "poses.csv"
    phone = f"ws://127.0.0.1:{closed_port()}"
    for extra in ([], ["--out", str(out)]):
        done = ionet(
            "bridge", "sensorserver", phone, "--url", f"ws://127.0.0.1:{closed_port()}", *extra
        )
        line = assert_one_line_error(done, phone, "Connection refused", "docs/phone.md")
        assert line.startswith("ionet bridge: error: cannot reach SensorServer"), line
        assert "address and port" in line
        assert done.stdout == ""  # nothing before the error, not even the CSV header
    assert not out.exists()


def test_evaluate_with_missing_data_fails_instead_of_going_synthetic(tmp_path: Path) -> None:
    done = ionet("evaluate", "--method", "still", "--data", str(tmp_path / "absent"))
    assert_one_line_error(done, "absent", "does not exist", "--synthetic")
    assert "SYNTHETIC" not in done.stdout


def test_export_of_a_missing_run(tmp_path: Path) -> None:
    out = tmp_path / "models"
    out.mkdir()
    (out / "kept.onnx").write_bytes(b"x")
    done = ionet("export", "--model", "/nonexistent", "--out", str(out))
    assert_one_line_error(done, "/nonexistent" if "torch" not in done.stderr else "'.[train]'")
    assert (out / "kept.onnx").exists()  # nothing was deleted before the check


def test_serve_on_a_port_out_of_range() -> None:
    done = ionet("serve", "--port", "99999")
    assert_one_line_error(done, "99999", "1-65535")


def test_serve_with_a_setting_out_of_range_in_the_environment() -> None:
    done = ionet("serve", IONET_PORT="99999")
    assert_one_line_error(done, "IONET_PORT", "docs/operations.md")


def test_serve_with_a_model_folder_without_manifest(tmp_path: Path) -> None:
    done = ionet("serve", "--models", str(tmp_path))
    assert_one_line_error(done, str(tmp_path), "manifest.json")


def test_serve_on_a_port_in_use_says_so_before_loading() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        done = ionet("serve", "--port", port)
    line = assert_one_line_error(done, port, "in use", "--port")
    assert line.startswith("ionet serve: error:")  # alone: no uvicorn lines, no models loaded


def test_version() -> None:
    done = ionet("--version")
    assert done.returncode == 0 and done.stdout.strip() == f"ionet {__version__}"


def test_top_level_help_says_what_each_command_does() -> None:
    done = ionet("--help")
    assert done.returncode == 0
    for name, (_, summary) in COMMANDS.items():
        assert any(line.split() == [name, *summary.split()] for line in done.stdout.splitlines())


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_option_has_help(command: str) -> None:
    parser = build_parser([command])
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    missing = [
        a.option_strings or a.dest
        for a in sub.choices[command]._actions
        if not a.help or a.help == argparse.SUPPRESS
    ]
    assert missing == []
