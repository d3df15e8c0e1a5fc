"""Inside Blender WITH a window (Xvfb, --enable-event-simulate): the Decompose operator as the
panel runs it — modal, worker thread, timer — finishes and loads the layers; a second one is
refused while it runs; Esc (a simulated key press) cancels a long one cleanly.

argv after "--": SHORT_SCENE LONG_SCENE OUT_DIR RESULT_JSON. Writes RESULT_JSON and quits.
"""
import json
import os
import sys
import traceback

import addon_utils
import bpy

short_scene, long_scene, out_dir, result_path = sys.argv[sys.argv.index("--") + 1:]
result = {"polls": []}


def finish(error=None):
    if error:
        result["error"] = error
    with open(result_path, "w", encoding="utf-8") as f:
        json.dump(result, f)
    bpy.ops.wm.quit_blender()


def guarded(step):
    def run():
        try:
            return step()
        except Exception:
            finish(traceback.format_exc())
            return None
    return run


def override():
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
    return bpy.context.temp_override(window=window, area=area)


def start():
    assert addon_utils.enable("sunshift", default_set=False) is not None
    from sunshift import operators
    settings = bpy.context.scene.sunshift
    settings.scene_path, settings.output_path = short_scene, os.path.join(out_dir, "short")
    settings.rays_per_vertex = 64
    with override():
        result["invoke"] = sorted(bpy.ops.sunshift.decompose("INVOKE_DEFAULT"))
        result["poll_while_running"] = bpy.ops.sunshift.decompose.poll()
    result["job_started"] = operators._running_job is not None
    bpy.app.timers.register(guarded(wait_short), first_interval=0.1)


def wait_short():
    from sunshift import operators
    job = operators._running_job
    if job is not None:
        result["polls"].append(job.progress()[0])
        return 0.05
    settings = bpy.context.scene.sunshift
    result["short_status"] = settings.status
    result["short_views"] = [v.name for v in settings.views]
    result["short_images"] = sorted(i.name for i in bpy.data.images if i.name.endswith(" layers"))
    # A long run, cancelled by Esc soon after it starts.
    settings.scene_path, settings.output_path = long_scene, os.path.join(out_dir, "long")
    settings.rays_per_vertex = 4096
    with override():
        result["invoke_long"] = sorted(bpy.ops.sunshift.decompose("INVOKE_DEFAULT"))
    bpy.app.timers.register(guarded(press_escape), first_interval=0.5)
    return None


def press_escape():
    from sunshift import operators
    result["long_running_at_escape"] = operators._running_job is not None
    bpy.context.window_manager.windows[0].event_simulate(type="ESC", value="PRESS")
    bpy.context.window_manager.windows[0].event_simulate(type="ESC", value="RELEASE")
    bpy.app.timers.register(guarded(wait_long), first_interval=0.1)
    return None


def wait_long():
    from sunshift import operators
    if operators._running_job is not None:
        return 0.1
    settings = bpy.context.scene.sunshift
    result["long_status"] = settings.status
    result["long_views"] = [v.name for v in settings.views]
    result["long_lighting_written"] = os.path.exists(os.path.join(out_dir, "long", "lighting.json"))
    finish()
    return None


bpy.app.timers.register(guarded(start), first_interval=0.5)
