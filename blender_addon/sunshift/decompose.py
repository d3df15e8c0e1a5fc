# SPDX-License-Identifier: GPL-3.0-or-later
"""Decompose: the native pipeline (`sunshift decompose`) off Blender's UI thread, and its layers
as image datablocks.

`DecomposeJob` runs `_native.load_scene` + `_native.decompose` on a worker thread (both release
the GIL while they compute). Its progress callback records the stage and fraction for the UI
thread to show, and returns False once cancel() was called, which makes the native side throw
`_native.Cancelled` at its next progress check. Nothing here touches bpy: only the UI thread
may, so `load_layers` runs after the job has finished.
"""
import os
import threading

import bpy

from . import native

# Layers of out/layers/<view>.exr (DESIGN.md "Outputs"): RGB ones, then one-channel ones.
RGB_LAYERS = ("reflectance", "sun_shading", "sky_shading", "indirect_shading")
VALUE_LAYERS = ("visibility", "shadow_label")
PROP_OUT = "sunshift_out"    # on each layers image: the absolute out folder it came from
PROP_VIEW = "sunshift_view"  # on each layers image: the view name
PROP_RESOLUTION = "sunshift_resolution"  # on each layers image: [W, H] (read by the native module)


class DecomposeJob:
    """One native decompose on a worker thread. Poll `done`; then read `report` or `error`."""

    def __init__(self, scene_dir, out_dir, rays_per_vertex=256):
        self.scene_dir, self.out_dir, self.rays_per_vertex = scene_dir, out_dir, rays_per_vertex
        self._native = native.load()  # an ImportError surfaces on the caller's thread
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self._stage, self._fraction = "starting", 0.0
        self.report = None  # the lighting.json report (dict) on success
        self.error = None   # the exception that ended the run (Cancelled included)
        self._thread = threading.Thread(target=self._run, name="sunshift-decompose", daemon=True)

    def start(self):
        self._thread.start()
        return self

    def cancel(self):
        """Asks the native side to stop at its next progress report."""
        self._cancel.set()

    @property
    def cancel_requested(self):
        return self._cancel.is_set()

    @property
    def done(self):
        return self._thread.ident is not None and not self._thread.is_alive()

    @property
    def cancelled(self):
        return isinstance(self.error, self._native.Cancelled)

    def progress(self):
        """(stage, fraction in [0, 1]) as last reported; the two stages are loading then decompose."""
        with self._lock:
            return self._stage, self._fraction

    def wait(self, timeout=None):
        self._thread.join(timeout)
        return self.done

    def _on_progress(self, stage, fraction):
        with self._lock:
            self._stage, self._fraction = stage, min(max(float(fraction), 0.0), 1.0)
        return not self._cancel.is_set()

    def _run(self):
        try:
            scene = self._native.load_scene(self.scene_dir, load_images=True, progress=self._on_progress)
            if self._cancel.is_set():  # loading has few progress checks
                raise self._native.Cancelled("cancelled")
            self.report = self._native.decompose(scene, self.out_dir, self.rays_per_vertex,
                                                 progress=self._on_progress)
        except BaseException as e:  # handed to the UI thread, which reports it
            self.error = e


def resolve_folders(settings):
    """(scene folder, out folder) as absolute paths from the settings; ValueError if unset or missing."""
    if not settings.scene_path.strip():
        raise ValueError("no scene folder set: choose one in the Sunshift panel")
    if not settings.output_path.strip():
        raise ValueError("no output folder set: choose one in the Sunshift panel")
    if settings.output_path.startswith("//") and not bpy.data.filepath:
        raise ValueError(f"the output folder '{settings.output_path}' is relative to the .blend, "
                         "which is not saved yet: save the file or choose an absolute folder")
    scene_dir = os.path.abspath(bpy.path.abspath(settings.scene_path))
    out_dir = os.path.abspath(bpy.path.abspath(settings.output_path))
    if not os.path.isdir(scene_dir):
        raise ValueError(f"{scene_dir}: scene folder does not exist")
    return scene_dir, out_dir


def layer_image_name(view):
    return f"Sunshift {view} layers"


def view_names(out_dir):
    """The views that have out/layers/<view>.exr, sorted; ValueError if none."""
    folder = os.path.join(out_dir, "layers")
    names = sorted(f[:-4] for f in os.listdir(folder) if f.endswith(".exr")) if os.path.isdir(folder) else []
    if not names:
        raise ValueError(f"{folder}: no layers (<view>.exr); run Decompose first")
    return names


def load_layers(out_dir, views=None):
    """Loads out/layers/<view>.exr of each view as one multilayer image datablock "Sunshift <view>
    layers" (the compositor's Image node shows its layers as sockets). An existing datablock of
    that name is reloaded in place, so node trees that use it stay connected. Returns the images.
    Every file is checked first, so a bad one changes nothing."""
    _native = native.load()
    views = view_names(out_dir) if views is None else list(views)
    paths = []
    for view in views:
        path = os.path.join(out_dir, "layers", f"{view}.exr")
        if not os.path.isfile(path):
            raise ValueError(f"{path}: layers file missing; run Decompose first")
        data, names = _native.read_channels(path)
        channels = set(names)
        missing = [f"{n}.{c}" for n in RGB_LAYERS for c in "RGB" if f"{n}.{c}" not in channels]
        missing += [f"{n}.V" for n in VALUE_LAYERS if f"{n}.V" not in channels]
        if missing:
            raise ValueError(f"{path}: not a Sunshift layers file (missing channels {', '.join(missing)})")
        paths.append((path, [int(data.shape[1]), int(data.shape[0])]))
    images = []
    for view, (path, resolution) in zip(views, paths):
        image = bpy.data.images.get(layer_image_name(view))
        if image is None:
            image = bpy.data.images.load(path)
            image.name = layer_image_name(view)
        else:
            image.filepath = path
            image.reload()
        image[PROP_OUT], image[PROP_VIEW], image[PROP_RESOLUTION] = out_dir, view, resolution
        image.use_fake_user = True  # kept in the .blend while no node shows it
        images.append(image)
    return images
