"""Simple predictors a GPDM has to beat, and the prediction-error protocol.

Both baselines follow scikit-learn conventions: parameters in ``__init__``,
learned state with a trailing underscore, ``fit`` returns ``self``. Training data
is one ``N x M`` pose array or a list of them; frames are only paired inside a
sequence.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nao_gpdm.metrics import as_sequences, rmse

__all__ = ["LastPoseBaseline", "LinearARBaseline", "evaluate_kstep", "evaluate_onestep"]

FloatArray = NDArray[np.float64]


def _check_steps(k: int) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be a positive integer number of frames, got {k!r}")
    return int(k)


class _PoseBaseline:
    """Shared input handling: poses are ``N x M`` (or one pose of length ``M``)."""

    n_features_in_: int

    def _check_fitted(self) -> None:
        if not hasattr(self, "n_features_in_"):
            raise RuntimeError(f"{type(self).__name__} is not fitted; call fit() first")

    def _as_poses(self, poses: ArrayLike) -> tuple[FloatArray, bool]:
        self._check_fitted()
        array = np.asarray(poses, dtype=float)
        single = array.ndim == 1
        if single:
            array = array[None, :]
        if array.ndim != 2 or array.shape[1] != self.n_features_in_:
            raise ValueError(
                f"poses must be N x {self.n_features_in_} (or one pose of that length), "
                f"got shape {np.shape(poses)}"
            )
        if not np.all(np.isfinite(array)):
            raise ValueError("poses contain NaN or infinite values")
        return array, single

    def predict_next(self, poses: ArrayLike) -> FloatArray:
        """Row ``t`` of the result predicts the frame after row ``t``."""
        return self.predict_ahead(poses, 1)

    def predict_ahead(self, poses: ArrayLike, k: int) -> FloatArray:  # pragma: no cover
        raise NotImplementedError


class LastPoseBaseline(_PoseBaseline):
    """Predict that the robot stays where it is: frame ``t + k`` = frame ``t``."""

    def fit(self, sequences: ArrayLike | Sequence[ArrayLike]) -> LastPoseBaseline:
        """Record the joint count; there is nothing else to learn."""
        self.n_features_in_ = as_sequences(sequences, "sequences")[0].shape[1]
        return self

    def predict_ahead(self, poses: ArrayLike, k: int) -> FloatArray:
        """Row ``t`` of the result predicts frame ``t + k``: a copy of row ``t``."""
        _check_steps(k)
        array, single = self._as_poses(poses)
        return array[0].copy() if single else array.copy()


class LinearARBaseline(_PoseBaseline):
    """Linear dynamics in a PCA subspace: ``z_{t+1} = A z_t + b``.

    ``z`` are the coordinates of the centred, unscaled poses on their first
    ``n_components`` principal axes (numpy SVD); ``A`` and ``b`` are fitted by
    least squares on consecutive frames inside each sequence. Predictions are
    mapped back to joint space, so the part of a pose outside the subspace is lost.
    """

    def __init__(self, n_components: int = 3) -> None:
        self.n_components = n_components

    def fit(self, sequences: ArrayLike | Sequence[ArrayLike]) -> LinearARBaseline:
        """Fit the PCA on all frames and the AR(1) map on within-sequence pairs."""
        seqs = as_sequences(sequences, "sequences")
        frames = np.concatenate(seqs)
        n_joints = frames.shape[1]
        d = self.n_components
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or not 1 <= d <= n_joints:
            raise ValueError(f"n_components must be an integer in [1, {n_joints}], got {d!r}")
        n_pairs = sum(max(len(s) - 1, 0) for s in seqs)
        if n_pairs < d + 1:
            raise ValueError(
                f"need at least {d + 1} consecutive-frame pairs to fit A and b, got {n_pairs}"
            )
        mean = frames.mean(axis=0)
        _, singular_values, vt = np.linalg.svd(frames - mean, full_matrices=False)
        components = vt[:d]
        # Deterministic signs: the largest-magnitude loading of each axis is positive.
        signs = np.sign(components[np.arange(d), np.argmax(np.abs(components), axis=1)])
        components = components * signs[:, None]

        latent = [(s - mean) @ components.T for s in seqs]
        current = np.concatenate([z[:-1] for z in latent])
        following = np.concatenate([z[1:] for z in latent])
        design = np.hstack([current, np.ones((len(current), 1))])
        solution, *_ = np.linalg.lstsq(design, following, rcond=None)

        self.mean_ = mean
        self.components_ = components
        self.singular_values_ = singular_values[:d]
        self.transition_ = solution[:d].T
        self.offset_ = solution[d]
        self.n_features_in_ = n_joints
        return self

    def transform(self, poses: ArrayLike) -> FloatArray:
        """PCA coordinates ``z`` of poses (``N x n_components``)."""
        array, single = self._as_poses(poses)
        latent = (array - self.mean_) @ self.components_.T
        return latent[0] if single else latent

    def predict_ahead(self, poses: ArrayLike, k: int) -> FloatArray:
        """Row ``t`` of the result predicts frame ``t + k``: ``k`` AR steps from row ``t``."""
        steps = _check_steps(k)
        array, single = self._as_poses(poses)
        latent = (array - self.mean_) @ self.components_.T
        for _ in range(steps):
            latent = latent @ self.transition_.T + self.offset_
        predicted = self.mean_ + latent @ self.components_
        return predicted[0] if single else predicted


def _held_out(poses: ArrayLike | Sequence[ArrayLike]) -> list[FloatArray]:
    return as_sequences(poses, "poses")


def evaluate_kstep(
    predict_ahead: Callable[[FloatArray, int], ArrayLike],
    poses: ArrayLike | Sequence[ArrayLike],
    k: int,
) -> float:
    """Joint-space RMSE of ``k``-step-ahead predictions over held-out poses.

    For each sequence ``P`` (``N x M``), ``predict_ahead(P[:N-k], k)`` is called
    once and must return an ``(N-k) x M`` array whose row ``t`` predicts
    ``P[t + k]`` using only ``P[:t + 1]`` (a stateful predictor may filter over
    the earlier rows; it must not look ahead). The squared errors against
    ``P[k:]`` are pooled over all sequences. Sequences with ``N <= k`` are skipped.
    """
    steps = _check_steps(k)
    predicted_parts, truth_parts = [], []
    for sequence in _held_out(poses):
        if len(sequence) <= steps:
            continue
        inputs = sequence[:-steps]
        predicted = np.asarray(predict_ahead(inputs, steps), dtype=float)
        if predicted.shape != inputs.shape:
            raise ValueError(f"predictor returned shape {predicted.shape}, expected {inputs.shape}")
        if not np.all(np.isfinite(predicted)):
            raise ValueError("predictor returned NaN or infinite poses")
        predicted_parts.append(predicted)
        truth_parts.append(sequence[steps:])
    if not predicted_parts:
        raise ValueError(f"no held-out sequence is longer than k={steps} frames")
    return rmse(np.concatenate(predicted_parts), np.concatenate(truth_parts))


def evaluate_onestep(
    predict_next: Callable[[FloatArray], ArrayLike],
    poses: ArrayLike | Sequence[ArrayLike],
) -> float:
    """Joint-space RMSE of one-step predictions: :func:`evaluate_kstep` with ``k = 1``.

    ``predict_next(P[:N-1])`` must return an ``(N-1) x M`` array whose row ``t``
    predicts ``P[t + 1]`` from ``P[:t + 1]``.
    """
    return evaluate_kstep(lambda inputs, _k: predict_next(inputs), poses, 1)
