# SPDX-License-Identifier: GPL-3.0-or-later
"""Sunshift: relight photographed scenes (intrinsic layers, moving cast shadows) inside Blender.

The work is done by the native module `_native` that ships inside this folder; this package is
the shim around it: properties, operators and panels. Nothing heavy happens at import time.
"""

bl_info = {
    "name": "Sunshift",
    "author": "Sunshift developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "3D Viewport > Sidebar > Sunshift",
    "description": "Un-light and re-light photogrammetry scenes: intrinsic layers, sun, relit plates",
    "doc_url": "",
    "category": "Lighting",
}

# Blender imports this file to read bl_info even when bpy is absent (e.g. plain Python importing
# sunshift._native); the Blender parts are only pulled in by register().
try:
    import bpy  # noqa: F401
    _HAS_BPY = True
except ImportError:
    _HAS_BPY = False


def register():
    from . import operators, panels, properties, relight
    properties.register()
    operators.register()
    panels.register()
    relight.register()


def unregister():
    from . import operators, panels, properties, relight
    relight.unregister()
    panels.unregister()
    operators.unregister()
    properties.unregister()
