"""`ionet evaluate` end to end, through the real `ionet` entry point."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ionet.cli import main
from ionet.core.readers import find_recordings
from ionet.core.recording import ATTACHMENTS
from ionet.core.split import select


def test_synthetic_walks_only_when_asked_and_said_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r.json"
    rc = main(
        [
            "evaluate",
            "--method",
            "pdr,still",
            "--synthetic",
            "--json",
            str(out),
            "--plots",
            str(tmp_path / "plots"),
        ]
    )
    printed = capsys.readouterr().out
    assert rc == 0
    assert "SYNTHETIC" in printed.splitlines()[0] and "SYNTHETIC" in printed.splitlines()[-1]
    records = json.loads(out.read_text())
    assert {(r["attachment"], r["method"]) for r in records} == {
        (a, m) for a in ATTACHMENTS for m in ("pdr", "still")
    }
    assert "per attachment:" in printed and "per source:" in printed
    assert (tmp_path / "plots" / "cdf_handheld.png").is_file()


def test_test_split_of_a_dataset(
    data_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ridi = data_root / "ridi_ethanjiang_subset"
    out = tmp_path / "r.json"
    rc = main(
        [
            "evaluate",
            "--method",
            "still,sins",
            "--data",
            str(ridi),
            "--split",
            "test",
            "--json",
            str(out),
        ]
    )
    assert rc == 0
    expected = {r.name for r in select(find_recordings(ridi), "test")}
    records = json.loads(out.read_text())
    assert {r["sequence"] for r in records} == expected
    assert [r["method"] for r in records[:2]] == ["still", "sins"]
    printed = capsys.readouterr().out
    assert all(name in printed for name in expected)


def test_a_single_recording_is_evaluated_whatever_its_split(
    data_root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    seq = data_root / "ridi_ethanjiang_subset" / "ds_Ridi" / "dan_body1"
    assert main(["evaluate", "--method", "still", "--data", str(seq)]) == 0
    printed = capsys.readouterr().out
    assert "split all" in printed and "ridi/dan_body1" in printed


def test_a_file_without_ground_truth_is_reported_not_scored(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = tmp_path / "walk.csv"
    rows = "\n".join(f"{i / 100},0,0,9.81,0,0,0" for i in range(300))
    csv.write_text("t,ax,ay,az,gx,gy,gz\n" + rows + "\n")
    assert main(["evaluate", "--method", "pdr", "--data", str(csv)]) == 1
    assert "no ground truth" in capsys.readouterr().err


def test_unknown_method_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", "--method", "pdr,magic"])
    assert exit_info.value.code == 2
    assert "magic" in capsys.readouterr().err


def test_fixes_are_scored_for_the_filter_pdr_and_reset(
    data_root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    walk = data_root / "advio" / "advio-02"
    rc = main(["evaluate", "--data", str(walk), "--method", "still", "--fixes-every", "60"])
    printed = capsys.readouterr().out
    assert rc == 0 and "fixes every 60 s, sigma 3 m" in printed
    table = printed.split("fixes every 60 s")[1].splitlines()
    row = next(line for line in table if line.startswith("advio/advio-02 "))
    fixes, rejected, filt, smoothed, pdr, reset = (float(v) for v in row.split()[1:7])
    assert fixes >= 3 and rejected == 0
    # Every way of using the fixes stays within tens of metres on a walk whose plain track
    # ends tens of metres off and whose first minute, 60 m walked, has one fix and so no
    # heading (docs/uncertainty.md has the numbers); smoothing uses later fixes too.
    assert 0 < filt < 30 and 0 < pdr < 30 and 0 < reset < 30 and 0 < smoothed < filt / 2
