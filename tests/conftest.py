"""Suite-wide settings: headless rendering, and no silent skips when the extras are required.

With ``IRMARL_REQUIRE_EXTRAS=1`` (``.ci/run`` sets it) every extra is installed, so a skipped test
means something is missing or broken: each skip (an ``importorskip`` at collection or a
``pytest.skip`` in a test) is listed and the session fails.
"""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REQUIRE_EXTRAS = os.environ.get("IRMARL_REQUIRE_EXTRAS") == "1"
_skipped: list[str] = []


def _note_skip(report) -> None:
    if REQUIRE_EXTRAS and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        _skipped.append(f"{report.nodeid}: {reason}")


def pytest_collectreport(report) -> None:
    _note_skip(report)


def pytest_runtest_logreport(report) -> None:
    _note_skip(report)


def pytest_terminal_summary(terminalreporter) -> None:
    if _skipped:
        terminalreporter.section("IRMARL_REQUIRE_EXTRAS=1: skipped tests fail the session", red=True)
        for line in _skipped:
            terminalreporter.write_line(line)


def pytest_sessionfinish(session, exitstatus) -> None:
    if _skipped and exitstatus in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED):
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
