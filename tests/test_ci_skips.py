"""A skip is a failure in CI (CI=true) and stays a skip with its reason elsewhere."""

from __future__ import annotations

import pytest

from tests.ci_skips import in_ci

pytest_plugins = ["pytester"]

SKIPPING = """
import pytest

def test_needs_the_shared_folder():
    pytest.skip("reference data folder ../shared/reference is absent")

@pytest.mark.skipif(True, reason="chromium is not installed")
def test_needs_chromium():
    pass

def test_runs():
    assert True
"""


@pytest.fixture
def suite(pytester: pytest.Pytester) -> pytest.Pytester:
    pytester.makeconftest("from tests.ci_skips import pytest_runtest_makereport  # noqa: F401")
    pytester.makepyfile(test_skipping=SKIPPING)
    return pytester


def test_in_ci_every_skip_fails_and_says_what_is_missing(suite, monkeypatch):
    monkeypatch.setenv("CI", "true")
    result = suite.runpytest("-rA")
    # A skip in the call fails the test; a skipif marker (evaluated at set-up) errors it.
    result.assert_outcomes(passed=1, failed=1, errors=1)
    assert result.ret != 0
    result.stdout.fnmatch_lines(["*skipped in CI*../shared/reference is absent*"])
    result.stdout.fnmatch_lines(["*skipped in CI*chromium is not installed*"])


def test_on_a_users_clone_a_skip_stays_a_skip_with_its_reason(suite, monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    result = suite.runpytest("-rs")
    result.assert_outcomes(passed=1, skipped=2)
    result.stdout.fnmatch_lines(["*../shared/reference is absent*", "*chromium is not installed*"])


@pytest.mark.parametrize(
    ("value", "expected"),
    [("true", True), ("TRUE", True), ("1", True), ("yes", True), ("", False), ("false", False)],
)
def test_ci_is_recognised_from_the_environment(value, expected):
    assert in_ci({"CI": value}) is expected
    assert in_ci({}) is False
