"""The shipped models: `models/manifest.json` plus ONNX files, verified and ready to run.

Only numpy and onnxruntime are needed. Every file is checked against the manifest's sha256 and
its input/output shapes against the manifest's spec before a session is used, so a corrupted
or mismatched artifact fails at start-up with a message naming the file, not mid-stream.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import json
import os
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from ionet.core.bias import GyroBiasParams
from ionet.core.classifier_features import FEATURE_NAMES, window_features
from ionet.core.drift import DriftParams
from ionet.core.features import FeatureSpec, decode, model_input
from ionet.core.filter import StrideNoise, stride_noise_of
from ionet.core.motion import MotionParams
from ionet.core.recording import GRAVITY
from ionet.core.windows import WINDOW, StreamShape

MANIFEST = "manifest.json"
# A classifier entry whose graph computes its own features from raw windows.
WINDOWS_INPUT = "windows"


def shipped_models_dir() -> Path:
    """Installed: the package data `ionet.models` (a wheel's copy of models/); else models/."""
    try:
        manifest = importlib.resources.files("ionet.models").joinpath(MANIFEST)
    except ModuleNotFoundError:  # a source checkout run from service/ (PYTHONPATH)
        return Path(__file__).resolve().parents[3] / "models"
    # Wheels install unpacked, so this is the file itself (as_file copies only from zips).
    with importlib.resources.as_file(manifest) as path:
        return path.parent


# The shipped models. `ModelRegistry.load` takes $IONET_MODELS first, read when it is called
# (not at import, so a process that sets it later, as tests do, gets what it set).
DEFAULT_MODELS_DIR = shipped_models_dir()
# Largest batch handed to onnxruntime in one run. A session's memory arena grows to its largest
# batch and never shrinks (a 1024-window LSTM batch takes ~160 MB per buffer), so a REST call
# with a whole recording would pin that much per model; bigger batches are run in slices.
MAX_RUN_BATCH = 256
PRECISIONS = ("fp32", "int8")


class ModelError(RuntimeError):
    """A model artifact is missing, corrupted, or does not match its manifest entry."""


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def session_options(intra_threads: int = 1) -> ort.SessionOptions:
    """Sequential, non-spinning sessions: the service runs many and must not burn idle cores."""
    so = ort.SessionOptions()
    so.intra_op_num_threads = intra_threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.log_severity_level = 3
    return so


def _dims(value_info: Any) -> list[int | None]:
    """Static dims as ints, symbolic or unknown ones as None."""
    return [d if isinstance(d, int) else None for d in value_info.shape]


def open_session(
    directory: Path,
    entry: dict[str, Any],
    in_shape: list[int | None],
    out_shape: list[int | None],
    intra_threads: int,
) -> ort.InferenceSession:
    """Session for one manifest file entry after checking its hash and its I/O shapes."""
    path = directory / entry["file"]
    if not path.is_file():
        raise ModelError(f"model file missing: {path}")
    digest = sha256_of(path)
    if digest != entry["sha256"]:
        raise ModelError(
            f"sha256 mismatch for {path}: manifest {entry['sha256']}, file {digest} "
            "(corrupted or replaced artifact)"
        )
    try:
        sess = ort.InferenceSession(
            str(path), session_options(intra_threads), providers=["CPUExecutionProvider"]
        )
    except Exception as err:  # onnxruntime raises its own exception types
        raise ModelError(f"onnxruntime cannot load {path}: {err}") from err
    inputs, outputs = sess.get_inputs(), sess.get_outputs()
    if len(inputs) != 1 or len(outputs) != 1:
        raise ModelError(f"{path}: expected one input and one output")
    for what, got, want in (("input", inputs[0], in_shape), ("output", outputs[0], out_shape)):
        dims = _dims(got)
        if len(dims) != len(want) or any(
            w is not None and d != w for d, w in zip(dims, want, strict=True)
        ):
            raise ModelError(f"{path}: {what} shape {got.shape} does not match manifest {want}")
        if dims[0] is not None:
            raise ModelError(f"{path}: {what} has a fixed batch size {dims[0]}, need a dynamic one")
    return sess


class OdometryModel:
    """One (dl, dpsi) model at one precision; preprocessing driven by its manifest entry."""

    def __init__(
        self,
        entry: dict[str, Any],
        precision: str,
        session: ort.InferenceSession,
        batch_invariant: bool = True,
    ):
        self.entry = entry
        self.name: str = entry["name"]
        self.attachment: str = entry["attachment"]
        self.precision = precision
        self.spec = FeatureSpec.from_dict(entry["input"])
        self.window, self.stride, self.offset = self.spec.window, self.spec.stride, self.spec.offset
        self.heading: str = self.spec.heading
        # Whether a batched window gives bit-identical results to the window alone at this
        # precision, as measured at export (dynamic int8 quantisation scales per batch).
        self.batch_invariant: bool = bool(batch_invariant)
        self._session = session
        self._input = session.get_inputs()[0].name
        self._floor_m = self.spec.rest_floor_mps * self.stride / self.spec.rate_hz  # per stride

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """[B, window, 6] raw windows -> [B, 2] float64 (dl [m], dpsi [rad]) per stride."""
        windows = np.asarray(windows)
        if windows.ndim == 3 and len(windows) == 0:
            return np.zeros((0, 2))
        if self.spec.in_graph:
            if windows.ndim != 3 or windows.shape[1:] != (self.window, 6):
                raise ModelError(f"{self.name}: windows must be [B, {self.window}, 6]")
            out = self._run(windows.astype(np.float32, copy=False)).astype(np.float64)
        else:
            try:
                x = model_input(windows, self.spec)
            except ValueError as err:
                raise ModelError(f"{self.name}: {err}") from err
            out = decode(self._run(x), windows, self.spec)
        out[np.abs(out[:, 0]) < self._floor_m, 0] = 0.0
        return out

    def _run(self, x: np.ndarray) -> np.ndarray:
        if len(x) <= MAX_RUN_BATCH:
            return self._session.run(None, {self._input: x})[0]
        return np.concatenate(
            [
                self._session.run(None, {self._input: x[i : i + MAX_RUN_BATCH]})[0]
                for i in range(0, len(x), MAX_RUN_BATCH)
            ]
        )


class AttachmentClassifier:
    """Tiny MLP over per-window summary features; probabilities per attachment class.

    Exports since 21 Dec compute the features inside the graph (manifest `input`: "windows"),
    one onnxruntime call a batch; older ones take the numpy features (`input` absent).
    """

    def __init__(self, entry: dict[str, Any], session: ort.InferenceSession):
        self.entry = entry
        self.name: str = entry["name"]
        self.classes: tuple[str, ...] = tuple(entry["classes"])
        self.switch_windows = int(entry["switch_windows"])
        # Classified strides: every k-th window (the carry mode changes over seconds, and the
        # classifier is a large part of a stream's per-frame cost).
        self.every_strides = int(entry.get("every_strides", 1))
        self.window = int(entry.get("window", WINDOW))
        self.in_graph = self.takes_windows(entry)
        self._mean = np.asarray(entry["feature_mean"], dtype=np.float32)
        self._std = np.asarray(entry["feature_std"], dtype=np.float32)
        self._session = session
        self._input = session.get_inputs()[0].name

    @staticmethod
    def takes_windows(entry: dict[str, Any]) -> bool:
        return entry.get("input") == WINDOWS_INPUT

    @classmethod
    def input_shape(cls, entry: dict[str, Any]) -> list[int | None]:
        """What the entry's file takes: raw windows, or (older exports) the features."""
        if cls.takes_windows(entry):
            return [None, int(entry.get("window", WINDOW)), 6]
        return [None, len(FEATURE_NAMES)]

    def predict_proba(self, windows: np.ndarray) -> np.ndarray:
        """[B, T, 6] raw windows -> [B, C] class probabilities (rows sum to 1)."""
        windows = np.asarray(windows)
        if windows.ndim == 3 and len(windows) == 0:
            return np.zeros((0, len(self.classes)))
        if self.in_graph:
            x = np.ascontiguousarray(windows, dtype=np.float32)
        else:
            x = ((window_features(windows) - self._mean) / self._std).astype(np.float32)
        return self._session.run(None, {self._input: x})[0].astype(np.float64)


def rest_windows(batch: int, window: int) -> np.ndarray:
    """Windows of a phone lying flat and still (what warm-up runs through the models)."""
    w = np.zeros((batch, window, 6), dtype=np.float32)
    w[:, :, 2] = GRAVITY
    return w


class ModelRegistry:
    """All odometry models of one precision plus the attachment classifier."""

    def __init__(
        self,
        manifest: dict[str, Any],
        models: dict[str, OdometryModel],
        classifier: AttachmentClassifier | None,
        precision: str,
    ):
        self.manifest = manifest
        self.models = models
        self.classifier = classifier
        self.precision = precision
        self.defaults: dict[str, str] = dict(manifest.get("defaults", {}))
        self.fallback: str | None = manifest.get("fallback")
        self.attachments: tuple[str, ...] = tuple(self.defaults)
        # Heading drift elimination (core.drift), for the attachments cross-validation chose.
        drift = manifest.get("heading_drift") or {}
        self.drift_params = DriftParams(**drift.get("params", {}))
        self.drift_attachments: frozenset[str] = frozenset(drift.get("attachments", ()))
        # Gyro bias at rest (core.bias), subtracted in the windows of the attachments it names.
        bias = manifest.get("gyro_bias") or {}
        self.bias_params = GyroBiasParams(**bias.get("params", {}))
        self.bias_attachments: frozenset[str] = frozenset(bias.get("attachments", ()))
        # Each attachment's stride noise (core.filter), calibrated in cross-validation.
        self.stride_noise: defaultdict[str, StrideNoise] = stride_noise_of(manifest)
        # The motion detector (core.motion): on unless the manifest's `motion` is null.
        motion = manifest.get("motion", {})
        self.motion_params = None if motion is None else MotionParams(**motion.get("params", {}))

    @classmethod
    def load(
        cls, directory: Path | None = None, precision: str | None = None, intra_threads: int = 1
    ) -> ModelRegistry:
        """Verify and open every model in `directory` (default: $IONET_MODELS, else models/).

        `precision` None takes the manifest's `default_precision`; raises `ModelError` on any
        missing file, hash mismatch or shape that disagrees with the manifest.
        """
        directory = Path(directory or os.environ.get("IONET_MODELS") or DEFAULT_MODELS_DIR)
        path = directory / MANIFEST
        if not path.is_file():
            raise ModelError(f"no {MANIFEST} in {directory}")
        try:
            manifest = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ModelError(f"{path} is not valid JSON: {err}") from err
        precision = precision or manifest["default_precision"]
        if precision not in PRECISIONS:
            raise ModelError(f"unknown precision {precision!r}; one of {PRECISIONS}")
        served = {*manifest.get("defaults", {}).values(), manifest.get("fallback")}
        models: dict[str, OdometryModel] = {}
        for entry in manifest["models"]:
            own = precision
            if own not in entry["files"]:
                # Reference models (the paper's formulation) may ship at one precision only, to
                # keep models/ small; a served model must have every precision.
                if entry["name"] in served or not entry["files"]:
                    raise ModelError(f"model {entry['name']} has no {precision} file")
                own = next(iter(entry["files"]))
            spec = FeatureSpec.from_dict(entry["input"])
            sess = open_session(
                directory,
                entry["files"][own],
                [None, spec.window, len(spec.feature_order)],
                [None, 2],
                intra_threads,
            )
            invariant = manifest.get("batch_invariance", {}).get(own, {})
            models[entry["name"]] = OdometryModel(
                entry, own, sess, invariant.get("bit_identical", False)
            )
        classifier = None
        if manifest.get("classifier"):
            entry = manifest["classifier"]
            if tuple(entry["features"]) != FEATURE_NAMES:
                raise ModelError("classifier features in the manifest differ from this code's")
            in_shape = AttachmentClassifier.input_shape(entry)
            sess = open_session(
                directory, entry, in_shape, [None, len(entry["classes"])], intra_threads
            )
            classifier = AttachmentClassifier(entry, sess)
        reg = cls(manifest, models, classifier, precision)
        for name in [*reg.defaults.values(), *([reg.fallback] if reg.fallback else [])]:
            if name not in models:
                raise ModelError(f"manifest names {name!r} as a default but ships no such model")
        return reg

    def files(self) -> list[tuple[str, str, str]]:
        """(name, precision, sha256) of each model file loaded, the classifier's included; each
        file's sha256 is the manifest's, which `load` checked it against."""
        found = [
            (m.name, m.precision, m.entry["files"][m.precision]["sha256"])
            for m in self.models.values()
        ]
        if self.classifier is not None:
            entry = self.classifier.entry
            found.append((entry["name"], entry["precision"], entry["sha256"]))
        return found

    def model(self, name: str) -> OdometryModel:
        """A shipped model by its manifest name (including non-default formulations)."""
        if name not in self.models:
            raise ModelError(f"no model named {name!r}; shipped: {sorted(self.models)}")
        return self.models[name]

    def odometry(self, attachment: str) -> OdometryModel:
        """The default model for `attachment`; the joint fallback for any other attachment."""
        name = self.defaults.get(attachment) or self.fallback
        if name is None:
            raise ModelError(
                f"no model for attachment {attachment!r} and no joint fallback shipped; "
                f"attachments: {self.attachments}"
            )
        return self.models[name]

    def stream_shape(self) -> StreamShape:
        """The window, stride and grid every served model shares (the stream's)."""
        shapes = {StreamShape(m.window, m.stride, m.spec.rate_hz) for m in self.served()}
        if len(shapes) > 1:
            raise ValueError(f"served models differ in (window, stride, rate_hz): {sorted(shapes)}")
        return shapes.pop() if shapes else StreamShape()

    def served(self) -> list[OdometryModel]:
        """The models `odometry` can return: each attachment's default and the fallback."""
        names = dict.fromkeys(
            [*self.defaults.values(), *([self.fallback] if self.fallback else [])]
        )
        return [self.models[n] for n in names]

    def blind_model(self) -> str | None:
        """The model every attachment runs on the same window, if one does (no gyro bias
        subtracted by class): then a window's class is first wanted after the model, and the
        classifier can run beside it (core.tracker defers the naming to `complete`)."""
        served = self.served()
        return served[0].name if len(served) == 1 and not self.bias_attachments else None

    def warmup(self, batch_sizes: Iterable[int]) -> None:
        """Run every served model and the classifier once at each batch size.

        First calls allocate onnxruntime's buffers for a shape; warming up keeps that out of
        the first real requests. Non-default formulations (reachable via `model`) are skipped.
        """
        for b in batch_sizes:
            for m in self.served():
                m.predict(rest_windows(b, m.window))
            if self.classifier is not None:
                self.classifier.predict_proba(rest_windows(b, self.classifier.window))
