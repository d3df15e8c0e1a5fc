"""The committed fixture scene is what its generator writes: regenerating it into a temporary
folder gives the same files, byte for byte (so a change to the generator or to the native writers
that alters the fixture shows here, and the fixture can always be rebuilt)."""
import os
import sys

from conftest import FIXTURE_SCENE, SOURCE_DIR

sys.path.insert(0, os.path.join(SOURCE_DIR, "tests", "data"))
import make_fixture_scene  # noqa: E402


def files_below(root):
    return sorted(os.path.relpath(os.path.join(d, f), root) for d, _, names in os.walk(root) for f in names)


def test_regenerating_the_fixture_gives_the_committed_bytes(tmp_path):
    out = tmp_path / "fixture_scene"
    make_fixture_scene.main(str(out))
    committed, regenerated = files_below(FIXTURE_SCENE), files_below(out)
    assert regenerated == committed
    assert len(committed) > 20  # images, GT layers, relit GT, cameras, proxy, JSON
    differ = [f for f in committed if (out / f).read_bytes() != open(os.path.join(FIXTURE_SCENE, f), "rb").read()]
    assert not differ, f"regenerated fixture files differ from the committed ones: {differ}"
