"""Writes the fuzz seed corpus tests/fuzz/corpus/<target>/ from the fixture scene and the
bad-input cases (tests/data/bad/), one file per distinct input, named after the case:

    /usr/bin/python3 tests/fuzz/make_corpus.py

  mesh/        every proxy (.ply binary and ascii, .obj) of the fixture and the bad cases
  colmap/      cameras.txt, a NUL byte, images.txt (native/fuzz/inputs.h) of each case
  scene_json/  each case's scene.json
  image/       every photo (EXR, PNG, JPEG) of the fixture and the bad cases, and extra/image/

Deterministic; tests/python/test_fuzz_corpus.py checks the committed corpus is what this writes.
Inputs that crashed a target live in tests/fuzz/regressions/<target>/ (kept by hand, not written here).
"""
import hashlib
import json
import os
import shutil
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "data")


def scene_folders():
    """(name, folder) of the fixture scene and every bad case, in a fixed order."""
    yield "fixture", os.path.join(DATA, "fixture_scene")
    bad = os.path.join(DATA, "bad")
    for name in sorted(os.listdir(bad)):
        if os.path.isdir(os.path.join(bad, name)):
            yield name, os.path.join(bad, name)


def read(path):
    with open(path, "rb") as fh:
        return fh.read()


def proxy_path(folder):
    """The proxy scene.json names, when scene.json parses and names a file that exists."""
    try:
        doc = json.loads(read(os.path.join(folder, "scene.json")))
        path = os.path.join(folder, doc["proxy"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return path if os.path.isfile(path) else None


def seeds():
    """{target: [(file name, bytes)]} with duplicates (same bytes) dropped."""
    out = {"mesh": [], "colmap": [], "scene_json": [], "image": []}
    for name, folder in scene_folders():
        proxy = proxy_path(folder)
        if proxy and proxy.lower().endswith((".ply", ".obj")):
            out["mesh"].append((name + os.path.splitext(proxy)[1].lower(), read(proxy)))
        sparse = os.path.join(folder, "sparse")
        cameras, images = os.path.join(sparse, "cameras.txt"), os.path.join(sparse, "images.txt")
        if os.path.isfile(cameras) and os.path.isfile(images):
            out["colmap"].append((name, read(cameras) + b"\0" + read(images)))
        if os.path.isfile(os.path.join(folder, "scene.json")):
            out["scene_json"].append((name + ".json", read(os.path.join(folder, "scene.json"))))
        images = os.path.join(folder, "images")
        for k, image in enumerate(sorted(os.listdir(images)) if os.path.isdir(images) else []):
            ext = os.path.splitext(image)[1].lower()
            out["image"].append((f"{name}_{k}{ext}", read(os.path.join(images, image))))
    # Forms the cases lack: an ascii PLY with colours and a quad, an OBJ with normals and uvs.
    out["mesh"].append(("ascii_colored_quad.ply", b"ply\nformat ascii 1.0\nelement vertex 4\n"
                        b"property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
                        b"property uchar green\nproperty uchar blue\nelement face 1\n"
                        b"property list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n"
                        b"1 0 0 0 255 0\n1 1 0 0 0 255\n0 1 0 9 9 9\n4 0 1 2 3\n"))
    out["mesh"].append(("normals_uvs.obj", b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\n"
                        b"vt 1 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4//1\n"))
    # Image forms the cases lack (tiled, mipmapped and two-part EXRs, every EXR codec, valid and
    # progressive JPEGs, 16-bit and alpha PNGs): written once by extra/make_image_seeds.cc.
    extra = os.path.join(HERE, "extra", "image")
    for image in sorted(os.listdir(extra)):
        out["image"].append(("extra_" + image, read(os.path.join(extra, image))))
    for target, items in out.items():
        seen, unique = set(), []
        for file_name, data in items:
            digest = hashlib.sha256(data).digest()
            if digest not in seen:
                seen.add(digest)
                unique.append((file_name, data))
        out[target] = unique
    return out


def main(root=os.path.join(HERE, "corpus")):
    for target, items in seeds().items():
        folder = os.path.join(root, target)
        shutil.rmtree(folder, ignore_errors=True)
        os.makedirs(folder)
        for file_name, data in items:
            with open(os.path.join(folder, file_name), "wb") as fh:
                fh.write(data)
        print(f"{target}: {len(items)} seeds", file=sys.stderr)


if __name__ == "__main__":
    main(*sys.argv[1:])
