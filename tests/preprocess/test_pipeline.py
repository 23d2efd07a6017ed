"""The two entry points end to end: photo → network input, and orientation uploads."""

from __future__ import annotations

import io
import json

import cv2
import numpy as np
import pytest
from PIL import Image

from hairnet.orientation import decode, to_bgr8
from service.preprocess import (
    PreprocessSettings,
    errors,
    orientation_upload,
    pose,
    preprocess,
)

from .conftest import encode

STAGES = ("decode", "face", "pose", "crop", "mask", "orientation", "label", "photo_mask")


def test_network_input_follows_spec_5(astronaut_result):
    image = astronaut_result.image
    assert image.shape == (3, 256, 256) and image.dtype == np.float32
    assert image.min() >= 0.0 and image.max() <= 1.0
    label = image[2]
    assert set(np.unique(label).tolist()) == {0.0, 0.5, 1.0}
    off = label != 1.0
    assert (image[0][off] == 0).all() and (image[1][off] == 0).all()
    hair = ~off
    # a direction, not noise: cos² + sin² = 1 on hair
    cos, sin = 2 * image[0][hair] - 1, image[1][hair]
    assert np.allclose(cos**2 + sin**2, 1.0, atol=1e-5)
    assert 1500 < hair.sum() < 4000
    phi, lab = decode(image)
    assert (lab == label).all() and phi.max() < np.pi


def test_view_and_summary(astronaut_result):
    v = astronaut_result.view
    assert abs(v.rx) <= 15 and abs(v.rz) <= 15 and abs(v.ry) <= 90
    assert (v.tx, v.ty, v.tz) == pytest.approx(pose.DEFAULT_TARGET)
    t = astronaut_result.timings_ms
    assert set(STAGES) | {"total", "debug"} == set(t)
    assert all(x >= 0 for x in t.values())
    assert t["total"] == pytest.approx(sum(t[k] for k in t if k != "total"))
    summary = json.loads(json.dumps(astronaut_result.summary()))
    assert summary["face_source"] == "blazeface" and summary["mask_source"] == "default"
    assert astronaut_result.photo_size == (512, 512)


def test_debug_pngs(astronaut_result):
    sizes = {
        "mask": (512, 512),
        "orientation": (512, 512),
        "orientation_bgr8": (256, 256),
        "overlay": (512, 512),
        "strands": (512, 512),
    }
    assert set(astronaut_result.debug_png) == set(sizes)
    for name, (w, h) in sizes.items():
        data = astronaut_result.debug_png[name]
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert img.shape[:2] == (h, w), name
    mask = cv2.imdecode(np.frombuffer(astronaut_result.debug_png["mask"], np.uint8), 0)
    assert ((mask > 127) == astronaut_result.hair_mask).all()


def test_no_debug_pngs_unless_asked(astronaut_jpeg, cache):
    result = preprocess(astronaut_jpeg, cache=cache)
    assert result.debug_png == {} and "debug" not in result.timings_ms


def test_exif_rotated_upload_gives_the_same_pose(astronaut, astronaut_result, cache):
    stored = np.rot90(astronaut, k=1)  # the camera held sideways …
    exif = Image.Exif()
    exif[0x0112] = 6  # … and EXIF says: rotate 90° clockwise to display
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(stored)).save(buf, "JPEG", quality=95, exif=exif.tobytes())
    result = preprocess(buf.getvalue(), cache=cache)
    a, b = astronaut_result.view.as_array(), result.view.as_array()
    assert np.abs(a - b).max() < 1.5
    assert (result.hair_mask != astronaut_result.hair_mask).mean() < 0.01


def test_hopper_end_to_end(hopper_jpeg, cache):
    result = preprocess(hopper_jpeg, cache=cache)
    assert result.photo_size == (512, 600) and result.hair_mask.shape == (600, 512)
    assert (result.image[2] == 1.0).sum() > 300
    assert abs(result.pose.yaw) < 10 and abs(result.pose.roll) < 10


def test_analysis_size_256_also_works(astronaut_png, astronaut_result, cache):
    result = preprocess(astronaut_png, settings=PreprocessSettings(analysis_size=256), cache=cache)
    same = (result.image[2] == astronaut_result.image[2]).mean()
    assert same > 0.98
    with pytest.raises(ValueError, match="analysis_size"):
        PreprocessSettings(analysis_size=300)


# ---------------------------------------------------------------- input=orientation
def test_orientation_upload_round_trip(astronaut_result):
    back = orientation_upload(astronaut_result.debug_png["orientation_bgr8"])
    img = astronaut_result.image
    assert back.shape == (3, 256, 256) and back.dtype == np.float32
    assert (back[2] == img[2]).all()
    assert np.abs(back[:2] - img[:2]).max() <= 0.5 / 255 + 1e-6


def test_orientation_upload_reads_the_official_channel_order(astronaut_result):
    """The file's red channel is the label: written by OpenCV from to_bgr8 (BGR)."""
    ok, buf = cv2.imencode(".png", to_bgr8(astronaut_result.image))
    rgb = np.asarray(Image.open(io.BytesIO(buf.tobytes())))
    assert set(np.unique(rgb[..., 0]).tolist()) <= {0, 128, 255}  # R = label
    assert (orientation_upload(buf.tobytes())[2] == astronaut_result.image[2]).all()


def test_orientation_upload_errors(astronaut_result):
    bgr = to_bgr8(astronaut_result.image)
    rgb = np.ascontiguousarray(bgr[..., ::-1])
    with pytest.raises(errors.InvalidOrientationImage, match="must be a PNG") as e:
        orientation_upload(encode(rgb, "JPEG"))
    assert e.value.code == "invalid_orientation_image" and e.value.status == 422
    with pytest.raises(errors.InvalidOrientationImage, match=r"256×256 pixels, not 128×128"):
        orientation_upload(encode(np.ascontiguousarray(rgb[::2, ::2]), "PNG"))
    with pytest.raises(errors.InvalidOrientationImage, match="3 colour channels"):
        orientation_upload(encode(rgb[..., 0], "PNG"))
    with pytest.raises(errors.InvalidOrientationImage, match="no hair pixel"):
        orientation_upload(encode(np.zeros((256, 256, 3), np.uint8), "PNG"))
    with pytest.raises(errors.NotAnImage):
        orientation_upload(b"just text")
    with pytest.raises(errors.EmptyImage):
        orientation_upload(b"")
    with pytest.raises(errors.TruncatedImage):
        data = encode(rgb, "PNG")
        orientation_upload(data[: len(data) // 2])


def test_large_jpeg_is_decoded_reduced_but_masked_in_full(astronaut, astronaut_result, cache):
    big = cv2.resize(astronaut, (2560, 2560), interpolation=cv2.INTER_CUBIC)  # 6.5 MP
    result = preprocess(encode(big, "JPEG", quality=90), cache=cache)
    assert result.photo_size == (2560, 2560)
    assert result.hair_mask.shape == (2560, 2560)
    small = (
        cv2.resize(result.hair_mask.astype(np.uint8), (512, 512), interpolation=cv2.INTER_AREA) > 0
    )
    assert (small != astronaut_result.hair_mask).mean() < 0.01
    assert np.abs(result.view.as_array() - astronaut_result.view.as_array()).max() < 1.5
    assert result.pose.crop_scale == pytest.approx(astronaut_result.pose.crop_scale / 5, rel=0.02)


def test_no_torch_or_tensorflow_at_run_time():
    """The service process must not pull in the training frameworks."""
    import subprocess
    import sys

    from .conftest import DATA

    code = (
        "import sys\n"
        "from service.preprocess import preprocess\n"
        f"r = preprocess(open({str(DATA / 'grace_hopper.jpg')!r}, 'rb').read())\n"
        "heavy = [m for m in ('torch', 'tensorflow', 'skimage', 'mediapipe') if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert "HEAVY []" in out.stdout, out.stdout + out.stderr
