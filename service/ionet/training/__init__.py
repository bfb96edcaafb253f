"""Training, export and model selection for IONet (needs the `train` extra: torch, onnx).

The numpy core (`ionet.core`) defines windows, labels, features and integration; this package
only adds what needs torch or is offline: fitting networks, exporting ONNX, quantising.
"""
