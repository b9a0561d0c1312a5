"""MediaPipe's face landmarks on the Python side: running the set-up's ONNX model, and the
mapping of its 468 landmarks onto template vertices."""
