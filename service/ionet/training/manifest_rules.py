"""The manifest's rules for `ionet export`: which model serves each attachment, which
precision is the default, what the classifier's entry says, what is carried over from an
existing manifest, and the text (licences, output semantics) every entry carries."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ionet.cli_errors import CommandError
from ionet.core.recording import ATTACHMENTS
from ionet.core.registry import (
    MANIFEST,
    WINDOWS_INPUT,
    AttachmentClassifier,
    open_session,
    sha256_of,
)
from ionet.core.windows import WINDOW
from ionet.training.data import JOINT

INT8_ATE_TOLERANCE = 0.03  # int8 may be the default only within 3 % of fp32's val ATE
LICENCES = {
    "oxiod": "OxIOD: research use; no licence is stated by the source repositories and none "
    "was found for OxIOD. Cite Chen et al., arXiv:1809.07491 (2018). Do not "
    "redistribute the data.",
    "advio": "ADVIO: CC BY-NC 4.0 (non-commercial use, attribution: Cortes, Solin, Rahtu, "
    "Kannala, ECCV 2018).",
    "ridi": "RIDI (third-party 100 Hz copy): no licence found; research use only. Cite Yan, "
    "Shan, Furukawa, ECCV 2018.",
}
OUTPUT_SEMANTICS = (
    "dl [m]: horizontal distance travelled over the label stride, signed along the heading; "
    "dpsi [rad]: change of heading psi (counter-clockwise from +x) over that stride. "
    "Integrate with core.integrate: psi += dpsi; x += dl cos psi; y += dl sin psi."
)


def file_entry(path: Path) -> dict[str, Any]:
    return {"file": path.name, "sha256": sha256_of(path), "bytes": path.stat().st_size}


def carried_over(
    out: Path, names: list[str], keep_classifier: bool
) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
    """Entries of `names` (as references) and the classifier from the manifest in `out`,
    their files checked against it so nothing changed under the kept entries."""
    path = out / MANIFEST
    if not names and not (keep_classifier and path.is_file()):
        return [], None
    old = json.loads(path.read_text())
    by_name = {e["name"]: e for e in old["models"]}
    missing = sorted(set(names) - set(by_name))
    if missing:
        raise CommandError(f"--keep {missing}: no such model in {path}")
    kept = [{**by_name[n], "role": "reference"} for n in names]
    classifier = old.get("classifier") if keep_classifier else None
    for f in [f for e in kept for f in e["files"].values()] + ([classifier] if classifier else []):
        if sha256_of(out / f["file"]) != f["sha256"]:
            raise CommandError(f"{out / f['file']} differs from its manifest entry")
    return kept, classifier


def lean(metrics: dict[str, Any]) -> dict[str, Any]:
    """Metrics rounded for the manifest."""

    def r(v: Any) -> Any:
        return round(v, 4) if isinstance(v, float) else v

    return {
        **{k: r(v) for k, v in metrics.items() if k != "per_track"},
        "per_track": [{k: r(v) for k, v in p.items()} for p in metrics["per_track"]],
    }


def val_ate(entry: dict[str, Any], attachment: str, precision: str = "fp32") -> float:
    """An entry's val ATE on one attachment's val recordings (NaN if not scored)."""
    m = entry["metrics"]
    if entry["attachment"] == JOINT:
        m = m.get("by_attachment", {}).get(attachment, {})
    return float(m.get(f"val_{precision}", {}).get("ate", np.nan))


def pick_defaults(
    entries: list[dict[str, Any]], forced: dict[str, str]
) -> dict[str, dict[str, str]]:
    """Per attachment: the forced model, else the lowest fp32 val ATE among the attachment's
    own models and the joint one, scored on that attachment's val recordings."""
    out = {}
    for att in ATTACHMENTS:
        cands = [e for e in entries if e["attachment"] in (att, JOINT) and e["role"] == "candidate"]
        if att in forced:
            out[att] = {"model": forced[att], "reason": "chosen explicitly at export"}
        elif cands and any(e["attachment"] == att for e in entries):
            best = min(cands, key=lambda e: np.nan_to_num(val_ate(e, att), nan=np.inf))
            scores = ", ".join(f"{e['name']} {val_ate(e, att):.2f} m" for e in cands)
            refs = ", ".join(
                f"{e['name']} {val_ate(e, att):.2f} m"
                for e in entries
                if e["attachment"] == att and e["role"] == "reference"
            )
            out[att] = {
                "model": best["name"],
                "reason": f"lowest val ATE (fp32) on the {att} val recordings: {scores}"
                + (f" (reference formulations, not served: {refs})" if refs else ""),
            }
    return out


def pick_precision(
    choice: str,
    entries: list[dict[str, Any]],
    defaults: dict[str, str],
    invariance: dict[str, Any],
) -> tuple[str, str]:
    """int8 only if every default model's val ATE is within 3 % of fp32 and int8 batches are
    bit-identical to lone windows (the service's stream == REST guarantee)."""
    by_name = {e["name"]: e for e in entries}
    worst = 0.0
    for att, name in defaults.items():
        fp32, int8 = val_ate(by_name[name], att), val_ate(by_name[name], att, "int8")
        if np.isfinite(fp32) and np.isfinite(int8):
            worst = max(worst, int8 / fp32 - 1.0)
    invariant = invariance["int8"]["bit_identical"]
    facts = (
        f"int8 val ATE is at most {100 * worst:+.1f} % vs fp32 over the default models; "
        f"int8 batched == alone: {invariant} (max |diff| "
        f"{invariance['int8']['max_abs_diff_dl_m']:.2e} m in dl), fp32: "
        f"{invariance['fp32']['bit_identical']}"
    )
    if choice != "auto":
        return choice, f"chosen explicitly at export; {facts}"
    if worst <= INT8_ATE_TOLERANCE and invariant:
        return "int8", f"int8 meets both conditions; {facts}"
    why = []
    if worst > INT8_ATE_TOLERANCE:
        why.append("int8 costs more than 3 % ATE")
    if not invariant:
        why.append(
            "dynamic quantisation scales the input over the whole batch, so a window's "
            "int8 result depends on the other devices' windows in its batch"
        )
    return "fp32", f"fp32 because {' and '.join(why)}; {facts}"


# The service scores every 5th window (0.5 s): the classifier was half of a stream's
# per-frame time when it scored all of them (docs/benchmarks.md).
CLASSIFY_EVERY = 5


SWITCH_RULE = (
    "core.attachment.AttachmentDetector: every every_strides-th window (0.1 s apart) is "
    "classified, the others keep the current class; a switch needs ceil(switch_windows / "
    "every_strides) consecutive classified windows voting for the same other class; "
    "switch_windows is the smallest count with no wrong switch on val"
)


def classifier_entry(run_dir: Path, out: Path) -> dict[str, Any]:
    from ionet.training.classifier import load_classifier
    from ionet.training.classifier_graph import InGraphClassifier
    from ionet.training.export import export_classifier

    net, s = load_classifier(run_dir)
    path = out / "attachment-classifier.onnx"
    window = WINDOW  # the classifier sees the odometry models' windows
    in_graph = InGraphClassifier(net, s["feature_mean"], s["feature_std"], window)
    export_classifier(in_graph, path, window)
    entry = {
        "name": "attachment-classifier",
        **file_entry(path),
        "precision": "fp32",
        "classes": s["classes"],
        "switch_windows": s["switch_windows"],
        "every_strides": CLASSIFY_EVERY,
        "switch_rule": SWITCH_RULE,
        "window": window,
        "input": WINDOWS_INPUT,
        "features": s["features"],
        "feature_code": "core.classifier_features.window_features (in the graph: "
        "training.classifier_graph)",
        "feature_mean": s["feature_mean"],
        "feature_std": s["feature_std"],
        "training": {
            "config": s["config"],
            "splits": s["splits"],
            "train_windows_per_class": s["train_windows_per_class"],
            "best_epoch": s["best_epoch"],
            "train_seconds": round(s["train_seconds"], 1),
        },
        "metrics": {
            "val": s["val"],
            "test": s["test"],
            "confusion_layout": "rows true class, columns predicted, order of classes",
        },
    }
    in_shape = AttachmentClassifier.input_shape(entry)
    sess = open_session(out, entry, in_shape, [None, len(s["classes"])], 1)
    AttachmentClassifier(entry, sess)  # constructs, i.e. the entry is complete
    return entry
