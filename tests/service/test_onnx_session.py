"""The one onnxruntime session factory: every option the project relies on is set."""

from __future__ import annotations

import onnxruntime as ort

from hairnet.onnx_session import onnx_session, session_options


def test_options_fix_threads_and_turn_spinning_off():
    opts = session_options(3, 2)
    assert opts.intra_op_num_threads == 3 and opts.inter_op_num_threads == 2
    assert opts.execution_mode == ort.ExecutionMode.ORT_SEQUENTIAL
    assert opts.graph_optimization_level == ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    for pool in ("intra_op", "inter_op"):
        assert opts.get_session_config_entry(f"session.{pool}.allow_spinning") == "0"


def test_session_runs_on_the_cpu(dev_model_dir):
    from hairnet.model_folder import ENCODER

    sess = onnx_session(dev_model_dir / ENCODER.file, threads=1)
    assert sess.get_providers() == ["CPUExecutionProvider"]
    assert tuple(i.name for i in sess.get_inputs()) == ENCODER.inputs
