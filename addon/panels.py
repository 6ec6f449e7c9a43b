"""Render Properties panels for Tessera, and Blender's standard panels shown for it.

Blender draws a panel for an engine only if the engine's id is in the panel's
COMPAT_ENGINES; the standard panels users expect (format, output, colour
management, film, camera, light, material, world, passes) get 'TESSERA' added
on register and removed on unregister.
"""
import bpy

ENGINE = "TESSERA"

COMPAT_PANELS = (
    # Output properties
    "RENDER_PT_format", "RENDER_PT_frame_range", "RENDER_PT_time_stretching", "RENDER_PT_output",
    "RENDER_PT_output_views", "RENDER_PT_output_color_management", "RENDER_PT_output_pixel_density",
    "RENDER_PT_encoding", "RENDER_PT_encoding_video", "RENDER_PT_encoding_audio", "RENDER_PT_post_processing",
    "RENDER_PT_stamp", "RENDER_PT_stamp_note", "RENDER_PT_stamp_burn", "RENDER_PT_stereoscopy",
    # Render properties: colour management and film (Workbench's film panel: transparency)
    "RENDER_PT_color_management", "RENDER_PT_color_management_working_space",
    "RENDER_PT_color_management_advanced", "RENDER_PT_color_management_curves",
    "RENDER_PT_color_management_white_balance", "RENDER_PT_display", "RENDER_PT_opengl_film",
    "RENDER_PT_simplify", "RENDER_PT_simplify_render",
    # Camera, light, material, world
    "DATA_PT_context_camera", "DATA_PT_lens", "DATA_PT_camera", "DATA_PT_camera_display",
    "DATA_PT_camera_display_composition_guides", "DATA_PT_camera_safe_areas",
    "DATA_PT_camera_safe_areas_center_cut", "DATA_PT_camera_background_image", "DATA_PT_camera_stereoscopy",
    "DATA_PT_custom_props_camera", "CAMERA_PT_presets", "CAMERA_PT_safe_areas_presets",
    "DATA_PT_context_light", "DATA_PT_EEVEE_light", "DATA_PT_spot", "DATA_PT_custom_props_light",
    "EEVEE_MATERIAL_PT_context_material", "EEVEE_MATERIAL_PT_surface", "MATERIAL_PT_custom_props",
    "WORLD_PT_context_world", "EEVEE_WORLD_PT_surface", "WORLD_PT_custom_props",
    # View layer
    "VIEWLAYER_PT_context_layer", "VIEWLAYER_PT_layer", "VIEWLAYER_PT_layer_passes",
)


def _standard_panels():
    # Not every Blender from 4.2 to 5.3 has every panel.
    for name in COMPAT_PANELS:
        cls = getattr(bpy.types, name, None)
        if cls is not None and hasattr(cls, "COMPAT_ENGINES"):
            yield cls


def add_compat_engine():
    for cls in _standard_panels():
        cls.COMPAT_ENGINES.add(ENGINE)


def remove_compat_engine():
    for cls in _standard_panels():
        cls.COMPAT_ENGINES.discard(ENGINE)


class TesseraPanel:
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    COMPAT_ENGINES = {ENGINE}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES


class TESSERA_PT_shading(TesseraPanel, bpy.types.Panel):
    bl_label = "Shading"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        props = context.scene.tessera
        layout.prop(props, "lighting")
        col = layout.column()
        col.active = props.lighting == "BLINN_PHONG"
        col.prop(props, "shading")
        col.prop(props, "ambient")
        col.prop(props, "two_sided")
        layout.prop(props, "backface_culling")


class TESSERA_PT_sampling(TesseraPanel, bpy.types.Panel):
    bl_label = "Anti-Aliasing"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        props = context.scene.tessera
        layout.prop(props, "aa")
        row = layout.row()
        row.active = props.aa in ("SSAA", "MSAA", "TAA")
        row.prop(props, "aa_samples")
        row = layout.row()
        row.active = props.aa == "TAA"
        row.prop(props, "taa_carry_history")


class TESSERA_PT_viewport(TesseraPanel, bpy.types.Panel):
    bl_label = "Viewport"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        props = context.scene.tessera
        layout.prop(props, "viewport_samples")
        layout.prop(props, "viewport_resolution_scale")
        layout.prop(props, "viewport_navigation")


class TESSERA_PT_textures(TesseraPanel, bpy.types.Panel):
    bl_label = "Textures"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(context.scene.tessera, "texture_filter")
        layout.prop(context.scene.tessera, "unwrap_time_limit")
        layout.operator("tessera.unwrap_xatlas", icon="UV")


class TESSERA_PT_performance(TesseraPanel, bpy.types.Panel):
    bl_label = "Performance"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(context.scene.tessera, "threads")
        layout.prop(context.scene.tessera, "memory_budget")


class TESSERA_PT_passes(TesseraPanel, bpy.types.Panel):
    bl_label = "Data"
    bl_context = "view_layer"
    bl_parent_id = "VIEWLAYER_PT_layer_passes"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        view_layer = context.view_layer
        layout.prop(context.scene.tessera, "passes_only")
        col = layout.column(heading="Include", align=True)
        col.prop(view_layer, "use_pass_z")
        col.prop(view_layer, "use_pass_normal")
        col.prop(view_layer, "use_pass_uv")
        col.prop(view_layer, "use_pass_vector")
        col.prop(view_layer, "use_pass_object_index")
        col.prop(view_layer, "use_pass_material_index")
        col.prop(view_layer.tessera, "use_pass_distance")
        col.prop(view_layer.tessera, "use_pass_normal_camera")
        col.prop(view_layer.tessera, "use_pass_instance")
        # Blender's own Cryptomatte switches, which Cycles reads too (cryptomatte.py)
        col.prop(view_layer, "use_pass_cryptomatte_object", text="Cryptomatte Object")
        col.prop(view_layer, "use_pass_cryptomatte_material", text="Cryptomatte Material")
        layout.prop(view_layer, "pass_cryptomatte_depth", text="Cryptomatte Levels")


classes = (TESSERA_PT_shading, TESSERA_PT_sampling, TESSERA_PT_viewport, TESSERA_PT_textures, TESSERA_PT_performance, TESSERA_PT_passes)
