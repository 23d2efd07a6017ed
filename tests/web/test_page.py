"""The web client (web/, issue 7) in real headless Chromium against the real service.

The test builds the page (`node web/build.mjs --out TMP/dist`), starts the service
(tests/harness.py: `python -m service` on a free port of 127.0.0.1) serving that build at
`/`, and runs
`tests/web/drive.mjs` (playwright-core driving Debian's `/usr/bin/chromium`). The driver
uploads two real portraits (scikit-image's astronaut and tests/data/grace_hopper.jpg),
waits for the 3D view after each, moves the blend slider and saves canvas pixels; this
module checks them:

- the 3D view with hair differs from the empty scene, and from the same view without hair;
- the blend at t = 0 and t = 1 differ, t = 0 reproduces the first hairstyle (reconstructed
  with "Fit the strands to the photo" off: a latent code carries no fitting; the second
  one is fitted, as by default);
- the preprocessing image shows up, and the page logs no JavaScript error;
- errors read in plain words: a photo without a face (the real service), a file too large
  and a busy service (answers the driver simulates), the last one retried by itself;
- the GLB, .data, .hair and USD download buttons give files the project's readers load;
- the "Strands over the photo" toggle shows a debug PNG of the photo's size (the fitted
  strands where the service draws them, else its pose overlay);
- the mask editor: the automatic mask loads, Clear empties it, a painted stroke, an erased
  dab and an undone stroke give exactly the mask sent as the `mask` field of "Run again"
  (the request body intercepted in the page, the PNG decoded here).

Screenshots of the page and of the mask editor go to a temporary folder; with
HAIRNET_WEB_SCREENSHOTS=docs they go to docs/web-client.png and docs/web-mask-editor.png
(the tracked pictures are only rewritten when asked). The model is HAIRNET_MODEL_DIR,
else models/hairnet-v1 when it exists, else the tiny dev model (`service.inference.devmodel`).

Skips (with the reason) when Chromium, node or web/node_modules is missing. Setup:
`apt-get install -y chromium && npm --prefix web ci`.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import urllib.error
import urllib.request
import uuid
from pathlib import Path

import numpy as np
import pytest

from tests import harness

ROOT = Path(__file__).resolve().parents[2]
WEB = ROOT / "web"
CHROMIUM = os.environ.get("HAIRNET_CHROMIUM", "/usr/bin/chromium")
SHOTS = os.environ.get("HAIRNET_WEB_SCREENSHOTS")  # a folder, relative to the repository

# a pixel "differs" when one of its RGBA channels moves by more than this (0–255): above
# the jitter of anti-aliased lines, below any real change of the picture
PIXEL_TOLERANCE = 24


def _missing() -> str | None:
    if not Path(CHROMIUM).exists():
        return f"{CHROMIUM} is missing (apt-get install -y chromium)"
    if shutil.which("node") is None:
        return "node is not installed"
    for pkg in ("three", "playwright-core"):
        if not (WEB / "node_modules" / pkg / "package.json").exists():
            return f"web/node_modules/{pkg} is missing (npm --prefix web ci)"
    return None


pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(_missing() is not None, reason=str(_missing())),
]


# ─────────────────────────────────────────────────────────────── fixtures
def _model_dir(tmp: Path) -> Path:
    if os.environ.get("HAIRNET_MODEL_DIR"):
        return Path(os.environ["HAIRNET_MODEL_DIR"])
    shipped = ROOT / "models" / "hairnet-v1"
    if (shipped / "model.json").exists():
        return shipped
    from service.inference.devmodel import build_dev_model

    return build_dev_model(tmp / "hairnet-dev")


def _get(url: str, timeout: float = 5.0) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def _post_image(url: str, path: Path, fields: dict[str, str]) -> tuple[int, bytes]:
    """A multipart POST of one `image` file and form fields (stdlib only)."""
    boundary = uuid.uuid4().hex
    parts = []
    for k, v in fields.items():
        parts.append(
            f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode()
        )
    parts.append(
        f'--{boundary}\r\nContent-Disposition: form-data; name="image"; '
        f'filename="{path.name}"\r\nContent-Type: application/octet-stream\r\n\r\n'.encode()
        + path.read_bytes()
        + b"\r\n"
    )
    parts.append(f"--{boundary}--\r\n".encode())
    req = urllib.request.Request(
        url,
        data=b"".join(parts),
        method="POST",
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
    )
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


@pytest.fixture(scope="module")
def portraits(tmp_path_factory) -> list[Path]:
    """Two real portraits: the astronaut (scikit-image) as PNG, and Grace Hopper."""
    import cv2
    from skimage import data

    d = tmp_path_factory.mktemp("portraits")
    astronaut = d / "astronaut.png"
    cv2.imwrite(str(astronaut), cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
    return [astronaut, ROOT / "tests" / "data" / "grace_hopper.jpg"]


@pytest.fixture(scope="module")
def no_face(tmp_path_factory) -> Path:
    """A real photo without a face: scikit-image's rocket."""
    import cv2
    from skimage import data

    path = tmp_path_factory.mktemp("photos") / "rocket.png"
    cv2.imwrite(str(path), cv2.cvtColor(data.rocket(), cv2.COLOR_RGB2BGR))
    return path


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    """The real service (uvicorn) serving a fresh build of the page; yields its base URL."""
    tmp = tmp_path_factory.mktemp("web")
    dist = tmp / "dist"
    build = subprocess.run(
        ["node", str(WEB / "build.mjs"), "--out", str(dist)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert build.returncode == 0, build.stderr
    assert (dist / "index.html").exists() and (dist / "vendor/three/build/three.module.js").exists()

    srv = harness.Server(
        {
            "HAIRNET_MODEL_DIR": str(_model_dir(tmp)),
            "HAIRNET_STATIC_DIR": str(dist),
            "HAIRNET_INTRA_OP_THREADS": "1",  # two cores, one of them busy elsewhere
            "HAIRNET_API_KEYS": None,
        }
    )
    with srv.start(tmp / "service.log"):
        srv.wait_ready(180)
        yield srv.url, tmp


# ─────────────────────────────────────────────────────────────── helpers
def _read(path: Path) -> np.ndarray:
    """PNG → (h, w, 4) uint8 RGBA."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img is not None, f"cannot read {path}"
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGRA)
    elif img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2BGRA)
    return img


def changed(a: Path, b: Path) -> float:
    """Fraction of pixels that differ between two equally sized canvas captures."""
    x, y = _read(a).astype(np.int16), _read(b).astype(np.int16)
    assert x.shape == y.shape, f"{a.name} {x.shape} vs {b.name} {y.shape}"
    return float((np.abs(x - y).max(axis=-1) > PIXEL_TOLERANCE).mean())


# ─────────────────────────────────────────────────────────────── the test
def test_page_reconstructs_shows_hair_and_blends(service, portraits, no_face):
    base, tmp = service
    # the service must take these photos (a face in each) before the browser is involved,
    # so that a preprocessing failure reads as one, not as a page timeout
    for p in portraits:
        status, body = _post_image(base + "/reconstruct", p, {"strands": "1", "format": "json"})
        assert status == 200, f"POST /reconstruct {p.name}: HTTP {status} {body[:300]!r}"

    status, html = _get(base + "/")
    assert status == 200 and b'<script type="importmap">' in html, "the page is not served at /"

    out = tmp / "drive"
    shots = (ROOT / SHOTS) if SHOTS else tmp / "shots"
    cfg = {
        "base_url": base + "/",
        "portraits": [str(p) for p in portraits],
        "no_face": str(no_face),
        "orientation_input": False,
        "out_dir": str(out),
        "screenshot": str(shots / "web-client.png"),
        "mask_screenshot": str(shots / "web-mask-editor.png"),
        "chromium": CHROMIUM,
        "timeout_ms": 180_000,
    }
    (tmp / "drive.json").write_text(json.dumps(cfg))
    driver = Path(__file__).with_name("drive.mjs")
    run = subprocess.run(
        ["node", str(driver), str(tmp / "drive.json")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    result_file = out / "result.json"
    result = json.loads(result_file.read_text()) if result_file.exists() else {}
    failure = result.get("failure") or run.stderr[-2000:]
    assert run.returncode == 0, (
        f"the browser run failed at {result.get('step')}: {failure}"
        f"\nconsole: {result.get('console')}\nservice log: "
        + (tmp / "service.log").read_text()[-2000:]
    )
    assert result["step"] == "done"
    assert result["webgl"] is True
    assert result["errors"] == [], f"JavaScript errors: {result['errors']}"
    # the browser logs every non-2xx answer; the three error steps cause exactly these
    expected = tuple(
        f"error: Failed to load resource: the server responded with a status of {c}"
        for c in (422, 413, 503)
    )
    logged = [m for m in result["console"] if m.startswith("error:") and not m.startswith(expected)]
    assert not logged, logged

    # errors in plain words: the real no-face answer, and 413 / 503 (simulated by the
    # driver) with the automatic retry after Retry-After
    assert result["error_no_face"].startswith("No face found |"), result["error_no_face"]
    assert result["error_too_large"].startswith("File too large |"), result["error_too_large"]
    assert result["error_busy"] == "The service is busy | The service is busy. Retrying in 1 s…"

    # what the page says it shows
    assert "1,000 strands" in result["stats_1"] and "100,000 points" in result["stats_1"]
    assert result["tray"] == 2
    assert "Server total" in result["timings_1"] and "Strand decoder" in result["timings_1"]
    assert "orientation" in result["debug_tabs"]

    # the canvas shows hair: different from the empty scene, and from the bust alone
    f = {
        name: out / f"{name}.png"
        for name in ("empty", "hair", "bust-only", "blend-0", "blend-1", "blend-half")
    }
    assert changed(f["empty"], f["hair"]) > 0.05, "the 3D view looks like the empty scene"
    assert changed(f["bust-only"], f["hair"]) > 0.01, "no hair pixels over the bust"

    # the blend slider changes the picture; at t = 0 it is hairstyle A again
    assert changed(f["blend-0"], f["blend-1"]) > 0.002, "blend t=0 and t=1 look the same"
    assert changed(f["blend-0"], f["blend-half"]) > 0.001, "blend t=0.5 looks like t=0"
    assert changed(f["blend-0"], f["hair"]) < 0.002, "blend t=0 is not the first hairstyle"

    # the four download buttons gave files that the project's readers load, 1,000 strands
    # each (GLB and .data of the first hairstyle, .hair and USD of the blend)
    from hairnet.formats import cem_hair, gltf, usc_data, usd

    assert [n.rsplit(".", 1)[1] for n in result["downloads"]] == ["glb", "data", "hair", "usdc"]
    readers = {"glb": gltf.loads, "data": usc_data.loads, "hair": cem_hair.loads, "usd": usd.loads}
    for fmt, read in readers.items():
        (path,) = out.glob(f"download-{fmt}-*")
        strands = read(path.read_bytes())
        assert len(strands) == 1000, f"{path.name}: {len(strands)} strands"
    first = np.asarray(gltf.loads(next(out.glob("download-glb-*")).read_bytes()))
    data = np.asarray(usc_data.loads(next(out.glob("download-data-*")).read_bytes()))
    assert np.allclose(first, data, atol=1e-5), "the .data download is not the hairstyle on screen"

    assert (shots / "web-client.png").stat().st_size > 10_000
    assert (shots / "web-mask-editor.png").stat().st_size > 5_000

    # strands over the photo: the service's picture of them when it draws one (the SPEC crop,
    # 512×512), else its pose overlay (the photo's own size, Grace Hopper 512×600)
    over = result["over_photo"]
    assert over["key"] in ("strands_over_photo", "strands_over_input", "overlay"), over
    if "strands_over_photo" in over["keys"]:
        assert over["key"] == "strands_over_photo"
        assert over["width"] >= 256 and over["height"] >= 256, over
    else:
        assert (over["width"], over["height"]) == (512, 600), over

    _check_sent_mask(out, result)


def _multipart_file(body: bytes, content_type: str, name: str) -> bytes:
    """The bytes of the form part `name` of a multipart/form-data body."""
    boundary = content_type.split("boundary=", 1)[1].strip().strip('"').encode()
    for part in body.split(b"--" + boundary):
        head, _, data = part.partition(b"\r\n\r\n")
        if f'name="{name}"'.encode() in head:
            return data[:-2] if data.endswith(b"\r\n") else data
    raise AssertionError(f"no form part {name!r} in the request")


def _check_sent_mask(out: Path, result: dict) -> None:
    """The mask sent by "Run again" is what the driver painted (photo px): stroke A at half
    height from 25 % to 75 % of the width, an erased dab on A's middle, stroke B painted and
    undone; the automatic mask had loaded and Clear had emptied it first."""
    import cv2

    w, h = result["mask_cleared"]["width"], result["mask_cleared"]["height"]
    assert (w, h) == (512, 600)
    assert result["mask_auto"]["pixels"] > 2000, "the automatic mask did not load"
    assert result["mask_cleared"]["pixels"] == 0
    assert result["mask_with_b"]["pixels"] > result["mask_painted"]["pixels"], "undo did nothing"
    assert result["mask_use"] is True, "painting did not switch 'Send this mask' on"
    body = (out / "sent-mask-request.bin").read_bytes()
    png = _multipart_file(body, result["sent_content_type"], "mask")
    assert png.startswith(b"\x89PNG"), "the mask is not sent as a PNG"
    sent = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert sent.shape[:2] == (h, w), f"the mask is {sent.shape}, the photo {h}×{w}"
    grey = sent if sent.ndim == 2 else sent[..., 0]
    assert set(np.unique(grey)) <= {0, 255}, "the mask is not black and white"
    hair = grey == 255
    assert int(hair.sum()) == result["mask_painted"]["pixels"]  # what the editor showed

    d = result["mask_painted"]["brush_px"]  # brush diameter, photo px
    (ax0, ay), _, (ax1, _) = result["mask_strokes"]["A"]
    (ex, ey) = result["mask_strokes"]["E"][0]
    (bx, by0), (_, by1) = result["mask_strokes"]["B"]
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    # distance of every pixel centre to segment A and to the dab E
    t = np.clip((xs - ax0) / (ax1 - ax0), 0, 1)
    dist_a = np.hypot(xs - (ax0 + t * (ax1 - ax0)), ys - ay)
    dist_e = np.hypot(xs - ex, ys - ey)
    expected = (dist_a <= d / 2) & (dist_e > d / 2)
    core = (dist_a <= d / 2 - 1.5) & (dist_e > d / 2 + 1.5)  # away from anti-aliased edges
    clear = (dist_a > d / 2 + 1.5) | (dist_e < d / 2 - 1.5)
    assert hair[core].all(), "the painted stroke is not all in the sent mask"
    assert not hair[clear].any(), (
        "the sent mask has hair where nothing was painted or it was erased"
    )
    assert abs(int(hair.sum()) - int(expected.sum())) < 0.05 * expected.sum()
    assert not hair[int(by0) : int(by1), int(bx)].any(), "the undone stroke was sent"
