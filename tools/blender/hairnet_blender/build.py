"""A service answer → Blender objects: a hair **Curves** object with the groom attributes,
and the bust mesh it grows on.

The answer is metres in the SPEC frame (y up, face toward +z); Blender is z up with the
front toward −y, so the objects carry a +90° rotation about x and keep the file's
coordinates as their local ones (an Alembic or USD export of the local data stays y up).
"""

from __future__ import annotations

import array
import math

import bpy

from .glb import Hair

HAIR_COLOR = (0.09, 0.05, 0.025, 1.0)  # linear RGBA, as the service's GLB
SKIN_COLOR = (0.80, 0.62, 0.52, 1.0)
Y_UP_TO_Z_UP = (math.pi / 2, 0.0, 0.0)


def _material(name: str, color) -> bpy.types.Material:
    material = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    material.diffuse_color = color  # Workbench and the viewport use this
    return material


def _curves_data(hair: Hair, name: str) -> bpy.types.Curves:
    """Hair Curves datablock with n curves of p points at the answer's positions."""
    n, p = hair.count, hair.points_per_strand
    if hasattr(bpy.types.Curves, "add_curves"):  # Blender ≥ 4.0
        curves = bpy.data.hair_curves.new(name)
        curves.add_curves([p] * n)
    else:  # 3.x: Python cannot size a Curves datablock; convert a poly curve instead
        legacy = bpy.data.curves.new(name, "CURVE")
        legacy.dimensions = "3D"
        co = array.array("f", [1.0]) * (4 * p)
        for i in range(n):
            spline = legacy.splines.new("POLY")
            spline.points.add(p - 1)
            for j in range(p):
                k = 3 * (i * p + j)
                co[4 * j : 4 * j + 3] = hair.points[k : k + 3]
            spline.points.foreach_set("co", co)
        temp = bpy.data.objects.new(name + "-convert", legacy)
        bpy.context.scene.collection.objects.link(temp)
        layer = bpy.context.view_layer
        active, selected = layer.objects.active, list(bpy.context.selected_objects)
        for other in selected:
            other.select_set(False)
        temp.select_set(True)
        layer.objects.active = temp
        bpy.ops.object.convert(target="CURVES")  # replaces temp's data in place
        curves = temp.data
        for other in selected:
            other.select_set(True)
        layer.objects.active = active
        bpy.data.objects.remove(temp)
        if legacy.users == 0:  # convert may have freed it already
            bpy.data.curves.remove(legacy)
        curves.name = name
    curves.position_data.foreach_set("vector", hair.points)
    return curves


def add_groom_attributes(curves: bpy.types.Curves, hair: Hair) -> None:
    """groom_id, groom_root_uv, groom_guide (per curve) and groom_width (per point), plus
    Blender's own `radius` (half the width) so that the renderers draw the taper."""
    n = hair.count
    ids = curves.attributes.new("groom_id", "INT", "CURVE")
    ids.data.foreach_set("value", array.array("i", range(n)))
    if hair.root_uv is not None:
        uv = curves.attributes.new("groom_root_uv", "FLOAT2", "CURVE")
        uv.data.foreach_set("vector", hair.root_uv)
    if hair.guide is not None:
        guide = curves.attributes.new("groom_guide", "INT", "CURVE")
        guide.data.foreach_set("value", array.array("i", (int(g) for g in hair.guide)))
    if hair.width is not None:
        width = curves.attributes.new("groom_width", "FLOAT", "POINT")
        width.data.foreach_set("value", hair.width)
        radius = curves.attributes.get("radius") or curves.attributes.new(
            "radius", "FLOAT", "POINT"
        )
        radius.data.foreach_set("value", array.array("f", (w / 2 for w in hair.width)))


def add_bust(hair: Hair, name: str = "HairNet bust") -> bpy.types.Object | None:
    """The answer's bust as a mesh object (None when the answer has none)."""
    if hair.bust_vertices is None:
        return None
    mesh = bpy.data.meshes.new(name)
    m, k = len(hair.bust_vertices) // 3, len(hair.bust_faces) // 3
    mesh.vertices.add(m)
    mesh.vertices.foreach_set("co", hair.bust_vertices)
    mesh.loops.add(3 * k)
    mesh.loops.foreach_set("vertex_index", hair.bust_faces)
    mesh.polygons.add(k)
    mesh.polygons.foreach_set("loop_start", array.array("i", range(0, 3 * k, 3)))
    mesh.polygons.foreach_set("loop_total", array.array("i", [3]) * k)
    mesh.update()
    mesh.validate()
    for polygon in mesh.polygons:
        polygon.use_smooth = True
    mesh.materials.append(_material("HairNet skin", SKIN_COLOR))
    bust = bpy.data.objects.new(name, mesh)
    bust.rotation_euler = Y_UP_TO_Z_UP
    bpy.context.scene.collection.objects.link(bust)
    return bust


def add_hair(hair: Hair, head: bpy.types.Object | None = None, name: str = "HairNet hair"):
    """The hair Curves object; on `head` (parented, keeping its place) when one is given,
    else on the answer's bust, which is added. returns : (hair object, bust object or None)
    """
    curves = _curves_data(hair, name)
    add_groom_attributes(curves, hair)
    curves.materials.append(_material("HairNet hair", HAIR_COLOR))
    obj = bpy.data.objects.new(name, curves)
    obj.rotation_euler = Y_UP_TO_Z_UP
    obj["hairnet_strands"] = hair.count
    obj["hairnet_units"] = "metres, y up (SPEC frame) in local coordinates"
    bpy.context.scene.collection.objects.link(obj)
    bust = None
    if head is None:
        bust = add_bust(hair)
        head = bust
    if head is not None:
        bpy.context.view_layer.update()  # head.matrix_world is current
        obj.parent = head
        obj.matrix_parent_inverse = head.matrix_world.inverted()
        if head.type == "MESH" and hasattr(curves, "surface"):
            curves.surface = head  # hair tools (sculpt, snap to surface) work on it
    return obj, bust
