"""Tables, aggregates and JSON of evaluation records."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from ionet.evaluation.report import (
    aggregate,
    aggregate_table,
    format_table,
    stops_table,
    write_json,
)
from ionet.evaluation.runner import Record

NAN = float("nan")


def record(seq: str, method: str, ate: float, attachment: str = "handheld", **kw: float) -> Record:
    values = (
        dict(
            rte60=1.0,
            rpe10=1.0,
            p90=1.0,
            end_pct=1.0,
            err50=1.0,
            err100=NAN,
            duration_s=60.0,
            path_m=70.0,
            length_pct=1.0,
            length10_pct=1.0,
            still_min=0.0,
            still_m_per_min=NAN,
            rest_added_max_m=0.0,
            rest_ate_growth_pct=0.0,
        )
        | kw
    )
    return Record(
        sequence=seq,
        attachment=attachment,
        source=seq.split("/")[0],
        method=method,
        ate=ate,
        **values,
    )


def test_table_columns_line_up() -> None:
    table = format_table(["name", "value"], [["a", 1.5], ["longer name", 123.456], ["b", NAN]])
    lines = table.splitlines()
    assert len(lines) == 5
    ends = {len(line) for line in lines}
    assert len(ends) == 1  # numbers are right-aligned to one edge
    assert lines[2].startswith("a ") and lines[3].startswith("longer name")
    assert lines[2].endswith("1.50") and lines[3].endswith("123.46") and lines[4].endswith("-")


def test_aggregate_medians_and_means_per_group_and_method() -> None:
    records = [
        record("advio/1", "pdr", 1.0),
        record("advio/2", "pdr", 2.0),
        record("advio/3", "pdr", 10.0),
        record("advio/1", "still", 5.0),
        record("ridi/1", "pdr", 4.0, attachment="body"),
    ]
    rows = {(a.group, a.method): a for a in aggregate(records, "attachment")}
    assert set(rows) == {("handheld", "pdr"), ("handheld", "still"), ("body", "pdr")}
    hp = rows["handheld", "pdr"]
    assert hp.n == 3 and hp.median["ate"] == 2.0 and hp.mean["ate"] == pytest.approx(13 / 3)
    by_source = {(a.group, a.method): a.n for a in aggregate(records, "source")}
    assert by_source == {("advio", "pdr"): 3, ("advio", "still"): 1, ("ridi", "pdr"): 1}


def test_undefined_values_are_left_out_of_statistics() -> None:
    records = [record("a/1", "pdr", 1.0, err50=NAN), record("a/2", "pdr", 3.0, err50=6.0)]
    (agg,) = aggregate(records, "attachment")
    assert agg.mean["err50"] == 6.0 and math.isnan(agg.mean["err100"])


def test_aggregate_table_lists_methods_side_by_side() -> None:
    records = [record("a/1", "pdr", 1.0), record("a/1", "still", 3.0)]
    lines = aggregate_table(records, "attachment").splitlines()
    assert lines[0].split()[:3] == ["attachment", "method", "n"]
    assert [line.split()[1] for line in lines[2:]] == ["pdr", "still"]


def test_json_is_strict_and_keeps_every_field(tmp_path: Path) -> None:
    records = [record("a/1", "pdr", 1.25)]
    out = tmp_path / "sub" / "records.json"
    write_json(out, records)
    (loaded,) = json.loads(out.read_text())
    assert loaded["err100"] is None and loaded["ate"] == 1.25 and loaded["method"] == "pdr"
    assert loaded["still_m_per_min"] is None  # the walk never stood still
    assert set(loaded) == set(records[0].to_json())
    json.dumps(loaded, allow_nan=False)


def test_stops_table_has_a_row_per_sequence_and_method() -> None:
    records = [record("a/1", "ionet", 1.0, still_min=0.5, still_m_per_min=0.02)]
    lines = stops_table(records).splitlines()
    assert lines[0].split() == [
        "sequence",
        "method",
        "still_min",
        "still_m_per_min",
        "rest_added_max_m",
        "rest_ate_growth_pct",
    ]
    assert lines[2].split() == ["a/1", "ionet", "0.50", "0.02", "0.00", "0.00"]
