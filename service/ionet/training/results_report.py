"""Test-split comparison of the shipped models with the baselines, for docs/results.md.

Runs through `ionet.evaluation` (same metrics, alignment and figures as `ionet evaluate`), with
the shipped models registered as extra methods:

* ``ionet`` (registered by `core.baselines.ionet_method`): the service pipeline with the
  attachment classifier choosing the model, as a phone without a hint gets it;
* ``ionet-true``: each recording's labelled attachment's default model (the joint fallback for
  RIDI body);
* ``ionet-paper``: the paper's formulation for the attachment, where one is shipped;
* ``ionet-joint``: the joint model for everything, where one is shipped;
* ``ionet-200step``: the same pipeline as ``ionet`` (classifier, drift elimination) with the
  paper-size network (200-step Bi-LSTM) on the served formulation, shipped as references:
  the attachment's own such model, else the joint one (the defaults until 15 Dec).

    python -m ionet.training.results_report --data ../shared/datasets --out runs/report \
        --figures docs/figures
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from ionet.core.baselines import Method, method_names, register
from ionet.core.integrate import Trajectory, integrate
from ionet.core.readers import DEFAULT_DATA, find_recordings
from ionet.core.recording import Recording
from ionet.core.registry import ModelRegistry
from ionet.core.split import select
from ionet.core.tracker import track, trajectory_of
from ionet.core.windows import stride_ends, windows_at
from ionet.evaluation.plots import write_plots
from ionet.evaluation.report import aggregate
from ionet.evaluation.runner import Record, prepare, run_all
from ionet.training.data import SOURCES, Track, load_tracks
from ionet.training.selection_scores import evaluate, predict_chunked

BASELINES = ["pdr", "sins", "still"]


def model_method(registry: ModelRegistry, pick: Callable[[Recording], str | None]) -> Method:
    """A Method running the model `pick(rec)` names over every stride of a gridded recording."""

    def method(rec: Recording) -> Trajectory:
        name = pick(rec)
        model = registry.model(name) if name else registry.odometry(rec.attachment or "")
        ends = stride_ends(len(rec.t))
        w = windows_at(rec.imu.astype(np.float32), ends)
        out = predict_chunked(model.predict, w)
        return integrate(rec.t[ends], out[:, 0], out[:, 1])

    return method


def pipeline_method(registry: ModelRegistry, by_attachment: dict[str, str]) -> Method:
    """The service pipeline (classifier, drift elimination, tracker) with other default
    models: `by_attachment` names one per attachment, "joint" the fallback."""
    fallback = by_attachment.get("joint", registry.fallback)
    defaults = {a: by_attachment.get(a, fallback) for a in registry.attachments}
    manifest = {**registry.manifest, "defaults": defaults, "fallback": fallback}
    other = ModelRegistry(manifest, registry.models, registry.classifier, registry.precision)

    def method(rec: Recording) -> Trajectory:
        return trajectory_of(track(other, rec.t, rec.imu).poses)

    return method


def register_models(registry: ModelRegistry) -> list[str]:
    """Register the shipped-model methods once; returns their names."""
    paper = {
        e["attachment"]: e["name"]
        for e in registry.manifest["models"]
        if e["formulation"]["frame"] == "device" and e["formulation"]["heading"] == "learned"
    }
    joint = next(
        (e["name"] for e in registry.manifest["models"] if e["attachment"] == "joint"), None
    )
    # The paper-size network on the served formulation (gravity frame, gyro heading), shipped
    # as fp32 references (the defaults before the stride network): per attachment its own such
    # model, else the joint one.
    big = {
        e["attachment"]: e["name"]
        for e in registry.manifest["models"]
        if e["role"] == "reference"
        and "fp32" in e["files"]
        and e.get("output", {}).get("network", "ionet") == "ionet"
        and e["formulation"]["frame"] == "gravity"
        and e["formulation"]["heading"] == "gyro"
    }
    methods = {"ionet-true": model_method(registry, lambda rec: None)}
    if big:
        methods["ionet-200step"] = pipeline_method(registry, big)
    if paper:
        methods["ionet-paper"] = model_method(
            registry, lambda rec: paper.get(rec.attachment or "", registry.fallback)
        )
    if joint:
        methods["ionet-joint"] = model_method(registry, lambda rec: joint)
    for name, fn in methods.items():
        if name not in method_names():
            register(name, fn)
    return list(methods)


def fmt(v: object) -> str:
    if isinstance(v, float):
        return "-" if np.isnan(v) else f"{v:.2f}"
    return str(v)


def markdown_table(records: list[Record], key: str) -> str:
    """Means and medians per group and method, as a Markdown table."""
    header = [
        "group",
        "method",
        "n",
        "ATE mean",
        "ATE median",
        "RPE10 mean",
        "RTE60 mean",
        "p90 median",
        "end % median",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for a in aggregate(records, key):
        row = [
            a.group,
            a.method,
            a.n,
            a.mean["ate"],
            a.median["ate"],
            a.mean["rpe10"],
            a.mean["rte60"],
            a.median["p90"],
            a.median["end_pct"],
        ]
        lines.append("| " + " | ".join(fmt(v) for v in row) + " |")
    return "\n".join(lines)


def validation_table(run_dirs: list[Path]) -> str:
    """One row per `ionet train` run: formulation, budget and its best val scores."""
    header = [
        "run",
        "attachment",
        "frame",
        "heading",
        "labels",
        "sources",
        "augment",
        "epochs (best)",
        "windows/epoch",
        "s/epoch",
        "val ATE",
        "val RPE10",
        "dist ratio",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for d in run_dirs:
        f = d / "summary.json"
        if not f.is_file():
            continue
        s = json.loads(f.read_text())
        c, v = s["config"], s["val"]
        row = [
            d.name,
            c["attachment"],
            c["frame"],
            c["heading"],
            c["labels"],
            "+".join(c["sources"]),
            c["augment"],
            f"{len(s['history'])} ({s['best_epoch']})",
            s["windows_per_epoch"],
            round(s["seconds_per_epoch"]),
            v["ate"],
            v["rpe10"],
            v["distance_ratio"],
        ]
        lines.append("| " + " | ".join(fmt(x) for x in row) + " |")
    return "\n".join(lines)


def remounted(track: Track, rng: np.random.Generator) -> Track:
    """The track as a phone mounted in another, fixed attitude and with sensor biases would
    record it: readings turned by one random rotation (any constant rotation of both triads is
    a physically valid re-mount on the same motion) plus acc 0.1 m/s^2 and gyro 0.005 rad/s
    biases per axis."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot = q * np.sign(np.linalg.det(q))
    imu = np.hstack([track.imu[:, :3] @ rot.T, track.imu[:, 3:] @ rot.T])
    imu += rng.normal(size=6) * np.array([0.1, 0.1, 0.1, 0.005, 0.005, 0.005])
    return replace(track, imu=imu.astype(np.float32))


def robustness_table(run_dirs: list[Path], data: Path, seeds: int = 3) -> str:
    """Val ATE/RPE10 of each run's checkpoint as recorded and after random re-mounts."""
    from ionet.core.features import FeatureSpec
    from ionet.training.train import load_checkpoint, torch_predictor

    header = ["run", "augment", "val ATE", "val RPE10", "re-mounted ATE", "re-mounted RPE10"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    cache: dict[str, list[Track]] = {}
    for d in run_dirs:
        net, s = load_checkpoint(d)
        att = s["config"]["attachment"]
        if att not in cache:
            cache[att] = load_tracks(data, att, SOURCES, "val")
        predict = torch_predictor(net, FeatureSpec.from_dict(s["spec"]))
        clean = evaluate(predict, cache[att])
        rng = np.random.default_rng(0)
        moved = [evaluate(predict, [remounted(t, rng) for t in cache[att]]) for _ in range(seeds)]
        row = [
            d.name,
            s["config"]["augment"],
            clean["ate"],
            clean["rpe10"],
            float(np.mean([m["ate"] for m in moved])),
            float(np.mean([m["rpe10"] for m in moved])),
        ]
        lines.append("| " + " | ".join(fmt(x) for x in row) + " |")
    return "\n".join(lines)


def versus_pdr(records: list[Record], key: str, method: str) -> dict[str, dict]:
    """Per group: mean ATE and RPE10 of `method` relative to PDR (0.7 = the 30 % bar)."""
    out = {}
    for a in aggregate(records, key):
        if a.method != method:
            continue
        pdr = next(b for b in aggregate(records, key) if b.group == a.group and b.method == "pdr")
        out[a.group] = {m: a.mean[m] / pdr.mean[m] for m in ("ate", "rpe10")}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--data", type=Path, default=DEFAULT_DATA)
    p.add_argument("--split", default="test")
    p.add_argument("--models", type=Path, default=None)
    p.add_argument("--out", type=Path, default=Path("runs/report"))
    p.add_argument("--figures", type=Path, help="write track and CDF PNGs here")
    p.add_argument("--runs", type=Path, nargs="*", help="only print the val table of these runs")
    p.add_argument(
        "--robustness",
        type=Path,
        nargs="*",
        help="only print these runs' val scores clean and randomly re-mounted",
    )
    args = p.parse_args(argv)
    if args.robustness:
        print(robustness_table(args.robustness, args.data))
        return 0
    if args.runs:
        print(validation_table(sorted(set(args.runs))))
        return 0
    registry = ModelRegistry.load(args.models, intra_threads=2)
    methods = ["ionet", *register_models(registry), *BASELINES]
    recs = prepare(select(find_recordings(args.data), args.split))
    runs = run_all(methods, recs)
    records = [r.record for r in runs]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "records.json").write_text(json.dumps([r.to_json() for r in records], indent=1))
    text = [
        f"## {args.split} split: per attachment\n",
        markdown_table(records, "attachment"),
        f"\n## {args.split} split: per dataset (cross-device)\n",
        markdown_table(records, "source"),
        "\n## IONet / PDR (mean over sequences; 0.70 is the 30 % bar)\n",
        json.dumps(
            {m: versus_pdr(records, "attachment", m) for m in ("ionet", "ionet-true")}, indent=1
        ),
    ]
    (args.out / "tables.md").write_text("\n".join(text) + "\n")
    print("\n".join(text))
    if args.figures:
        shown = [r for r in runs if r.record.method in ("ionet", "ionet-paper", "pdr", "sins")]
        write_plots(args.figures, shown)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
