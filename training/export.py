"""Export a trained HairNet to a model folder of three ONNX graphs (`hairnet.model_folder`).

    python -m training.export --checkpoint runs/cpu-half/ckpt-best.pt --out models/cpu-half \
        --calib-data data/synth

writes
    encoder.onnx         image (N, 3, 256, 256) float32 → z (N, z_dim)
    decoder.onnx         z (N, z_dim) → features (N, C, 32, 32)
    strand_decoder.onnx  features (N, C, H, W) → positions (N, 300, H, W), curvatures (N, 100, H, W)
    bust.json, scalp.npz the bust ellipsoids and the 32×32 scalp the model was trained against
    model.json           name, version, config, C, sha256 of every file, training summary,
                         fp32 parity and the small variant's error
    int8/                the same three graphs, smaller: static int8 QDQ (calibrated on
                         dataset images) when --calib-data is given, else fp16 weights

The fp32 graphs must match PyTorch within 1e-4 (max abs, metres); export fails otherwise.
Static QDQ int8 ran a few times faster than fp32 in onnxruntime on 2 CPU threads
(docs/SPEC.md §10); dynamic int8 (ConvInteger) was several times slower, fp16 runs at fp32
speed at half the size.
By default the last 1×1 conv of each strand-decoder branch stays fp32, so positions are
not rounded to an 8-bit grid of a ±0.5 m range (≈ 4 mm steps).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from hairnet.bust import Bust
from hairnet.model_folder import (
    BUST,
    DECODER,
    ENCODER,
    GRAPH_FILES,
    GRID,
    HASHED,
    IMAGE_SHAPE,
    META,
    POINTS,
    SCALP,
    SMALL,
    STRAND_DECODER,
    hash_table,
)
from hairnet.onnx_session import onnx_session
from hairnet.scalp import grid_scalp

from .model import HairNet, ModelConfig

PARITY_TOL = 1e-4


# ------------------------------------------------------------------------------ ONNX graphs
def export_graphs(model: HairNet, out: Path, dynamo: bool = True) -> None:
    """Write the three fp32 graphs. dynamo=False uses the older TorchScript exporter
    (same graphs, parity equal, many times faster to export: what the tests use)."""
    import logging
    import warnings

    # "torchvision is not installed. Skipping torchvision::nms" and the like: noise here
    logging.getLogger("torch.onnx._internal.exporter._registration").setLevel(logging.ERROR)
    cfg = model.config
    model = model.eval().float()
    examples = {
        ENCODER: torch.rand(2, *IMAGE_SHAPE),
        DECODER: torch.rand(2, cfg.z_dim),
        STRAND_DECODER: torch.rand(2, cfg.feature_channels, GRID, GRID),
    }
    for graph, example in examples.items():
        module = getattr(model, graph.name)  # the graph's stem is the HairNet attribute
        name, inputs, outputs = graph.file, list(graph.inputs), list(graph.outputs)
        spatial = graph is STRAND_DECODER
        if dynamo:
            n = torch.export.Dim("N", min=1, max=4096)
            dims = {0: n}
            if spatial:
                dims.update({2: torch.export.Dim("H", min=1), 3: torch.export.Dim("W", min=1)})
            kw = {"dynamic_shapes": {inputs[0]: dims}}
        else:
            axes = {0: "N", 2: "H", 3: "W"} if spatial else {0: "N"}
            kw = {"dynamic_axes": {k: axes for k in inputs + outputs}}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the exporters' deprecation chatter
            torch.onnx.export(
                module, (example,), str(out / name), input_names=inputs, output_names=outputs,
                dynamo=dynamo, external_data=False, verbose=False, **kw,
            )  # fmt: skip


class OnnxHairNet:
    """The three graphs of a model folder chained, as the service runs them."""

    def __init__(self, folder: str | Path, threads: int = 2):
        folder = Path(folder)
        self.encoder = onnx_session(folder / ENCODER.file, threads)
        self.decoder = onnx_session(folder / DECODER.file, threads)
        self.strand_decoder = onnx_session(folder / STRAND_DECODER.file, threads)

    def features(self, image: np.ndarray) -> np.ndarray:
        """image (N, 3, 256, 256) float32 → features (N, C, 32, 32)."""
        (z,) = self.encoder.run(None, {ENCODER.input: image})
        (features,) = self.decoder.run(None, {DECODER.input: z})
        return features

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """image (N, 3, 256, 256) → positions (N, 300, 32, 32), curvatures (N, 100, 32, 32)."""
        feed = {STRAND_DECODER.input: self.features(image)}
        positions, curvatures = self.strand_decoder.run(None, feed)
        return positions, curvatures


# ------------------------------------------------------------------------------ small variant
def calibration_images(data_dir: str | None, n: int, seed: int = 0) -> np.ndarray | None:
    """(n, 3, 256, 256) float32 images spread over the dataset's samples, or None."""
    if not data_dir:
        return None
    from .data import ShardDataset

    data = ShardDataset(data_dir, "all", max_hairstyles=max(1, n))
    idx = np.random.default_rng(seed).permutation(len(data))[:n]
    return np.stack([data.images[divmod(int(k), data.n_views)] for k in idx]).astype(
        np.float32
    ) / np.float32(255.0)


def fallback_images(n: int, seed: int = 0) -> np.ndarray:
    """Orientation-image-like inputs for when no dataset is at hand: a hair blob over a body
    blob, smooth random φ (SPEC §5 encoding). Good for parity; not for calibration."""
    from hairnet.orientation import encode

    rng = np.random.default_rng(seed)
    side = IMAGE_SHAPE[-1]
    yy, xx = np.mgrid[0:side, 0:side] / side
    out = np.empty((n, *IMAGE_SHAPE), np.float32)
    for i in range(n):
        cx, cy, r = rng.uniform(0.4, 0.6), rng.uniform(0.3, 0.5), rng.uniform(0.15, 0.3)
        body = (xx - 0.5) ** 2 + (yy - 0.8) ** 2 < 0.12
        hair = (xx - cx) ** 2 + (yy - cy) ** 2 < r * r
        label = np.where(hair, 1.0, np.where(body, 0.5, 0.0))
        phi = np.pi / 2 + rng.uniform(-1, 1) * (xx - cx) * 4 + rng.normal(0, 0.1, xx.shape)
        out[i] = encode(phi, label)
    return out


def quantize_int8(src: Path, dst: Path, model: HairNet, images: np.ndarray, keep_last: bool):
    """Static int8 QDQ graphs (per-channel weights, MinMax calibration on `images`)."""
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    # calibration inputs of every graph come from the fp32 network on the same images
    with torch.no_grad():
        z = model.encoder(torch.from_numpy(images)).numpy()
        features = model.decoder(torch.from_numpy(z)).numpy()
    feeds = {
        ENCODER.file: (ENCODER.input, images),
        DECODER.file: (DECODER.input, z),
        STRAND_DECODER.file: (STRAND_DECODER.input, features),
    }

    class Reader(CalibrationDataReader):
        def __init__(self, name: str, array: np.ndarray, batch: int = 8):
            self.items = iter([{name: array[i : i + batch]} for i in range(0, len(array), batch)])

        def get_next(self):
            return next(self.items, None)

    with tempfile.TemporaryDirectory() as tmp:
        for graph in GRAPH_FILES:
            pre = Path(tmp) / graph
            quant_pre_process(str(src / graph), str(pre), skip_symbolic_shape=False)
            exclude = []
            if keep_last and graph == STRAND_DECODER.file:
                exclude = last_conv_nodes(pre)
            quantize_static(
                str(pre), str(dst / graph), Reader(*feeds[graph]),
                quant_format=QuantFormat.QDQ, per_channel=True,
                activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                nodes_to_exclude=exclude,
            )  # fmt: skip


def last_conv_nodes(path: Path) -> list[str]:
    """Names of the Conv nodes that produce the graph's outputs."""
    import onnx

    graph = onnx.load(str(path)).graph
    outputs = {o.name for o in graph.output}
    return [n.name for n in graph.node if n.op_type == "Conv" and set(n.output) & outputs]


def convert_fp16(src: Path, dst: Path) -> None:
    """fp16 weights, fp32 inputs and outputs: half the size, fp32 speed on CPU."""
    import onnx
    from onnxruntime.transformers.float16 import convert_float_to_float16

    for graph in GRAPH_FILES:
        m = convert_float_to_float16(onnx.load(str(src / graph)), keep_io_types=True)
        onnx.save(m, str(dst / graph))


# ------------------------------------------------------------------------------ checks
def torch_outputs(model: HairNet, images: np.ndarray) -> dict[str, np.ndarray]:
    with torch.no_grad():
        z = model.encoder(torch.from_numpy(images))
        features = model.decoder(z)
        positions, curvatures = model.strand_decoder(features)
    return {
        "z": z.numpy(),
        "features": features.numpy(),
        "positions": positions.numpy(),
        "curvatures": curvatures.numpy(),
    }


def parity(model: HairNet, folder: Path, images: np.ndarray) -> dict[str, float]:
    """Max abs difference of each graph (fed the PyTorch input) and end to end."""
    ref = torch_outputs(model, images)
    net = OnnxHairNet(folder)
    (z,) = net.encoder.run(None, {ENCODER.input: images})
    (features,) = net.decoder.run(None, {DECODER.input: ref["z"]})
    positions, curvatures = net.strand_decoder.run(None, {STRAND_DECODER.input: ref["features"]})
    e2e_pos, e2e_curv = net(images)
    return {
        "encoder_z": float(np.abs(z - ref["z"]).max()),
        "decoder_features": float(np.abs(features - ref["features"]).max()),
        "strand_decoder_positions": float(np.abs(positions - ref["positions"]).max()),
        "strand_decoder_curvatures": float(np.abs(curvatures - ref["curvatures"]).max()),
        "end_to_end_positions": float(np.abs(e2e_pos - ref["positions"]).max()),
        "end_to_end_curvatures": float(np.abs(e2e_curv - ref["curvatures"]).max()),
    }


def small_error(model: HairNet, folder: Path, images: np.ndarray) -> dict[str, float]:
    """End-to-end error of the small variant against PyTorch fp32, metres."""
    ref = torch_outputs(model, images)
    positions, curvatures = OnnxHairNet(folder)(images)
    d = np.linalg.norm(
        (positions - ref["positions"]).reshape(len(images), -1, 3, GRID, GRID), axis=2
    )  # (N, 100, 32, 32) point distances
    return {
        "positions_max_abs_m": float(np.abs(positions - ref["positions"]).max()),
        "point_distance_mean_m": float(d.mean()),
        "point_distance_p99_m": float(np.quantile(d, 0.99)),
        "curvatures_max_abs_m": float(np.abs(curvatures - ref["curvatures"]).max()),
        "images": len(images),
    }


# ------------------------------------------------------------------------------ the folder
def export(
    checkpoint: str | Path,
    out: str | Path,
    name: str | None = None,
    version: str = "0.1.0",
    calib_data: str | None = None,
    calib_samples: int = 64,
    keep_last_fp32: bool = True,
    dynamo: bool = True,
) -> dict:
    """Write a complete model folder; returns the model.json dict."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ckpt = torch.load(checkpoint, map_location="cpu", weights_only=False)
    chain = lineage(ckpt.get("config", {}).get("init"))  # before `out` (maybe the same) changes
    model = HairNet(ModelConfig(**ckpt["model_args"]))
    model.load_state_dict(ckpt["model"])
    model.eval()
    torch.set_num_threads(2)

    t0 = time.time()
    export_graphs(model, out, dynamo)
    bust = Bust()
    bust.save(out / BUST)
    grid_scalp(bust=bust).save(out / SCALP)
    print(f"exported 3 graphs in {time.time() - t0:.1f} s", file=sys.stderr)

    # fp32 parity: dataset images when there are any, else image-like fakes, plus N=1
    calib = calibration_images(calib_data, calib_samples)
    check = (calib if calib is not None else fallback_images(8))[:8]
    errors = parity(model, out, check)
    errors["strand_decoder_48x48"] = strand_decoder_hw(model, out, 48)
    worst = max(errors.values())
    for k, v in errors.items():
        print(f"parity {k:28s} max abs {v:.2e}", file=sys.stderr)
    if worst > PARITY_TOL:
        raise SystemExit(f"ONNX parity failed: {worst:.2e} > {PARITY_TOL:.0e}")

    small = out / SMALL
    if small.exists():
        shutil.rmtree(small)
    small.mkdir()
    if calib is not None:
        quantize_int8(out, small, model, calib, keep_last_fp32)
        kind = "int8-qdq" + ("+fp32-output-convs" if keep_last_fp32 else "")
    else:
        convert_fp16(out, small)
        kind = "fp16"
    small_err = {"kind": kind, **small_error(model, small, check)}
    print(f"small variant ({kind}): {small_err}", file=sys.stderr)

    cfg = ckpt.get("config", {})
    info = {
        "name": name or out.name,
        "version": version,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "config": asdict(model.config),
        "feature_channels": model.config.feature_channels,
        "z_dim": model.config.z_dim,
        "grid": GRID,
        "params": model.num_params(),
        "inputs": {ENCODER.input: ["N", *IMAGE_SHAPE]},
        "outputs": {
            STRAND_DECODER.outputs[0]: "offsets from the roots, metres, channel 3·i + k",
            STRAND_DECODER.outputs[1]: "SPEC §3, metres",
        },
        "files": hash_table(out),
        "sizes_bytes": {f: (out / f).stat().st_size for f in HASHED},
        "training": {
            "checkpoint": str(checkpoint),
            "step": ckpt.get("step"),
            "images_seen": ckpt.get("images_seen"),
            "train_seconds": ckpt.get("train_seconds"),
            "best_val_pos_err_m": ckpt.get("best_val"),
            "val": ckpt.get("val"),
            "data_dir": cfg.get("data_dir"),
            "config": cfg,
        },
        "parity_fp32_max_abs": errors,
        "small_variant": small_err,
        "lineage": chain,
    }
    info["training"]["total_train_seconds"] = (ckpt.get("train_seconds") or 0) + sum(
        c.get("train_seconds") or 0 for c in chain
    )
    info["training"]["total_images_seen"] = (ckpt.get("images_seen") or 0) + sum(
        c.get("images_seen") or 0 for c in chain
    )
    (out / META).write_text(json.dumps(info, indent=2) + "\n")
    return info


def lineage(init: str | None) -> list[dict]:
    """The training chunks behind the model folder a run was initialised from (`--init`),
    oldest first: every chunk's steps, images and seconds, so the total is known."""
    if not init or not (Path(init) / META).exists():
        return []
    prev = json.loads((Path(init) / META).read_text())
    t = prev.get("training", {})
    chunk = {
        "name": prev.get("name"),
        "version": prev.get("version"),
        "created": prev.get("created"),
        "step": t.get("step"),
        "images_seen": t.get("images_seen"),
        "train_seconds": t.get("train_seconds"),
        "data_dir": t.get("data_dir"),
    }
    return [*prev.get("lineage", []), chunk]


def strand_decoder_hw(model: HairNet, folder: Path, hw: int) -> float:
    """Max abs error of the strand decoder on an hw×hw feature map (dynamic H, W)."""
    x = torch.rand(1, model.config.feature_channels, hw, hw)
    with torch.no_grad():
        ref, _ = model.strand_decoder(x)
    feed = {STRAND_DECODER.input: x.numpy()}
    (positions, _) = onnx_session(folder / STRAND_DECODER.file, 2).run(None, feed)
    assert positions.shape == (1, 3 * POINTS, hw, hw), positions.shape
    return float(np.abs(positions - ref.numpy()).max())


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--out", required=True, help="model folder, e.g. models/<name>")
    p.add_argument("--name", default=None, help="model name (default: the folder's)")
    p.add_argument("--version", default="0.1.0")
    p.add_argument("--calib-data", default=None, help="shard folder for int8 calibration")
    p.add_argument("--calib-samples", type=int, default=64)
    p.add_argument("--quantize-outputs", action="store_true",
                   help="int8 also for the last strand-decoder convs")  # fmt: skip
    p.add_argument("--torchscript", action="store_true",
                   help="use the older TorchScript exporter (fast, deprecated)")  # fmt: skip
    a = p.parse_args(argv)
    export(
        a.checkpoint, a.out, a.name, a.version, a.calib_data, a.calib_samples,
        keep_last_fp32=not a.quantize_outputs, dynamo=not a.torchscript,
    )  # fmt: skip


if __name__ == "__main__":
    main()
