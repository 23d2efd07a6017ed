"""The shipped MediaPipe conversions: files intact, licence present, documented I/O."""

from __future__ import annotations

import hashlib
import json

import numpy as np

from service.preprocess import model_sessions as models

IO = {
    "face_detection_short_range.onnx": (
        [1, 128, 128, 3],
        {"regressors": [1, 896, 16], "scores": [1, 896, 1]},
    ),
    "face_landmark.onnx": (
        [1, 192, 192, 3],
        {"landmarks": [1, 1, 1, 1404], "face_flag": [1, 1, 1, 1]},
    ),
    "selfie_segmentation.onnx": ([1, 256, 256, 3], {"mask": [1, 256, 256, 1]}),
}


def test_files_match_the_manifest():
    folder = models.MEDIAPIPE_DIR
    manifest = json.loads((folder / "MANIFEST.json").read_text())
    for entry in manifest.values():
        data = (folder / entry["file"]).read_bytes()
        assert hashlib.sha256(data).hexdigest() == entry["sha256"], entry["file"]
        assert entry["max_abs_diff_vs_tflite"] < 1e-3
    assert "Apache License" in (folder / "LICENSE").read_text()
    assert "Apache License, Version 2.0" in (folder / "NOTICE").read_text()


def test_documented_inputs_and_outputs(cache):
    for name, (shape, outputs) in IO.items():
        sess = cache.get(models.MEDIAPIPE_DIR / name)
        (inp,) = sess.get_inputs()
        assert inp.name == "image" and inp.shape == shape
        assert {o.name: o.shape for o in sess.get_outputs()} == outputs
        got = sess.run(None, {"image": np.zeros(shape, np.float32)})
        assert [g.shape for g in got] == [tuple(s) for s in outputs.values()]


def test_no_custom_operators_left():
    import onnx

    for name in IO:
        model = onnx.load(str(models.MEDIAPIPE_DIR / name))
        assert all(n.domain in ("", "ai.onnx") for n in model.graph.node)
        assert not any(n.op_type.startswith("TFL_") for n in model.graph.node)
