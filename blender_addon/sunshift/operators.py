# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators. Each one reports errors as an operator ERROR and returns CANCELLED: an artist never
sees an uncaught exception, and a failed operator leaves the .blend as it was."""
import os
import traceback

import bpy

from . import authoring, compositor, decompose, importer, native, relight, sun


def _report_errors(op, action):
    """Runs action() -> set; turns exceptions into operator error reports."""
    try:
        return action()
    except (ValueError, ImportError, RuntimeError, OSError) as e:
        # Bad input: the native module and Blender name the file and the problem.
        op.report({"ERROR"}, f"Sunshift: {e}")
    except Exception as e:  # a bug: still no crash, but say where to look
        traceback.print_exc()
        op.report({"ERROR"}, f"Sunshift internal error ({type(e).__name__}: {e}); "
                             "the traceback is in the system console")
    return {"CANCELLED"}


def _load_scene_header(context):
    """The scene folder's native Scene without pixels (cameras, proxy, sun are validated)."""
    path = context.scene.sunshift.scene_path
    if not path.strip():
        raise ValueError("no scene folder set: choose one in the Sunshift panel")
    return native.load().load_scene(bpy.path.abspath(path), load_images=False)


class SUNSHIFT_OT_check_scene(bpy.types.Operator):
    """Load the scene folder with the native module and report its views, proxy and sun"""
    bl_idname = "sunshift.check_scene"
    bl_label = "Check Scene"
    bl_options = {"REGISTER"}

    def execute(self, context):
        def action():
            scene = _load_scene_header(context)
            stats = scene.proxy.stats()
            status = (f"{len(scene.views)} views, {stats['vertices']} vertices, "
                      f"{stats['triangles']} triangles")
            context.scene.sunshift.status = status
            self.report({"INFO"}, f"Sunshift: {status}")
            return {"FINISHED"}
        return _report_errors(self, action)


class SUNSHIFT_OT_import_scene(bpy.types.Operator):
    """Import the scene folder: a collection with the proxy mesh and one camera per view, the
    photo as each camera's background. Lens distortion cannot be represented by a Blender camera:
    distorted views get their undistorted pinhole camera"""
    bl_idname = "sunshift.import_scene"
    bl_label = "Import Scene"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        def action():
            plan = importer.plan_import(context.scene.sunshift.scene_path)
            collection = importer.create_scene(context, plan)
            status = f"Imported '{collection.name}': {importer.summary(plan)}"
            context.scene.sunshift.status = status
            distorted = [v.name for v in plan.views if v.intrinsics.has_distortion]
            if distorted:
                self.report({"WARNING"}, "Sunshift: a Blender camera cannot represent lens "
                            f"distortion; the cameras of {', '.join(distorted)} use the undistorted "
                            "pinhole model (their background photos stay distorted)")
            self.report({"INFO"}, f"Sunshift: {status}")
            return {"FINISHED"}
        return _report_errors(self, action)


class SUNSHIFT_OT_use_view(bpy.types.Operator):
    """Make an imported camera the scene camera with its photo's resolution and pixel aspect"""
    bl_idname = "sunshift.use_view"
    bl_label = "Use View"
    bl_options = {"REGISTER", "UNDO"}

    camera: bpy.props.StringProperty(
        name="Camera", description="Camera object name; empty: the active object")

    def execute(self, context):
        def action():
            obj = bpy.data.objects.get(self.camera) if self.camera else context.active_object
            importer.use_view(context.scene, obj)
            width, height = obj[importer.PROP_RESOLUTION]
            context.scene.sunshift.status = f"View '{obj.name}', {width}x{height}"
            return {"FINISHED"}
        return _report_errors(self, action)


class SUNSHIFT_OT_set_sun(bpy.types.Operator):
    """Create or update the Sun lamp "Sunshift Sun" from the scene folder's sun direction"""
    bl_idname = "sunshift.set_sun"
    bl_label = "Set Sun from Scene"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        def action():
            scene = _load_scene_header(context)  # validates the sun (above the horizon)
            omega = tuple(float(c) for c in scene.sun_direction)
            sun.set_sun_lamp(context, omega)
            context.scene.sunshift.status = "Sun from scene: ({:.3f}, {:.3f}, {:.3f})".format(*omega)
            return {"FINISHED"}
        return _report_errors(self, action)


class SUNSHIFT_OT_store_cursor(bpy.types.Operator):
    """Store the 3D cursor as the shadow point or the caster point for "Sun from Points\""""
    bl_idname = "sunshift.store_cursor"
    bl_label = "Store Cursor"
    bl_options = {"REGISTER", "UNDO"}

    role: bpy.props.EnumProperty(
        name="Role", items=(("SHADOW", "Shadow Point", "A point in cast shadow"),
                            ("CASTER", "Caster Point", "The point that casts that shadow")))

    def execute(self, context):
        settings = context.scene.sunshift
        location = tuple(context.scene.cursor.location)
        if self.role == "SHADOW":
            settings.shadow_point, settings.has_shadow_point = location, True
        else:
            settings.caster_point, settings.has_caster_point = location, True
        settings.status = "{} point stored: ({:.3f}, {:.3f}, {:.3f})".format(
            self.role.capitalize(), *location)
        return {"FINISHED"}


class SUNSHIFT_OT_sun_from_points(bpy.types.Operator):
    """Aim the Sun lamp from a point in shadow to the point that casts it:
    omega = normalize(caster - shadow). In mesh edit mode: the two selected vertices, the first
    selected being the shadow point; otherwise the two stored 3D-cursor points"""
    bl_idname = "sunshift.sun_from_points"
    bl_label = "Sun from Points"
    bl_options = {"REGISTER", "UNDO"}

    source: bpy.props.EnumProperty(
        name="Points", default="AUTO",
        items=(("AUTO", "Automatic", "Selected vertices in mesh edit mode, else the stored cursor points"),
               ("VERTICES", "Selected Vertices", "Two vertices selected in edit mode, shadow first"),
               ("CURSOR", "Stored Cursor Points", "The stored shadow and caster 3D-cursor points")))

    def execute(self, context):
        def action():
            settings = context.scene.sunshift
            source = self.source
            if source == "AUTO":
                source = "VERTICES" if context.mode == "EDIT_MESH" else "CURSOR"
            if source == "VERTICES":
                shadow, caster = sun.points_from_edit_mesh(context.edit_object or context.active_object)
            else:
                missing = [n for n, ok in (("shadow", settings.has_shadow_point),
                                           ("caster", settings.has_caster_point)) if not ok]
                if missing:
                    raise ValueError(f"no {' and '.join(missing)} point stored: place the 3D cursor "
                                     "and use 'Store Cursor as Shadow / Caster Point'")
                shadow, caster = settings.shadow_point, settings.caster_point
            omega = sun.direction_from_points(shadow, caster, settings.scene_up)
            sun.set_sun_lamp(context, omega)
            settings.status = "Sun from points: ({:.3f}, {:.3f}, {:.3f})".format(*omega)
            return {"FINISHED"}
        return _report_errors(self, action)


class SUNSHIFT_OT_sun_from_time(bpy.types.Operator):
    """Aim the Sun lamp from latitude, longitude and a local time with its UTC offset (solar
    position: PSA with atmospheric refraction; world +Y is north, +Z up)"""
    bl_idname = "sunshift.sun_from_time"
    bl_label = "Sun from Place and Time"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        def action():
            settings = context.scene.sunshift
            _native = native.load()
            omega = tuple(float(c) for c in _native.sun_direction(
                settings.latitude_deg, settings.longitude_deg, settings.time, tuple(settings.scene_up), (0.0, 1.0, 0.0)))
            up = tuple(settings.scene_up)
            norm = sum(u * u for u in up) ** 0.5
            if sum(o * u for o, u in zip(omega, up)) <= 0.0 or norm == 0.0:
                raise ValueError(f"at {settings.time} the sun is at or below the horizon there")
            sun.set_sun_lamp(context, omega)
            settings.status = "Sun from place and time: ({:.3f}, {:.3f}, {:.3f})".format(*omega)
            return {"FINISHED"}
        return _report_errors(self, action)


# The one decompose running in this Blender session (modal), or None: a second one is refused.
_running_job = None


def _loaded_layers(context, out_dir, views=None):
    """Loads the layers of out_dir as images and makes them the scene's decomposed views."""
    images = decompose.load_layers(out_dir, views)
    relight.forget_relighters()  # they hold the previous layers of this folder
    settings = context.scene.sunshift
    settings.decomposed_path = out_dir
    current = settings.view
    settings.views.clear()
    for image in images:
        settings.views.add().name = image[decompose.PROP_VIEW]
    names = [image[decompose.PROP_VIEW] for image in images]
    settings.view = current if current in names else names[0]  # update: shows it
    return images


class SUNSHIFT_OT_decompose(bpy.types.Operator):
    """Run the Sunshift decomposition on the scene folder into the output folder (a few seconds to
    minutes; Esc cancels), then load the layers of every view as images"""
    bl_idname = "sunshift.decompose"
    bl_label = "Decompose"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return _running_job is None

    def _start(self, context):
        """The started job, or None after reporting why it could not start."""
        started = []

        def action():
            settings = context.scene.sunshift
            scene_dir, out_dir = decompose.resolve_folders(settings)
            started.append(decompose.DecomposeJob(scene_dir, out_dir, settings.rays_per_vertex).start())
            return {"FINISHED"}
        _report_errors(self, action)
        return started[0] if started else None

    def _finish(self, context, job):
        """Runs on the UI thread once the job ended: reports, and on success loads the layers."""
        def action():
            if job.cancelled:
                context.scene.sunshift.status = "Decompose cancelled"
                self.report({"WARNING"}, "Sunshift: decompose cancelled (files it had already "
                            f"completed stay in {job.out_dir})")
                return {"CANCELLED"}
            if job.error is not None:
                raise job.error
            images = _loaded_layers(context, job.out_dir)
            sun_color = job.report["sun"]["color"]
            status = (f"Decomposed {len(images)} views into {job.out_dir}; sun colour "
                      "({:.3f}, {:.3f}, {:.3f})".format(*sun_color))
            context.scene.sunshift.status = status
            self.report({"INFO"}, f"Sunshift: {status}")
            return {"FINISHED"}
        return _report_errors(self, action)

    def execute(self, context):
        """Blocking: scripts and background mode (which has no timer events for a modal)."""
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        job.wait()
        return self._finish(context, job)

    def invoke(self, context, event):
        global _running_job
        if bpy.app.background or context.window is None:
            return self.execute(context)
        self._job = self._start(context)
        if self._job is None:
            return {"CANCELLED"}
        _running_job = self._job
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        context.workspace.status_text_set("Sunshift decompose: starting (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def _stop(self, context):
        global _running_job
        _running_job = None
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS" and not job.cancel_requested:
            job.cancel()  # the native side stops at its next progress report
            context.workspace.status_text_set("Sunshift decompose: cancelling...")
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}  # the UI stays usable while it runs
        if not job.done:
            stage, fraction = job.progress()
            context.window_manager.progress_update(int(100 * fraction))
            if not job.cancel_requested:
                context.workspace.status_text_set(
                    f"Sunshift decompose: {stage} {100 * fraction:.0f}% (Esc to cancel)")
            return {"RUNNING_MODAL"}
        self._stop(context)
        return self._finish(context, job)

    def cancel(self, context):
        """Blender ends the modal (file closed, window gone): stop the native run and wait for it."""
        self._job.cancel()
        self._job.wait()
        self._stop(context)


class SUNSHIFT_OT_load_layers(bpy.types.Operator):
    """Load the layers of an earlier decomposition in the output folder as images"""
    bl_idname = "sunshift.load_layers"
    bl_label = "Load Layers"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        def action():
            settings = context.scene.sunshift
            if not settings.output_path.strip():
                raise ValueError("no output folder set: choose one in the Sunshift panel")
            out_dir = os.path.abspath(bpy.path.abspath(settings.output_path))
            images = _loaded_layers(context, out_dir)
            settings.status = f"Loaded the layers of {len(images)} views from {out_dir}"
            return {"FINISHED"}
        return _report_errors(self, action)


class SUNSHIFT_OT_build_compositor(bpy.types.Operator):
    """Show the active view's layers through the "Sunshift Relight" node group in the compositor
    (weights as group inputs: grade live)"""
    bl_idname = "sunshift.build_compositor"
    bl_label = "Build Compositor"
    bl_options = {"REGISTER", "UNDO"}

    view: bpy.props.StringProperty(name="View", description="View to show; empty: the active view")

    def execute(self, context):
        def action():
            settings = context.scene.sunshift
            view = self.view or settings.view
            image = bpy.data.images.get(decompose.layer_image_name(view)) if view else None
            if image is None:
                raise ValueError(f"no layers loaded for view '{view}': run Decompose or Load Layers first"
                                 if view else "no layers loaded: run Decompose or Load Layers first")
            compositor.build_tree(context.scene, image)
            if settings.view != view:
                settings.view = view
            settings.status = f"Compositor shows '{view}' through '{compositor.GROUP_NAME}'"
            return {"FINISHED"}
        return _report_errors(self, action)


def _decomposed_path(context):
    path = context.scene.sunshift.decomposed_path
    if not path:
        raise ValueError("no decomposition loaded: run Decompose or Load Layers first")
    return path


class SUNSHIFT_OT_light_like_plates(bpy.types.Operator):
    """Set the Sun lamp (direction, colour, strength) and the World (environment map) from the
    decomposition, so that inserted CG objects are lit like the photos"""
    bl_idname = "sunshift.light_like_plates"
    bl_label = "Light Like Plates"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        def action():
            lamp, _ = authoring.light_like_plates(context, _decomposed_path(context))
            status = ("Sun {:.3f} W/m2, colour ({:.3f}, {:.3f}, {:.3f}); World from the environment "
                      "map").format(lamp.data.energy, *lamp.data.color)
            context.scene.sunshift.status = status
            self.report({"INFO"}, f"Sunshift: {status}")
            return {"FINISHED"}
        return _report_errors(self, action)


class SUNSHIFT_OT_project_plate(bpy.types.Operator):
    """Project the plate of the imported camera nearest to the scene camera (or a named one) onto
    the proxy with the "Sunshift Projection" material, for previews from new viewpoints"""
    bl_idname = "sunshift.project_plate"
    bl_label = "Project Nearest Plate"
    bl_options = {"REGISTER", "UNDO"}

    camera: bpy.props.StringProperty(
        name="Camera", description="Imported camera to project from; empty: the one nearest to the "
                                   "scene camera (the 3D cursor if there is no scene camera)")

    def execute(self, context):
        def action():
            scene = context.scene
            if self.camera:
                camera = bpy.data.objects.get(self.camera)
            else:
                where = scene.camera.matrix_world.translation if scene.camera else scene.cursor.location
                camera = authoring.nearest_camera(where)
            proxies = authoring.proxy_objects()
            if not proxies:
                raise ValueError("no proxy imported by Sunshift: run Import Scene first")
            image = authoring.plate_image(context, camera)
            material = authoring.projection_material(camera, image)
            for proxy in proxies:
                authoring.assign_material(proxy, material)
            scene.sunshift.status = f"Proxy shows '{image.name}' projected from '{camera.name}'"
            return {"FINISHED"}
        return _report_errors(self, action)


class SUNSHIFT_OT_bake_relit(bpy.types.Operator):
    """Relight every decomposed view for the Sun lamp's direction into out/relit/<tag>/ (EXR and an
    sRGB PNG preview per view) and load the EXRs as images"""
    bl_idname = "sunshift.bake_relit"
    bl_label = "Bake Relit Plates"
    bl_options = {"REGISTER"}

    def execute(self, context):
        def action():
            wm = context.window_manager
            wm.progress_begin(0, 100)
            try:
                report = relight.bake(context.scene, context.scene.sunshift.relight_tag,
                                      progress=lambda stage, f: wm.progress_update(int(100 * f)))
            finally:
                wm.progress_end()
            folder = os.path.join(context.scene.sunshift.decomposed_path, "relit", report["tag"])
            status = f"Baked {len(report['views'])} relit plates into {folder}"
            context.scene.sunshift.status = status
            self.report({"INFO"}, f"Sunshift: {status}")
            return {"FINISHED"}
        return _report_errors(self, action)


classes = (
    SUNSHIFT_OT_check_scene,
    SUNSHIFT_OT_import_scene,
    SUNSHIFT_OT_use_view,
    SUNSHIFT_OT_set_sun,
    SUNSHIFT_OT_store_cursor,
    SUNSHIFT_OT_sun_from_points,
    SUNSHIFT_OT_sun_from_time,
    SUNSHIFT_OT_decompose,
    SUNSHIFT_OT_load_layers,
    SUNSHIFT_OT_build_compositor,
    SUNSHIFT_OT_light_like_plates,
    SUNSHIFT_OT_project_plate,
    SUNSHIFT_OT_bake_relit,
)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
