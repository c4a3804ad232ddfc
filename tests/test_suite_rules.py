"""The suite's own rules (tests/conftest.py): under CI a skip is a failure unless CI cannot meet it."""

import types

import conftest
import pytest


def _report(outcome, longrepr, **extra):
    return types.SimpleNamespace(outcome=outcome, longrepr=longrepr,
                                 skipped=outcome == "skipped", **extra)


def _through_hook(report, monkeypatch, ci):
    if ci:
        monkeypatch.setenv("CI", "true")
    else:
        monkeypatch.delenv("CI", raising=False)
    hook = conftest.pytest_runtest_makereport(item=None, call=None)
    next(hook)
    with pytest.raises(StopIteration):
        hook.send(types.SimpleNamespace(get_result=lambda: report))
    return report


@pytest.mark.parametrize("ci", [True, False])
def test_a_skip_fails_under_ci_and_stays_a_skip_elsewhere(monkeypatch, ci):
    r = _through_hook(_report("skipped", ("f.py", 3, "Skipped: no chromium on this machine")), monkeypatch, ci)
    assert r.outcome == ("failed" if ci else "skipped")
    if ci:
        assert "skipped under CI" in r.longrepr and "no chromium on this machine" in r.longrepr


def test_what_ci_cannot_meet_and_xfails_and_passes_are_left_alone(monkeypatch):
    reason = f"Skipped: {conftest.CI_CANNOT} needs a GPU"
    assert _through_hook(_report("skipped", ("f.py", 3, reason)), monkeypatch, True).outcome == "skipped"
    assert _through_hook(_report("skipped", "x", wasxfail="known"), monkeypatch, True).outcome == "skipped"
    assert _through_hook(_report("passed", None), monkeypatch, True).outcome == "passed"
