"""POST /reconstruct: JSON answer, every binary format (re-loaded), density, refine, debug."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hairnet.bust import Bust
from hairnet.formats import arrays, cem_hair, gltf, usc_data
from service.answers.fields import STAGES
from service.schemas import ReconstructResponse
from tests.service.svc_helpers import assert_error, upload, validated

ROOT = Path(__file__).resolve().parents[2]
VALIDATOR = ROOT / "tools" / "gltf-validator"


@pytest.fixture(scope="module")
def answer(client, orientation_png) -> dict:
    r = client.post("/reconstruct", **upload(orientation_png, strands=1000, debug=True))
    return validated(r, ReconstructResponse)


def test_json_answer_fields(answer):
    assert answer["model_version"] == "dev-0"
    assert answer["strand_count"] == 1000
    assert answer["points_per_strand"] == 100
    assert answer["point_count"] == 100_000
    assert answer["grid"]["height"] >= 33 and answer["grid"]["width"] >= 33
    assert len(answer["latent"]) == 512
    assert all(-1.0 <= v <= 1.0 for v in answer["latent"])
    strands = np.asarray(answer["strands"])
    assert strands.shape == (1000, 100, 3)
    optional = {"view", "mirror", "fit"}  # an upload without `view`, mirror averaging or
    # fitting adds them
    for stage in [*STAGES, "total"]:
        assert stage in optional or answer["timings"][stage] >= 0, stage
    ordered = [s for s in answer["timings"] if s in STAGES]
    assert ordered == [s for s in STAGES if s in answer["timings"]]


def test_strands_are_outside_the_bust_and_rooted(answer, dev_model_dir):
    bust = Bust.load(dev_model_dir / "bust.json")
    strands = np.asarray(answer["strands"], np.float64)
    assert not bust.inside(strands[:, 1:]).any()  # rounding to 0.1 mm stays outside
    roots = strands[:, 0]
    # roots sit on the cranium (0.5 mm above it), in the SPEC's scalp extents
    r = bust.normalized_radius(roots)[:, bust.names.index("cranium")]
    assert np.all(np.abs(r - 1) < 0.01)
    assert roots[:, 1].min() > 1.6 and roots[:, 1].max() < 1.9
    lengths = np.linalg.norm(np.diff(strands, axis=1), axis=-1).sum(axis=1)
    assert 0.1 < np.median(lengths) < 1.0


def test_debug_images_are_pngs(answer):
    import cv2

    debug = answer["debug"]
    assert set(debug) == {
        "mask", "orientation", "orientation_bgr8", "overlay", "strands", "strands_over_input",
        "strands_over_photo",
    }  # fmt: skip
    assert debug["strands_over_photo"] is None  # an orientation upload has no photo

    def decode(name):
        return cv2.imdecode(np.frombuffer(base64.b64decode(debug[name]), np.uint8), -1)

    assert decode("orientation").shape[2] == 3
    assert decode("strands_over_input").shape == (512, 512, 3)
    assert decode("orientation_bgr8").shape == (256, 256, 3)
    mask = decode("mask")
    assert mask.shape == (256, 256) and mask.max() == 255


def test_no_debug_by_default(client, orientation_png):
    r = client.post("/reconstruct", **upload(orientation_png, strands=64))
    assert validated(r, ReconstructResponse)["debug"] is None


@pytest.mark.parametrize("count", [1, 37, 1024, 5000])
def test_requested_count_is_exact(client, orientation_png, count):
    r = client.post("/reconstruct", **upload(orientation_png, strands=count, format="npz"))
    assert r.status_code == 200, r.text
    assert r.headers["x-strand-count"] == str(count)
    assert arrays.loads_npz(r.content)["strands"].shape == (count, 100, 3)


def test_same_image_same_strands(client, orientation_png):
    a = client.post("/reconstruct", **upload(orientation_png, strands=200, format="npz"))
    b = client.post("/reconstruct", **upload(orientation_png, strands=200, format="npz"))
    np.testing.assert_array_equal(
        arrays.loads_npz(a.content)["strands"], arrays.loads_npz(b.content)["strands"]
    )


def test_different_images_different_latents(client, orientation_png, orientation_png_b):
    za, zb = (
        validated(client.post("/reconstruct", **upload(png, strands=10)), ReconstructResponse)
        for png in (orientation_png, orientation_png_b)
    )
    za, zb = za["latent"], zb["latent"]
    assert np.abs(np.subtract(za, zb)).max() > 0.01


def test_refine_off_is_rougher(client, orientation_png):
    from hairnet.strands import curvature

    on = client.post("/reconstruct", **upload(orientation_png, strands=300, format="npz"))
    off = client.post(
        "/reconstruct", **upload(orientation_png, strands=300, format="npz", refine=False)
    )
    s_on = arrays.loads_npz(on.content)["strands"]
    s_off = arrays.loads_npz(off.content)["strands"]
    np.testing.assert_allclose(s_on[:, 0], s_off[:, 0])  # same roots
    assert not np.allclose(s_on, s_off)
    assert curvature(s_off).mean() != pytest.approx(curvature(s_on).mean())


# ------------------------------------------------------------------------ formats
def test_npz(client, orientation_png):
    r = client.post("/reconstruct", **upload(orientation_png, strands=500, format="npz"))
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/x-npz"
    assert r.headers["content-disposition"] == 'attachment; filename="hair.npz"'
    members = arrays.loads_npz(r.content)
    assert members["strands"].shape == (500, 100, 3) and members["strands"].dtype == np.float32
    assert members["roots"].shape == (500, 3)
    np.testing.assert_allclose(members["strands"][:, 0], members["roots"])
    latent = np.frombuffer(base64.b64decode(r.headers["x-latent"]), "<f4")
    np.testing.assert_array_equal(latent, members["latent"])


def _glb(client, png, **fields) -> bytes:
    r = client.post("/reconstruct", **upload(png, format="glb", **fields))
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "model/gltf-binary"
    assert r.headers["content-disposition"] == 'attachment; filename="hair.glb"'
    return r.content


def test_glb_reloads_with_strand_boundaries(client, orientation_png):
    import pygltflib

    data = _glb(client, orientation_png, strands=700)
    strands = gltf.loads(data)
    assert strands.shape == (700, 100, 3)
    doc = pygltflib.GLTF2.load_from_bytes(data)
    prim = doc.meshes[0].primitives[0]
    assert prim.mode == 1 and prim.indices is not None  # indexed LINES
    assert doc.accessors[prim.attributes.POSITION].count == 700 * 100
    extras = doc.meshes[0].extras
    assert extras["strand_count"] == 700 and extras["points_per_strand"] == 100


def test_glb_with_bust_node(client, orientation_png):
    import pygltflib

    data = _glb(client, orientation_png, strands=100, bust=True)
    doc = pygltflib.GLTF2.load_from_bytes(data)
    assert len(doc.meshes) == 2 and len(doc.nodes) >= 2
    assert gltf.loads(data).shape == (100, 100, 3)


@pytest.mark.skipif(
    shutil.which("node") is None or not (VALIDATOR / "node_modules" / "gltf-validator").is_dir(),
    reason="Khronos glTF validator not installed (npm ci in tools/gltf-validator)",
)
def test_glb_passes_khronos_validator(client, orientation_png, tmp_path):
    path = tmp_path / "hair.glb"
    path.write_bytes(_glb(client, orientation_png, strands=300, bust=True))
    run = subprocess.run(
        ["node", str(VALIDATOR / "validate.mjs"), str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    report = json.loads(run.stdout)
    assert run.returncode == 0 and report["errors"] == 0, report["messages"][:5]


def test_data(client, orientation_png):
    r = client.post("/reconstruct", **upload(orientation_png, strands=321, format="data"))
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/octet-stream"
    assert r.headers["content-disposition"] == 'attachment; filename="hair.data"'
    strands = usc_data.loads(r.content)
    assert len(strands) == 321 and all(s.shape == (100, 3) for s in strands)


def test_hair(client, orientation_png):
    r = client.post("/reconstruct", **upload(orientation_png, strands=222, format="hair"))
    assert r.status_code == 200
    assert r.headers["content-disposition"] == 'attachment; filename="hair.hair"'
    assert r.content[:4] == b"HAIR"
    strands = cem_hair.loads(r.content)
    assert len(strands) == 222 and strands[0].shape == (100, 3)


def test_usd(client, orientation_png, tmp_path):
    from pxr import Usd, UsdGeom

    r = client.post("/reconstruct", **upload(orientation_png, strands=150, format="usd"))
    assert r.status_code == 200
    assert r.headers["content-disposition"] == 'attachment; filename="hair.usdc"'
    path = tmp_path / "hair.usdc"
    path.write_bytes(r.content)
    stage = Usd.Stage.Open(str(path))
    curves = [UsdGeom.BasisCurves(p) for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)]
    assert len(curves) == 1
    counts = curves[0].GetCurveVertexCountsAttr().Get()
    assert len(counts) == 150 and set(counts) == {100}


def test_binary_answers_carry_counts_and_timing(client, orientation_png):
    r = client.post("/reconstruct", **upload(orientation_png, strands=99, format="data"))
    assert r.headers["x-strand-count"] == "99"
    assert r.headers["x-points-per-strand"] == "100"
    assert r.headers["x-model-version"] == "dev-0"
    assert "strand_decoder;dur=" in r.headers["server-timing"]
    assert len(base64.b64decode(r.headers["x-latent"])) == 512 * 4


def test_mask_with_orientation_input_is_refused(client, orientation_png):
    kw = upload(orientation_png)
    kw["files"]["mask"] = ("mask.png", orientation_png, "image/png")
    assert_error(
        client.post("/reconstruct", **kw),
        422,
        "invalid_parameter",
        "mask cannot be combined with input=orientation",
    )
