"""Process pools and BLAS threads: task order, worker failures, progress, the threadpoolctl fallback."""

from __future__ import annotations

import logging
import math
import sys

import pytest

from nao_gpdm import parallel
from nao_gpdm.parallel import Progress, one_blas_thread, run_tasks


def test_one_blas_thread_without_threadpoolctl_warns_once(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    # None in sys.modules makes ``import threadpoolctl`` raise ImportError.
    monkeypatch.setitem(sys.modules, "threadpoolctl", None)
    parallel._warn_without_threadpoolctl.cache_clear()
    ran = []
    with caplog.at_level(logging.WARNING, logger="nao_gpdm.parallel"):
        for _ in range(3):
            with one_blas_thread():
                ran.append(True)
    warnings = [r for r in caplog.records if "threadpoolctl is not installed" in r.getMessage()]
    assert len(warnings) == 1 and warnings[0].levelno == logging.WARNING
    assert ran == [True] * 3  # the block still runs, every time
    assert parallel.blas_threads() is None
    parallel._warn_without_threadpoolctl.cache_clear()


def test_one_blas_thread_with_threadpoolctl_limits_blas_silently(
    caplog: pytest.LogCaptureFixture,
) -> None:
    threadpoolctl = pytest.importorskip("threadpoolctl")
    with caplog.at_level(logging.WARNING, logger="nao_gpdm.parallel"), one_blas_thread():
        counts = [
            pool["num_threads"]
            for pool in threadpoolctl.threadpool_info()
            if pool["user_api"] == "blas"
        ]
    assert set(counts) <= {1}
    assert not caplog.records


def test_in_process_tasks_run_in_order_and_report_each_result() -> None:
    seen = []
    assert run_tasks(math.sqrt, [4.0, 9.0, 16.0], jobs=1, on_result=seen.append) == [2, 3, 4]
    assert seen == [2.0, 3.0, 4.0]
    # In this process an exception propagates as from a plain call.
    with pytest.raises(ValueError, match="math domain error"):
        run_tasks(math.sqrt, [4.0, -1.0], jobs=1, on_worker_error=lambda task, exc: None)


def test_pool_results_come_in_task_order_and_a_failure_becomes_a_result() -> None:
    seen = []
    results = run_tasks(
        math.sqrt,
        [4.0, -1.0, 9.0],
        jobs=2,
        on_result=seen.append,
        on_worker_error=lambda task, exc: f"{task}: {type(exc).__name__}",
    )
    assert results == [2.0, "-1.0: ValueError", 3.0]
    assert sorted(map(str, seen)) == sorted(map(str, results))  # each reported once
    # Without a handler the worker's exception is the caller's.
    with pytest.raises(ValueError, match="math domain error"):
        run_tasks(math.sqrt, [-1.0, 4.0], jobs=2)


@pytest.mark.parametrize("jobs", [0, -1, True, 1.5])
def test_jobs_must_be_a_positive_integer(jobs: object) -> None:
    with pytest.raises(ValueError, match="jobs must be a positive integer"):
        run_tasks(math.sqrt, [1.0], jobs=jobs)  # type: ignore[arg-type]


def test_progress_logs_a_count_and_an_eta_per_result(caplog: pytest.LogCaptureFixture) -> None:
    logger = logging.getLogger("test_parallel.progress")
    progress = Progress(2, lambda value: f"got {value}", logger)
    with caplog.at_level(logging.INFO, logger=logger.name):
        progress(1)
        progress(2)
    lines = [r.getMessage() for r in caplog.records]
    assert lines[0].startswith("[1/2] got 1; elapsed ") and ", ETA " in lines[0]
    assert lines[1].startswith("[2/2] got 2; elapsed ") and lines[1].endswith("ETA 0.0 s")
