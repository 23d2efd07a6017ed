"""USD BasisCurves: reopened with pxr, round trips in crate and text, bad data."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from hairnet.bust import Bust
from hairnet.formats import usd

from .conftest import assert_same_strands


def open_stage(tmp_path, data: bytes, suffix: str) -> Usd.Stage:
    path = tmp_path / f"hair{suffix}"
    path.write_bytes(data)
    return Usd.Stage.Open(str(path))


@pytest.mark.parametrize(("binary", "suffix"), [(True, ".usdc"), (False, ".usda")])
def test_stage_reopens_with_pxr(tmp_path, strands, binary, suffix):
    data = usd.dumps(strands, binary=binary, root_width=1e-4, tip_width=2e-5)
    assert data.startswith(b"PXR-USDC" if binary else b"#usda")
    stage = open_stage(tmp_path, data, suffix)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/Hairstyle"
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Hairstyle/Hair"))
    assert curves.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    counts = np.array(curves.GetCurveVertexCountsAttr().Get())
    np.testing.assert_array_equal(counts, np.full(len(strands), 100))
    points = np.array(curves.GetPointsAttr().Get())
    np.testing.assert_array_equal(points, strands.reshape(-1, 3))
    widths = np.array(curves.GetWidthsAttr().Get()).reshape(len(strands), 100)
    assert curves.GetWidthsInterpolation() == UsdGeom.Tokens.vertex
    np.testing.assert_allclose(widths[:, 0], 1e-4, rtol=1e-6)
    np.testing.assert_allclose(widths[:, -1], 2e-5, rtol=1e-6)
    assert (np.diff(widths, axis=1) < 0).all()  # root-to-tip taper
    lo, hi = np.array(curves.GetExtentAttr().Get())
    assert (lo <= points.min(axis=0)).all() and (hi >= points.max(axis=0)).all()
    assert curves.GetPrim().IsValid()


def test_round_trips(strands):
    for binary in (True, False):
        out = usd.loads(usd.dumps(strands, binary=binary))
        assert_same_strands(out, strands)


def test_ragged_round_trip_and_bald_roots(ragged):
    kept = [s for s in ragged if len(s) >= 2]
    assert_same_strands(usd.loads(usd.dumps(kept)), kept)
    with pytest.raises(ValueError, match="at least 2 points; strand 1 has 1"):
        usd.dumps(ragged)


def test_bust_mesh(tmp_path, strands):
    bust = Bust().mesh(1)
    stage = open_stage(tmp_path, usd.dumps(strands, bust_mesh=bust), ".usdc")
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Hairstyle/Bust"))
    assert len(mesh.GetFaceVertexCountsAttr().Get()) == len(bust.faces)
    np.testing.assert_array_equal(
        np.array(mesh.GetFaceVertexIndicesAttr().Get()), bust.faces.reshape(-1)
    )
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    # the bust is not hair: loads returns only the curves
    assert len(usd.loads(usd.dumps(strands, bust_mesh=bust))) == len(strands)


def test_read_write(tmp_path, strands):
    usd.write(tmp_path / "a.usda", strands)
    assert (tmp_path / "a.usda").read_bytes().startswith(b"#usda")
    usd.write(tmp_path / "a.usdc", strands)
    assert_same_strands(usd.read(tmp_path / "a.usdc"), strands)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"hello world", "not a USD layer"),
        (b"PXR-USDC" + b"\0" * 80, "not a readable USD layer"),
        (b'#usda 1.0\n(\n    upAxis = "Y"\n)\n\ndef Xform "A"\n{\n}\n', "no BasisCurves"),
        (
            b'#usda 1.0\ndef BasisCurves "C" {\n  int[] curveVertexCounts = [3]\n'
            b"  point3f[] points = [(0, 0, 0), (1, 1, 1)]\n}\n",
            "add up to 3, points has 2",
        ),
        (b'#usda 1.0\ndef Xform "A" {{{{\n', "not a readable USD layer"),
    ],
)
def test_bad_data_is_refused(data, message):
    with pytest.raises(ValueError, match=message):
        usd.loads(data)


def test_truncated_crate_is_refused(strands):
    data = usd.dumps(strands)
    with pytest.raises(ValueError, match="not a readable USD layer"):
        usd.loads(data[: len(data) // 2])
