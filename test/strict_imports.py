"""A pytest plugin: under CI, a test skipped for a missing import fails the run.

The node tests call ``pytest.importorskip("rclpy")`` so that a user without the
ROS wheels can still run the rest; in CI (``CI`` set) the project's own files
install everything, so a missing module means the install broke, and a run that
skipped every node test must not pass. Registered by ``conftest.py``.
"""

from __future__ import annotations

import os

import pytest

_MISSING: list[str] = []


def _reason(report: pytest.CollectReport | pytest.TestReport) -> str:
    longrepr = report.longrepr
    return str(longrepr[-1]) if isinstance(longrepr, tuple) else str(longrepr)


def _note(report: pytest.CollectReport | pytest.TestReport) -> None:
    if report.skipped and "could not import" in _reason(report):
        _MISSING.append(f"{report.nodeid or report.fspath}: {_reason(report)}")


def pytest_collectreport(report: pytest.CollectReport) -> None:
    _note(report)


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    _note(report)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if os.environ.get("CI") and _MISSING:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            reporter.write_line("CI: tests were skipped for a missing module:", red=True)
            for line in _MISSING:
                reporter.write_line(f"  {line}", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
