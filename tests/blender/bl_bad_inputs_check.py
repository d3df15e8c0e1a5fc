"""Inside Blender: Check Scene and Import Scene on cases of tests/data/bad (one Blender launch).

argv after "--": CASES_JSON NAME [NAME ...]. For a case that does not load, both operators must
raise RuntimeError (bpy's way of surfacing an operator ERROR report) carrying the expected message,
and leave bpy.data as it was. A `pixels_only` case loads at header level (both operators finish);
the broken photo is then decoded by Blender itself, which must not crash, and Decompose (which
decodes the photos) must raise the expected message, writing nothing. A valid case imports; if
its decomposition fails as documented (no view sees the proxy), Decompose reports that reason.
Prints SUNSHIFT_RESULT {json}; any failed assert exits non-zero (--python-exit-code 1).
"""
import json
import os
import sys
import tempfile

import addon_utils
import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
manifest_path, names = argv[0], argv[1:]
with open(manifest_path, encoding="utf-8") as fh:
    cases = {c["case"]: c for c in json.load(fh)["cases"]}
corpus = os.path.dirname(manifest_path)

assert addon_utils.enable("sunshift", default_set=True, handle_error=None) is not None
settings = bpy.context.scene.sunshift


def counts():
    return {name: len(getattr(bpy.data, name))
            for name in ("objects", "meshes", "cameras", "collections", "images", "lights")} | {
        "scene_children": len(bpy.context.scene.collection.children)}


def expect_error(op, c):
    try:
        result = op()
    except RuntimeError as e:
        message = str(e)
        assert c["expect"] in message and c["file"] in message, (c["case"], message)
        return message
    raise AssertionError(f"{c['case']}: {op.idname()} returned {result} instead of an error report")


results = {}
for name in names:
    c = cases[name]
    settings.scene_path = os.path.join(corpus, name)
    before = counts()
    entry = {}
    if c["exit"] == 1 and not c["pixels_only"]:
        entry["check_scene"] = expect_error(bpy.ops.sunshift.check_scene, c)
        entry["import_scene"] = expect_error(bpy.ops.sunshift.import_scene, c)
        assert counts() == before, (name, counts(), before)  # a failed import changes nothing
    else:
        assert bpy.ops.sunshift.check_scene() == {"FINISHED"}, name
        assert bpy.ops.sunshift.import_scene() == {"FINISHED"}, name
        collection = bpy.data.collections[f"Sunshift {name}"]
        cameras = [o for o in collection.objects if o.type == "CAMERA"]
        assert len(cameras) == 3, (name, [o.name for o in collection.objects])
        # Make Blender decode every photo (a broken one: Blender's own loader must cope).
        decoded = {}
        for camera in cameras:
            image = camera.data.background_images[0].image
            image.reload()
            decoded[camera.name] = {"size": list(image.size), "has_data": bool(image.has_data)}
            if image.has_data:
                assert len(image.pixels) == image.size[0] * image.size[1] * image.channels
        entry["decoded"] = decoded
        # Decompose decodes the photos (pixels_only) or fails later with a documented reason.
        failing = c if c["pixels_only"] else c["decompose"] if c["decompose"]["exit"] == 1 else None
        if failing is not None:
            with tempfile.TemporaryDirectory() as tmp:
                settings.output_path = os.path.join(tmp, "out")
                entry["decompose"] = expect_error(bpy.ops.sunshift.decompose, dict(failing, case=name, file=""))
                written = [f for _, _, files in os.walk(tmp) for f in files]
                assert not written, (name, written)  # failed before writing any output
    results[name] = entry

# Which module ran: scripts/test-asan.sh must exercise the sanitized one inside Blender.
from sunshift import _native  # noqa: E402
with open(_native.__file__, "rb") as fh:
    instrumented = b"__asan_init" in fh.read()
addon_utils.disable("sunshift", default_set=True)
print("SUNSHIFT_RESULT " + json.dumps({"cases": results, "module_has_asan": instrumented}, ensure_ascii=False))
