"""bench/silhouette_bench.cc (geometry/silhouette_evidence.h, docs/labelling.md "Session 9"): its truth
check, its segment file and its bad-input errors, on the fixture scene."""
import json
import os
import re
import struct
import subprocess

import pytest

from conftest import FIXTURE_SCENE, SOURCE_DIR


@pytest.fixture(scope="module")
def bench():
    cli = os.environ.get("SUNSHIFT_CLI", os.path.join(SOURCE_DIR, "build", "bin", "sunshift"))
    path = os.path.join(os.path.dirname(cli), "silhouette_bench")
    assert os.path.exists(path), f"silhouette_bench not built at {path}"

    def run(*args):
        return subprocess.run([path, *map(str, args)], capture_output=True, text=True, timeout=300)
    return run


def read_segments(path):
    """WriteFreeSegmentsPly's layout: 2N float xyz vertices, N edges (int, int, float weight, int view)."""
    data = open(path, "rb").read()
    head, body = data.split(b"end_header\n", 1)
    n = int(re.search(rb"element edge (\d+)", head).group(1))
    assert int(re.search(rb"element vertex (\d+)", head).group(1)) == 2 * n
    assert len(body) == 2 * n * 12 + n * 16
    xyz = struct.unpack(f"<{6 * n}f", body[:24 * n])
    edges = [struct.unpack("<iifi", body[24 * n + 16 * k:24 * n + 16 * (k + 1)]) for k in range(n)]
    return xyz, edges


LOOSE = ("--min-b-views", "1", "--min-e-views", "1", "--match", "0.3", "--mismatch", "0.4")  # 3 views only


def fattened_proxy(native, path):
    """The fixture's proxy with its box (vertices 4-11, |x|, |y| <= 1, z <= 2) 1.3x wider and 0.4 m taller:
    the rim of the fat box is empty space the photos see through."""
    mesh = native.read_mesh(os.path.join(FIXTURE_SCENE, "proxy.ply"))
    verts = [list(map(float, v)) for v in mesh.vertices]
    assert len(verts) == 12 and max(abs(c) for v in verts[4:] for c in v[:2]) == 1.0
    for v in verts[4:]:
        v[0], v[1] = 1.3 * v[0], 1.3 * v[1]
        if v[2] > 1:
            v[2] = 2.4
    tris = [list(map(int, t)) for t in mesh.triangles]
    with open(path, "w") as f:
        f.write(f"ply\nformat ascii 1.0\nelement vertex {len(verts)}\nproperty float x\nproperty float y\n"
                f"property float z\nelement face {len(tris)}\nproperty list uchar int vertex_indices\nend_header\n")
        f.writelines("%r %r %r\n" % tuple(v) for v in verts)
        f.writelines("3 %d %d %d\n" % tuple(t) for t in tris)
    return path


def test_an_exact_proxy_has_no_see_through_a_fattened_one_has(bench, native, tmp_path):
    proxy = os.path.join(FIXTURE_SCENE, "proxy.ply")
    r = bench(FIXTURE_SCENE, "--truth", proxy, "--json", tmp_path / "exact.json", *LOOSE)
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp_path / "exact.json").read_text())
    assert d["parts"]["all"]["candidates"] > 0
    # The truth is the proxy itself: every candidate's ray meets true material at e, before its end.
    assert d["parts"]["all"]["true_see_through"] == 0 and d["parts"]["all"]["correct"] == 0

    fat = fattened_proxy(native, tmp_path / "fat.ply")
    seg, report = tmp_path / "seg.ply", tmp_path / "r.json"
    r = bench(FIXTURE_SCENE, "--proxy", fat, "--truth", proxy, "--segments", seg, "--json", report, *LOOSE)
    assert r.returncode == 0, r.stderr
    d = json.loads(report.read_text())
    assert d["parts"]["all"]["true_see_through"] > 100  # the fat box's rim
    assert d["parts"]["all"]["emitted"] >= 10
    assert d["parts"]["all"]["precision"] >= 0.9 and d["parts"]["all"]["harmful"] == 0
    xyz, edges = read_segments(seg)
    assert len(edges) == d["segments"] == d["parts"]["all"]["emitted"]
    assert all(v == v and abs(v) < 1e6 for v in xyz)
    assert all(0 < w <= 1 and 0 <= view < 3 and (a, b) == (2 * k, 2 * k + 1) for k, (a, b, w, view) in enumerate(edges))
    # Without --truth it only writes the segments: the same bytes.
    alone = tmp_path / "alone.ply"
    r = bench(FIXTURE_SCENE, "--proxy", fat, "--segments", alone, *LOOSE)
    assert r.returncode == 0, r.stderr
    assert alone.read_bytes() == seg.read_bytes()


def test_bad_inputs_are_named_errors_and_write_nothing(bench, tmp_path):
    seg = tmp_path / "seg.ply"
    r = bench(tmp_path / "nowhere", "--segments", seg)
    assert r.returncode == 1 and "nowhere" in r.stderr and not seg.exists()
    r = bench(FIXTURE_SCENE, "--truth", tmp_path / "missing.ply", "--segments", seg)
    assert r.returncode == 1 and "missing.ply" in r.stderr and not seg.exists()
    r = bench(FIXTURE_SCENE, "--segments", seg, "--match", "0.5", "--mismatch", "0.4")  # mismatch must exceed match
    assert r.returncode == 1 and "options out of range" in r.stderr and not seg.exists()
    r = bench(FIXTURE_SCENE)
    assert r.returncode == 1 and "usage" in r.stderr
