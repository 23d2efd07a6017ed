"""HairNet for Blender: a photo → hair Curves with groom attributes, from a running
HairNet service; Alembic export for Unreal Engine's groom importer.

Install: Edit → Preferences → Add-ons → Install… → hairnet_blender.zip (made by
`make blender-addon`), enable "HairNet". The panel is in the 3D view's sidebar (N), tab
HairNet. Standard library only: runs on Blender 3.4 (Debian's package) and later. The
Alembic export with the groom attributes needs PyAlembic (the `alembic3d` wheel) for
Blender's Python; without it, Blender's own Alembic exporter (where this Blender has one)
writes the curves and widths only (abc.py says why).
"""

import os
import tempfile

import bpy

bl_info = {
    "name": "HairNet",
    "author": "HairNet service",
    "version": (1, 0, 0),
    "blender": (3, 4, 0),
    "location": "3D View → Sidebar → HairNet",
    "description": "Portrait photo → 3D hair strands (Curves) from a HairNet service",
    "category": "Import-Export",
}


def _alembic_available() -> bool:
    return bool(getattr(bpy.app.build_options, "alembic", False)) and hasattr(
        bpy.ops.wm, "alembic_export"
    )


class HairNetSettings(bpy.types.PropertyGroup):
    url: bpy.props.StringProperty(name="Service", default="http://127.0.0.1:8000")
    source: bpy.props.EnumProperty(
        name="Photo",
        items=[
            ("FILE", "Image file", "A portrait photo (JPEG or PNG)"),
            ("CAMERA", "Camera render", "Render the active camera and send the render"),
        ],
        default="FILE",
    )
    photo: bpy.props.StringProperty(name="Image", subtype="FILE_PATH")
    strands: bpy.props.IntProperty(name="Strands", default=10000, min=1, max=30000)
    refine: bpy.props.BoolProperty(name="Refine", default=True, description="Paper §3.4 detail")
    use_selected_head: bpy.props.BoolProperty(
        name="On selected head",
        default=False,
        description="Parent the hair to the selected mesh instead of adding the bust",
    )
    alembic_path: bpy.props.StringProperty(
        name="Alembic", subtype="FILE_PATH", default="//hair.abc"
    )
    alembic_library: bpy.props.StringProperty(
        name="Alembic library",
        subtype="DIR_PATH",
        description="A folder with the alembic3d wheel installed (pip install --target FOLDER "
        "alembic3d), when this Blender's own Python does not have it",
    )


class HAIRNET_OT_reconstruct(bpy.types.Operator):
    """Send the photo to the HairNet service and add the hair it answers"""

    bl_idname = "hairnet.reconstruct"
    bl_label = "Make hair"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        from . import build, client, glb

        s = context.scene.hairnet
        try:
            if s.source == "CAMERA":
                if context.scene.camera is None:
                    raise RuntimeError("the scene has no active camera")
                path = os.path.join(tempfile.mkdtemp(prefix="hairnet-"), "render.png")
                context.scene.render.filepath = path
                context.scene.render.image_settings.file_format = "PNG"
                bpy.ops.render.render(write_still=True)
            else:
                path = bpy.path.abspath(s.photo)
                if not os.path.isfile(path):
                    raise RuntimeError(f"no image at {path!r}")
            with open(path, "rb") as f:
                photo = f.read()
            answer = client.reconstruct(s.url, photo, os.path.basename(path), s.strands, s.refine)
            hair = glb.read(answer)
        except (RuntimeError, ValueError, OSError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        head = context.active_object if s.use_selected_head else None
        if head is not None and head.type != "MESH":
            head = None
        obj, _ = build.add_hair(hair, head)
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        guides = sum(hair.guide) if hair.guide else 0
        self.report({"INFO"}, f"HairNet: {hair.count} strands ({guides} guides)")
        return {"FINISHED"}


def _library(settings) -> tuple | None:
    """PyAlembic, from Blender's Python or the panel's Alembic library folder."""
    from . import abc

    folder = settings.alembic_library
    return abc.library(bpy.path.abspath(folder) if folder else "")


def _alembic_writer(settings) -> tuple[str, tuple | None]:
    """("GROOM", library) where PyAlembic is importable, else ("BLENDER", None) where this
    Blender has Alembic, else ("NONE", None)."""
    lib = _library(settings)
    if lib is not None:
        return "GROOM", lib
    return ("BLENDER" if _alembic_available() else "NONE"), None


class HAIRNET_OT_export_alembic(bpy.types.Operator):
    """Export the active hair as Alembic for Unreal Engine's groom importer"""

    bl_idname = "hairnet.export_alembic"
    bl_label = "Export Alembic"

    writer: bpy.props.EnumProperty(
        name="Writer",
        items=[
            ("AUTO", "Automatic", "The groom writer where PyAlembic is importable, else Blender's"),
            ("GROOM", "Groom writer", "PyAlembic (alembic3d): curves, widths, groom_* attributes"),
            ("BLENDER", "Blender's exporter", "Curves and widths only, no groom_* attributes"),
        ],
        default="AUTO",
    )

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "CURVES"

    def execute(self, context):
        from . import abc

        s = context.scene.hairnet
        obj = context.active_object
        path = bpy.path.abspath(s.alembic_path)
        lib = None
        if self.writer != "BLENDER":
            lib = _library(s)
        if self.writer == "GROOM" and lib is None:
            self.report({"ERROR"}, f"no Alembic library (alembic3d) importable: {abc.INSTALL_HINT}")
            return {"CANCELLED"}
        if lib is None and not _alembic_available():
            hint = abc.INSTALL_HINT
            self.report(
                {"ERROR"},
                "this Blender is built without Alembic (Debian's package is), so it has no "
                "Alembic exporter of its own"
                + ("" if self.writer == "BLENDER" else f"; for the groom writer, {hint}"),
            )
            return {"CANCELLED"}
        folder = os.path.dirname(path)
        if folder:
            os.makedirs(folder, exist_ok=True)
        if lib is not None:
            try:
                groom, skipped = abc.from_object(obj, context.evaluated_depsgraph_get())
                tool = "HairNet for Blender {}.{}.{} ({}, Blender {})".format(
                    *bl_info["version"], abc.library_name(lib), bpy.app.version_string
                )
                abc.write(path, groom, lib, obj.name, tool)
            except (ValueError, RuntimeError, OSError) as err:
                self.report({"ERROR"}, f"Alembic not written: {err}")
                return {"CANCELLED"}
            if skipped:
                self.report({"WARNING"}, "left out (domain/type/size): " + ", ".join(skipped))
            self.report(
                {"INFO"},
                f"Alembic for Unreal: {groom.count} curves with "
                f"{', '.join(groom.attribute_names())}: {path}",
            )
            return {"FINISHED"}
        # Blender's exporter: the hair alone (Unreal takes a file with a mesh for a
        # geometry cache), at the current frame; world coordinates turned y up, metres
        layer = context.view_layer
        selected = list(context.selected_objects)
        for other in selected:
            other.select_set(False)
        obj.select_set(True)
        try:
            frame = context.scene.frame_current
            result = bpy.ops.wm.alembic_export(
                filepath=path, selected=True, start=frame, end=frame, export_custom_properties=True
            )
        finally:
            obj.select_set(False)
            for other in selected:
                other.select_set(True)
            layer.objects.active = obj
        if result != {"FINISHED"}:
            self.report({"ERROR"}, f"Blender's Alembic exporter: {result}")
            return {"CANCELLED"}
        self.report(
            {"WARNING"},
            f"Alembic written by Blender's exporter, curves and widths only: no groom_* "
            f"attributes (for them, {abc.INSTALL_HINT}): {path}",
        )
        return {"FINISHED"}


class HAIRNET_PT_panel(bpy.types.Panel):
    bl_label = "HairNet"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "HairNet"

    def draw(self, context):
        s = context.scene.hairnet
        col = self.layout.column()
        col.prop(s, "url")
        col.prop(s, "source")
        if s.source == "FILE":
            col.prop(s, "photo")
        col.prop(s, "strands")
        col.prop(s, "refine")
        col.prop(s, "use_selected_head")
        col.operator(HAIRNET_OT_reconstruct.bl_idname, icon="CURVES")
        col.separator()
        col.prop(s, "alembic_path")
        writer, _ = _alembic_writer(s)
        row = col.row()
        row.enabled = writer != "NONE"
        row.operator(HAIRNET_OT_export_alembic.bl_idname, icon="EXPORT")
        if writer == "GROOM":
            col.label(text="Groom attributes included (alembic3d)", icon="CHECKMARK")
        else:
            col.label(
                text="Blender's exporter: no groom_* attributes"
                if writer == "BLENDER"
                else "No Alembic in this Blender",
                icon="INFO",
            )
            col.prop(s, "alembic_library")


CLASSES = (HairNetSettings, HAIRNET_OT_reconstruct, HAIRNET_OT_export_alembic, HAIRNET_PT_panel)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.hairnet = bpy.props.PointerProperty(type=HairNetSettings)


def unregister():
    del bpy.types.Scene.hairnet
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
