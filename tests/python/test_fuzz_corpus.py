"""The committed fuzz seed corpus (tests/fuzz/corpus/) is exactly what tests/fuzz/make_corpus.py
writes from the fixture scene and the bad-input cases, so a changed case reaches the fuzzers."""
import os
import runpy

from conftest import SOURCE_DIR


def files(root):
    out = {}
    for folder, _, names in os.walk(root):
        for name in names:
            path = os.path.join(folder, name)
            with open(path, "rb") as fh:
                out[os.path.relpath(path, root)] = fh.read()
    return out


def test_committed_corpus_is_what_make_corpus_writes(tmp_path):
    script = os.path.join(SOURCE_DIR, "tests", "fuzz", "make_corpus.py")
    runpy.run_path(script)["main"](str(tmp_path))
    written = files(tmp_path)
    assert {k.split(os.sep)[0] for k in written} == {"mesh", "colmap", "scene_json", "image"}
    assert len(written) >= 40
    assert written == files(os.path.join(SOURCE_DIR, "tests", "fuzz", "corpus"))
