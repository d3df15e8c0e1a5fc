"""Data safety (DESIGN.md "Engineering rules"): inputs are never written; outputs appear under their
final names only when complete (written to a hidden temporary and renamed), so a run killed at any
moment leaves no half-written file behind a final name; a later run into the same folder works and
removes the temporaries killed runs left (RemoveStaleTemporaries: dead pids only)."""
import hashlib
import json
import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest

# WriteAtomically (native/src/io/atomic_file.cc): ".<stem>.tmp<pid>_<counter><ext>" beside the target.
TEMPORARY = re.compile(r"^\.(?P<stem>.+)\.tmp(?P<pid>\d+)_\d+(?P<ext>\.[^.]+)?$")


def snapshot(root):
    """Every file and folder under root: content digest, size, mode and modification time."""
    state = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = os.path.join(folder, name)
            st = os.stat(path)
            digest = None
            if os.path.isfile(path):
                with open(path, "rb") as fh:
                    digest = hashlib.sha256(fh.read()).hexdigest()
            state[os.path.relpath(path, root)] = (digest, st.st_size, st.st_mode, st.st_mtime_ns)
    return state


def split_outputs(out):
    """(final files, hidden temporaries) under out, as paths relative to out."""
    finals, temporaries = [], []
    for folder, _, files in os.walk(out):
        for name in files:
            rel = os.path.relpath(os.path.join(folder, name), out)
            if TEMPORARY.match(name):
                temporaries.append(rel)
            else:
                assert not name.startswith("."), f"hidden file that is not a temporary: {rel}"
                finals.append(rel)
    return sorted(finals), sorted(temporaries)


def assert_complete(native, path, reference):
    """A final-name file reads back whole; EXR and PLY outputs are byte-identical to an uninterrupted
    run's (decompose is deterministic), lighting.json (which holds timings) parses."""
    if path.endswith(".exr"):
        data, _ = native.read_channels(path)
        assert np.isfinite(data).all(), path
    elif path.endswith(".ply"):
        assert native.read_mesh(path).vertices.shape[0] > 0, path
    elif path.endswith(".json"):
        with open(path, encoding="utf-8") as fh:
            json.load(fh)
        return
    else:
        raise AssertionError(f"unexpected output {path}")
    with open(path, "rb") as fh, open(reference, "rb") as ref:
        assert fh.read() == ref.read(), f"{path} differs from the uninterrupted run's"


def cli_path():
    from conftest import SOURCE_DIR
    return os.environ.get("SUNSHIFT_CLI", os.path.join(SOURCE_DIR, "build", "bin", "sunshift"))


def test_inputs_are_never_written(cli, native, fixture_scene, tmp_path):
    before = snapshot(fixture_scene)
    out = tmp_path / "out"
    r = cli("-q", "decompose", fixture_scene, "-o", out)
    assert r.returncode == 0, r.stderr
    assert snapshot(fixture_scene) == before
    outputs = snapshot(out)
    r = cli("-q", "eval", fixture_scene, out, "--json", tmp_path / "report.json")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "report.json").read_text())
    assert snapshot(fixture_scene) == before
    assert snapshot(out) == outputs  # eval reads the decomposition, never rewrites it
    # The module does the same through the same pipeline.
    scene = native.load_scene(str(fixture_scene))
    native.describe_scene(scene)
    native.decompose(scene, str(tmp_path / "out_module"), rays_per_vertex=32)
    native.evaluate(scene, str(tmp_path / "out_module"))
    assert snapshot(fixture_scene) == before


def test_a_killed_run_leaves_no_partial_file_under_a_final_name(cli, native, fixture_scene, tmp_path):
    reference = tmp_path / "reference"
    start = time.monotonic()
    r = cli("-q", "decompose", fixture_scene, "-o", reference)
    total = time.monotonic() - start
    assert r.returncode == 0, r.stderr
    expected, leftovers = split_outputs(reference)
    assert leftovers == [] and len(expected) >= 8, (expected, leftovers)

    # Kill moments: during the computation (fractions of the run), then while the outputs are
    # being written: 0, 1, 2, 4 ... ms after the first file (temporary or final) appears. On a busy
    # machine a kill can miss the writes: more write-phase kills follow until three landed.
    write_delays = [ms / 1000.0 for ms in (0, 1, 2, 3, 5, 8, 12, 18, 27, 40, 60, 90)]
    moments = [("run", f) for f in (0.05, 0.3, 0.6)] + [("write", d) for d in write_delays]
    moments += [("write", write_delays[k % 8]) for k in range(24)] + [("end", None)]
    runs = []
    for k, (phase, delay) in enumerate(moments):
        if phase == "write" and k >= 15 and sum(1 for r in runs if r[2] and 0 < r[3] < len(expected)) >= 3:
            continue
        out = tmp_path / f"out{k}"
        proc = subprocess.Popen([cli_path(), "-q", "decompose", str(fixture_scene), "-o", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        if phase == "run":
            deadline = time.monotonic() + delay * total
        elif phase == "write":
            deadline = None
            while proc.poll() is None and deadline is None:
                if any(files for _, _, files in os.walk(out)):
                    deadline = time.monotonic() + delay
        else:
            deadline = float("inf")
        while proc.poll() is None and deadline is not None and time.monotonic() < deadline:
            time.sleep(0.0005)
        killed = proc.poll() is None
        if killed:
            proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=120)
        stderr = proc.stderr.read().decode()
        proc.stderr.close()
        if killed and proc.returncode == 0:
            killed = False  # it finished between the poll and the signal: a completed run
        assert proc.returncode == (-signal.SIGKILL if killed else 0), stderr
        finals, temporaries = split_outputs(out) if out.exists() else ([], [])
        for rel in finals:
            assert rel in expected, rel
            assert_complete(native, str(out / rel), str(reference / rel))
        if not killed:
            assert finals == expected and temporaries == []
        runs.append((phase, delay, killed, len(finals), len(temporaries)))
    print("(phase, delay, killed, final files, temporaries):", runs)
    killed_while_writing = [r for r in runs if r[2] and 0 < r[3] < len(expected)]
    assert len(killed_while_writing) >= 3, runs  # the kills did land among the writes
    assert not runs[-1][2], runs  # the last one ran to the end


def test_a_later_run_removes_stale_temporaries_and_keeps_live_ones(cli, native, fixture_scene, tmp_path):
    """A killed run leaves hidden temporaries (".<stem>.tmp<pid>_<n><ext>"). Policy
    (RemoveStaleTemporaries, native/src/io/atomic_file.cc): the next run removes, in every folder it
    writes, the temporaries of processes that no longer exist; temporaries of a live process (a
    concurrent run) and every other file stay; nothing reads a temporary as an output."""
    out = tmp_path / "out"
    r = cli("-q", "decompose", fixture_scene, "-o", out)
    assert r.returncode == 0, r.stderr
    reference = tmp_path / "reference"
    os.rename(out, reference)
    # What SIGKILL in the middle of writing leaves: half a file under the temporary name of a dead
    # process, and a final file from an older run.
    dead_pid = 2 ** 22 + 1  # above pid_max's default: no such process
    (out / "layers").mkdir(parents=True)
    half = (reference / "layers" / "front.exr").read_bytes()
    stale = out / "layers" / f".front.tmp{dead_pid}_0.exr"
    stale.write_bytes(half[: len(half) // 2])
    stale_top = out / f".lighting.tmp{dead_pid}_7.json"
    stale_top.write_text("{ half")
    (out / "layers" / "side.exr").write_bytes(b"an older, different output")
    live = out / "layers" / f".back.tmp{os.getpid()}_3.exr"  # this test process: alive
    live.write_bytes(b"a concurrent writer's unfinished file")
    others = [out / "layers" / f".front.tmpX{dead_pid}_0.exr", out / "notes.txt"]
    for path in others:
        path.write_text("not Sunshift's temporary")
    r = cli("-q", "decompose", fixture_scene, "-o", out)
    assert r.returncode == 0, r.stderr
    assert not stale.exists() and not stale_top.exists()
    assert live.read_bytes() == b"a concurrent writer's unfinished file"
    for path in others:
        assert path.read_text() == "not Sunshift's temporary"
        path.unlink()
    live.unlink()
    finals, temporaries = split_outputs(out)
    expected, _ = split_outputs(reference)
    assert finals == expected and temporaries == []
    for rel in finals:
        assert_complete(native, str(out / rel), str(reference / rel))


def test_a_killed_run_leaves_only_temporaries_the_next_run_removes(cli, native, fixture_scene, tmp_path):
    """A real SIGKILL while the outputs are written, then a second run into the same folder: every
    temporary the first left is gone, every output is complete."""
    reference = tmp_path / "reference"
    r = cli("-q", "decompose", fixture_scene, "-o", reference)
    assert r.returncode == 0, r.stderr
    expected, _ = split_outputs(reference)
    left = []
    for attempt in range(40):
        out = tmp_path / f"out{attempt}"
        proc = subprocess.Popen([cli_path(), "-q", "decompose", str(fixture_scene), "-o", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while proc.poll() is None:
            _, temporaries = split_outputs(out) if out.exists() else ([], [])
            if temporaries:  # a write is under way: kill it there
                proc.send_signal(signal.SIGKILL)
                break
        proc.wait(timeout=120)
        if proc.returncode == -signal.SIGKILL:
            _, left = split_outputs(out)
            if left:
                break
    assert left, "no kill landed while a temporary existed in 40 runs"
    r = cli("-q", "decompose", fixture_scene, "-o", out)
    assert r.returncode == 0, r.stderr
    finals, temporaries = split_outputs(out)
    assert temporaries == [], (left, temporaries)
    assert finals == expected
    for rel in finals:
        assert_complete(native, str(out / rel), str(reference / rel))
