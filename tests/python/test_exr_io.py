"""samples/generate/exr_io.py, the generator's own EXR writer: its files (ZIP blocks deflated by
libdeflate) read back bit-exactly through OpenImageIO and through exr_io, the same input gives the
same bytes, and --recompress keeps every pixel."""
import os
import sys
import zlib

import numpy as np
import pytest

from conftest import SOURCE_DIR

sys.path.insert(0, os.path.join(SOURCE_DIR, "samples", "generate"))
import exr_io  # noqa: E402


def noisy_channels(rng, height=37, width=53):
    """Half-representable values with structure and noise, as the renders have (37 rows: a partial
    last 16-line ZIP block)."""
    y, x = np.mgrid[0:height, 0:width]
    base = 0.5 + 0.4 * np.sin(x / 7.0) * np.cos(y / 5.0)
    return {c: (base * k + 0.05 * rng.standard_normal(base.shape)).astype(np.float16).astype(np.float32)
            for k, c in ((1.0, "R"), (0.8, "G"), (0.6, "B"))}


@pytest.mark.parametrize("pixel_type", ["HALF", "FLOAT"])
def test_zip_files_read_back_exactly_through_oiio_and_exr_io(native, tmp_path, pixel_type):
    channels = noisy_channels(np.random.default_rng(7))
    path = str(tmp_path / "a.exr")
    exr_io.write_exr(path, channels, pixel_type=pixel_type, compression="ZIP")
    data, names = native.read_channels(path)
    assert names == ["R", "G", "B"]  # stored sorted (B, G, R); OIIO orders R, G, B
    for i, c in enumerate(names):
        np.testing.assert_array_equal(data[..., i], channels[c])
    back = exr_io.read_exr(path)
    for c in channels:
        np.testing.assert_array_equal(back[c], channels[c])
    again = str(tmp_path / "b.exr")
    exr_io.write_exr(again, channels, pixel_type=pixel_type, compression="ZIP")
    assert open(path, "rb").read() == open(again, "rb").read()  # same input, same bytes


def test_deflate_is_a_standard_zlib_stream_no_larger_than_zlib_9():
    raw = np.random.default_rng(3).integers(0, 16, 200_000, dtype=np.uint8).tobytes()
    packed = exr_io._deflate_zlib(raw)
    assert zlib.decompress(packed) == raw
    assert len(packed) <= len(zlib.compress(raw, 9))


def test_recompress_keeps_every_pixel_and_refuses_foreign_headers(native, tmp_path, monkeypatch):
    channels = noisy_channels(np.random.default_rng(11))
    path = str(tmp_path / "c.exr")
    with monkeypatch.context() as m:  # a file of the generator before libdeflate: zlib level 9
        m.setattr(exr_io, "_deflate_zlib", lambda data: zlib.compress(data, 9))
        exr_io.write_exr(path, channels)
    old_bytes = open(path, "rb").read()
    before, _ = native.read_channels(path)
    size_before, size_after = exr_io.recompress(path)
    assert size_before == len(old_bytes) and size_after == os.path.getsize(path)
    assert size_after < size_before  # on these noisy halves
    after, names = native.read_channels(path)
    assert names == ["R", "G", "B"]
    np.testing.assert_array_equal(after.view(np.uint32), before.view(np.uint32))
    assert exr_io.recompress(path) == (size_after, size_after)  # a second pass writes the same file
    # OIIO's own file has attributes exr_io does not write: refused, and left as it was.
    foreign = str(tmp_path / "oiio.exr")
    native.write_image(foreign, np.stack([channels[c] for c in "RGB"], -1))
    foreign_bytes = open(foreign, "rb").read()
    with pytest.raises(ValueError, match="not a file exr_io wrote"):
        exr_io.recompress(foreign)
    assert open(foreign, "rb").read() == foreign_bytes
