"""Hard inputs (tests/data/bad/cases.json): every case gets its documented answer from the CLI and
the module, a clear one-line error naming the file and the problem, never a crash or an internal
error; the valid ones load, decompose, and give finite outputs."""
import filecmp
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import SOURCE_DIR

BAD = os.path.join(SOURCE_DIR, "tests", "data", "bad")
with open(os.path.join(BAD, "cases.json"), encoding="utf-8") as _fh:
    CASES = json.load(_fh)["cases"]
IDS = [c["case"] for c in CASES]
LOADS = [c for c in CASES if c["exit"] == 0]

EXIT_BAD_INPUT, EXIT_INTERNAL = 1, 3
# libpng prints its own "libpng error: ..." line to stderr before OpenImageIO gets the error; OIIO
# 2.4 installs no libpng error handler, so Sunshift cannot silence it (README "Reliability").
LIBRARY_CHATTER = ("libpng error: ",)


def case_dir(c):
    return os.path.join(BAD, c["case"])


def assert_no_crash(r, what):
    assert r.returncode >= 0, f"{what}: killed by signal {-r.returncode}\n{r.stderr[-3000:]}"
    assert r.returncode != EXIT_INTERNAL, f"{what}: internal error\n{r.stderr[-3000:]}"


def error_line(r):
    """The one line of stderr that gives the reason (with -q nothing else may be printed)."""
    lines = [line for line in r.stderr.splitlines() if not line.startswith(LIBRARY_CHATTER)]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("sunshift: error: "), r.stderr
    return lines[0]


def assert_names_file_and_problem(message, c, expect=None):
    assert (expect or c["expect"]) in message, message
    assert c["file"] in message, message  # the file (or the scene.json field's file) at fault


def reject_constant(name):
    raise AssertionError(f"non-finite number {name} in JSON output")


def assert_outputs_complete_and_finite(native, out, view_names):
    """Every output file reads back; no NaN or Inf anywhere; no temporary left behind."""
    files = sorted(p for p in out.rglob("*") if p.is_file())
    assert files, f"{out} is empty"
    for path in files:
        assert ".tmp" not in path.name, f"leftover temporary {path}"
        if path.suffix == ".exr":
            data, names = native.read_channels(str(path))
            assert data.size > 0 and np.isfinite(data).all(), (path, names)
        elif path.suffix == ".ply":
            mesh = native.read_mesh(str(path))
            assert np.isfinite(mesh.vertices).all() and np.isfinite(mesh.colors).all(), path
        elif path.suffix == ".json":
            json.loads(path.read_text(encoding="utf-8"), parse_constant=reject_constant)
    for name in view_names:
        assert (out / "layers" / f"{name}.exr").is_file(), name
    report = json.loads((out / "lighting.json").read_text(encoding="utf-8"))
    assert all(math.isfinite(c) for c in report["sun"]["color"])


# --- the corpus itself ---------------------------------------------------------------------------

def test_corpus_is_listed_small_and_large_enough():
    folders = sorted(e for e in os.listdir(BAD) if os.path.isdir(os.path.join(BAD, e)) and e != "__pycache__")
    assert folders == sorted(IDS)
    assert len(CASES) >= 30
    assert sum(c["exit"] == 1 for c in CASES) >= 30
    size = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(BAD) for f in fs)
    assert size < 1_000_000, size
    for c in CASES:
        assert c["broken"] and c["file"], c
        if c["exit"]:
            assert len(c["expect"]) > len(c["file"]), c  # says the problem, not only where
        else:
            assert c["info_stdout"] and c["decompose"]["exit"] in (0, 1), c


def test_corpus_is_what_make_cases_writes(tmp_path):
    """The committed corpus is reproducible: regenerating it gives the same files, byte for byte."""
    out = tmp_path / "bad"
    subprocess.run([sys.executable, os.path.join(BAD, "make_cases.py"), str(out)], check=True,
                   capture_output=True, timeout=300)
    committed = sorted(os.path.relpath(os.path.join(d, f), BAD) for d, _, fs in os.walk(BAD) for f in fs
                       if "__pycache__" not in d and f != "make_cases.py")
    generated = sorted(os.path.relpath(os.path.join(d, f), out) for d, _, fs in os.walk(out) for f in fs)
    assert committed == generated
    _, mismatch, errors = filecmp.cmpfiles(BAD, out, committed, shallow=False)
    assert not mismatch and not errors, (mismatch, errors)


# --- CLI -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_cli_info(cli, c):
    r = cli("-q", "info", case_dir(c))
    assert_no_crash(r, "info")
    assert r.returncode == c["exit"], r.stderr
    if c["exit"] == EXIT_BAD_INPUT:
        assert_names_file_and_problem(error_line(r), c)
        assert r.stdout == ""
    else:
        assert c["info_stdout"] in r.stdout, r.stdout
        assert r.stderr == ""


@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_cli_decompose(cli, native, c, tmp_path):
    out = tmp_path / "out"
    r = cli("-q", "decompose", case_dir(c), "-o", out)
    assert_no_crash(r, "decompose")
    if c["exit"] == EXIT_BAD_INPUT:  # the scene does not load: the same reason, and nothing written
        assert r.returncode == EXIT_BAD_INPUT, r.stderr
        assert_names_file_and_problem(error_line(r), c)
        assert not out.exists()
        return
    expected = c["decompose"]
    assert r.returncode == expected["exit"], r.stderr
    if expected["exit"] == EXIT_BAD_INPUT:
        assert expected["expect"] in error_line(r)
        assert not out.exists() or not any(p.is_file() for p in out.rglob("*"))  # failed before writing
    else:
        views = [v.name for v in native.load_scene(case_dir(c), load_images=False).views]
        assert_outputs_complete_and_finite(native, out, views)


# --- Python module -------------------------------------------------------------------------------

@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_module_load_scene(native, c):
    if c["exit"] == 0:
        scene = native.load_scene(case_dir(c))
        assert len(scene.views) >= 1
        assert c["info_stdout"] in native.describe_scene(scene)
        assert len(native.load_scene(case_dir(c), load_images=False).views) == len(scene.views)
        return
    with pytest.raises(ValueError) as error:
        native.load_scene(case_dir(c))
    assert_names_file_and_problem(str(error.value), c)
    assert "\n" not in str(error.value)
    if c["pixels_only"]:  # a header-only load (Blender's Check Scene) does not decode pixels
        assert len(native.load_scene(case_dir(c), load_images=False).views) == 3
    else:
        with pytest.raises(ValueError) as error:
            native.load_scene(case_dir(c), load_images=False)
        assert_names_file_and_problem(str(error.value), c)


@pytest.mark.parametrize("c", LOADS, ids=[c["case"] for c in LOADS])
def test_module_decompose(native, c, tmp_path):
    scene = native.load_scene(case_dir(c))
    if c["decompose"]["exit"] == EXIT_BAD_INPUT:
        with pytest.raises(ValueError, match=c["decompose"]["expect"]):
            native.decompose(scene, str(tmp_path / "out"), rays_per_vertex=32)
        return
    report = native.decompose(scene, str(tmp_path / "out"), rays_per_vertex=32)
    assert all(math.isfinite(x) for x in report["sun"]["color"])
    assert_outputs_complete_and_finite(native, tmp_path / "out", [v.name for v in scene.views])


@pytest.mark.parametrize("name", ["exr_header_100000x100000/images/front.exr",
                                  "png_header_100000x100000/images/back.png"])
def test_huge_headers_are_refused_before_allocating(native, name):
    """read_image / read_channels have no camera to compare with: the header limit alone stops them."""
    for read in (native.read_image, native.read_channels):
        with pytest.raises(ValueError, match="image header claims 100000x100000 pixels"):
            read(os.path.join(BAD, name))


def test_the_asan_pass_runs_the_sanitized_cli_and_module(native):
    """scripts/test-asan.sh preloads libasan: then the CLI and the module must be the instrumented
    builds (build-asan/), or the pass would test the release code. Nothing to check otherwise."""
    if "libasan" not in os.environ.get("LD_PRELOAD", ""):
        return
    for path in (native.__file__, os.environ["SUNSHIFT_CLI"]):
        with open(path, "rb") as fh:
            assert b"__asan_init" in fh.read(), f"{path} is not built with ASan"
