"""Verified imports (issue 16), run inside Blender in background mode:

    blender -b --factory-startup --python-exit-code 1 --python tools/blender/check.py -- \
        [--url URL --photo FILE | --answer ANSWER.glb] --strands N \
        [--glb FILE.glb] [--usd FILE.usdc] [--site SITE_PACKAGES] [--abc-site FOLDER] \
        [--screenshot PNG] --out DIR
    python tools/blender/check.py -- …     # the same with the bpy module (PyPI's `bpy`)

1. The add-on (registered from tools/blender) makes hair: from a live service (`--url`,
   `--photo`: the panel's button, `hairnet.reconstruct`) or from a saved answer
   (`--answer`). Checked: a Curves object with N curves of 100 points, groom_root_uv in
   [0, 1], groom_width tapering from 0.1 mm to 0.02 mm, guides 1 … 1024, groom_id 0 … N−1,
   points in the bust's head region.
2. Alembic (the panel's *Export Alembic*, `hairnet.export_alembic`): with PyAlembic
   (`alembic3d`, importable or in `--abc-site`), the groom writer's file read back with it:
   N curves of 100 points at the Curves' own coordinates, groom_width (vertex) 0.02–0.1
   mm, groom_root_uv (uniform) in (0, 1), the guides, groom_id 0 … N−1, version 1.4; the
   hair moved by 1 m lands 1 m over in the file; where this Blender has Alembic, its
   importer reads N curves back. Blender's own exporter (where it has one): N curves read
   back by Blender; where it has none, the operator must say so. With neither, Alembic
   is SKIPPED, loudly, and the exit status is 77 (never a pass).
3. The service's GLB through Blender's own glTF importer: vertices n·p, edges n·(p − 1),
   n connected strands. The service's USD: Blender's importer where built with USD, else
   the add-on's pxr reader (`--site`: where usd-core is installed) → Curves, n curves.
4. `--screenshot`: a Workbench render (Blender's own renderer; works headless here through
   surfaceless EGL) of the hair on the bust.

Writes DIR/results.json; exits 1 (with --python-exit-code 1) on any failed check, 77 when
nothing failed but a part was skipped (Alembic), 0 otherwise.
"""

import argparse
import json
import os
import sys
import time

import bpy
from mathutils import Vector

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def parse() -> argparse.Namespace:
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    ap = argparse.ArgumentParser(prog="check.py")
    ap.add_argument("--url")
    ap.add_argument("--photo")
    ap.add_argument("--answer")
    ap.add_argument("--strands", type=int, required=True)
    ap.add_argument("--glb")
    ap.add_argument("--usd")
    ap.add_argument("--usd-strands", type=int, help="strands in --usd (default --strands)")
    ap.add_argument("--site")
    ap.add_argument("--abc-site", help="folder with alembic3d (pip install --target)")
    ap.add_argument("--screenshot")
    ap.add_argument("--out", required=True)
    return ap.parse_args(argv)


RESULTS: dict = {
    "blender": bpy.app.version_string,
    "checks": {},
    "not_checked": {},
    "skipped": {},
}
SKIP_STATUS = 77


def check(name: str, ok: bool, detail) -> None:
    RESULTS["checks"][name] = {"ok": bool(ok), "detail": detail}
    print(f"[blender-check] {'PASS' if ok else 'FAIL'} {name}: {detail}", flush=True)


def not_checked(name: str, why: str) -> None:
    RESULTS["not_checked"][name] = why
    print(f"[blender-check] NOT CHECKED {name}: {why}", flush=True)


def skipped(name: str, why: str) -> None:
    RESULTS["skipped"][name] = why
    bar = "!" * 78
    print(f"[blender-check] {bar}\n[blender-check] SKIPPED {name}: {why}\n[blender-check] {bar}")


def clear_scene() -> None:
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)


def components(n_vertices: int, edges) -> int:
    """Connected components of a graph (union-find): strands of an imported LINES mesh."""
    parent = list(range(n_vertices))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in edges:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
    return sum(1 for v in range(n_vertices) if find(v) == v)


def check_hair(obj, n: int, prefix: str) -> None:
    import array

    curves = obj.data
    p = len(curves.points) // max(len(curves.curves), 1)
    check(
        f"{prefix}curve_count", len(curves.curves) == n, f"{len(curves.curves)} curves (asked {n})"
    )
    check(f"{prefix}points_per_curve", len(curves.points) == n * 100, f"{p} points a curve")
    names = {a.name for a in curves.attributes}
    need = {"groom_id", "groom_root_uv", "groom_guide", "groom_width"}
    check(f"{prefix}attributes", need <= names, sorted(n for n in names if n.startswith("groom_")))
    if not need <= names:
        return
    uv = array.array("f", [0.0]) * (2 * n)
    curves.attributes["groom_root_uv"].data.foreach_get("vector", uv)
    check(
        f"{prefix}root_uv_range",
        0 < min(uv) and max(uv) < 1,
        [round(min(uv), 4), round(max(uv), 4)],
    )
    width = array.array("f", [0.0]) * (n * 100)
    curves.attributes["groom_width"].data.foreach_get("value", width)
    roots, tips = width[0::100], width[99::100]
    taper = all(r > t for r, t in zip(roots, tips, strict=True))
    check(
        f"{prefix}width_taper",
        taper and abs(max(width) - 1e-4) < 1e-9 and abs(min(width) - 2e-5) < 1e-9,
        [min(width), max(width)],
    )
    guide = array.array("i", [0]) * n
    curves.attributes["groom_guide"].data.foreach_get("value", guide)
    check(f"{prefix}guides", 1 <= sum(guide) <= min(n, 1024), f"{sum(guide)} guides of {n}")
    ids = array.array("i", [0]) * n
    curves.attributes["groom_id"].data.foreach_get("value", ids)
    check(f"{prefix}ids", list(ids) == list(range(n)), f"0 … {max(ids)}")
    pos = array.array("f", [0.0]) * (3 * n * 100)
    curves.position_data.foreach_get("vector", pos)
    roots_y = pos[1::300]
    check(
        f"{prefix}roots_on_head",
        1.6 < min(roots_y) and max(roots_y) < 1.95,
        [min(roots_y), max(roots_y)],
    )


def make_hair(args):
    """Step 1: the add-on's button against the live service, or a saved answer."""
    import hairnet_blender
    from hairnet_blender import build, glb

    hairnet_blender.register()
    s = bpy.context.scene.hairnet
    t0 = time.perf_counter()
    if args.url:
        s.url, s.photo, s.strands, s.source = args.url, args.photo, args.strands, "FILE"
        result = bpy.ops.hairnet.reconstruct()
        check("operator", result == {"FINISHED"}, str(result))
        obj = bpy.data.objects.get("HairNet hair")
    else:
        with open(args.answer, "rb") as f:
            obj, _ = build.add_hair(glb.read(f.read()))
    RESULTS["make_hair_s"] = round(time.perf_counter() - t0, 2)
    check("hair_object", obj is not None and obj.type == "CURVES", obj and obj.type)
    check_hair(obj, args.strands, "")
    check(
        "bust_added",
        bpy.data.objects.get("HairNet bust") is not None,
        "parent " + str(obj.parent and obj.parent.name),
    )
    return obj


def _export(obj, writer: str):
    """The panel's Export Alembic on the hair alone: (result, error message or None)."""
    for o in bpy.context.selected_objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    try:
        return bpy.ops.hairnet.export_alembic(writer=writer), None
    except RuntimeError as err:  # the operator's ERROR report
        return {"CANCELLED"}, str(err)


def _blender_import(path: str) -> int:
    """Curves that Blender's own Alembic importer reads from `path` (objects removed)."""
    before = set(bpy.data.objects)
    bpy.ops.wm.alembic_import(filepath=path)
    new = [o for o in bpy.data.objects if o not in before]
    count = sum(
        len(o.data.curves) if o.type == "CURVES" else len(o.data.splines)
        for o in new
        if o.type in ("CURVES", "CURVE")
    )
    for o in new:
        bpy.data.objects.remove(o)
    return count


def alembic(obj, args):
    """Step 2."""
    import array

    from hairnet_blender import _alembic_available, abc

    n = args.strands
    s = bpy.context.scene.hairnet
    s.alembic_library = args.abc_site or ""
    lib = abc.library(s.alembic_library)
    native = _alembic_available()
    RESULTS["alembic"] = {"library": lib and abc.library_name(lib), "blender_alembic": native}
    if lib is None and not native:
        result, err = _export(obj, "AUTO")
        check(
            "alembic_absent_reported",
            result == {"CANCELLED"} and "built without Alembic" in (err or ""),
            err,
        )
        skipped(
            "alembic",
            "NO ALEMBIC HERE: this Blender is built without Alembic and no Alembic library "
            "(alembic3d) is importable (--abc-site): no .abc written or read back",
        )
        return
    if lib is None:
        not_checked("alembic_groom", "no Alembic library (alembic3d): no groom_* attributes")
    else:
        path = os.path.join(args.out, "hair.abc")
        s.alembic_path = path
        t0 = time.perf_counter()
        result, err = _export(obj, "GROOM")
        RESULTS["alembic_export_s"] = round(time.perf_counter() - t0, 2)
        check("alembic_export", result == {"FINISHED"}, f"{path}: {err or result}")
        if result != {"FINISHED"}:
            return
        back = abc.read_back(path, lib)
        check("alembic_count", back.curves == n, f"{back.curves} curves read back (asked {n})")
        check("alembic_points", back.points == 100 * n, f"{back.points} points")
        own = array.array("f", [0.0]) * (3 * len(obj.data.points))
        obj.data.position_data.foreach_get("vector", own)
        same = len(back.positions) == len(own)
        off = max((abs(a - b) for a, b in zip(back.positions, own, strict=False)), default=0.0)
        check(
            "alembic_positions",
            same and off < 1e-6,
            f"{len(back.positions) // 3} points, largest difference to the Curves' "
            f"coordinates {off:.3g} m",
        )
        need = {"groom_root_uv", "groom_width", "groom_guide", "groom_id"}
        need |= {"groom_version_major", "groom_version_minor"}
        p = back.params
        check(
            "alembic_groom_attributes",
            need <= set(p),
            {k: f"{v[0]}, {len(v[1] or [])}" for k, v in sorted(p.items())},
        )
        if need <= set(p):
            scope, uv = p["groom_root_uv"]
            flat = [c for v in uv for c in v]
            check(
                "alembic_root_uv",
                scope == "uni" and len(uv) == n and 0 < min(flat) and max(flat) < 1,
                [scope, len(uv), round(min(flat), 4), round(max(flat), 4)],
            )
            scope, width = p["groom_width"]
            check(
                "alembic_width",
                scope == "vtx"
                and len(width) == 100 * n
                and abs(min(width) - 2e-5) < 1e-9
                and abs(max(width) - 1e-4) < 1e-9
                and all(width[i] > width[i + 99] for i in range(0, len(width), 100)),
                [scope, len(width), min(width), max(width)],
            )
            guides = array.array("i", [0]) * n
            obj.data.attributes["groom_guide"].data.foreach_get("value", guides)
            scope, guide = p["groom_guide"]
            check(
                "alembic_guides",
                scope == "uni" and list(guide) == list(guides),
                f"{scope}, {sum(guide)} guides of {len(guide)}",
            )
            scope, ids = p["groom_id"]
            check(
                "alembic_ids",
                scope == "uni" and list(ids) == list(range(n)),
                f"{scope}, 0 … {max(ids)}",
            )
            version = (p["groom_version_major"][1], p["groom_version_minor"][1])
            check("alembic_version", version == ([1], [4]), version)
        # the artist moves the hair 1 m along Blender's x: the file's points move with it
        moved = os.path.join(args.out, "hair-moved.abc")
        s.alembic_path = moved
        obj.location.x += 1.0
        bpy.context.view_layer.update()
        try:
            result, err = _export(obj, "GROOM")
        finally:
            obj.location.x -= 1.0
            bpy.context.view_layer.update()
        if result == {"FINISHED"}:
            shift = abc.read_back(moved, lib).positions
            same = len(shift) == len(back.positions)
            dx = [a - b for a, b in zip(shift[0::3], back.positions[0::3], strict=False)] or [0.0]
            rest = max(
                (
                    abs(a - b)
                    for i, (a, b) in enumerate(zip(shift, back.positions, strict=False))
                    if i % 3
                ),
                default=0.0,
            )
            check(
                "alembic_moved",
                same and abs(min(dx) - 1) < 1e-5 and abs(max(dx) - 1) < 1e-5 and rest < 1e-5,
                f"x moved {min(dx):.6f} … {max(dx):.6f} m, y and z {rest:.2g} m",
            )
        else:
            check("alembic_moved", False, err)
        s.alembic_path = path
        if native:
            count = _blender_import(path)
            check("alembic_blender_import", count == n, f"{count} curves (Blender's importer)")
        else:
            not_checked("alembic_blender_import", "this Blender has no Alembic importer")
    if native:
        path = os.path.join(args.out, "hair-blender.abc")
        s.alembic_path = path
        result, err = _export(obj, "BLENDER")
        check("alembic_blender_export", result == {"FINISHED"}, f"{path}: {err or result}")
        if result == {"FINISHED"}:
            count = _blender_import(path)
            check("alembic_blender_export_count", count == n, f"{count} curves read back")
            if lib is not None:  # what Blender's exporter leaves out, for the docs
                names = sorted(abc.read_back(path, lib).params)
                RESULTS["alembic"]["blender_exporter_params"] = names
                print(
                    f"[blender-check] INFO Blender's exporter wrote geometry parameters: "
                    f"{names or 'none'}"
                )
    else:
        result, err = _export(obj, "BLENDER")
        check(
            "alembic_absent_reported",
            result == {"CANCELLED"} and "built without Alembic" in (err or ""),
            err,
        )


def glb_import(path: str) -> None:
    """Step 3a: Blender's own glTF importer on the service's GLB."""
    from hairnet_blender import glb

    with open(path, "rb") as f:
        hair = glb.read(f.read())
    n, p = hair.count, hair.points_per_strand
    before = set(bpy.data.objects)
    bpy.ops.import_scene.gltf(filepath=path)
    meshes = [
        o
        for o in bpy.data.objects
        if o not in before and o.type == "MESH" and len(o.data.edges) and not len(o.data.polygons)
    ]
    check("glb_hair_object", len(meshes) == 1, [o.name for o in meshes])
    if len(meshes) != 1:
        return
    mesh = meshes[0].data
    check("glb_vertices", len(mesh.vertices) == n * p, f"{len(mesh.vertices)} vertices, {n} × {p}")
    check("glb_edges", len(mesh.edges) == n * (p - 1), f"{len(mesh.edges)} line segments")
    edges = [tuple(e.vertices) for e in mesh.edges]
    strands = components(len(mesh.vertices), edges)
    check("glb_strands", strands == n, f"{strands} connected strands")
    for o in meshes:
        bpy.data.objects.remove(o)


def usd_import(path: str, n: int) -> None:
    """Step 3b: the service's USD."""
    if getattr(bpy.app.build_options, "usd", False) and hasattr(bpy.ops.wm, "usd_import"):
        before = set(bpy.data.objects)
        bpy.ops.wm.usd_import(filepath=path)
        new = [o for o in bpy.data.objects if o not in before and o.type in ("CURVES", "CURVE")]
        count = sum(len(o.data.curves) if o.type == "CURVES" else len(o.data.splines) for o in new)
        check("usd_native_curves", count == n, f"{count} curves (Blender's USD importer)")
        return
    not_checked("usd_native", "this Blender is built without USD; the add-on's pxr reader is used")
    try:
        from hairnet_blender import build, usd
    except ImportError as err:
        check("usd_pxr_reader", False, str(err))
        return
    try:
        hair = usd.read(path)
    except ImportError:
        check("usd_pxr_reader", False, "pxr not importable: pass --site with usd-core")
        return
    obj, _ = build.add_hair(hair, head=None, name="HairNet USD hair")
    check_hair(obj, n, "usd_")


def screenshot(obj, path: str) -> None:
    """Step 4: Workbench render, three-quarter view of the head."""
    scene = bpy.context.scene
    cam_data = bpy.data.cameras.new("HairNet camera")
    cam_data.lens = 85
    cam = bpy.data.objects.new("HairNet camera", cam_data)
    scene.collection.objects.link(cam)
    # Blender frame: the face looks toward −y; head centre about (0, 0, 1.72)
    cam.location = (0.55, -0.95, 1.85)
    target = Vector((0.0, 0.0, 1.68))
    cam.rotation_euler = (target - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "MATERIAL"
    scene.display.shading.show_cavity = True
    scene.render.resolution_x = scene.render.resolution_y = 720
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    check("screenshot", os.path.isfile(path), path)


def main() -> None:
    args = parse()
    os.makedirs(args.out, exist_ok=True)
    if args.site:
        sys.path.append(args.site)
    clear_scene()
    obj = make_hair(args)
    alembic(obj, args)
    if args.glb:
        glb_import(args.glb)
    if args.usd:
        usd_import(args.usd, args.usd_strands or args.strands)
    if args.screenshot:
        for o in bpy.data.objects:  # only the add-on's hair and bust in the picture
            o.hide_render = o.name not in ("HairNet hair", "HairNet bust")
        screenshot(obj, args.screenshot)
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(RESULTS, f, indent=1)
    failed = [k for k, v in RESULTS["checks"].items() if not v["ok"]]
    print(
        f"[blender-check] {len(RESULTS['checks']) - len(failed)} passed, {len(failed)} failed, "
        f"{len(RESULTS['skipped'])} skipped, {len(RESULTS['not_checked'])} not checked "
        f"(Blender {bpy.app.version_string})"
    )
    if failed:
        raise SystemExit(f"failed: {failed}")
    if RESULTS["skipped"]:
        raise SystemExit(SKIP_STATUS)


main()
