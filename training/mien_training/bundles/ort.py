"""ONNX Runtime sessions for the bundles' graphs, set up as the Rust runtime runs them (CPU, one intra-op thread)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["ort_session"]


def ort_session(path: Path, *, threads: int = 1, optimized_path: Path | None = None,
                level: str = "all"):
    """An ONNX Runtime CPU session (``threads`` intra-op threads, like the Rust runtime's 1)."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.graph_optimization_level = {"basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
                                   "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL}[level]
    if optimized_path is not None:
        so.optimized_model_filepath = str(optimized_path)
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
