"""Convert the MediaPipe 0.10.14 TFLite models that the preprocessing uses into ONNX.

This is a one-off tool: its outputs are committed under `models/third_party/mediapipe/` and
the service never runs it. It needs its own environment, because mediapipe 0.10.14 pins
numpy<2 and protobuf<5 (docs/SPEC.md §10):

    python3 -m venv .venv-convert
    .venv-convert/bin/pip install "mediapipe==0.10.14" "numpy<2" "protobuf<5" \
        tensorflow-cpu tf2onnx onnx onnxruntime
    .venv-convert/bin/python tools/convert_mediapipe/convert.py

What it does, for each model:
1. `tf2onnx.convert.from_tflite` (opset 17). The inputs stay NHWC, as in TFLite.
2. The selfie model's MediaPipe custom op `Convolution2DTransposeBias` (stride 2, 2×2 kernel,
   SAME padding, weights O×H×W×I) is replaced by a standard ONNX `ConvTranspose` on the NCHW
   tensor that tf2onnx transposed away just before it, plus the bias and a transpose back.
3. Graph inputs and outputs get stable names (`image`, `landmarks`, ...), everything else
   positional names, so reruns give byte-identical files.
4. The ONNX graph is run with onnxruntime and compared with the TFLite interpreter on two
   random inputs and a real photo (`--check-image`, default tests/data/grace_hopper.jpg);
   the tool fails when the largest difference exceeds 1e-3.
5. A `MANIFEST.json` records file sizes, SHA-256, source wheel and the measured differences.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
OUT_DIR = REPO / "models" / "third_party" / "mediapipe"

# file stem -> (path under mediapipe/modules, input renames, output renames)
MODELS = {
    "face_detection_short_range": (
        "face_detection/face_detection_short_range.tflite",
        {"input": "image"},
        {"regressors": "regressors", "classificators": "scores"},
    ),
    "face_landmark": (
        "face_landmark/face_landmark.tflite",
        {"input_1": "image"},
        {"conv2d_21": "landmarks", "conv2d_31": "face_flag"},
    ),
    "selfie_segmentation": (
        "selfie_segmentation/selfie_segmentation.tflite",
        {"input_1": "image"},
        {"activation_10": "mask"},
    ),
}

TOLERANCE = 1e-3


def mediapipe_modules() -> Path:
    import mediapipe

    version = getattr(mediapipe, "__version__", "?")
    if version != "0.10.14":
        print(f"warning: mediapipe {version}, the committed files come from 0.10.14")
    return Path(mediapipe.__file__).resolve().parent / "modules"


def replace_transpose_conv_bias(model):
    """Swap MediaPipe's `Convolution2DTransposeBias` for ConvTranspose + bias (in place).

    tf2onnx leaves the custom node fed by `Transpose(perm=0,2,3,1)` of an NCHW tensor, with
    weights (O, kh, kw, I) and bias (O,). The ONNX replacement works on that NCHW tensor:
    ConvTranspose(weights (I, O, kh, kw), stride 2, bias) then Transpose back to NHWC, so the
    rest of the graph (the sigmoid on the NHWC output) is untouched.
    """
    import onnx
    from onnx import helper, numpy_helper

    graph = model.graph
    inits = {i.name: i for i in graph.initializer}
    producers = {o: n for n in graph.node for o in n.output}
    for idx, node in enumerate(list(graph.node)):
        if node.op_type != "TFL_Convolution2DTransposeBias":
            continue
        x_nhwc, w_name, b_name = node.input
        w = numpy_helper.to_array(inits[w_name])  # (O, kh, kw, I)
        b = numpy_helper.to_array(inits[b_name])  # (O,)
        if w.shape[1:3] != (2, 2):
            raise SystemExit(f"unexpected transpose-conv kernel {w.shape}")
        pre = producers[x_nhwc]
        perm = list(next(a for a in pre.attribute if a.name == "perm").ints)
        if pre.op_type != "Transpose" or perm != [0, 2, 3, 1]:
            raise SystemExit("custom node is not fed by an NCHW→NHWC transpose")
        x_nchw = pre.input[0]
        w_onnx = numpy_helper.from_array(
            np.ascontiguousarray(w.transpose(3, 0, 1, 2)).astype(np.float32), w_name + "_oihw"
        )
        b_onnx = numpy_helper.from_array(b.astype(np.float32).reshape(-1), b_name + "_bias")
        graph.initializer.extend([w_onnx, b_onnx])
        deconv = helper.make_node(
            "ConvTranspose",
            [x_nchw, w_onnx.name, b_onnx.name],
            [node.output[0] + "_nchw"],
            name=node.name + "_convtranspose",
            strides=[2, 2],
            kernel_shape=[2, 2],
        )
        back = helper.make_node(
            "Transpose",
            [deconv.output[0]],
            [node.output[0]],
            name=node.name + "_to_nhwc",
            perm=[0, 2, 3, 1],
        )
        graph.node.remove(node)
        graph.node.insert(idx, back)
        graph.node.insert(idx, deconv)
    # drop the now unused transpose and the custom-op domain
    used = {i for n in graph.node for i in n.input} | {o.name for o in graph.output}
    for node in list(graph.node):
        if all(o not in used for o in node.output):
            graph.node.remove(node)
    keep = [op for op in model.opset_import if op.domain in ("", "ai.onnx")]
    del model.opset_import[:]
    model.opset_import.extend(keep)
    used = {i for n in graph.node for i in n.input}
    for init in list(graph.initializer):
        if init.name not in used:
            graph.initializer.remove(init)
    onnx.checker.check_model(model)
    return model


def rename_io(model, inputs: dict[str, str], outputs: dict[str, str]) -> None:
    """Rename graph inputs/outputs and every node reference to them (in place)."""
    mapping = {**inputs, **outputs}
    for value in list(model.graph.input) + list(model.graph.output):
        if value.name in mapping:
            value.name = mapping[value.name]
    for node in model.graph.node:
        for i, name in enumerate(node.input):
            if name in mapping:
                node.input[i] = mapping[name]
        for i, name in enumerate(node.output):
            if name in mapping:
                node.output[i] = mapping[name]


def canonical_names(model) -> None:
    """Rename nodes, intermediate tensors and initializers by position (in place).

    tf2onnx numbers generated names with a process-wide counter, so the same model would
    get different names depending on what was converted before it; positional names make
    the output byte-for-byte reproducible.
    """
    graph = model.graph
    keep = {v.name for v in list(graph.input) + list(graph.output)}
    inits = {init.name: init for init in graph.initializer}
    mapping: dict[str, str] = {}
    order = []  # initializers by first use (tf2onnx's own order varies between runs)
    counter = 0
    for node in graph.node:
        for name in node.input:
            if name in inits and name not in mapping:
                mapping[name] = f"w{len(order)}"
                order.append(inits[name])
        for out in node.output:
            if out and out not in keep and out not in mapping:
                mapping[out] = f"t{counter}"
                counter += 1
    copies = [type(init)() for init in order]
    for copy, init in zip(copies, order, strict=True):
        copy.CopyFrom(init)
        copy.name = mapping[init.name]
    del graph.initializer[:]
    graph.initializer.extend(copies)
    for i, node in enumerate(graph.node):
        node.name = f"{node.op_type}_{i}"
        for j, name in enumerate(node.input):
            node.input[j] = mapping.get(name, name)
        for j, name in enumerate(node.output):
            node.output[j] = mapping.get(name, name)
    del graph.value_info[:]  # shape hints under the old names; onnxruntime re-infers them


def tflite_outputs(path: Path, x: np.ndarray) -> dict[str, np.ndarray]:
    import tensorflow as tf

    interp = tf.lite.Interpreter(model_path=str(path))
    interp.allocate_tensors()
    interp.set_tensor(interp.get_input_details()[0]["index"], x)
    interp.invoke()
    return {d["name"]: interp.get_tensor(d["index"]) for d in interp.get_output_details()}


def check_image_input(check_image: Path | None, shape: tuple[int, ...], low: float) -> list:
    """Inputs for the parity check: two random ones, plus the check image resized."""
    rng = np.random.default_rng(0)
    xs = [rng.uniform(low, 1.0, size=shape).astype(np.float32) for _ in range(2)]
    if check_image is not None:
        import tensorflow as tf

        if check_image.suffix == ".npy":
            img = np.load(check_image)
        else:
            img = tf.io.decode_image(check_image.read_bytes(), channels=3).numpy()
        img = img.astype(np.float32) / 255.0
        img = tf.image.resize(img[None], shape[1:3]).numpy().astype(np.float32)
        xs.append(img * (1.0 - low) + low)  # [0, 1] or [-1, 1] as the model expects
    return xs


def convert_one(name: str, modules: Path, out_dir: Path, check_image: Path | None) -> dict:
    import onnx
    import onnxruntime as ort
    import tf2onnx

    rel, in_names, out_names = MODELS[name]
    src = modules / rel
    model_proto, _ = tf2onnx.convert.from_tflite(str(src), opset=17)
    if any(n.op_type.startswith("TFL_") for n in model_proto.graph.node):
        model_proto = replace_transpose_conv_bias(model_proto)
    rename_io(model_proto, in_names, out_names)
    canonical_names(model_proto)
    model_proto.producer_name = "hairnet tools/convert_mediapipe"
    model_proto.doc_string = f"Converted from mediapipe==0.10.14 modules/{rel} (Apache-2.0)"
    onnx.checker.check_model(model_proto)
    dst = out_dir / f"{name}.onnx"
    onnx.save(model_proto, str(dst))

    sess = ort.InferenceSession(str(dst), providers=["CPUExecutionProvider"])
    shape = tuple(sess.get_inputs()[0].shape)
    low = -1.0 if name.startswith("face_detection") else 0.0
    worst = 0.0
    for x in check_image_input(check_image, shape, low):
        ref = tflite_outputs(src, x)
        got = dict(
            zip(out_names.values(), sess.run(list(out_names.values()), {"image": x}), strict=True)
        )
        for old, new in out_names.items():
            diff = float(np.abs(ref[old].reshape(got[new].shape) - got[new]).max())
            worst = max(worst, diff)
    print(f"{name}: input {shape}, max |onnx - tflite| = {worst:.2e}")
    if worst > TOLERANCE:
        raise SystemExit(f"{name}: parity check failed ({worst:.2e} > {TOLERANCE})")
    data = dst.read_bytes()
    return {
        "file": dst.name,
        "source": f"mediapipe==0.10.14 wheel, mediapipe/modules/{rel}",
        "source_sha256": hashlib.sha256(src.read_bytes()).hexdigest(),
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "input": {"name": "image", "shape": list(shape), "layout": "NHWC RGB"},
        "outputs": list(out_names.values()),
        "max_abs_diff_vs_tflite": worst,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT_DIR)
    ap.add_argument(
        "--check-image",
        type=Path,
        default=REPO / "tests/data/grace_hopper.jpg",
        help="a real photo (JPEG/PNG, or an (H, W, 3) uint8 RGB .npy) added to "
        "the parity check's random inputs",
    )
    args = ap.parse_args(argv)
    modules = mediapipe_modules()
    args.out.mkdir(parents=True, exist_ok=True)
    manifest = {name: convert_one(name, modules, args.out, args.check_image) for name in MODELS}
    (args.out / "MANIFEST.json").write_text(json.dumps(manifest, indent=2) + "\n")
    lic = modules.parent.parent / "mediapipe-0.10.14.dist-info" / "LICENSE"
    if lic.exists():
        shutil.copyfile(lic, args.out / "LICENSE")
    return 0


if __name__ == "__main__":
    sys.exit(main())
