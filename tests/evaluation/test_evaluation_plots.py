"""PNG output: one track figure per sequence, one CDF per attachment."""

from __future__ import annotations

from pathlib import Path

from ionet.evaluation.plots import file_stem, write_plots
from ionet.evaluation.runner import Run

PNG = b"\x89PNG\r\n\x1a\n"


def test_file_stem_is_a_plain_name() -> None:
    assert file_stem("oxiod/multi users/user2/4") == "oxiod_multi_users_user2_4"
    assert file_stem("oxiod/pocket/data1/5[0.80:1.00]") == "oxiod_pocket_data1_5_0.80_1.00"


def test_plots_are_written_per_sequence_and_attachment(runs: list[Run], tmp_path: Path) -> None:
    files = write_plots(tmp_path, runs)
    sequences = {r.record.sequence for r in runs}
    attachments = {r.record.attachment for r in runs}
    assert len(files) == len(sequences) + len(attachments)
    assert {f.name for f in files if f.parent.name == "tracks"} == {
        f"{file_stem(s)}.png" for s in sequences
    }
    assert {f.name for f in files if f.parent == tmp_path} == {f"cdf_{a}.png" for a in attachments}
    for f in files:
        assert f.read_bytes()[:8] == PNG and f.stat().st_size > 5000
