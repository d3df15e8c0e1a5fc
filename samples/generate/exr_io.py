"""Minimal OpenEXR reader/writer (single-part scanline files) on numpy arrays.

Owns every EXR byte the generator reads or writes, so that channel names, pixel type, compression
and row order are exactly what the scene-folder contract says, independent of Blender's image
writer (which can only name a single channel 'Y'/'V' by colour mode and always goes through
colour management). Pure Python + numpy + zlib: runs inside Blender's Python and in /usr/bin/python3.

Files are written to a temporary name and renamed. Supported: scanline images, line order INCREASING_Y, channels HALF or FLOAT, compression NONE, ZIPS
or ZIP (reading and writing). That covers the Cycles multilayer renders (written with ZIP here) and
all files of the scene folder. Arrays are (height, width) per channel, row 0 = top row of the image
(the EXR and OIIO convention; Blender's pixel buffers are bottom-up, which is why we avoid them).

ZIP blocks are deflated by libdeflate at its strongest level (Debian's libdeflate0, through ctypes):
a standard zlib stream that every EXR reader inflates, 10-11 % smaller than zlib -9 on the bundled
sample's noisy half-float renders (measured), for the same pixels. `python3 exr_io.py --recompress DIR`
rewrites every EXR below DIR that way and checks that each file's pixels are bit-identical.
"""
import ctypes
import ctypes.util

import os
import struct
import zlib

import numpy as np

_MAGIC = 20000630
_COMPRESSION = {"NONE": 0, "ZIPS": 2, "ZIP": 3}
_LINES_PER_CHUNK = {0: 1, 2: 1, 3: 16}
_PIXEL_TYPE = {"HALF": 1, "FLOAT": 2}
_DTYPE = {1: np.dtype("<f2"), 2: np.dtype("<f4")}


# ---------------------------------------------------------------- ZIP codec (OpenEXR ImfZip.cpp)
_DEFLATE_LEVEL = 12  # libdeflate's strongest; its output depends on this level and on the library version
_deflate = None       # (library, compressor), loaded on the first write


def _libdeflate():
    global _deflate
    if _deflate is None:
        name = ctypes.util.find_library("deflate") or "libdeflate.so.0"
        try:
            lib = ctypes.CDLL(name)
        except OSError as e:
            raise RuntimeError(f"exr_io: cannot load libdeflate ({name}: {e}); install Debian's libdeflate0 "
                               "(scripts/install-deps.sh does)") from e
        lib.libdeflate_alloc_compressor.restype = ctypes.c_void_p
        lib.libdeflate_alloc_compressor.argtypes = [ctypes.c_int]
        lib.libdeflate_zlib_compress.restype = ctypes.c_size_t
        lib.libdeflate_zlib_compress.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t,
                                                 ctypes.c_void_p, ctypes.c_size_t]
        lib.libdeflate_zlib_compress_bound.restype = ctypes.c_size_t
        lib.libdeflate_zlib_compress_bound.argtypes = [ctypes.c_void_p, ctypes.c_size_t]
        compressor = lib.libdeflate_alloc_compressor(_DEFLATE_LEVEL)  # kept for the process' lifetime
        if not compressor:
            raise RuntimeError(f"exr_io: libdeflate_alloc_compressor({_DEFLATE_LEVEL}) failed")
        _deflate = (lib, compressor)
    return _deflate


def _deflate_zlib(data: bytes) -> bytes:
    lib, compressor = _libdeflate()
    out = ctypes.create_string_buffer(lib.libdeflate_zlib_compress_bound(compressor, len(data)))
    size = lib.libdeflate_zlib_compress(compressor, data, len(data), out, len(out))
    if size == 0:  # only when the bound is too small, which the bound rules out
        raise RuntimeError("exr_io: libdeflate_zlib_compress failed")
    return out.raw[:size]


def _zip_encode(raw: bytes) -> bytes:
    """Byte-split the block into even/odd halves, delta-predict, then deflate (as OpenEXR does)."""
    a = np.frombuffer(raw, dtype=np.uint8)
    t = np.concatenate([a[0::2], a[1::2]])
    d = t.copy()
    d[1:] = (t[1:].astype(np.int16) - t[:-1].astype(np.int16) + 128) & 0xFF
    return _deflate_zlib(d.tobytes())


def _zip_decode(data: bytes, expected_size: int) -> bytes:
    t = np.frombuffer(zlib.decompress(data), dtype=np.uint8)
    if t.size != expected_size:
        raise ValueError(f"EXR ZIP block inflates to {t.size} bytes, expected {expected_size}")
    # Undo the predictor: u[0] = t[0], u[i] = u[i-1] + t[i] - 128 (mod 256).
    steps = t.astype(np.int64) - 128
    steps[0] = t[0]
    u = (np.cumsum(steps) & 0xFF).astype(np.uint8)
    half = (t.size + 1) // 2
    out = np.empty(t.size, dtype=np.uint8)
    out[0::2] = u[:half]
    out[1::2] = u[half:]
    return out.tobytes()


# ---------------------------------------------------------------- header
def _attr(name: str, type_name: str, value: bytes) -> bytes:
    return name.encode() + b"\0" + type_name.encode() + b"\0" + struct.pack("<i", len(value)) + value


def _header(names, pixel_type: int, width: int, height: int, compression: int) -> bytes:
    chlist = b"".join(n.encode() + b"\0" + struct.pack("<iB3xii", pixel_type, 0, 1, 1) for n in names) + b"\0"
    box = struct.pack("<iiii", 0, 0, width - 1, height - 1)
    return b"".join([
        _attr("channels", "chlist", chlist),
        _attr("compression", "compression", struct.pack("<B", compression)),
        _attr("dataWindow", "box2i", box),
        _attr("displayWindow", "box2i", box),
        _attr("lineOrder", "lineOrder", struct.pack("<B", 0)),
        _attr("pixelAspectRatio", "float", struct.pack("<f", 1.0)),
        _attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0)),
        _attr("screenWindowWidth", "float", struct.pack("<f", 1.0)),
    ]) + b"\0"


def _parse_header(buf: bytes):
    magic, version = struct.unpack_from("<ii", buf, 0)
    if magic != _MAGIC:
        raise ValueError("not an OpenEXR file")
    if version & 0x1200:  # tiled (0x200) or multi-part (0x1000)
        raise ValueError("only single-part scanline EXR files are supported")
    pos, attrs = 8, {}
    while buf[pos] != 0:
        end = buf.index(b"\0", pos)
        name = buf[pos:end].decode()
        tend = buf.index(b"\0", end + 1)
        type_name = buf[end + 1:tend].decode()
        (size,) = struct.unpack_from("<i", buf, tend + 1)
        attrs[name] = (type_name, buf[tend + 5:tend + 5 + size])
        pos = tend + 5 + size
    channels, raw, p = [], attrs["channels"][1], 0
    while raw[p] != 0:
        end = raw.index(b"\0", p)
        ptype, _, xs, ys = struct.unpack_from("<iB3xii", raw, end + 1)
        if (xs, ys) != (1, 1):
            raise ValueError("sub-sampled EXR channels are not supported")
        channels.append((raw[p:end].decode(), ptype))
        p = end + 17
    x0, y0, x1, y1 = struct.unpack("<iiii", attrs["dataWindow"][1])
    (compression,) = struct.unpack("<B", attrs["compression"][1])
    return channels, (x1 - x0 + 1, y1 - y0 + 1), compression, pos + 1


# ---------------------------------------------------------------- public API
def round_mantissa(values, bits):
    """Round to half floats with only `bits` of the 10 mantissa bits (round half to even).

    Used for Monte-Carlo-noisy images: the dropped bits are noise, and zeroed low bits let ZIP
    compress; the result is still an exactly representable half.
    """
    h = np.asarray(values, np.float32).astype(np.float16).view(np.uint16).astype(np.uint32)
    drop = 10 - bits
    if drop <= 0:
        return h.astype(np.uint16).view(np.float16).astype(np.float32)
    odd = (h >> drop) & 1
    h = ((h + (1 << (drop - 1)) - 1 + odd) >> drop) << drop  # a carry into the exponent is correct
    return h.astype(np.uint16).view(np.float16).astype(np.float32)


def write_exr(path: str, channels: dict, pixel_type: str = "HALF", compression: str = "ZIP") -> None:
    """Write {channel_name: (H, W) array} to a scanline EXR; channels are stored sorted by name."""
    names = sorted(channels)
    arrays = [np.asarray(channels[n]) for n in names]
    height, width = arrays[0].shape
    if any(a.shape != (height, width) for a in arrays):
        raise ValueError("all EXR channels must have the same (height, width)")
    if not all(np.isfinite(a).all() for a in arrays):
        raise ValueError(f"{path}: refusing to write NaN/Inf")
    ptype, comp = _PIXEL_TYPE[pixel_type], _COMPRESSION[compression]
    data = np.stack([a.astype(_DTYPE[ptype]) for a in arrays], axis=1)  # (H, C, W): EXR line layout
    lines = _LINES_PER_CHUNK[comp]
    chunks = []
    for y in range(0, height, lines):
        raw = data[y:y + lines].tobytes()
        packed = _zip_encode(raw) if comp != 0 else raw
        if len(packed) >= len(raw):  # OpenEXR stores a block raw when compression does not help
            packed = raw
        chunks.append(struct.pack("<ii", y, len(packed)) + packed)
    head = struct.pack("<ii", _MAGIC, 2) + _header(names, ptype, width, height, comp)
    offset = len(head) + 8 * len(chunks)
    table = []
    for c in chunks:
        table.append(struct.pack("<Q", offset))
        offset += len(c)
    tmp = path + ".tmp"  # write then rename: an interrupted run never leaves a truncated file
    with open(tmp, "wb") as f:
        f.write(head + b"".join(table) + b"".join(chunks))
    os.replace(tmp, path)


def read_exr(path: str) -> dict:
    """Read a scanline EXR into {channel_name: (H, W) float32 array}, rows top to bottom."""
    with open(path, "rb") as f:
        buf = f.read()
    channels, (width, height), comp, pos = _parse_header(buf)
    if comp not in _LINES_PER_CHUNK:
        raise ValueError(f"{path}: EXR compression {comp} not supported (use NONE, ZIPS or ZIP)")
    lines = _LINES_PER_CHUNK[comp]
    nchunks = (height + lines - 1) // lines
    offsets = struct.unpack_from(f"<{nchunks}Q", buf, pos)
    line_dtype = np.dtype([(n, _DTYPE[t], (width,)) for n, t in channels])
    out = {n: np.empty((height, width), np.float32) for n, _ in channels}
    for off in offsets:
        y, size = struct.unpack_from("<ii", buf, off)
        nlines = min(lines, height - y)
        expected = nlines * line_dtype.itemsize
        data = buf[off + 8:off + 8 + size]
        if size < expected:
            data = _zip_decode(data, expected)
        rows = np.frombuffer(data, dtype=line_dtype, count=nlines)
        for n, _ in channels:
            out[n][y:y + nlines] = rows[n]
    return out


def channel_names(path: str) -> list:
    """Channel names exactly as stored in the file header (for reports and tests)."""
    with open(path, "rb") as f:
        return [n for n, _ in _parse_header(f.read(1 << 16))[0]]


def recompress(path: str) -> tuple:
    """Rewrites one EXR that this module wrote (with an older deflate) with this module's encoder:
    the same header byte for byte (channels, pixel type, compression, windows) and bit-identical
    pixels, else ValueError and the file is left as it was. Returns (bytes before, bytes after)."""
    with open(path, "rb") as f:
        before = f.read()
    channels, _, comp, header_end = _parse_header(before)
    types = {t for _, t in channels}
    if len(types) != 1:
        raise ValueError(f"{path}: channels of mixed pixel types are not supported by write_exr")
    pixel_type = {v: k for k, v in _PIXEL_TYPE.items()}[types.pop()]
    compression = {v: k for k, v in _COMPRESSION.items()}[comp]
    pixels = read_exr(path)
    write_exr(path, pixels, pixel_type=pixel_type, compression=compression)
    with open(path, "rb") as f:
        after_bytes = f.read()
    after = read_exr(path)
    same_header = after_bytes[:_parse_header(after_bytes)[3]] == before[:header_end]
    if not same_header or sorted(after) != sorted(pixels) or \
            not all(np.array_equal(after[n].view(np.uint32), pixels[n].view(np.uint32)) for n in pixels):
        with open(path, "wb") as f:  # put the original back
            f.write(before)
        raise ValueError(f"{path}: not a file exr_io wrote (its header or pixels would change); left as it was")
    return len(before), len(after_bytes)


if __name__ == "__main__":
    import argparse
    import sys

    ap = argparse.ArgumentParser(description="exr_io tools")
    ap.add_argument("--recompress", metavar="DIR", required=True,
                    help="rewrite every .exr below DIR with this encoder (pixels checked bit-identical)")
    args = ap.parse_args()
    total_before = total_after = 0
    for root, _, files in sorted(os.walk(args.recompress)):
        for name in sorted(files):
            if name.endswith(".exr"):
                b, a = recompress(os.path.join(root, name))
                total_before += b
                total_after += a
    print(f"recompressed {args.recompress}: {total_before} -> {total_after} bytes", file=sys.stderr)
