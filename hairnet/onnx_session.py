"""The one way the project makes an onnxruntime session (service, benchmarks, training).

Options follow docs/SPEC.md §10: a fixed intra-op thread count, one inter-op thread unless
asked, sequential execution, every graph optimisation, and no spinning: a spinning pool
steals the cores the next of a chain of sessions needs (that halved the chained graphs'
time on 2 cores). CPU provider; warnings and below are not logged.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

PROVIDERS = ("CPUExecutionProvider",)


def session_options(threads: int = 1, inter_op_threads: int = 1) -> Any:
    """`onnxruntime.SessionOptions` with `threads` intra-op threads, no spinning."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = inter_op_threads
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.add_session_config_entry("session.inter_op.allow_spinning", "0")
    opts.log_severity_level = 3
    return opts


def onnx_session(path: str | Path, threads: int = 1, inter_op_threads: int = 1) -> Any:
    """An `onnxruntime.InferenceSession` for the graph at `path` (onnxruntime's own
    exceptions propagate; callers name the file in their own error)."""
    import onnxruntime as ort

    return ort.InferenceSession(
        str(path),
        sess_options=session_options(threads, inter_op_threads),
        providers=list(PROVIDERS),
    )
