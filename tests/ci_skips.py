"""In CI a skipped test is a failed test; on a user's clone a skip stays a skip with its reason.

Tests skip when something beside the repository is missing: the shared reference data
(``../shared``), g++ (the firmware's host build), Chromium and chromedriver (the browser tests),
openssl (TLS). A user's clone may lack them; CI must not, and a skip there would hide exactly
the checks that need them. CI runs ``.ci/run`` with ``CI=true``; then every skip, whatever
raised it (``pytest.skip``, a ``skipif`` marker, ``importorskip``), is reported as a failure
that says what was missing. The hook is registered in ``tests/conftest.py``.
"""

from __future__ import annotations

import os
from collections.abc import Generator, Mapping
from typing import Any

import pytest

CI_VALUES = frozenset({"true", "1", "yes"})


def in_ci(environ: Mapping[str, str] = os.environ) -> bool:
    """Whether the suite runs in CI (``CI`` set to true, 1 or yes, as CI services set it)."""
    return environ.get("CI", "").strip().lower() in CI_VALUES


def skip_reason(report: pytest.TestReport) -> str:
    longrepr: Any = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        return str(longrepr[2]).removeprefix("Skipped: ")
    return str(longrepr)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Generator[None, Any, None]:
    outcome = yield
    report: pytest.TestReport = outcome.get_result()
    if report.skipped and in_ci() and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        report.longrepr = (
            f"skipped in CI (CI={os.environ.get('CI')}), where nothing the tests need may be "
            f"missing: {skip_reason(report)}"
        )
