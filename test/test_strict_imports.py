"""Under CI a missing optional module fails the run instead of skipping it silently."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

TEST_DIR = Path(__file__).resolve().parent

MODULE = """
import pytest

pytest.importorskip("nao_gpdm_no_such_module")


def test_never_runs():
    pass
"""


def _run(tmp_path: Path, ci: bool) -> subprocess.CompletedProcess:
    (tmp_path / "test_needs_missing.py").write_text(MODULE)
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    if ci:
        env["CI"] = "true"
    env["PYTHONPATH"] = os.pathsep.join([str(TEST_DIR), env.get("PYTHONPATH", "")])
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "strict_imports",
            "-p",
            "no:cacheprovider",
            str(tmp_path),
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_a_missing_module_skips_outside_ci(tmp_path: Path) -> None:
    result = _run(tmp_path, ci=False)
    # 5: pytest collected no test to run, which is what a skipped module leaves
    assert result.returncode == 5, result.stdout + result.stderr
    assert "1 skipped" in result.stdout


def test_a_missing_module_fails_the_run_under_ci(tmp_path: Path) -> None:
    result = _run(tmp_path, ci=True)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "skipped for a missing module" in result.stdout
    assert "nao_gpdm_no_such_module" in result.stdout
