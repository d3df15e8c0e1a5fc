#!/usr/bin/env bash
# Builds dist/sunshift-<version>.zip from blender_addon/sunshift: the add-on as Preferences > Add-ons >
# Install (Blender 3.4) and Install from Disk (4.2+ extensions) expect it, native module inside, no
# __pycache__. The version comes from bl_info and must equal blender_manifest.toml's.
# Usage: scripts/make-addon-zip.sh [OUT_DIR]   (default: dist/). Prints the zip's path.
set -euo pipefail
cd "$(dirname "$0")/.."
/usr/bin/python3 - "${1:-dist}" <<'PY'
import ast, os, sys, tomllib, zipfile

out_dir = sys.argv[1]
package = os.path.join("blender_addon", "sunshift")
with open(os.path.join(package, "__init__.py"), encoding="utf-8") as f:
    tree = ast.parse(f.read())
bl_info = next(ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
               and any(getattr(t, "id", None) == "bl_info" for t in node.targets))
version = ".".join(map(str, bl_info["version"]))
with open(os.path.join(package, "blender_manifest.toml"), "rb") as f:
    manifest_version = tomllib.load(f)["version"]
if manifest_version != version:
    sys.exit(f"make-addon-zip.sh: bl_info version {version} != blender_manifest.toml version "
             f"{manifest_version}: make them equal")
natives = [n for n in os.listdir(package) if n.startswith("_native.") and n.endswith(".so")]
if not natives:
    sys.exit(f"make-addon-zip.sh: no native module in {package}: run scripts/build.sh first")

os.makedirs(out_dir, exist_ok=True)
target = os.path.join(out_dir, f"sunshift-{version}.zip")
partial = target + ".partial"
with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
    for root, dirs, files in os.walk(package):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith((".pyc", ".pyo")):
                continue
            path = os.path.join(root, name)
            z.write(path, os.path.relpath(path, os.path.dirname(package)))  # sunshift/...
os.replace(partial, target)  # never leave a half-written zip under the final name
print(target)
PY
