"""The suite's own guard: with IRMARL_REQUIRE_EXTRAS=1 a skipped test fails the session."""

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

SKIPPING = """
import pytest

def test_runs():
    assert True

def test_needs_something():
    pytest.importorskip("irmarl_no_such_extra")
"""

SKIPPED_MODULE = """
import pytest

pytest.importorskip("irmarl_no_such_extra")

def test_never_collected():
    assert True
"""


@pytest.fixture
def suite(pytester):
    pytester.makeconftest((Path(__file__).parent / "conftest.py").read_text())
    return pytester


@pytest.mark.parametrize("source", [SKIPPING, SKIPPED_MODULE], ids=["skip in a test", "skipped module"])
def test_a_skip_fails_the_session_only_when_extras_are_required(suite, monkeypatch, source):
    suite.makepyfile(test_sample=source)
    monkeypatch.delenv("IRMARL_REQUIRE_EXTRAS", raising=False)
    assert suite.runpytest_subprocess("-q").ret in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED)
    monkeypatch.setenv("IRMARL_REQUIRE_EXTRAS", "1")
    result = suite.runpytest_subprocess("-q")
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    result.stdout.fnmatch_lines(["*skipped tests fail the session*", "*test_sample.py*irmarl_no_such_extra*"])


def test_no_skip_passes_with_extras_required(suite, monkeypatch):
    suite.makepyfile(test_sample="def test_runs():\n    assert True\n")
    monkeypatch.setenv("IRMARL_REQUIRE_EXTRAS", "1")
    assert suite.runpytest_subprocess("-q").ret == pytest.ExitCode.OK
