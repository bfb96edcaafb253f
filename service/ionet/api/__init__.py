"""The ionet web service: WebSocket streaming, REST, batching across devices and metrics.

It imports `ionet.core` (pure numpy + onnxruntime) and never the training package.
"""
