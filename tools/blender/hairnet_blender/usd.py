"""The service's USD answer → `glb.Hair`, through pxr when this Blender's Python has it.

Debian's Blender 3.4 is built without USD (`bpy.app.build_options.usd` is False), so
there is no `bpy.ops.wm.usd_import`; usd-core's pxr, installed for the same Python, reads
the BasisCurves and its groom primvars instead (docs/GROOM.md).
"""

import array

from .glb import Hair


def read(path: str) -> Hair:
    """Hair of the first BasisCurves with equal curve lengths. Raises ImportError without
    pxr, ValueError when the file has no such curves."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(path)
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.BasisCurves):
            continue
        curves = UsdGeom.BasisCurves(prim)
        counts = list(curves.GetCurveVertexCountsAttr().Get())
        if not counts or min(counts) != max(counts):
            continue
        points = array.array("f", (c for v in curves.GetPointsAttr().Get() for c in v))
        hair = Hair(len(counts), counts[0], points)
        api = UsdGeom.PrimvarsAPI(curves)
        if api.HasPrimvar("groom_root_uv"):
            hair.root_uv = array.array(
                "f", (c for v in api.GetPrimvar("groom_root_uv").Get() for c in v)
            )
        if api.HasPrimvar("groom_guide"):
            hair.guide = [bool(g) for g in api.GetPrimvar("groom_guide").Get()]
        widths = curves.GetWidthsAttr().Get()
        if widths is not None and len(widths) == len(points) // 3:
            hair.width = array.array("f", widths)
        return hair
    raise ValueError(f"{path}: no BasisCurves with equal curve lengths")
