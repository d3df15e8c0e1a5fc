"""Run by scripts/panel-screenshot.sh inside Blender with a window (Xvfb): imports and decomposes
the fixture scene, opens the Sunshift sidebar tab and saves a PNG of it.

argv after "--": OUT.png SCENE WORK_DIR
"""
import os
import sys

import addon_utils
import bpy
import numpy as np

out_png, scene_dir, work_dir = sys.argv[sys.argv.index("--") + 1:]


def fail(message):
    print(f"panel_screenshot.py: error: {message}", file=sys.stderr)
    bpy.ops.wm.quit_blender()


def view3d():
    window = bpy.context.window_manager.windows[0]
    area = max((a for a in window.screen.areas if a.type == "VIEW_3D"), key=lambda a: a.width * a.height)
    return window, area, next(r for r in area.regions if r.type == "UI")


def prepare():
    if addon_utils.enable("sunshift", default_set=False) is None:
        return fail("the Sunshift add-on did not load")
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    settings = bpy.context.scene.sunshift
    settings.scene_path = scene_dir
    settings.output_path = os.path.join(work_dir, "out")
    settings.rays_per_vertex = 64
    bpy.ops.sunshift.import_scene()
    bpy.ops.sunshift.set_sun()
    bpy.ops.sunshift.decompose()  # blocking from a script
    window, area, _ = view3d()
    area.spaces[0].show_region_ui = True
    area.spaces[0].region_3d.view_perspective = "CAMERA"  # look through the imported view
    bpy.app.timers.register(select_tab, first_interval=1.0)


def select_tab():
    # Blender 3.4 has no API to pick a sidebar tab: hide the other tabs' panels for the picture.
    for cls in bpy.types.Panel.__subclasses__():
        if getattr(cls, "bl_space_type", "") == "VIEW_3D" and getattr(cls, "bl_region_type", "") == "UI" \
                and getattr(cls, "bl_category", "") != "Sunshift":
            try:
                bpy.utils.unregister_class(cls)
            except RuntimeError:  # a subclass that was never registered itself
                pass
    _, _, region = view3d()
    region.tag_redraw()
    bpy.app.timers.register(shoot, first_interval=1.5)


def shoot():
    window, area, region = view3d()
    full = os.path.join(work_dir, "area.png")
    with bpy.context.temp_override(window=window, area=area):
        bpy.ops.screen.screenshot_area(filepath=full)
    image = bpy.data.images.load(full)
    width, height = image.size
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(height, width, 4)
    left = region.x - area.x
    crop = np.ascontiguousarray(pixels[:, max(0, left):left + region.width])
    shot = bpy.data.images.new("panel", crop.shape[1], crop.shape[0], alpha=True)
    shot.pixels.foreach_set(crop.ravel())
    shot.filepath_raw = out_png
    shot.file_format = "PNG"
    shot.save()
    print(f"panel_screenshot.py: wrote {out_png} ({crop.shape[1]}x{crop.shape[0]})")
    bpy.ops.wm.quit_blender()


bpy.app.timers.register(prepare, first_interval=0.5)
