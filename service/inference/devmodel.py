"""A tiny stand-in model folder with the contracted graph names, I/O and shapes
(`hairnet.model_folder`).

For tests and local development before (or without) the trained `models/hairnet-v1`:

    python -m service.inference.devmodel /tmp/hairnet-dev     # then
    HAIRNET_MODEL_DIR=/tmp/hairnet-dev uvicorn service.app:app

The graphs are built with `onnx.helper` (onnx is a dev/train dependency, imported here
only). They are cheap but real functions of their
inputs, so different images give different latents and strands:

- encoder: 32×32 average pooling → (N, 192) → dense → tanh → z (N, 512)
- decoder: dense → (N, C, 4, 4) → bilinear ×8 → + a fixed per-cell pattern (channels 0–2:
  the root normal) → tanh → features
- strand decoder: two 1×1 convolutions; strands leave the root along its normal (5 cm)
  and fall (0.35 m, mostly −y); the curvature head is a ReLU.

`int8/` (every precision's folder) holds copies of the fp32 graphs, so that
`HAIRNET_PRECISION=int8` loads too.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

from hairnet.bust import Bust
from hairnet.model_folder import (
    BUST,
    DECODER,
    ENCODER,
    GRAPH_PREFIXES,
    GRID,
    IMAGE_SHAPE,
    META,
    POINTS,
    SCALP,
    STRAND_DECODER,
    hash_table,
)
from hairnet.scalp import grid_scalp

OPSET = 17


def _graphs(channels: int, seed: int):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(seed)
    f32 = TensorProto.FLOAT
    image, z, features = ENCODER.input, DECODER.input, STRAND_DECODER.input
    positions, curvatures = STRAND_DECODER.outputs

    def init(name: str, array: np.ndarray):
        return numpy_helper.from_array(np.asarray(array), name)

    def model(nodes, inputs, outputs, inits, name):
        graph = helper.make_graph(nodes, name, inputs, outputs, inits)
        m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
        m.ir_version = 8
        onnx.checker.check_model(m)
        return m

    # encoder: image (N,3,256,256) → z (N,512)
    enc = model(
        [
            helper.make_node(
                "AveragePool", [image], ["pooled"], kernel_shape=[32, 32], strides=[32, 32]
            ),
            helper.make_node("Reshape", ["pooled", "flat_shape"], ["flat"]),
            helper.make_node("Gemm", ["flat", "enc_w", "enc_b"], ["pre"]),
            helper.make_node("Tanh", ["pre"], [z]),
        ],
        [helper.make_tensor_value_info(image, f32, ["N", *IMAGE_SHAPE])],
        [helper.make_tensor_value_info(z, f32, ["N", 512])],
        [
            init("flat_shape", np.array([-1, 192], np.int64)),
            init("enc_w", rng.normal(0, 0.15, (192, 512)).astype(np.float32)),
            init("enc_b", rng.normal(0, 0.2, 512).astype(np.float32)),
        ],
        "encoder",
    )

    # decoder: z (N,512) → features (N,C,32,32)
    c = channels
    yy, xx = np.meshgrid(np.linspace(-1, 1, GRID), np.linspace(-1, 1, GRID), indexing="ij")
    freq = rng.uniform(0.5, 2.0, (c, 2))
    pattern = 0.3 * np.sin(np.pi * (freq[:, :1, None] * yy + freq[:, 1:, None] * xx))
    pattern[:3] = 0.9 * grid_scalp().normals.transpose(2, 0, 1)  # channels 0–2: root normal
    w_dec = rng.normal(0, 0.08, (512, c, 16))
    w_dec[:, :3] *= 0.1  # keep the normal channels mostly z-independent
    dec = model(
        [
            helper.make_node("Gemm", [z, "dec_w", "dec_b"], ["small"]),
            helper.make_node("Reshape", ["small", "grid_shape"], ["grid4"]),
            helper.make_node("Resize", ["grid4", "", "scales"], ["grid32"], mode="linear"),
            helper.make_node("Add", ["grid32", "pattern"], ["sum"]),
            helper.make_node("Tanh", ["sum"], [features]),
        ],
        [helper.make_tensor_value_info(z, f32, ["N", 512])],
        [helper.make_tensor_value_info(features, f32, ["N", c, GRID, GRID])],
        [
            init("dec_w", w_dec.reshape(512, c * 16).astype(np.float32)),
            init("dec_b", np.zeros(c * 16, np.float32)),
            init("grid_shape", np.array([-1, c, 4, 4], np.int64)),
            init("scales", np.array([1, 1, GRID // 4, GRID // 4], np.float32)),
            init("pattern", pattern[None].astype(np.float32)),
        ],
        "decoder",
    )

    # strand decoder: features (N,C,H,W) → positions (N,300,H,W), curvatures (N,100,H,W)
    i = np.arange(POINTS)
    bias = np.zeros((POINTS, 3), np.float32)
    bias[:, 1] = -0.35 * i / (POINTS - 1)  # fall 0.35 m
    bias[:, 2] = -0.04 * i / (POINTS - 1)  # and a little backwards
    ramp = (i / (POINTS - 1))[:, None, None]  # offsets grow from 0 at the root
    w_pos = rng.normal(0, 0.02, (POINTS, 3, c)) * ramp
    lift = 0.05 * (1 - np.exp(-i / 12.0)) / np.tanh(0.9)  # out along the normal first
    w_pos[:, :, :3] = 0.0
    for k in range(3):
        w_pos[:, k, k] = lift
    w_pos = w_pos.reshape(3 * POINTS, c, 1, 1).astype(np.float32)
    w_curv = rng.normal(0, 0.002, (POINTS, c, 1, 1)).astype(np.float32)
    b_curv = np.full(POINTS, 0.0004, np.float32)
    b_curv[[0, -1]] = -1.0  # SPEC §3: curvature 0 at both ends
    sd = model(
        [
            helper.make_node("Conv", [features, "pos_w", "pos_b"], [positions]),
            helper.make_node("Conv", [features, "curv_w", "curv_b"], ["curv_pre"]),
            helper.make_node("Relu", ["curv_pre"], [curvatures]),
        ],
        [helper.make_tensor_value_info(features, f32, ["N", c, "H", "W"])],
        [
            helper.make_tensor_value_info(positions, f32, ["N", 3 * POINTS, "H", "W"]),
            helper.make_tensor_value_info(curvatures, f32, ["N", POINTS, "H", "W"]),
        ],
        [
            init("pos_w", w_pos),
            init("pos_b", bias.reshape(-1)),
            init("curv_w", w_curv),
            init("curv_b", b_curv),
        ],
        "strand_decoder",
    )
    return {ENCODER.file: enc, DECODER.file: dec, STRAND_DECODER.file: sd}


def build_dev_model(
    out: str | Path, channels: int = 16, seed: int = 0, version: str = "dev-0"
) -> Path:
    """Write a complete dev model folder.

    out : folder to create (or overwrite)
    channels : feature channels C of the strand features
    returns : the folder
    """
    import onnx

    root = Path(out)
    for prefix in GRAPH_PREFIXES.values():  # the folder itself, int8/
        (root / prefix).mkdir(parents=True, exist_ok=True)
    for name, m in _graphs(channels, seed).items():
        onnx.save(m, root / name)
        for prefix in filter(None, GRAPH_PREFIXES.values()):
            shutil.copyfile(root / name, root / prefix / name)
    Bust().save(root / BUST)
    grid_scalp().save(root / SCALP)
    meta = {
        "name": "hairnet-dev",
        "version": version,
        "config": {"dev": True, "feature_channels": channels, "z_dim": 512},
        "feature_channels": channels,
        "files": hash_table(root),
    }
    (root / META).write_text(json.dumps(meta, indent=2) + "\n")
    return root


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "models/dev")
    print(build_dev_model(target))
