"""HairNet for Blender: a photo → hair Curves with groom attributes, from a running
HairNet service; Alembic export for Unreal Engine's groom importer.

Install: Edit → Preferences → Add-ons → Install… → hairnet_blender.zip (made by
`make blender-addon`), enable "HairNet". The panel is in the 3D view's sidebar (N), tab
HairNet. Standard library only: runs on Blender 3.4 (Debian's package) and later.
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


class HAIRNET_OT_export_alembic(bpy.types.Operator):
    """Export the active hair as Alembic for Unreal Engine's groom importer"""

    bl_idname = "hairnet.export_alembic"
    bl_label = "Export Alembic"

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "CURVES"

    def execute(self, context):
        if not _alembic_available():
            self.report(
                {"ERROR"},
                "this Blender is built without Alembic (Debian's package is): use a "
                "blender.org build, or the service's USD answer",
            )
            return {"CANCELLED"}
        path = bpy.path.abspath(context.scene.hairnet.alembic_path)
        # Curves objects export from Blender 4.2 on; the local frame is y up, metres
        bpy.ops.wm.alembic_export(
            filepath=path, selected=True, start=1, end=1, export_custom_properties=True
        )
        self.report({"INFO"}, f"Alembic written: {path}")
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
        row = col.row()
        row.enabled = _alembic_available()
        row.operator(HAIRNET_OT_export_alembic.bl_idname, icon="EXPORT")
        if not _alembic_available():
            col.label(text="This Blender has no Alembic", icon="INFO")


CLASSES = (HairNetSettings, HAIRNET_OT_reconstruct, HAIRNET_OT_export_alembic, HAIRNET_PT_panel)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.hairnet = bpy.props.PointerProperty(type=HairNetSettings)


def unregister():
    del bpy.types.Scene.hairnet
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
