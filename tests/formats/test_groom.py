"""Groom attributes (issue 16) in USD and GLB: names, interpolations, values, validators."""

from __future__ import annotations

import numpy as np
import pytest

from hairnet.bust import Bust
from hairnet.formats import gltf, usd
from hairnet.formats.groom import ROOT_WIDTH, TIP_WIDTH, Groom, taper

from ..usdcheck import usdcheck
from .conftest import make_strands


def make_groom(n: int, colors: bool = False) -> Groom:
    rng = np.random.default_rng(3)
    return Groom.of(
        rng.random((n, 2)), np.arange(n) % 4 == 0, rng.random((n, 3)) if colors else None
    )


def test_taper_runs_root_to_tip():
    w = taper(np.array([3, 2]), 1e-4, 2e-5)
    np.testing.assert_allclose(w, [1e-4, 6e-5, 2e-5, 1e-4, 2e-5], rtol=1e-6)
    with pytest.raises(ValueError, match="non-negative"):
        taper(np.array([2]), -1.0, 0.0)


@pytest.mark.parametrize(
    ("uv", "guide", "message"),
    [
        (np.zeros((3, 3)), np.zeros(3), r"root_uv must be \(n, 2\)"),
        (np.zeros((3, 2)), np.zeros(2), r"guide must be \(3,\)"),
        (np.full((3, 2), 1.5), np.zeros(3), r"within \[0, 1\]"),
    ],
)
def test_groom_is_checked(uv, guide, message):
    with pytest.raises(ValueError, match=message):
        Groom.of(uv, guide)


def test_usd_groom_primvars(tmp_path):
    from pxr import Usd, UsdGeom

    strands, groom = make_strands(40, 100), make_groom(40, colors=True)
    path = tmp_path / "hair.usdc"
    path.write_bytes(usd.dumps(strands, groom=groom, bust_mesh=Bust().mesh()))
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Hairstyle/Hair"))
    api = UsdGeom.PrimvarsAPI(curves)
    expect = {
        "groom_id": ("uniform", 40),
        "groom_root_uv": ("uniform", 40),
        "groom_guide": ("uniform", 40),
        "groom_width": ("vertex", 4000),
        "groom_color": ("uniform", 40),
        "groom_version_major": ("constant", None),
    }
    for name, (interpolation, size) in expect.items():
        primvar = api.GetPrimvar(name)
        assert primvar and primvar.GetInterpolation() == interpolation, name
        if size is not None:
            assert len(primvar.Get()) == size, name
            # the size fits the interpolation by UsdGeom's own rule
            assert curves.ComputeInterpolationForSize(size, Usd.TimeCode.Default()) in (
                interpolation,
                "varying" if interpolation == "vertex" else interpolation,
            )
    np.testing.assert_array_equal(np.array(api.GetPrimvar("groom_id").Get()), np.arange(40))
    np.testing.assert_allclose(np.array(api.GetPrimvar("groom_root_uv").Get()), groom.root_uv)
    np.testing.assert_array_equal(np.array(api.GetPrimvar("groom_guide").Get()), groom.guide)
    widths = np.array(api.GetPrimvar("groom_width").Get()).reshape(40, 100)
    np.testing.assert_allclose(widths[:, 0], ROOT_WIDTH, rtol=1e-6)
    np.testing.assert_allclose(widths[:, -1], TIP_WIDTH, rtol=1e-6)
    np.testing.assert_array_equal(widths.ravel(), np.array(curves.GetWidthsAttr().Get()))
    assert api.GetPrimvar("groom_version_major").Get() == 1
    assert curves.GetDisplayColorPrimvar().GetInterpolation() == "uniform"
    assert usdcheck(path) == []


def test_usd_without_groom_still_has_ids_and_widths():
    stage_data = usd.dumps(make_strands(5, 10), binary=False).decode()
    assert "primvars:groom_id" in stage_data and "primvars:groom_width" in stage_data
    assert "groom_root_uv" not in stage_data


def test_usd_groom_of_other_count_is_refused():
    with pytest.raises(ValueError, match="groom attributes are for 4 strands, strands has 5"):
        usd.dumps(make_strands(5, 10), groom=make_groom(4))


def test_usdcheck_can_fail(tmp_path):
    """The check finds problems: a stage without upAxis / metersPerUnit fails."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(tmp_path / "bare.usda"))
    UsdGeom.BasisCurves.Define(stage, "/Hair")
    stage.GetRootLayer().Save()
    assert any("StageMetadataChecker" in p for p in usdcheck(tmp_path / "bare.usda"))


def test_glb_groom_attributes():
    strands, groom = make_strands(30, 100), make_groom(30, colors=True)
    data = gltf.dumps(strands, groom=groom)
    doc, _ = gltf.read_glb(data)
    attributes = doc["meshes"][0]["primitives"][0]["attributes"]
    for key in ("_STRAND_ID", "_GROOM_ROOT_UV", "_GROOM_GUIDE", "_GROOM_WIDTH", "COLOR_0"):
        assert key in attributes and doc["accessors"][attributes[key]]["count"] == 3000
    assert doc["meshes"][0]["extras"]["groom"]["guides"] == int(groom.guide.sum())
    out = gltf.loads_groom(data)
    np.testing.assert_array_equal(out["groom_id"], np.arange(30))
    np.testing.assert_allclose(out["groom_root_uv"], groom.root_uv, atol=1 / 65535)
    np.testing.assert_array_equal(out["groom_guide"], groom.guide)
    np.testing.assert_allclose(out["groom_width"][:, 0], ROOT_WIDTH, rtol=1e-6)
    np.testing.assert_allclose(out["groom_width"][:, -1], TIP_WIDTH, rtol=1e-6)
    np.testing.assert_array_equal(gltf.loads(data), strands)  # the points are untouched
