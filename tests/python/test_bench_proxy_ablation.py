"""bench/proxy_ablation.py without Blender: its variants must be what they claim (one component of
degrade.LEVELS[2] at its L1 value, read from samples/generate/degrade.py itself), and its bookkeeping
(PLY header counts, f1_map zone totals, clear errors) must be right."""
import ast
import os
import subprocess
import sys

from conftest import SOURCE_DIR

sys.path.insert(0, os.path.join(SOURCE_DIR, "bench"))
import proxy_ablation as pa  # noqa: E402

BENCH = os.path.join(SOURCE_DIR, "bench", "proxy_ablation.py")


def degrade_levels():
    """degrade.LEVELS as literals (degrade.py imports bpy: parse it, do not import it)."""
    tree = ast.parse(open(os.path.join(SOURCE_DIR, "samples", "generate", "degrade.py")).read())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "LEVELS" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("degrade.py defines no LEVELS")


def norm(v):
    return tuple(v) if isinstance(v, (list, tuple)) else v


def test_single_component_variants_take_the_other_levels_value():
    levels = degrade_levels()
    for name, (level, patch, salt, _) in pa.VARIANTS.items():
        if level == 0 or not patch:
            continue
        for key, value in patch.items():
            assert key in levels[level], (name, key)
            assert norm(value) != norm(levels[level][key]), f"{name}: {key} patched to its own value"
        if name == "L2-sigma-0":
            assert patch == {"sigma": 0.0}
            continue
        other = 1 if level == 2 else 2  # L2 variants take L1's value, L1 variants L2's
        for key, value in patch.items():
            assert norm(value) == norm(levels[other][key]), f"{name}: {key}={value} is not L{other}'s {levels[other][key]}"
    # the baseline and the controls are unpatched
    assert pa.VARIANTS["L2"][1:3] == ({}, None)
    assert all(pa.VARIANTS[n][1] == {} and pa.VARIANTS[n][2] is not None for n in ("L2-redraw-1", "L2-redraw-2"))


def test_ply_counts_and_zone_totals(tmp_path):
    ply = tmp_path / "p.ply"
    ply.write_bytes(b"ply\nformat binary_little_endian 1.0\ncomment x\nelement vertex 7\nproperty float x\n"
                    b"element face 3\nproperty list uchar int vertex_indices\nend_header\n\x00\x01element face 99\n")
    assert pa.ply_counts(str(ply)) == (7, 3)
    cells = {"FA/thin": [1, 2, 10], "FA/r0": [3, 4, 10], "TERM/far": [5, 0, 10], "SUN/r1": [0, 6, 10]}
    assert pa.zone_totals(cells) == {"FA": [4, 6], "TERM": [5, 0], "SUN": [0, 6]}


def test_clear_errors(tmp_path):
    r = subprocess.run([sys.executable, BENCH, str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "no scene.json" in r.stderr, r.stderr
    r = subprocess.run([sys.executable, BENCH, os.path.join(SOURCE_DIR, "samples", "courtyard"), "--variants", "L9"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "unknown variant 'L9'" in r.stderr, r.stderr
