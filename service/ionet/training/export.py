"""ONNX export (dynamic batch axis), int8 dynamic quantisation and the checks on both.

The TorchScript exporter (`dynamo=False`) is used on purpose: it maps `nn.LSTM` to ONNX's
fused `LSTM` op, which onnxruntime's dynamic quantiser turns into `DynamicQuantizeLSTM`.
Exporters that unroll the LSTM into a loop of MatMuls leave the recurrence in fp32 (or
quantise it matmul by matmul), so the int8 file is checked for the fused quantised op.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from onnxruntime.quantization import QuantType, quantize_dynamic

from ionet.core.registry import session_options

INPUT, OUTPUT = "x", "y"
OPSET = 17
QUANTIZED_LSTM = "DynamicQuantizeLSTM"


def export_odometry(net: torch.nn.Module, path: Path, window: int, channels: int) -> None:
    """fp32 ONNX of `net` (an `IONet`, or one wrapped with its pre-processing by
    `training.graph.InGraph`) with input x [B, window, channels] and output y [B, 2]."""
    net = net.eval()
    example = torch.zeros(2, window, channels)
    with warnings.catch_warnings():
        # The TorchScript path is deprecated in favour of dynamo, which does not keep the
        # fused LSTM op this project needs (see module docstring).
        warnings.simplefilter("ignore")
        torch.onnx.export(
            net,
            (example,),
            str(path),
            dynamo=False,
            opset_version=OPSET,
            input_names=[INPUT],
            output_names=[OUTPUT],
            dynamic_axes={INPUT: {0: "batch"}, OUTPUT: {0: "batch"}},
        )
    onnx.checker.check_model(onnx.load(str(path)))


def export_classifier(net: torch.nn.Module, path: Path, window: int) -> None:
    """fp32 ONNX of the classifier with its features in the graph (a
    `training.classifier_graph.InGraphClassifier`): raw windows [B, window, 6] ->
    probabilities [B, C]."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            net.eval(),
            (torch.zeros(2, window, 6),),
            str(path),
            dynamo=False,
            opset_version=OPSET,
            input_names=["windows"],
            output_names=["proba"],
            dynamic_axes={"windows": {0: "batch"}, "proba": {0: "batch"}},
        )
    onnx.checker.check_model(onnx.load(str(path)))


def op_types(path: Path) -> list[str]:
    return [n.op_type for n in onnx.load(str(path)).graph.node]


def quantize_int8(src: Path, dst: Path, expected_lstms: int = 2) -> None:
    """Dynamic int8 quantisation (weights int8, activations quantised per call).

    Raises if the result does not hold `expected_lstms` fused quantised LSTM ops.
    """
    logging.getLogger().setLevel(logging.ERROR)  # the quantiser's pre-processing hint is noise
    try:
        quantize_dynamic(str(src), str(dst), weight_type=QuantType.QInt8)
    finally:
        logging.getLogger().setLevel(logging.INFO)
    ops = op_types(dst)
    found = ops.count(QUANTIZED_LSTM)
    if found != expected_lstms or "LSTM" in ops:
        raise RuntimeError(
            f"{dst}: expected {expected_lstms} {QUANTIZED_LSTM} ops and no fp32 LSTM, got {ops}"
        )


def ort_session(path: Path, threads: int = 1) -> Any:
    import onnxruntime as ort

    return ort.InferenceSession(
        str(path), session_options(threads), providers=["CPUExecutionProvider"]
    )


def parity(net: torch.nn.Module, path: Path, x: np.ndarray) -> float:
    """Max |torch - onnxruntime| over raw outputs for network inputs x [B, T, C]."""
    with torch.no_grad():
        ref = net.eval()(torch.from_numpy(x)).numpy()
    got = ort_session(path).run(None, {INPUT: x})[0]
    return float(np.max(np.abs(ref - got)))


def batch_invariance(
    predict: Callable[[np.ndarray], np.ndarray], windows: np.ndarray
) -> dict[str, Any]:
    """predict(w)[i] against predict(w[i:i+1]): are batched results those of a lone window?"""
    full = predict(windows)
    alone = np.concatenate([predict(windows[i : i + 1]) for i in range(len(windows))])
    diff = np.abs(full - alone)
    return {
        "windows": len(windows),
        "max_abs_diff_dl_m": float(diff[:, 0].max()),
        "max_abs_diff_dpsi_rad": float(diff[:, 1].max()),
        "bit_identical": bool(np.array_equal(full, alone)),
    }
