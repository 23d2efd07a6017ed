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
    affine,
    errors,
    model_sessions,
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


def _hair_to_the_edge(rgb: np.ndarray, seed: int = 0) -> tuple[np.ndarray, ...]:
    """The astronaut with long hair painted on: two fans of strands (her own hair colours,
    shaded 0.75–1.05) from the sides of her head over the shoulders and the chest, wider
    than the old head box (1.3 face heights either side of the face axis) and down past
    the bottom of the photo; and a lock from the hairline down over her right cheek.

    returns : photo (512, 512, 3) uint8; painted, lock : (512, 512) bool, the regions of
              the fans and of the lock (strands closed over 5 px)
    """
    rng = np.random.default_rng(seed)
    img = rgb.copy()
    colours = rgb[25:60, 190:260].reshape(-1, 3).astype(np.float32)
    painted = np.zeros(rgb.shape[:2], np.uint8)
    lock = np.zeros(rgb.shape[:2], np.uint8)
    t = np.linspace(0, 1, 48)

    def strand(xs: np.ndarray, ys: np.ndarray, region: np.ndarray, shade: float) -> None:
        pts = np.round(np.stack([xs, ys], 1) * 16).astype(np.int32)
        colour = np.clip(colours[rng.integers(len(colours))] * shade, 0, 255).tolist()
        cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA, shift=4)
        cv2.polylines(region, [pts], False, 1, 2, cv2.LINE_8, shift=4)

    for x_top, x_bot in ((178, 105), (276, 345)):
        for _ in range(1400):
            u = rng.uniform(-1, 1)
            x0, x1 = x_top + 18 * u, x_bot + 70 * u
            y0, y1 = rng.uniform(85, 115), rng.uniform(470, 540)
            xs = x0 + (x1 - x0) * t**1.3 + 5 * np.sin(7 * t + 3 * u)
            strand(xs, y0 + (y1 - y0) * t, painted, rng.uniform(0.75, 1.05))
    for _ in range(260):
        u = rng.uniform(-1, 1)
        xs = 192 + 6 * u - 10 * t + 3 * np.sin(5 * t + u)
        strand(xs, 62 + t * rng.uniform(85, 100), lock, rng.uniform(0.85, 1.05))
    k = np.ones((5, 5), np.uint8)
    return (
        img,
        cv2.morphologyEx(painted, cv2.MORPH_CLOSE, k) > 0,
        cv2.morphologyEx(lock, cv2.MORPH_CLOSE, k) > 0,
    )


def test_hair_down_to_the_frame_edge_and_over_the_face(astronaut, cache):
    """No head box: the fans are kept down to the analysis frame's bottom edge and beyond
    1.3 face heights from the face axis, and so is the lock over the cheek (the head-box
    mask of before kept 57 % of the hair below the shoulders, 10 % of the wide part and
    21 % of the lock)."""
    photo, painted, lock = _hair_to_the_edge(astronaut)
    result = preprocess(encode(photo), cache=cache)
    m = result.hair_mask
    h, w = m.shape
    ys, xs = np.mgrid[0:h, 0:w]
    centres = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1)
    spec = affine.apply_affine(result.pose.crop, centres).reshape(h, w, 2)
    frame = (spec >= 0).all(2) & (spec < 256).all(2)  # the part of the photo the network sees
    assert 380 < ys[frame].max() < 400  # the frame ends above the photo's bottom edge
    below_shoulders = painted & frame & (ys > 260)
    assert m[below_shoulders].mean() > 0.9
    edge = painted & frame & (spec[..., 1] > 246)  # the frame's last 10 rows
    assert m[edge].mean() > 0.9
    wide = painted & frame & (np.abs(xs - 225) > 145)  # face axis x ≈ 225, height ≈ 107 px
    assert wide.sum() > 300 and m[wide].mean() > 0.8
    assert m[lock].mean() > 0.5
    # what is left of the suit and the backdrop below the chin stays clear (the helmet
    # ring under the chin, dark and ringed, is the part taken: 2 %; 6 % while thin seams
    # below the chin still joined it to the hair)
    near = cv2.dilate((painted | lock).astype(np.uint8), np.ones((11, 11), np.uint8)) > 0
    clear = frame & (ys > 200) & ~near
    assert m[clear].mean() < 0.04
    assert not m[330:390, 20:40].any()  # the suit's sleeve outside the left fan
    # the eyes and the mouth are never hair, even under the lock's tips
    for x, y in [(205, 105), (245, 105), (222, 150)]:
        assert not m[y, x], f"{(x, y)} taken for hair"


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
    prob, photo_to_prob = parser.hair_probability(rgb, lm, model_sessions.SessionCache(1))
    assert prob.dtype == np.float32 and prob.shape[0] == prob.shape[1]
    back = affine.warp(prob, affine.invert_affine(photo_to_prob), (400, 300)) > 0.5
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
