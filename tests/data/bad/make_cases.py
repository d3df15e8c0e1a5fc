"""Writes tests/data/bad/: one small scene folder per hard input, derived from the fixture scene,
and cases.json saying what each breaks and what Sunshift must answer.

    PYTHONPATH=blender_addon /usr/bin/python3 tests/data/bad/make_cases.py [OUT]

Every case is the fixture scene without its ground truth, with one thing broken. cases.json lists,
per case: `broken` (what is wrong), `file` (the file the message names), `expect` (a substring of the error
message: it names the file or field and the problem), `exit` (exit code of `sunshift info`),
`pixels_only` (the problem is in pixel data, so a header-only load, `load_scene(load_images=False)`
as Blender's Check Scene does, succeeds), and for the cases that load: `info_stdout` (a substring
of `sunshift info`'s report) and `decompose` ({"exit": 0} or {"exit": 1, "expect": ...}).

The output is deterministic (same bytes on every run): tests/python/test_bad_inputs.py regenerates
the corpus and compares it with the committed one.
"""
import json
import os
import shutil
import struct
import sys
import zlib

import numpy as np

from sunshift import _native

HERE = os.path.dirname(os.path.abspath(__file__))
FIXTURE = os.path.join(os.path.dirname(HERE), "fixture_scene")

CASES = []


def case(name, broken, file, expect=None, *, pixels_only=False, info_stdout=None, decompose=None):
    """Registers a case: `expect` None means the input is valid (`sunshift info` exits 0)."""
    def register(build):
        CASES.append({"case": name, "broken": broken, "file": file, "expect": expect,
                      "exit": 0 if expect is None else 1, "pixels_only": pixels_only,
                      "info_stdout": info_stdout, "decompose": decompose, "_build": build})
        return build
    return register


# --- helpers -------------------------------------------------------------------------------------

def path(root, *parts):
    return os.path.join(root, *parts)


def read(root, rel, mode="r"):
    """A file of the case as text (mode "r") or bytes (mode "rb")."""
    with open(path(root, rel), mode, **({} if "b" in mode else {"encoding": "utf-8"})) as fh:
        return fh.read()


def write(root, rel, data):
    full = path(root, rel)
    os.makedirs(os.path.dirname(full), exist_ok=True)
    if isinstance(data, bytes):
        with open(full, "wb") as fh:
            fh.write(data)
    else:
        with open(full, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(data)


def scene_json(root):
    return json.loads(read(root, "scene.json"))


def set_scene_json(root, doc):
    write(root, "scene.json", json.dumps(doc, indent=2, ensure_ascii=False) + "\n")


def edit_json(root, change):
    doc = scene_json(root)
    change(doc)
    set_scene_json(root, doc)


def set_sun(root, sun):
    edit_json(root, lambda d: d.__setitem__("sun", sun))


def cameras_lines(root):
    return read(root, "sparse/cameras.txt").splitlines()


def set_camera(root, camera_id, line):
    """Replaces the line of camera `camera_id` in cameras.txt."""
    lines = [line if l.split()[:1] == [str(camera_id)] else l for l in cameras_lines(root)]
    write(root, "sparse/cameras.txt", "\n".join(lines) + "\n")


def image_lines(root):
    """images.txt as (header comment lines, [image line, ...]) — the POINTS2D lines are empty."""
    lines = read(root, "sparse/images.txt").splitlines()
    return [l for l in lines if l.startswith("#")], [l for l in lines if l.strip() and not l.startswith("#")]


def set_images(root, images):
    header, _ = image_lines(root)
    write(root, "sparse/images.txt", "\n".join(header) + "\n" + "".join(l + "\n\n" for l in images))


def edit_image_line(root, index, change):
    """change(tokens) -> tokens for image line `index` (0 front, 1 side, 2 back)."""
    _, images = image_lines(root)
    tokens = images[index].split(" ", 9)
    images[index] = " ".join(change(tokens))
    set_images(root, images)


def rename_image(root, index, new_name):
    old = image_lines(root)[1][index].split(" ", 9)[9]
    os.rename(path(root, "images", old), path(root, "images", new_name))
    edit_image_line(root, index, lambda t: t[:9] + [new_name])


def fixture_mesh():
    return _native.read_mesh(path(FIXTURE, "proxy.ply"))


def ascii_ply(vertices, faces):
    lines = ["ply", "format ascii 1.0", f"element vertex {len(vertices)}", "property float x",
             "property float y", "property float z", f"element face {len(faces)}",
             "property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(str(c) for c in v) for v in vertices]
    lines += [f"{len(f)} " + " ".join(str(i) for i in f) for f in faces]
    return "\n".join(lines) + "\n"


def fixture_ascii_ply(change_vertices=None, change_faces=None):
    mesh = fixture_mesh()
    vertices = [[float(c) for c in v] for v in mesh.vertices]
    faces = [[int(i) for i in f] for f in mesh.triangles]
    if change_vertices:
        change_vertices(vertices)
    if change_faces:
        change_faces(faces)
    return ascii_ply(vertices, faces)


def look_at(center, target):
    """COLMAP (qvec, tvec) for a camera at `center` looking at `target`, world Z up."""
    forward = np.subtract(target, center, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.stack([right, down, forward])
    return _native.qvec_from_rotation(rotation), -rotation @ np.asarray(center, np.float64)


def point_camera_at(root, index, center, target):
    q, t = look_at(center, target)
    edit_image_line(root, index, lambda tok: [tok[0]] + [repr(float(v)) for v in q] +
                    [repr(float(v)) for v in t] + tok[8:])


def png_chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def exr_attribute(name, kind, value):
    return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value


def exr_huge(width, height):
    """A scanline OpenEXR file (RGB half, DWAB) with a width x height data window but no pixels:
    a complete header and line-offset table (DWAB: 256 lines per block keeps the table at
    ~3 KB), every offset pointing at one tiny, bogus block."""
    channels = b"".join(c + b"\0" + struct.pack("<iBBBBii", 1, 0, 0, 0, 0, 1, 1) for c in (b"B", b"G", b"R")) + b"\0"
    box = struct.pack("<iiii", 0, 0, width - 1, height - 1)
    header = (b"\x76\x2f\x31\x01" + struct.pack("<i", 2)
              + exr_attribute("channels", "chlist", channels)
              + exr_attribute("compression", "compression", b"\x09")  # DWAB_COMPRESSION
              + exr_attribute("dataWindow", "box2i", box)
              + exr_attribute("displayWindow", "box2i", box)
              + exr_attribute("lineOrder", "lineOrder", b"\0")
              + exr_attribute("pixelAspectRatio", "float", struct.pack("<f", 1.0))
              + exr_attribute("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0))
              + exr_attribute("screenWindowWidth", "float", struct.pack("<f", 1.0))
              + b"\0")
    blocks = -(-height // 256)
    first_block = len(header) + 8 * blocks
    return (header + struct.pack("<Q", first_block) * blocks
            + struct.pack("<ii", 0, 8) + bytes(8))  # block: y = 0, 8 bytes of nothing


def photo(name):
    """A fixture photo as linear RGB (H, W, 3)."""
    return _native.read_image(path(FIXTURE, "images", name), "srgb")[0]


def to_srgb(image):
    image = np.clip(image, 0, 1)
    return np.where(image <= 0.0031308, image * 12.92, 1.055 * np.power(image, 1 / 2.4) - 0.055)


def with_jpeg_back(root):
    """Replaces the PNG view by the same photo as a JPEG (sRGB, 8-bit)."""
    _native.write_image(path(root, "images", "back.jpg"), to_srgb(photo("back.png")).astype(np.float32), half=False)
    os.remove(path(root, "images", "back.png"))
    edit_image_line(root, 2, lambda t: t[:9] + ["back.jpg"])
    return read(root, "images/back.jpg", "rb")


# --- images --------------------------------------------------------------------------------------

@case("exr_truncated", "front.exr cut to half its bytes (header intact, pixel data missing)",
      "images/front.exr", "images/front.exr: cannot decode image", pixels_only=True)
def _(root):
    data = read(root, "images/front.exr", "rb")
    write(root, "images/front.exr", data[: len(data) // 2])


@case("exr_header_truncated", "front.exr cut inside its header", "images/front.exr",
      "images/front.exr: cannot read image")
def _(root):
    write(root, "images/front.exr", read(root, "images/front.exr", "rb")[:120])


@case("exr_empty", "front.exr is a zero-byte file", "images/front.exr",
      "images/front.exr: cannot read image")
def _(root):
    write(root, "images/front.exr", b"")


@case("exr_corrupt_data", "the zip-compressed pixel data of front.exr overwritten with other bytes",
      "images/front.exr", "images/front.exr: cannot decode image", pixels_only=True)
def _(root):
    data = bytearray(read(root, "images/front.exr", "rb"))
    end = len(data) - 40
    data[end - 400:end] = bytes((i * 37 + 11) % 256 for i in range(400))
    write(root, "images/front.exr", bytes(data))


@case("exr_not_an_image", "front.exr holds text, not an OpenEXR file", "images/front.exr",
      "images/front.exr: cannot read image")
def _(root):
    write(root, "images/front.exr", "this is not an image\n")


@case("exr_header_100000x100000", "a hand-made OpenEXR file (3 KB) whose header claims 100000x100000 "
      "pixels", "images/front.exr", "images/front.exr: image header claims 100000x100000")
def _(root):
    write(root, "images/front.exr", exr_huge(100000, 100000))


@case("png_truncated", "back.png cut to half its bytes", "images/back.png",
      "images/back.png: cannot decode image", pixels_only=True)
def _(root):
    data = read(root, "images/back.png", "rb")
    write(root, "images/back.png", data[: len(data) // 2])


@case("png_corrupt_crc", "one byte of back.png's IDAT chunk flipped (broken zlib data, chunk CRC no longer matches)",
      "images/back.png", "images/back.png: cannot decode image", pixels_only=True)
def _(root):
    data = bytearray(read(root, "images/back.png", "rb"))
    data[data.index(b"IDAT") + 10] ^= 0xFF
    write(root, "images/back.png", bytes(data))


@case("png_header_100000x100000", "a hand-made PNG: IHDR claiming 100000x100000 RGB pixels, "
      "a tiny IDAT, IEND", "images/back.png", "images/back.png: image header claims 100000x100000")
def _(root):
    ihdr = struct.pack(">IIBBBBB", 100000, 100000, 8, 2, 0, 0, 0)
    write(root, "images/back.png", b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) +
          png_chunk(b"IDAT", zlib.compress(bytes(64))) + png_chunk(b"IEND", b""))


@case("jpeg_truncated", "the back view as a JPEG cut to half its bytes (libjpeg only warns: "
      "'Premature end of JPEG file')", "images/back.jpg", "images/back.jpg: cannot decode image",
      pixels_only=True)
def _(root):
    data = with_jpeg_back(root)
    write(root, "images/back.jpg", data[: len(data) // 2])


@case("jpeg_corrupt_header", "the back view as a JPEG whose bytes after the SOI marker are garbage",
      "images/back.jpg", "images/back.jpg: cannot read image")
def _(root):
    data = bytearray(with_jpeg_back(root))
    data[2:200] = bytes((i * 53 + 7) % 256 for i in range(198))
    write(root, "images/back.jpg", bytes(data))


@case("image_missing", "images.txt names front_missing.exr, which is not in images/",
      "images/front_missing.exr", "images/front_missing.exr: image file not found")
def _(root):
    edit_image_line(root, 0, lambda t: t[:9] + ["front_missing.exr"])


@case("image_size_mismatch", "front.exr is 32x24 but its camera (PINHOLE, camera 1) is 64x48",
      "images/front.exr", "images/front.exr: image is 32x24 but its camera is 64x48")
def _(root):
    _native.write_image(path(root, "images", "front.exr"), photo("front.exr")[::2, ::2].copy())


@case("image_1x1_camera_64x48", "front.exr is a single pixel, its camera 64x48", "images/front.exr",
      "images/front.exr: image is 1x1 but its camera is 64x48")
def _(root):
    _native.write_image(path(root, "images", "front.exr"), photo("front.exr")[24:25, 32:33].copy())


@case("valid_1x1_view", "VALID: the side view is a 1x1 photo with a 1x1 SIMPLE_PINHOLE camera",
      "images/side.exr", info_stdout="1x1  SIMPLE_PINHOLE", decompose={"exit": 0})
def _(root):
    _native.write_image(path(root, "images", "side.exr"), photo("side.exr")[24:25, 32:33].copy())
    set_camera(root, 2, "2 SIMPLE_PINHOLE 1 1 0.8 0.5 0.5")


@case("valid_exr_nan_inf_negative_pixels", "VALID: front.exr has NaN, +Inf and negative pixels "
      "(masked as invalid, never propagated)", "images/front.exr", info_stdout="valid  98.6 %", decompose={"exit": 0})
def _(root):
    image = photo("front.exr").copy()
    image[5, 5:15] = np.nan
    image[20, 10:20] = np.inf
    image[30, 30:40] = -1.0
    image[40, 0:13, 1] = np.nan
    _native.write_image(path(root, "images", "front.exr"), image, half=False)


@case("valid_png_saturated", "VALID: back.png is white everywhere (every pixel clipped, so masked)",
      "images/back.png", info_stdout="valid   0.0 %", decompose={"exit": 0})
def _(root):
    _native.write_image(path(root, "images", "back.png"), np.ones((48, 64, 3), np.float32), half=False)


# --- proxy mesh ----------------------------------------------------------------------------------

@case("ply_index_out_of_range", "proxy.ply (ascii): face 5 refers to vertex 99 of 12", "proxy.ply",
      "proxy.ply: cannot read mesh: Validation failed: aiMesh::mFaces[5]::mIndices[2] is out of range")
def _(root):
    write(root, "proxy.ply", fixture_ascii_ply(change_faces=lambda f: f[5].__setitem__(2, 99)))


@case("ply_negative_index", "proxy.ply (ascii): face 3 refers to vertex -1", "proxy.ply", "proxy.ply: cannot read mesh: Validation failed: aiMesh::mFaces[3]::mIndices[0] is out of range")
def _(root):
    write(root, "proxy.ply", fixture_ascii_ply(change_faces=lambda f: f[3].__setitem__(0, -1)))


@case("ply_nan_vertex", "proxy.ply (binary): vertex 3's x is a NaN float", "proxy.ply",
      "proxy.ply: vertex 3 has a non-finite coordinate")
def _(root):
    data = bytearray(read(root, "proxy.ply", "rb"))
    start = data.index(b"end_header\n") + len(b"end_header\n")
    data[start + 3 * 12:start + 3 * 12 + 4] = struct.pack("<f", float("nan"))
    write(root, "proxy.ply", bytes(data))


@case("ply_inf_vertex_ascii", "proxy.ply (ascii): vertex 7's z is 'inf'", "proxy.ply",
      "proxy.ply: vertex 7 has a non-finite coordinate")
def _(root):
    write(root, "proxy.ply", fixture_ascii_ply(change_vertices=lambda v: v[7].__setitem__(2, "inf")))


@case("valid_ply_zero_area_faces", "VALID: proxy.ply has 3 extra zero-area faces (a repeated index, "
      "three collinear vertices, a face on one point); info reports them as degenerate", "proxy.ply",
      info_stdout="17 triangles, 3 degenerate", decompose={"exit": 0})
def _(root):
    def add_midpoint(v):
        v.append([0.0, -5.0, 0.0])  # vertex 12: the midpoint of edge 0-1 of the ground

    def add_faces(f):
        f += [[0, 0, 1], [0, 12, 1], [5, 5, 5]]
    write(root, "proxy.ply", fixture_ascii_ply(add_midpoint, add_faces))


@case("ply_empty", "proxy.ply has 0 vertices and 0 faces", "proxy.ply", "proxy.ply: cannot read mesh: Invalid .ply file: Unable to extract mesh data")
def _(root):
    write(root, "proxy.ply", ascii_ply([], []))


@case("ply_points_only", "proxy.ply has 12 vertices and no faces (a point cloud, not a mesh)",
      "proxy.ply", "contains no faces")
def _(root):
    write(root, "proxy.ply", fixture_ascii_ply(change_faces=lambda f: f.clear()))


@case("ply_truncated", "proxy.ply (binary) cut in the middle of its face list", "proxy.ply", "proxy.ply: cannot read mesh: Validation failed")
def _(root):
    data = read(root, "proxy.ply", "rb")
    write(root, "proxy.ply", data[: len(data) - 60])


@case("ply_huge_vertex_count", "proxy.ply's header claims 2000000000 vertices; the file holds 12",
      "proxy.ply", "proxy.ply: PLY header declares 2000000000 vertex elements, more than the 326 bytes after the header can hold")
def _(root):
    data = read(root, "proxy.ply", "rb")
    write(root, "proxy.ply", data.replace(b"element vertex 12\n", b"element vertex 2000000000\n"))


@case("ply_not_a_mesh", "proxy.ply holds text that is not PLY", "proxy.ply", "proxy.ply: cannot read mesh")
def _(root):
    write(root, "proxy.ply", "solid nothing\nendsolid\n")


@case("obj_index_out_of_range", "the proxy is proxy.obj, whose last face refers to vertex 99 of 12",
      "proxy.obj", "proxy.obj: cannot read mesh: OBJ: vertex index out of range")
def _(root):
    mesh = fixture_mesh()
    lines = [f"v {x} {y} {z}" for x, y, z in mesh.vertices.tolist()]
    faces = mesh.triangles.tolist()
    faces[-1][1] = 98
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces]
    write(root, "proxy.obj", "\n".join(lines) + "\n")
    os.remove(path(root, "proxy.ply"))
    edit_json(root, lambda d: d.__setitem__("proxy", "proxy.obj"))


@case("proxy_missing", "scene.json names proxy mesh.ply, which does not exist", "mesh.ply",
      "mesh.ply: mesh file not found")
def _(root):
    edit_json(root, lambda d: d.__setitem__("proxy", "mesh.ply"))


@case("proxy_unsupported_format", "the proxy is proxy.stl", "proxy.stl",
      "proxy.stl: unsupported mesh format '.stl'")
def _(root):
    os.rename(path(root, "proxy.ply"), path(root, "proxy.stl"))
    edit_json(root, lambda d: d.__setitem__("proxy", "proxy.stl"))


# --- COLMAP model --------------------------------------------------------------------------------

@case("camera_zero_focal", "camera 1 (PINHOLE) has fx = fy = 0", "sparse/cameras.txt",
      "sparse/cameras.txt:2: focal length must be positive, got 0, 0")
def _(root):
    set_camera(root, 1, "1 PINHOLE 64 48 0 0 32 24")


@case("camera_negative_focal", "camera 2 (SIMPLE_PINHOLE) has f = -50", "sparse/cameras.txt",
      "sparse/cameras.txt:3: focal length must be positive, got -50")
def _(root):
    set_camera(root, 2, "2 SIMPLE_PINHOLE 64 48 -50 32 24")


@case("camera_unknown_model", "camera 3 uses model FULL_OPENCV, which Sunshift does not support",
      "sparse/cameras.txt", "sparse/cameras.txt:4: unsupported camera model 'FULL_OPENCV'")
def _(root):
    set_camera(root, 3, "3 FULL_OPENCV 64 48 52 53 31.7 24.2 -0.05 0.01 0.001 -0.001 0 0 0 0")


@case("camera_param_count", "camera 1 is PINHOLE with 3 parameters instead of 4", "sparse/cameras.txt",
      "sparse/cameras.txt:2: PINHOLE needs 4 parameters, got 3")
def _(root):
    set_camera(root, 1, "1 PINHOLE 64 48 56 32 24")


@case("camera_nan_param", "camera 1's cx is 'nan'", "sparse/cameras.txt",
      "sparse/cameras.txt:2: expected a number, got 'nan'")
def _(root):
    set_camera(root, 1, "1 PINHOLE 64 48 56 56 nan 24")


@case("camera_zero_width", "camera 1 is 0x48 pixels", "sparse/cameras.txt",
      "sparse/cameras.txt:2: image size must be positive, got 0x48")
def _(root):
    set_camera(root, 1, "1 PINHOLE 0 48 56 56 32 24")


@case("camera_duplicate_id", "cameras.txt defines camera 1 twice", "sparse/cameras.txt",
      "sparse/cameras.txt:5: duplicate camera id 1")
def _(root):
    write(root, "sparse/cameras.txt", read(root, "sparse/cameras.txt") + "1 PINHOLE 64 48 56 56 32 24\n")


@case("cameras_txt_missing", "sparse/cameras.txt does not exist", "sparse/cameras.txt",
      "sparse/cameras.txt: file not found or unreadable")
def _(root):
    os.remove(path(root, "sparse", "cameras.txt"))


@case("image_unknown_camera", "image 2 refers to camera 9, which cameras.txt does not define",
      "sparse/images.txt", "image 'side.exr' refers to camera 9")
def _(root):
    edit_image_line(root, 1, lambda t: t[:8] + ["9", t[9]])


@case("image_duplicate_name", "images.txt lists front.exr twice (image ids 1 and 4)",
      "sparse/images.txt", "sparse/images.txt:8: duplicate image name 'front.exr'")
def _(root):
    _, images = image_lines(root)
    set_images(root, images + ["4" + images[0][1:]])


@case("image_duplicate_view_name", "images front.exr and front.png: two views named 'front'",
      "sparse/images.txt", "sparse/images.txt: two images share the view name 'front'")
def _(root):
    _native.write_image(path(root, "images", "front.png"), to_srgb(photo("front.exr")).astype(np.float32), half=False)
    _, images = image_lines(root)
    set_images(root, images + ["4" + images[0][1:].replace("front.exr", "front.png")])


@case("image_duplicate_id", "images.txt uses image id 1 twice", "sparse/images.txt",
      "sparse/images.txt:4: duplicate image id 1")
def _(root):
    edit_image_line(root, 1, lambda t: ["1"] + t[1:])


@case("image_zero_quaternion", "image 1's rotation quaternion is 0 0 0 0", "sparse/images.txt",
      "sparse/images.txt:2: rotation quaternion is zero or not finite")
def _(root):
    edit_image_line(root, 0, lambda t: [t[0], "0", "0", "0", "0"] + t[5:])


@case("image_missing_fields", "image 3's line has no translation and no camera", "sparse/images.txt",
      "sparse/images.txt:6: expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME")
def _(root):
    edit_image_line(root, 2, lambda t: t[:5])


@case("image_bad_number", "image 2's TX is 'abc'", "sparse/images.txt",
      "sparse/images.txt:4: expected TX, got 'abc'")
def _(root):
    edit_image_line(root, 1, lambda t: t[:5] + ["abc"] + t[6:])


@case("images_txt_empty", "images.txt has only comments", "sparse/images.txt",
      "sparse/images.txt: no images")
def _(root):
    set_images(root, [])


@case("valid_view_sees_no_proxy", "VALID (documented warning): the front camera looks at the sky and "
      "sees none of the proxy", "sparse/images.txt", info_stdout="WARNING: sees none of the proxy",
      decompose={"exit": 0})
def _(root):
    point_camera_at(root, 0, [8.0, -6.0, 4.0], [9.0, -6.0, 40.0])


@case("no_view_sees_proxy", "every camera looks at the sky: no view sees the proxy",
      "sparse/images.txt", info_stdout="WARNING: sees none of the proxy",
      decompose={"exit": 1, "expect": "cannot estimate the sun colour"})
def _(root):
    for index, center in enumerate(([8.0, -6.0, 4.0], [-7.0, -7.0, 5.0], [0.0, 9.0, 3.0])):
        point_camera_at(root, index, center, [center[0] + 1.0, center[1], 40.0])


# --- scene.json ----------------------------------------------------------------------------------

@case("json_invalid", "scene.json is cut in the middle (invalid JSON)", "scene.json",
      "scene.json: invalid JSON")
def _(root):
    text = read(root, "scene.json")
    write(root, "scene.json", text[: len(text) // 2])


@case("json_top_level_array", "scene.json is a JSON array", "scene.json",
      "scene.json: top level must be an object")
def _(root):
    write(root, "scene.json", "[1, 2, 3]\n")


@case("json_missing", "the scene folder has no scene.json", "scene.json",
      "scene.json: file not found or unreadable")
def _(root):
    os.remove(path(root, "scene.json"))


@case("json_wrong_format", "scene.json's format is 'sunshift-scene/2'", "scene.json",
      "scene.json: format is 'sunshift-scene/2', expected 'sunshift-scene/1'")
def _(root):
    edit_json(root, lambda d: d.__setitem__("format", "sunshift-scene/2"))


@case("json_missing_proxy", "scene.json has no 'proxy'", "scene.json",
      "scene.json: missing field 'proxy'")
def _(root):
    edit_json(root, lambda d: d.pop("proxy"))


@case("json_missing_sun", "scene.json has no 'sun'", "scene.json", "scene.json: missing field 'sun'")
def _(root):
    edit_json(root, lambda d: d.pop("sun"))


@case("json_proxy_wrong_type", "scene.json's 'proxy' is the number 5", "scene.json",
      "scene.json: field 'proxy' must be a string")
def _(root):
    edit_json(root, lambda d: d.__setitem__("proxy", 5))


@case("json_up_wrong_type", "scene.json's 'up' is the string 'z'", "scene.json",
      "scene.json: field 'up' must be an array of 3 numbers")
def _(root):
    edit_json(root, lambda d: d.__setitem__("up", "z"))


@case("json_up_zero", "scene.json's 'up' is [0, 0, 0]", "scene.json",
      "scene.json: 'up' must be a non-zero vector")
def _(root):
    edit_json(root, lambda d: d.__setitem__("up", [0, 0, 0]))


@case("json_color_space_unknown", "scene.json's color_space is 'rec2020'", "scene.json",
      "scene.json: color_space is 'rec2020', expected 'linear' or 'srgb'")
def _(root):
    edit_json(root, lambda d: d.__setitem__("color_space", "rec2020"))


@case("json_sun_wrong_type", "scene.json's sun is the string 'noon'", "scene.json",
      "scene.json: field 'sun' must be an object")
def _(root):
    set_sun(root, "noon")


@case("json_sun_empty", "scene.json's sun is {}", "scene.json",
      "scene.json: field 'sun' needs 'direction'")
def _(root):
    set_sun(root, {})


@case("sun_zero_vector", "sun direction [0, 0, 0]", "scene.json",
      "scene.json: sun direction is zero or not finite")
def _(root):
    set_sun(root, {"direction": [0, 0, 0]})


@case("sun_below_horizon", "sun direction [0.3, 0.2, -0.5] points below the horizon", "scene.json",
      "scene.json: sun is at or below the horizon")
def _(root):
    set_sun(root, {"direction": [0.3, 0.2, -0.5]})


@case("sun_on_horizon", "sun direction [1, 0, 0] lies exactly on the horizon", "scene.json",
      "scene.json: sun is at or below the horizon (elevation 0 deg)")
def _(root):
    set_sun(root, {"direction": [1, 0, 0]})


@case("sun_direction_two_numbers", "sun direction [0.3, 0.9] has 2 components", "scene.json",
      "scene.json sun: field 'direction' must be an array of 3 numbers")
def _(root):
    set_sun(root, {"direction": [0.3, 0.9]})


@case("sun_direction_overflow", "sun direction [0, 0, 1e999]: the number overflows a double",
      "scene.json", "scene.json: invalid JSON: [json.exception.out_of_range.406] number overflow parsing '1e999'")
def _(root):
    doc = scene_json(root)
    doc["sun"] = "SUN"  # json.dumps cannot write 1e999: put the literal in by hand
    write(root, "scene.json", json.dumps(doc, indent=2).replace('"SUN"', '{"direction": [0, 0, 1e999]}') + "\n")


@case("sun_points_coincide", "sun from two points: shadow_point == caster_point", "scene.json",
      "scene.json: sun direction is zero or not finite")
def _(root):
    set_sun(root, {"shadow_point": [1, 2, 0], "caster_point": [1, 2, 0]})


@case("sun_missing_caster_point", "sun has a shadow_point but no caster_point", "scene.json",
      "scene.json sun: missing field 'caster_point'")
def _(root):
    set_sun(root, {"shadow_point": [1, 2, 0]})


@case("sun_time_without_offset", "sun from latitude/longitude and a local time with no UTC offset",
      "scene.json", "no UTC offset")
def _(root):
    set_sun(root, {"latitude": 39.742476, "longitude": -105.1786, "time": "2003-10-17T12:30:30"})


@case("sun_time_not_a_time", "sun time is 'yesterday at noon'", "scene.json", "time 'yesterday at noon'")
def _(root):
    set_sun(root, {"latitude": 39.742476, "longitude": -105.1786, "time": "yesterday at noon"})


@case("sun_latitude_out_of_range", "sun latitude 123 degrees", "scene.json",
      "latitude 123 deg is outside [-90, 90]")
def _(root):
    set_sun(root, {"latitude": 123, "longitude": -105.1786, "time": "2003-10-17T12:30:30-07:00"})


@case("sun_time_at_night", "sun from latitude/longitude/time at 00:30 local time (the sun is down)",
      "scene.json", "scene.json: sun is at or below the horizon")
def _(root):
    set_sun(root, {"latitude": 39.742476, "longitude": -105.1786, "time": "2003-10-17T00:30:30-07:00"})


@case("sun_latitude_wrong_type", "sun latitude is the string '39.7 N'", "scene.json",
      "scene.json sun: field 'latitude' must be a finite number")
def _(root):
    set_sun(root, {"latitude": "39.7 N", "longitude": -105.1786, "time": "2003-10-17T12:30:30-07:00"})


@case("sun_color_negative", "sun color [1, -0.5, 1]", "scene.json",
      "scene.json: sun 'color' must be positive in every channel")
def _(root):
    set_sun(root, {"direction": scene_json(root)["sun"]["direction"], "color": [1, -0.5, 1]})


@case("valid_sun_from_time", "VALID: the sun from the SPA report's test place and time (zenith 50.1 deg), "
      "with a given sun colour (the photos were shaded with another sun, so it cannot be estimated)",
      "scene.json", info_stdout="elevation 39.89 deg", decompose={"exit": 0})
def _(root):
    set_sun(root, {"latitude": 39.742476, "longitude": -105.1786, "time": "2003-10-17T12:30:30-07:00",
                   "color": [1.0, 0.95, 0.85]})


# Non-ASCII folder, photo and proxy names (and a space): must work end to end.
@case("valid_non_ascii_scène_日本", "VALID: non-ASCII folder, photo and proxy names, one with a space "
      "(façade ü.exr, maillage_é.ply)", "images/façade ü.exr", info_stdout="façade ü", decompose={"exit": 0})
def _(root):
    rename_image(root, 0, "façade ü.exr")
    rename_image(root, 2, "arrière_日本.png")
    os.rename(path(root, "proxy.ply"), path(root, "maillage_é.ply"))
    edit_json(root, lambda d: d.__setitem__("proxy", "maillage_é.ply"))


# --- driver --------------------------------------------------------------------------------------

def base_scene(root):
    """The fixture scene without its ground truth (the cases test loading, not evaluation)."""
    shutil.copytree(FIXTURE, root, ignore=shutil.ignore_patterns("gt", "__pycache__"))
    edit_json(root, lambda d: d.pop("gt", None))


def main(out=HERE):
    names = [c["case"] for c in CASES]
    assert len(set(names)) == len(names), "duplicate case names"
    os.makedirs(out, exist_ok=True)
    for entry in sorted(os.listdir(out)):  # regenerate from scratch, keep the script
        full = os.path.join(out, entry)
        if entry == "cases.json":
            os.remove(full)
        elif os.path.isdir(full) and entry != "__pycache__":
            shutil.rmtree(full)
    manifest = []
    for c in CASES:
        root = os.path.join(out, c["case"])
        base_scene(root)
        c["_build"](root)
        manifest.append({k: v for k, v in c.items() if not k.startswith("_")})
    with open(os.path.join(out, "cases.json"), "w", encoding="utf-8", newline="\n") as fh:
        json.dump({"format": "sunshift-bad-cases/1",
                   "about": "hard inputs for Sunshift; generated by make_cases.py, read by "
                            "tests/python/test_bad_inputs.py and tests/blender/test_bad_inputs.py",
                   "cases": manifest}, fh, indent=1, ensure_ascii=False)
        fh.write("\n")
    print(f"wrote {len(manifest)} cases to {out}")


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
