"""Strands as OpenUSD `UsdGeom.BasisCurves` (SPEC §7), through `usd-core` (pxr).

The stage, as DCC tools (Houdini, Blender, Maya, Omniverse) read hair::

    /Hairstyle            Xform, the default prim
    /Hairstyle/Hair       BasisCurves: type linear, wrap nonperiodic,
                          curveVertexCounts (n,) int, points (sum p_i,) point3f in metres,
                          widths (sum p_i,) float, vertex interpolation: a linear taper
                          from `root_width` at the root to `tip_width` at the tip,
                          extent, constant displayColor; groom primvars
                          (`hairnet.formats.groom`, docs/GROOM.md):
                          groom_id (uniform int), groom_width (vertex float,
                          = widths), groom_root_uv (uniform texCoord2f) and
                          groom_guide (uniform int) when a `Groom` is given,
                          groom_color (uniform or vertex color3f) with colours,
                          groom_version_major/minor (constant int)
    /Hairstyle/Bust       Mesh (optional): the bust's triangles, subdivisionScheme none

Stage metadata: upAxis Y and metersPerUnit 1, which is the SPEC §1 frame, so no transform.
Binary files are USD crate (`.usdc`, magic ``PXR-USDC``), text files `.usda`. pxr is slow
to import, so it is imported inside the functions only.

Linear curves need at least 2 points each: a bald root (1-point strand) cannot be stored.

Text (`binary=False`) is many times larger and slower than crate: USDA is for debugging,
not for serving (docs/BENCHMARKS.md, "Format writers and readers").
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ._strands import Strands, bounds, flatten, split
from .groom import ROOT_WIDTH, TIP_WIDTH, VERSION, Groom, taper

__all__ = ["dumps", "loads", "read", "write"]

USDC_MAGIC = b"PXR-USDC"
USDA_MAGIC = b"#usda"
USDZ_MAGIC = b"PK\x03\x04"
HAIR_COLOR = (0.09, 0.05, 0.025)  # linear RGB, dark brown
SKIN_COLOR = (0.80, 0.62, 0.52)


def dumps(
    strands: Strands,
    binary: bool = True,
    root_width: float = ROOT_WIDTH,
    tip_width: float = TIP_WIDTH,
    bust_mesh: Any = None,
    groom: Groom | None = None,
) -> bytes:
    """Encode strands as a USD layer.

    strands : (n, p, 3) float array, or a sequence of n (p_i, 3) float arrays, p_i ≥ 2;
        metres
    binary : True for USD crate (.usdc), False for text (.usda)
    root_width, tip_width : strand diameter at the root and at the tip, metres
    bust_mesh : None, or a triangle mesh (`vertices` (m, 3), `faces` (k, 3)), metres, such
        as `hairnet.bust.Bust().mesh()`
    groom : None, or the strands' `Groom` (root uv, guide flags, optional colours)
    returns : the layer's bytes
    """
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    counts, points = flatten(strands)
    if len(counts) == 0:
        raise ValueError("USD export needs at least one strand")
    if counts.min() < 2:
        raise ValueError(
            f"USD linear curves need at least 2 points; strand {int(np.argmin(counts))} has "
            f"{int(counts.min())} (bald roots cannot be stored)"
        )
    widths = taper(counts, root_width, tip_width)  # (sum p_i,) metres
    if groom is not None:
        groom.check(len(counts), int(counts[0]) if (counts == counts[0]).all() else None)

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Hairstyle")
    stage.SetDefaultPrim(root.GetPrim())

    curves = UsdGeom.BasisCurves.Define(stage, "/Hairstyle/Hair")
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(counts.astype(np.int32)))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(widths))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    half = float(max(root_width, tip_width)) / 2.0
    lo, hi = bounds(points)
    lo, hi = lo - half, hi + half
    curves.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())]))
    _groom_primvars(UsdGeom.PrimvarsAPI(curves), len(counts), widths, groom, Sdf, UsdGeom, Vt)
    colors = None if groom is None else groom.colors
    if colors is None:
        curves.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
            Vt.Vec3fArray([Gf.Vec3f(*HAIR_COLOR)])
        )
    else:
        scope = UsdGeom.Tokens.uniform if colors.ndim == 2 else UsdGeom.Tokens.vertex
        curves.CreateDisplayColorPrimvar(scope).Set(Vt.Vec3fArray.FromNumpy(colors.reshape(-1, 3)))

    if bust_mesh is not None:
        vertices = np.ascontiguousarray(bust_mesh.vertices, np.float32)
        faces = np.ascontiguousarray(bust_mesh.faces, np.int32)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(
                f"bust must have vertices (m, 3) and faces (k, 3), got {vertices.shape} and "
                f"{faces.shape}"
            )
        mesh = UsdGeom.Mesh.Define(stage, "/Hairstyle/Bust")
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(vertices))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.reshape(-1)))
        mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*v.tolist()) for v in bounds(vertices)]))
        mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
            Vt.Vec3fArray([Gf.Vec3f(*SKIN_COLOR)])
        )

    # Export by file name: the extension picks crate or text. Sdf.Layer.ExportToString
    # would only give text.
    with tempfile.TemporaryDirectory(prefix="hairnet-usd-") as tmp:
        path = Path(tmp) / ("hair.usdc" if binary else "hair.usda")
        if not stage.GetRootLayer().Export(str(path)):
            raise RuntimeError(f"USD export to {path} failed")
        del stage  # release the in-memory layer before the folder goes
        return path.read_bytes()


def _groom_primvars(api, n: int, widths: np.ndarray, groom: Groom | None, Sdf, UsdGeom, Vt):
    """The `groom_*` primvars of the hair curves (module docstring)."""
    uniform, vertex, constant = (
        UsdGeom.Tokens.uniform,
        UsdGeom.Tokens.vertex,
        UsdGeom.Tokens.constant,
    )
    names = Sdf.ValueTypeNames
    api.CreatePrimvar("groom_version_major", names.Int, constant).Set(VERSION[0])
    api.CreatePrimvar("groom_version_minor", names.Int, constant).Set(VERSION[1])
    ids = Vt.IntArray.FromNumpy(np.arange(n, dtype=np.int32))
    api.CreatePrimvar("groom_id", names.IntArray, uniform).Set(ids)
    api.CreatePrimvar("groom_width", names.FloatArray, vertex).Set(Vt.FloatArray.FromNumpy(widths))
    if groom is None:
        return
    uv = Vt.Vec2fArray.FromNumpy(groom.root_uv)
    api.CreatePrimvar("groom_root_uv", names.TexCoord2fArray, uniform).Set(uv)
    guide = Vt.IntArray.FromNumpy(groom.guide.astype(np.int32))
    api.CreatePrimvar("groom_guide", names.IntArray, uniform).Set(guide)
    if groom.colors is not None:
        scope = uniform if groom.colors.ndim == 2 else vertex
        colors = Vt.Vec3fArray.FromNumpy(groom.colors.reshape(-1, 3))
        api.CreatePrimvar("groom_color", names.Color3fArray, scope).Set(colors)


def loads(data: bytes) -> list[np.ndarray]:
    """Decode the strands of a USD layer (crate, text or usdz).

    Every BasisCurves prim of the stage contributes its curves, in traversal order. Points
    are returned as authored (default time, no transforms applied); for cubic curves they
    are the control vertices.

    data : the layer's bytes
    returns : n arrays (p_i, 3) float32, metres (views into one array)
    Raises ValueError when the data is not a readable USD layer, has no BasisCurves, or its
    counts do not match its points.
    """
    data = bytes(data)
    if data.startswith(USDC_MAGIC):
        suffix = ".usdc"
    elif data.startswith(USDA_MAGIC):
        suffix = ".usda"
    elif data.startswith(USDZ_MAGIC):
        suffix = ".usdz"
    else:
        raise ValueError(f"not a USD layer: starts with {data[:8]!r}")

    with tempfile.TemporaryDirectory(prefix="hairnet-usd-") as tmp:
        path = Path(tmp) / ("hair" + suffix)
        path.write_bytes(data)
        try:
            counts_all, points_all = _read_curves(str(path))
        except ValueError:
            raise
        except Exception as err:  # pxr raises Tf.ErrorException, also while reading values
            message = " ".join(str(err).split())[:300]
            raise ValueError(f"not a readable USD layer: {message}") from None
    if not counts_all:
        raise ValueError("USD layer has no BasisCurves prim")
    points = np.concatenate(points_all)
    if not np.isfinite(points).all():
        raise ValueError("USD curve points contain NaN or infinite values")
    return split(points, np.concatenate(counts_all))


def _read_curves(path: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """curveVertexCounts (n_k,) int64 and points (m_k, 3) float32 of every BasisCurves."""
    from pxr import Sdf, Usd, UsdGeom

    # anonymous: never served from (or left in) Sdf's registry of layers by identifier
    layer = Sdf.Layer.OpenAsAnonymous(path)
    stage = Usd.Stage.Open(layer) if layer is not None else None
    if stage is None:
        raise ValueError("not a readable USD layer")
    counts_all, points_all = [], []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.BasisCurves):
            continue
        curves = UsdGeom.BasisCurves(prim)
        counts = np.array(curves.GetCurveVertexCountsAttr().Get() or [], np.int64)
        points = np.array(curves.GetPointsAttr().Get() or [], np.float32).reshape(-1, 3)
        if (counts < 0).any() or int(counts.sum()) != len(points):
            raise ValueError(
                f"USD curves {prim.GetPath()}: curveVertexCounts add up to "
                f"{int(counts.sum())}, points has {len(points)}"
            )
        counts_all.append(counts)
        points_all.append(points)
    return counts_all, points_all


def read(path: str | Path) -> list[np.ndarray]:
    """Read the strands of a USD file. returns : n arrays (p_i, 3) float32, metres."""
    return loads(Path(path).read_bytes())


def write(path: str | Path, strands: Strands, **options) -> None:
    """Write strands as USD; crate unless the name ends in `.usda`. `options` as `dumps`."""
    options.setdefault("binary", not str(path).endswith(".usda"))
    Path(path).write_bytes(dumps(strands, **options))
