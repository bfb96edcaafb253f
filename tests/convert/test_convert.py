"""`ionet convert`: datasets' and Sensor Logger's layouts -> the wire CSV, exactly."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ionet.api.ingest.convention import STANDARD_GRAVITY
from ionet.cli import main
from ionet.core.readers import load_recording
from ionet.core.readers.user import parse_csv
from ionet.core.synthetic import synthesize

EPOCH_NS = 1_765_800_000_000_000_000


def _export(folder: Path, ios: bool) -> np.ndarray:
    """A Sensor Logger export of a synthetic walk; returns the wire rows it holds."""
    rec = synthesize("handheld", 6.0, seed=2)
    ns = EPOCH_NS + np.round(rec.t * 1e9).astype(np.int64)
    gravity = np.tile(rec.acc.mean(axis=0), (len(ns), 1))
    user = rec.acc - gravity
    scale = -1 / STANDARD_GRAVITY if ios else 1.0
    folder.mkdir()
    for name, xyz in [
        ("Accelerometer", user * scale),
        ("Gravity", gravity * scale),
        ("Gyroscope", rec.gyro),
        ("Magnetometer", rec.gyro),
    ]:
        lines = ["time,seconds_elapsed,z,y,x"] + [
            f"{t},{(t - ns[0]) / 1e9!r},{v[2]!r},{v[1]!r},{v[0]!r}"
            for t, v in zip(ns.tolist(), xyz.tolist(), strict=True)
        ]
        (folder / f"{name}.csv").write_text("\n".join(lines) + "\n")
    return np.column_stack([ns / 1e9, rec.acc, rec.gyro])


@pytest.mark.parametrize("ios", [False, True], ids=["android", "ios"])
def test_sensor_logger_export_folder_and_zip(
    tmp_path: Path, ios: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    want = _export(tmp_path / "export", ios)
    archive = tmp_path / "export.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for path in (tmp_path / "export").iterdir():
            zf.write(path, f"Recording_1/{path.name}")
    for source in (tmp_path / "export", archive):
        out = tmp_path / f"{source.stem}.csv"
        assert main(["convert", str(source), "-o", str(out)]) == 0
        assert f"({'ios' if ios else 'android'} signs)" in capsys.readouterr().err
        rec = parse_csv(out.read_text())
        got = np.column_stack([rec.t, rec.acc, rec.gyro])
        assert got.shape == want.shape
        np.testing.assert_array_equal(got[:, 0], want[:, 0])
        np.testing.assert_allclose(got[:, 1:], want[:, 1:], rtol=0, atol=1e-12)


def test_frame_option_overrides_the_gravity_rule(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _export(tmp_path / "export", ios=True)
    out = tmp_path / "out.csv"
    assert main(["convert", str(tmp_path / "export"), "--frame", "android", "-o", str(out)]) == 0
    assert "(android signs)" in capsys.readouterr().err
    assert parse_csv(out.read_text()).acc[:, 2].mean() < 0  # as told, not as detected


@pytest.mark.parametrize(
    "relative",
    [
        "oxiod/handheld/data1/syn/imu4.csv",
        "advio/advio-01",
        "ridi_ethanjiang_subset/ds_Ridi/dan_body1",
    ],
)
def test_datasets_convert_exactly(data_root: Path, tmp_path: Path, relative: str) -> None:
    source = data_root / relative
    if not source.exists():
        pytest.skip(f"{source} absent")
    out = tmp_path / "out.csv"
    assert main(["convert", str(source), "-o", str(out)]) == 0
    rec, got = load_recording(source), parse_csv(out.read_text())
    np.testing.assert_array_equal(got.t, rec.t)
    np.testing.assert_array_equal(got.acc, rec.acc)
    np.testing.assert_array_equal(got.gyro, rec.gyro)


def test_unreadable_sources_get_clear_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def error(source: Path) -> str:
        """The one line `ionet convert SOURCE` says, after its prefix."""
        assert main(["convert", str(source)]) == 1
        (line,) = capsys.readouterr().err.splitlines()
        assert line.startswith("ionet convert: error: "), line
        return line.removeprefix("ionet convert: error: ")

    assert "does not exist" in error(tmp_path / "nope")
    folder = tmp_path / "export"
    folder.mkdir()
    (folder / "Gyroscope.csv").write_text("time,seconds_elapsed,z,y,x\n1,0,0,0,0\n")
    assert "no accelerometer" in error(folder)
    # Rows and columns as a spreadsheet shows them: the header is row 1, a blank line a row.
    (folder / "Accelerometer.csv").write_text("time,z,y,x\n1,1,2,3\n\nsoon,1,2,3\n")
    want = "Accelerometer.csv row 4, column 1 (time): 'soon' is not an integer (ns)"
    assert error(folder) == want
    (folder / "Accelerometer.csv").write_text("time,z,y,x\n1,1,2,3\n2,1,two,3\n")
    assert error(folder) == "Accelerometer.csv row 3, column 3 (y): 'two' is not a number"
    (folder / "Accelerometer.csv").write_text("time,z,y,x\n1,1,2\n")
    assert error(folder) == "Accelerometer.csv row 2 has 3 values, the header 4"


def test_an_exports_locations_become_the_json_bodys_geodetic_fixes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Location.csv rows (the app's columns) with a usable accuracy become fixes at their
    times; rows without one are skipped and counted. A CSV output says it holds none."""
    want = _export(tmp_path / "export", ios=False)
    header = (
        "time,seconds_elapsed,bearingAccuracy,speedAccuracy,verticalAccuracy,"
        "horizontalAccuracy,speed,bearing,altitude,longitude,latitude"
    )
    ns = [EPOCH_NS + 10**9, EPOCH_NS + 2 * 10**9, EPOCH_NS + 3 * 10**9, EPOCH_NS + 4 * 10**9]
    lines = [
        header,
        f"{ns[0]},1.0,5,0.5,3,4.5,1.2,90,60,-1.2577,51.752",
        f"{ns[1]},2.0,5,0.5,3,,1.2,90,60,-1.2576,51.752",  # no accuracy
        f"{ns[2]},3.0,5,0.5,3,-1,1.2,90,60,-1.2575,51.752",  # iOS: invalid
        f"{ns[3]},4.0,5,0.5,3,6,1.2,90,60,-1.2574,51.7521",
    ]
    (tmp_path / "export" / "Location.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "walk.json"
    assert main(["convert", str(tmp_path / "export"), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert ", 2 fixes of a Sensor Logger export" in err and "2 location(s)" in err, err
    body = json.loads(out.read_text())
    assert body["fixes"] == [
        {"t": ns[0] / 1e9, "lat": 51.752, "lon": -1.2577, "sigma_m": 4.5},
        {"t": ns[3] / 1e9, "lat": 51.7521, "lon": -1.2574, "sigma_m": 6.0},
    ]
    np.testing.assert_array_equal(np.array(body["samples"])[:, 0], want[:, 0])
    assert main(["convert", str(tmp_path / "export"), "-o", str(tmp_path / "walk.csv")]) == 0
    assert "2 fixes (a CSV holds none: -o OUT.json)" in capsys.readouterr().err
