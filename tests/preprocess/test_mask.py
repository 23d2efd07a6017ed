"""Hair masks: the built-in default on real photos, client masks, the face-parsing adapter."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from service.preprocess import (
    FaceParsingModel,
    PreprocessSettings,
    errors,
    face,
    models,
    preprocess,
)

from .conftest import encode

# points judged by eye on the astronaut photo (x, y), photo px
ASTRONAUT_HAIR = [(225, 30), (170, 70), (290, 70), (165, 100), (290, 105), (200, 45), (255, 40)]
ASTRONAUT_NOT_HAIR = {
    "forehead": (225, 85),
    "right eye": (205, 105),
    "left eye": (245, 105),
    "nose": (223, 130),
    "chin": (220, 175),
    "neck": (230, 215),
    "flag": (60, 60),
    "backdrop": (380, 150),
    "suit": (200, 400),
}


def test_default_mask_on_astronaut(astronaut_result):
    m = astronaut_result.hair_mask
    assert astronaut_result.mask_source == "default"
    assert m.shape == (512, 512) and m.dtype == bool
    for x, y in ASTRONAUT_HAIR:
        assert m[y, x], f"hair missed at {(x, y)}"
    for name, (x, y) in ASTRONAUT_NOT_HAIR.items():
        assert not m[y, x], f"{name} taken for hair"
    ys, xs = np.nonzero(m)
    # the hair cap spans the head: about x 152–302, y 15–135 in the photo
    assert 140 <= xs.min() <= 165 and 290 <= xs.max() <= 315
    assert 5 <= ys.min() <= 30 and 115 <= ys.max() <= 150
    assert 6000 < m.sum() < 13000
    # one connected cap
    count, _ = cv2.connectedComponents(m.astype(np.uint8))
    assert count - 1 <= 2


def _long_hair(rgb: np.ndarray, seed: int = 0) -> np.ndarray:
    """The astronaut with two bands of hair-coloured strands painted from the sides of her
    head down over the shoulders (semi-synthetic long hair)."""
    rng = np.random.default_rng(seed)
    img = rgb.copy()
    colours = rgb[25:60, 190:260].reshape(-1, 3)  # her real hair colours
    for x_top, x_bot in ((175, 150), (282, 310)):
        for _ in range(900):
            u = rng.uniform(-1, 1)
            t = np.linspace(0, 1, 30)
            x0, x1 = x_top + 22 * u, x_bot + 40 * u
            y0, y1 = rng.uniform(90, 120), rng.uniform(300, 360)
            xs = x0 + (x1 - x0) * t + 6 * np.sin(6 * t + 3 * u)
            ys = y0 + (y1 - y0) * t
            pts = np.round(np.stack([xs, ys], 1) * 16).astype(np.int32)
            colour = colours[rng.integers(len(colours))].tolist()
            cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA, shift=4)
    return img


def test_long_hair_over_the_shoulders_is_kept(astronaut, cache):
    result = preprocess(encode(_long_hair(astronaut)), cache=cache)
    m = result.hair_mask
    assert m[150:300, 130:180].mean() > 0.5  # the left band, below the head
    assert m[150:300, 290:340].mean() > 0.5  # the right band
    assert not m[300:400, 200:260].any()  # the suit between the bands
    phi, label = result.image[:2], result.image[2]
    # the painted strands hang down: directions in the lower bands are near vertical
    rows = slice(150, 200)
    hair = label[rows] == 1.0
    ang = np.degrees(np.arctan2(phi[1][rows], 2 * phi[0][rows] - 1))[hair]
    assert np.median(np.abs(np.mod(ang, 180) - 90)) < 25


def test_client_mask_takes_precedence(astronaut_png, cache):
    m = np.zeros((512, 512), np.uint8)
    m[20:140, 150:300] = 255
    m[60:190, 190:260] = 0  # a face-shaped hole
    result = preprocess(astronaut_png, encode(m), cache=cache)
    assert result.mask_source == "client"
    agree = (result.hair_mask == (m > 0)).mean()
    assert agree > 0.995  # mapped into the SPEC frame and back: edges move ≤ 1 px


def test_client_mask_of_the_wrong_size(astronaut_png, cache):
    with pytest.raises(errors.MaskSizeMismatch, match="the photo 512×512"):
        preprocess(astronaut_png, encode(np.full((100, 80), 255, np.uint8)), cache=cache)


# ---------------------------------------------------------------- face-parsing adapter
def tiny_parsing_model(
    path: Path,
    size: int = 64,
    classes: int = 19,
    hair: int = 17,
    output: str = "logits",
    layout: str = "NCHW",
    downsample: bool = False,
) -> Path:
    """A 1×1-convolution 'face parser' built with onnx.helper: the hair logit is
    8·(R − G) of the normalised input, every other logit 0 — red pixels are hair.

    output : 'logits' (1, C, S', S') float or 'labels' (1, S', S') int64 (ArgMax)
    downsample : halve the output resolution (S' = S/2), as many parsers do
    """
    w = np.zeros((classes, 3, 1, 1), np.float32)
    w[hair, 0, 0, 0], w[hair, 1, 0, 0] = 8.0, -8.0
    nodes, inits = [], [numpy_helper.from_array(w, "w")]
    shape_in = [1, 3, size, size] if layout == "NCHW" else [1, size, size, 3]
    x = "input"
    if layout == "NHWC":
        nodes.append(helper.make_node("Transpose", [x], ["x_nchw"], perm=[0, 3, 1, 2]))
        x = "x_nchw"
    nodes.append(helper.make_node("Conv", [x, "w"], ["logits"]))
    y = "logits"
    if downsample:
        inits.append(numpy_helper.from_array(np.array([1, 1, 0.5, 0.5], np.float32), "scales"))
        nodes.append(helper.make_node("Resize", [y, "", "scales"], ["small"], mode="linear"))
        y = "small"
    out_size = size // 2 if downsample else size
    if output == "labels":
        nodes.append(helper.make_node("ArgMax", [y], ["labels"], axis=1, keepdims=0))
        out = helper.make_tensor_value_info("labels", TensorProto.INT64, [1, out_size, out_size])
    else:
        if layout == "NHWC":
            nodes.append(helper.make_node("Transpose", [y], ["logits_nhwc"], perm=[0, 2, 3, 1]))
            y = "logits_nhwc"
        dims = (
            [1, classes, out_size, out_size]
            if layout == "NCHW"
            else [1, out_size, out_size, classes]
        )
        nodes.append(helper.make_node("Identity", [y], ["scores"]))
        out = helper.make_tensor_value_info("scores", TensorProto.FLOAT, dims)
    graph = helper.make_graph(
        nodes,
        "tiny_parser",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, shape_in)],
        [out],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def _red_disc_photo() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A grey 400×300 photo with a red disc, fake landmarks framing it, the disc mask."""
    rgb = np.full((300, 400, 3), 128, np.uint8)
    cv2.circle(rgb, (210, 110), 35, (255, 0, 0), -1)
    lm = np.zeros((468, 2))
    lm[152], lm[10] = (200, 220), (200, 120)  # chin, forehead: a 100-px face, upright
    disc = np.zeros((300, 400), np.uint8)
    cv2.circle(disc, (210, 110), 35, 1, -1)
    return rgb, lm, disc > 0


@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"output": "labels"},
        {"layout": "NHWC"},
        {"downsample": True},
        {"output": "labels", "downsample": True},
    ],
)
def test_face_parsing_adapter(tmp_path, variant):
    path = tiny_parsing_model(tmp_path / "parser.onnx", **variant)
    parser = FaceParsingModel(path, input_size=64, layout=variant.get("layout", "NCHW"))
    rgb, lm, disc = _red_disc_photo()
    prob, photo_to_prob = parser.hair_probability(rgb, lm, models.SessionCache(1))
    assert prob.dtype == np.float32 and prob.shape[0] == prob.shape[1]
    back = face.warp(prob, face.invert_affine(photo_to_prob), (400, 300)) > 0.5
    inter, union = (back & disc).sum(), (back | disc).sum()
    coarse = variant.get("downsample") or variant.get("output") == "labels"  # hard 4-px cells
    assert inter / union > (0.7 if coarse else 0.85)
    # the crop is centred above the face centre: 2.6 face heights wide
    side = 100 * parser.crop_factor
    assert math.isclose(64 / side * (prob.shape[0] / 64), abs(photo_to_prob[0, 0]), rel_tol=1e-6)


def test_face_parsing_in_the_pipeline(tmp_path, astronaut_png, cache):
    path = tiny_parsing_model(tmp_path / "parser.onnx")
    settings = PreprocessSettings.with_face_parsing(path, input_size=64)
    result = preprocess(astronaut_png, settings=settings, cache=cache)
    assert result.mask_source == "face_parsing"
    assert result.hair_mask.any()
    ys, xs = np.nonzero(result.hair_mask)
    assert ys.max() < 400  # only the face crop (2.6 face heights) is parsed


def test_face_parsing_contract_errors(tmp_path, astronaut_png, cache):
    missing = PreprocessSettings.with_face_parsing(tmp_path / "nope.onnx")
    with pytest.raises(errors.ModelUnavailable, match=r"^model file nope.onnx is missing$") as e:
        preprocess(astronaut_png, settings=missing, cache=cache)
    assert e.value.status == 503
    few = tiny_parsing_model(tmp_path / "few.onnx", classes=5, hair=3)
    wrong = PreprocessSettings.with_face_parsing(few, input_size=64)  # hair = 17 by default
    with pytest.raises(errors.ModelUnavailable, match="has 5 classes, hair label 17"):
        preprocess(astronaut_png, settings=wrong, cache=cache)
    broken = tmp_path / "broken.onnx"
    broken.write_bytes(b"not an onnx file")
    with pytest.raises(errors.ModelUnavailable, match="does not load"):
        preprocess(
            astronaut_png, settings=PreprocessSettings.with_face_parsing(broken), cache=cache
        )
