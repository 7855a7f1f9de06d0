"""The shared error types (nao_gpdm.exceptions)."""

from __future__ import annotations

import pytest

from nao_gpdm.exceptions import DataError, NotFittedError, ParameterError


def test_parameter_errors_survive_a_process_pool() -> None:
    """Errors raised in a worker reach the parent by pickling."""
    import pickle

    from nao_gpdm.training import TrainingConfigError

    for error in (ParameterError("n_frames", "must be >= 3"), TrainingConfigError("seed", "bad")):
        back = pickle.loads(pickle.dumps(error))
        assert type(back) is type(error)
        assert (back.field, back.reason, str(back)) == (error.field, error.reason, str(error))


def test_every_estimator_raises_the_one_not_fitted_error() -> None:
    """One NotFittedError for the reductions, the GPDM and the baselines, as scikit-learn."""
    import numpy as np

    from nao_gpdm.baselines import RidgeARBaseline
    from nao_gpdm.gpdm import GPDM
    from nao_gpdm.reduction import make_reduction

    for call in (
        lambda: GPDM().predict_next_latent(np.zeros(3)),
        lambda: make_reduction("pca", n_components=3).transform(np.zeros((4, 5))),
        lambda: RidgeARBaseline().predict_next(np.zeros((4, 5))),
    ):
        with pytest.raises(NotFittedError):
            call()
    assert issubclass(NotFittedError, ValueError) and issubclass(NotFittedError, AttributeError)
    assert issubclass(ParameterError, ValueError) and issubclass(DataError, ValueError)
