"""pytest plugin: a skipped test fails the run. CI must never pass because a kind of test quietly
did not run (no Blender, no module): the README promises all three kinds execute."""
import pytest

_skipped = []


def pytest_runtest_logreport(report):
    if report.skipped:
        _skipped.append(report.nodeid)


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session, exitstatus):
    if _skipped and session.exitstatus == 0:
        print(f"\nno_skip_plugin: {len(_skipped)} test(s) skipped, failing the run: {_skipped}")
        session.exitstatus = 1
