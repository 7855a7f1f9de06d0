"""Shared fixtures: the real data in ``../shared`` and ROS environments on loopback."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DIR = REPO_ROOT.parent / "shared"

# Under CI a test skipped for a missing module (rclpy, mcap, ...) fails the run.
pytest_plugins = ["strict_imports"]


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``: real recordings nobody on the team wrote.

    On a user's machine it may be absent and the tests that need it skip; in CI
    (``CI`` set) it is always beside the clone, so its absence is a failure.
    """
    data = SHARED_DIR / "data"
    if not data.is_dir():
        if os.environ.get("CI"):
            pytest.fail(f"{data} is missing; CI must have ../shared beside the clone")
        pytest.skip(f"real data not available: {data} does not exist")
    return data


@pytest.fixture(autouse=True, scope="session")
def _one_blas_thread() -> Iterator[None]:
    """One BLAS thread in the test process and in every process it starts.

    The tests' fits are small and two test processes may share the 2 cores: with
    OpenBLAS's threads they ran 10-100x slower (measured). ``make test`` sets the
    variables already; this also covers a bare ``pytest``.
    """
    from threadpoolctl import threadpool_limits

    with pytest.MonkeyPatch.context() as patch, threadpool_limits(limits=1, user_api="blas"):
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            patch.setenv(name, "1")
        yield


@pytest.fixture(scope="session")
def tiny_walk():
    """400 frames of the synthetic walk, the 23 default joints (a numpy array)."""
    from nao_gpdm.joints import DEFAULT_JOINT_NAMES
    from nao_gpdm.synth import synthesize

    return synthesize("walk_forward", 400, 100.0, seed=0).select(DEFAULT_JOINT_NAMES)


@pytest.fixture(scope="session")
def tiny_model_path(tiny_walk, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small B-GPDM of ``tiny_walk[:200]`` saved as a model file (100 Hz)."""
    from nao_gpdm.gpdm import GPDM
    from nao_gpdm.joints import DEFAULT_JOINT_NAMES
    from nao_gpdm.model_io import save_model

    model = GPDM(n_outer=3, n_inner=5).fit(tiny_walk[:200], DEFAULT_JOINT_NAMES)
    return save_model(
        model, tmp_path_factory.mktemp("model") / "tiny.npz", metadata={"rate_hz": 100.0}
    )
