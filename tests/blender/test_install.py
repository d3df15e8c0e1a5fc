"""Installation: scripts/make-addon-zip.sh builds a zip that Blender installs and enables; the
4.2+ extension manifest is valid and agrees with bl_info."""
import ast
import os
import subprocess
import tomllib
import zipfile

from conftest import FIXTURE, SOURCE_DIR, result_of

PACKAGE = os.path.join(SOURCE_DIR, "blender_addon", "sunshift")


def bl_info():
    with open(os.path.join(PACKAGE, "__init__.py"), encoding="utf-8") as f:
        tree = ast.parse(f.read())
    return next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                and any(getattr(t, "id", None) == "bl_info" for t in n.targets))


def test_addon_zip_installs_and_enables(run_blender, tmp_path):
    # A stray bytecode cache in the source tree must not reach the zip.
    cache = os.path.join(PACKAGE, "__pycache__")
    made_cache = not os.path.isdir(cache)
    os.makedirs(cache, exist_ok=True)
    probe = os.path.join(cache, "sunshift_zip_probe.cpython-311.pyc")
    open(probe, "wb").close()
    try:
        built = subprocess.run(["bash", os.path.join(SOURCE_DIR, "scripts", "make-addon-zip.sh"),
                                str(tmp_path / "dist")], capture_output=True, text=True, timeout=120)
    finally:
        os.remove(probe)
        if made_cache:
            os.rmdir(cache)
    assert built.returncode == 0, built.stderr
    version = ".".join(map(str, bl_info()["version"]))
    zip_path = tmp_path / "dist" / f"sunshift-{version}.zip"
    assert built.stdout.strip() == str(zip_path)
    with zipfile.ZipFile(zip_path) as z:
        names = z.namelist()
    expected = sorted("sunshift/" + n for n in os.listdir(PACKAGE) if n != "__pycache__")
    assert sorted(names) == expected, names
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)
    assert any(n.startswith("sunshift/_native.cpython-311") and n.endswith(".so") for n in names)

    user_scripts = tmp_path / "empty_user_scripts"
    user_scripts.mkdir()
    result = result_of(run_blender("bl_zip_install_check.py", zip_path, FIXTURE, user_scripts=user_scripts))
    assert result["installed"] == sorted(n.split("/", 1)[1] for n in names)
    assert result["version"] == list(bl_info()["version"]) and result["blender"] == [3, 4, 0]
    assert result["cameras"] == ["back", "front", "side"]


def _terse(text):
    """Blender 4.2's rule for tagline and permission reasons: <= 64 characters, no trailing punctuation."""
    return 0 < len(text) <= 64 and text == text.strip() and (text[-1].isalnum() or text[-1] in ")]}")


def test_extension_manifest_is_valid_and_matches_bl_info():
    with open(os.path.join(PACKAGE, "blender_manifest.toml"), "rb") as f:
        m = tomllib.load(f)
    for key in ("schema_version", "id", "version", "name", "tagline", "maintainer", "type",
                "blender_version_min", "license"):
        assert isinstance(m.get(key), (str, list)), key
    assert m["schema_version"] == "1.0.0" and m["type"] == "add-on"
    assert m["id"] == "sunshift" and m["id"].isidentifier()
    assert m["version"] == ".".join(map(str, bl_info()["version"]))
    assert m["name"] == bl_info()["name"]
    assert tuple(int(p) for p in m["blender_version_min"].split(".")) >= (4, 2, 0)
    assert m["license"] == ["SPDX:GPL-3.0-or-later"]
    assert _terse(m["tagline"]), m["tagline"]
    assert set(m["platforms"]) <= {"windows-x64", "windows-arm64", "macos-x64", "macos-arm64", "linux-x64"}
    assert set(m["permissions"]) <= {"files", "network", "clipboard", "camera", "microphone"}
    assert all(_terse(reason) for reason in m["permissions"].values()), m["permissions"]
    assert set(m) <= {"schema_version", "id", "version", "name", "tagline", "maintainer", "type",
                      "blender_version_min", "blender_version_max", "license", "platforms",
                      "permissions", "website", "tags", "copyright", "wheels", "build"}, sorted(m)


# APIs that Blender 4.x removed or changed incompatibly; the add-on must work in both 3.4 and 4.2+.
REMOVED_IN_4X = ("import bgl", "bgl.", "calc_normals(", "use_auto_smooth", "face_maps", "vertex_colors",
                 "loop_total =", "NodeSocketInterface", "user_preferences", "context.copy()",
                 "inputs.new(", "outputs.new(")  # 4.0: node groups' sockets are in NodeTree.interface


def test_addon_source_avoids_apis_removed_in_4x_and_absolute_imports():
    for name in sorted(os.listdir(PACKAGE)):
        if not name.endswith(".py"):
            continue
        with open(os.path.join(PACKAGE, name), encoding="utf-8") as f:
            text = f.read()
        for api in REMOVED_IN_4X:
            assert api not in text, (name, api)
        # As a 4.2 extension the package is bl_ext.<repo>.sunshift: only relative imports work.
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ImportFrom) and node.level == 0:
                assert node.module.split(".")[0] != "sunshift", (name, node.module)
            if isinstance(node, ast.Import):
                assert all(a.name.split(".")[0] != "sunshift" for a in node.names), name
