"""Dimensionality reductions that initialise the GPDM latent space (paper §4.1-4.2, §5.2).

scikit-learn style: parameters are stored unchanged by ``__init__`` and checked
by ``fit``; learned state ends in an underscore; ``fit`` returns ``self``.
Every reduction normalises the poses first (:class:`Standardizer`, METHOD.md §2)
and can be written to / read from a plain ``{"params": json, "arrays": ndarrays}``
dictionary (:meth:`Reduction.to_dict`, :meth:`Reduction.from_dict`), so model
files need no pickle.

Eigenvalue conventions:

- :class:`PCA` eigenvalues are those of the sample covariance with the unbiased
  ``N - 1`` denominator, so they equal scikit-learn's ``PCA.explained_variance_``.
- :class:`KernelPCA` eigenvalues are those of the double-centred Gram matrix
  itself (no ``1/N``), as in scikit-learn's ``KernelPCA.eigenvalues_``; for the
  linear kernel they are ``N - 1`` times the PCA eigenvalues.
- In both, eigenvalues within ``N * eps * max|lambda|`` of zero are rounding
  noise of the eigensolver and are stored as exactly 0; anything more negative
  is a genuine negative eigenvalue of an indefinite kernel and is reported.
- Cumulative contribution rate of the first m components:
  ``sum(max(lambda[:m], 0)) / sum(lambda[lambda > 0])``; negative eigenvalues
  enter neither sum, so the rates are monotone and reach 1.
"""

from __future__ import annotations

import inspect
from numbers import Integral, Real
from typing import Any, ClassVar

import numpy as np
from scipy.linalg import eigh
from scipy.optimize import minimize

from nao_gpdm.base import ParamsMixin
from nao_gpdm.exceptions import NotFittedError, ParameterError
from nao_gpdm.kernels import KERNEL_NAMES, PoseKernel, make_kernel

__all__ = [
    "PCA",
    "REDUCTION_NAMES",
    "AutoEncoder",
    "KernelPCA",
    "NotFittedError",
    "Reduction",
    "ReductionParameterError",
    "Standardizer",
    "autoencoder_loss",
    "make_reduction",
]

REDUCTION_NAMES: tuple[str, ...] = (
    "pca",
    "autoencoder",
    "linear",
    "polynomial",
    "tanh",
    "rbf",
    "rbf_ht_a",
    "rbf_ht_b",
)


class ReductionParameterError(ParameterError):
    """A reduction parameter (``n_components``, ``standardize``, ...) is invalid."""


def _check_poses(Y: Any, what: str = "Y") -> np.ndarray:
    try:
        poses = np.asarray(Y, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be a numeric array: {exc}") from exc
    if poses.ndim != 2:
        raise ValueError(f"{what} must be 2-D (frames x joints), got shape {poses.shape}")
    if poses.shape[0] == 0 or poses.shape[1] == 0:
        raise ValueError(f"{what} is empty (shape {poses.shape})")
    if not np.all(np.isfinite(poses)):
        bad = np.argwhere(~np.isfinite(poses))[0]
        raise ValueError(
            f"{what} contains NaN or inf (first at frame {bad[0]}, joint column {bad[1]})"
        )
    return poses


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise ReductionParameterError(name, f"must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ReductionParameterError(name, f"must be True or False, got {value!r}")
    return bool(value)


def _check_n_components(n_components: Any, n_samples: int, n_features: int | None) -> int:
    d = _check_int("n_components", n_components, 1)
    # Centred data of N frames spans at most N - 1 directions.
    if n_samples <= d:
        raise ValueError(f"need more frames than n_components={d}, got {n_samples} frames")
    if n_features is not None and d > n_features:
        raise ValueError(f"n_components={d} exceeds the number of joints ({n_features})")
    return d


def _snap_zero(eigenvalues: np.ndarray, n: int) -> np.ndarray:
    tol = n * np.finfo(float).eps * float(np.max(np.abs(eigenvalues)))
    snapped = eigenvalues.copy()
    snapped[np.abs(snapped) <= tol] = 0.0
    return snapped


def _fix_signs(vectors: np.ndarray) -> np.ndarray:
    """Flip each column so that its largest-magnitude entry is positive."""
    rows = np.argmax(np.abs(vectors), axis=0)
    signs = np.sign(vectors[rows, np.arange(vectors.shape[1])])
    signs[signs == 0] = 1.0
    return vectors * signs


def _check_leading(eigenvalues: np.ndarray, d: int, what: str) -> None:
    n_positive = int(np.sum(eigenvalues > 0))
    if n_positive < d:
        raise ValueError(
            f"{what}: component {n_positive + 1} of {d} has eigenvalue "
            f"{eigenvalues[n_positive]:.3g} <= 0 (only {n_positive} positive eigenvalues); "
            "use fewer components or another kernel"
        )


def _cumulative_rates(eigenvalues: np.ndarray, max_dim: int) -> np.ndarray:
    max_dim = _check_int("max_dim", max_dim, 1)
    positive = np.maximum(eigenvalues, 0.0)
    return np.cumsum(positive[:max_dim]) / positive.sum()


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars turned into Python ones, so that json accepts it."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value.item() if isinstance(value, np.generic) else value


class Reduction(ParamsMixin):
    """Base class: parameter handling, validation and (de)serialisation."""

    _type: ClassVar[str] = ""
    _fitted_attribute: ClassVar[str] = "n_features_in_"
    n_features_in_: int

    def fit(self, Y: Any) -> Reduction:
        raise NotImplementedError

    def transform(self, Y: Any) -> np.ndarray:
        raise NotImplementedError

    def fit_transform(self, Y: Any) -> np.ndarray:
        """Fit on ``Y`` and return its low-dimensional coordinates."""
        return self.fit(Y).transform(Y)

    def _check_fitted(self) -> None:
        if not hasattr(self, self._fitted_attribute):
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet; call fit(Y)")

    def _check_features(self, Y: Any, what: str = "Y") -> np.ndarray:
        self._check_fitted()
        poses = _check_poses(Y, what)
        if poses.shape[1] != self.n_features_in_:
            raise ValueError(
                f"{what} has {poses.shape[1]} joints but {type(self).__name__} was fitted on "
                f"{self.n_features_in_}"
            )
        return poses

    def to_dict(self) -> dict[str, Any]:
        """Learned state as ``{"params": <JSON-able>, "arrays": {name: ndarray}}``."""
        self._check_fitted()
        state, arrays = self._get_state()
        params = {"type": self._type, "init": _plain(self.get_params()), "state": _plain(state)}
        return {
            "params": params,
            "arrays": {k: np.array(v, dtype=float) for k, v in arrays.items()},
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Reduction:
        """Rebuild a fitted reduction from :meth:`to_dict` output (base class dispatches)."""
        try:
            params, arrays = data["params"], data["arrays"]
            kind, init, state = params["type"], params["init"], params["state"]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"not a reduction description: missing {exc}") from exc
        target = _REDUCTION_TYPES.get(kind)
        if target is None:
            raise ValueError(
                f"unknown reduction type {kind!r}; expected {sorted(_REDUCTION_TYPES)}"
            )
        if cls is not Reduction and target is not cls:
            raise ValueError(f"description is of a {kind!r}, not a {cls._type!r}")
        reduction = target(**init)
        try:
            reduction._set_state(state, {k: np.asarray(v, dtype=float) for k, v in arrays.items()})
        except KeyError as exc:
            raise ValueError(f"{kind} description lacks {exc}") from exc
        return reduction

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        raise NotImplementedError

    def _set_state(self, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        raise NotImplementedError

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


class Standardizer(Reduction):
    """Per-joint centring and z-score (population std).

    A joint whose standard deviation is below ``min_std`` (rad) does not move in
    the motion: it is centred and not scaled (``scale_ = 1``). With
    ``scale=False`` every joint is only centred. ``scale_floor`` (rad) is the least
    scale a joint is divided by: a joint that holds still within a few encoder counts
    (12-bit: 0.0015 rad a count) keeps its small size instead of being scaled up to
    weigh like motion (METHOD.md §2, the product's normalisation); 0 is the plain
    z-score of the paper.
    """

    _type = "standardizer"
    mean_: np.ndarray
    scale_: np.ndarray

    def __init__(self, scale: bool = True, min_std: float = 1e-8, scale_floor: float = 0.0) -> None:
        self.scale = scale
        self.min_std = min_std
        self.scale_floor = scale_floor

    def fit(self, Y: Any) -> Standardizer:
        scale = _check_bool("scale", self.scale)
        min_std = self.min_std
        if isinstance(min_std, bool) or not isinstance(min_std, Real) or not min_std >= 0:
            raise ReductionParameterError(
                "min_std", f"must be a finite number >= 0, got {self.min_std!r}"
            )
        floor = self.scale_floor
        if isinstance(floor, bool) or not isinstance(floor, Real) or not 0 <= floor < np.inf:
            raise ReductionParameterError(
                "scale_floor", f"must be a finite number >= 0, got {self.scale_floor!r}"
            )
        poses = _check_poses(Y)
        self.mean_ = poses.mean(axis=0)
        std = poses.std(axis=0)
        self.scale_ = np.where(scale & (std >= min_std), np.maximum(std, floor), 1.0)
        self.n_features_in_ = poses.shape[1]
        return self

    def transform(self, Y: Any) -> np.ndarray:
        """Normalised poses ``(Y - mean_) / scale_``."""
        return (self._check_features(Y) - self.mean_) / self.scale_

    def inverse_transform(self, Z: Any) -> np.ndarray:
        """Joint angles from normalised poses."""
        return self._check_features(Z, "Z") * self.scale_ + self.mean_

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        return {}, {"mean": self.mean_, "scale": self.scale_}

    def _set_state(self, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        mean, scale = arrays["mean"].ravel(), arrays["scale"].ravel()
        if mean.shape != scale.shape or not (np.all(np.isfinite(mean)) and np.all(scale > 0)):
            raise ValueError("standardizer mean/scale must be finite, equally long, scale > 0")
        self.mean_, self.scale_, self.n_features_in_ = mean, scale, mean.size


class _Normalising(Reduction):
    """A reduction that works on :class:`Standardizer`-normalised poses."""

    standardize: bool | float
    standardizer_: Standardizer

    def _make_standardizer(self) -> Standardizer:
        """``standardize``: True z-scores each joint, False only centres it, a number
        z-scores with that floor on each joint's scale (rad; see :class:`Standardizer`)."""
        value = self.standardize
        if isinstance(value, bool | np.bool_):
            return Standardizer(scale=bool(value))
        if isinstance(value, Real) and 0 < value < np.inf:
            return Standardizer(scale=True, scale_floor=float(value))
        raise ReductionParameterError(
            "standardize",
            f"must be True, False or a scale floor in rad (> 0), got {value!r}",
        )

    def _fit_standardizer(self, poses: np.ndarray) -> tuple[Standardizer, np.ndarray]:
        # Not stored until the whole fit succeeds, so a failed fit leaves no half state.
        standardizer = self._make_standardizer()
        return standardizer, standardizer.fit_transform(poses)

    def _set_standardizer(self, standardizer: Standardizer) -> None:
        self.standardizer_ = standardizer
        self.n_features_in_ = standardizer.n_features_in_

    def _normalise(self, Y: Any) -> np.ndarray:
        poses = self._check_features(Y)
        return self.standardizer_.transform(poses)

    def _standardizer_arrays(self) -> dict[str, np.ndarray]:
        return {"mean": self.standardizer_.mean_, "scale": self.standardizer_.scale_}

    def _restore_standardizer(self, arrays: dict[str, np.ndarray]) -> None:
        self.standardizer_ = self._make_standardizer()
        self.standardizer_._set_state({}, arrays)
        self.n_features_in_ = self.standardizer_.n_features_in_


class PCA(_Normalising):
    """Paper Algorithm 1: eigenvectors of the covariance of the normalised poses.

    ``X = Y_norm @ components_.T``; each component's largest-magnitude entry is
    positive. ``eigenvalues_`` holds all M covariance eigenvalues, descending.
    """

    _type = "pca"

    def __init__(self, n_components: int = 3, standardize: bool | float = True) -> None:
        self.n_components = n_components
        self.standardize = standardize

    def fit(self, Y: Any) -> PCA:
        poses = _check_poses(Y)
        d = _check_n_components(self.n_components, *poses.shape)
        standardizer, normalised = self._fit_standardizer(poses)
        covariance = normalised.T @ normalised / (poses.shape[0] - 1)
        eigenvalues, vectors = eigh(covariance)
        order = np.argsort(eigenvalues)[::-1]
        eigenvalues = _snap_zero(eigenvalues[order], poses.shape[1])
        _check_leading(eigenvalues, d, "PCA")
        self.eigenvalues_ = eigenvalues
        self.components_ = _fix_signs(vectors[:, order[:d]]).T
        self.negative_eigenvalues_ = eigenvalues[eigenvalues < 0]
        self._set_standardizer(standardizer)
        return self

    def transform(self, Y: Any) -> np.ndarray:
        """Latent coordinates (N x n_components)."""
        return self._normalise(Y) @ self.components_.T

    def inverse_transform(self, X: Any) -> np.ndarray:
        """Joint angles reconstructed from latent coordinates."""
        self._check_fitted()
        latent = _check_poses(X, "X")
        if latent.shape[1] != self.components_.shape[0]:
            raise ValueError(
                f"X has {latent.shape[1]} columns, expected {self.components_.shape[0]}"
            )
        return self.standardizer_.inverse_transform(latent @ self.components_)

    def contribution_rates(self, max_dim: int = 6) -> np.ndarray:
        """Cumulative contribution rates of 1..max_dim components (fewer if M < max_dim)."""
        self._check_fitted()
        return _cumulative_rates(self.eigenvalues_, max_dim)

    def contribution_report(self, max_dim: int = 6) -> dict[str, Any]:
        """Same keys as :meth:`KernelPCA.contribution_report`."""
        self._check_fitted()
        return _report(self.eigenvalues_, max_dim)

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        arrays = {"components": self.components_, "eigenvalues": self.eigenvalues_}
        return {}, {**self._standardizer_arrays(), **arrays}

    def _set_state(self, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        self._restore_standardizer(arrays)
        self.components_ = np.atleast_2d(arrays["components"])
        self.eigenvalues_ = arrays["eigenvalues"].ravel()
        self.negative_eigenvalues_ = self.eigenvalues_[self.eigenvalues_ < 0]
        if self.components_.shape[1] != self.n_features_in_:
            raise ValueError("PCA components do not match the standardizer's joint count")


def _report(eigenvalues: np.ndarray, max_dim: int) -> dict[str, Any]:
    negative = eigenvalues[eigenvalues < 0]
    positive_sum = float(eigenvalues[eigenvalues > 0].sum())
    return {
        "rates": [float(r) for r in _cumulative_rates(eigenvalues, max_dim)],
        "n_positive": int(np.sum(eigenvalues > 0)),
        "n_negative": int(negative.size),
        "most_negative": float(negative.min()) if negative.size else 0.0,
        "negative_to_positive": float(np.abs(negative).sum() / positive_sum),
    }


class KernelPCA(_Normalising):
    """Paper Algorithm 2: eigen-decomposition of the double-centred Gram matrix.

    ``kernel`` is a name from :data:`nao_gpdm.kernels.KERNEL_NAMES` and
    ``kernel_params`` its parameters; data-dependent defaults are resolved on
    the normalised training poses and the concrete kernel is ``kernel_``.
    Training projections are ``A[:, :d] * sqrt(lambda[:d])`` (scikit-learn's
    convention); new poses go through the centred cross-kernel.
    """

    _type = "kernel_pca"

    def __init__(
        self,
        n_components: int = 3,
        kernel: str = "rbf",
        kernel_params: dict[str, Any] | None = None,
        standardize: bool | float = True,
    ) -> None:
        self.n_components = n_components
        self.kernel = kernel
        self.kernel_params = kernel_params
        self.standardize = standardize

    def _make_kernel(self) -> PoseKernel:
        if not isinstance(self.kernel, str) or self.kernel not in KERNEL_NAMES:
            raise ReductionParameterError(
                "kernel", f"unknown kernel {self.kernel!r}; expected one of {KERNEL_NAMES}"
            )
        if self.kernel_params is not None and not isinstance(self.kernel_params, dict):
            raise ReductionParameterError(
                "kernel_params", f"must be a dict or None, got {self.kernel_params!r}"
            )
        return make_kernel(self.kernel, **(self.kernel_params or {}))

    def fit(self, Y: Any) -> KernelPCA:
        self._fit_training(Y)
        return self

    def fit_transform(self, Y: Any) -> np.ndarray:
        """Fit and return the training projections ``A[:, :d] * sqrt(lambda[:d])``."""
        return self._fit_training(Y)

    def _fit_training(self, Y: Any) -> np.ndarray:
        poses = _check_poses(Y)
        n = poses.shape[0]
        d = _check_n_components(self.n_components, n, None)
        kernel = self._make_kernel()
        standardizer, normalised = self._fit_standardizer(poses)
        kernel = kernel.resolve(normalised)
        gram = kernel(normalised)
        column_means = gram.mean(axis=0)
        total_mean = float(column_means.mean())
        centred = gram - column_means[None, :] - column_means[:, None] + total_mean
        eigenvalues, vectors = eigh(centred)
        order = np.argsort(eigenvalues)[::-1]
        eigenvalues = _snap_zero(eigenvalues[order], n)
        _check_leading(eigenvalues, d, f"kernel PCA with the {kernel.name} kernel")
        self.kernel_ = kernel
        self.eigenvalues_ = eigenvalues
        self.eigenvectors_ = _fix_signs(vectors[:, order[:d]])
        self.negative_eigenvalues_ = eigenvalues[eigenvalues < 0]
        self.training_poses_ = normalised
        self.gram_column_means_ = column_means
        self.gram_mean_ = total_mean
        self._set_standardizer(standardizer)
        return self.eigenvectors_ * np.sqrt(eigenvalues[:d])

    def transform(self, Y: Any) -> np.ndarray:
        """Project poses through the centred cross-kernel with the training poses."""
        normalised = self._normalise(Y)
        cross = self.kernel_(normalised, self.training_poses_)
        centred = (
            cross
            - cross.mean(axis=1, keepdims=True)
            - self.gram_column_means_[None, :]
            + self.gram_mean_
        )
        d = self.eigenvectors_.shape[1]
        return centred @ (self.eigenvectors_ / np.sqrt(self.eigenvalues_[:d]))

    def contribution_rates(self, max_dim: int = 6) -> np.ndarray:
        """Cumulative contribution rates of 1..max_dim components."""
        self._check_fitted()
        return _cumulative_rates(self.eigenvalues_, max_dim)

    def contribution_report(self, max_dim: int = 6) -> dict[str, Any]:
        """JSON-able: ``rates`` (1..max_dim), ``n_positive``, ``n_negative``,
        ``most_negative`` (0.0 if none) and ``negative_to_positive`` (sum of
        negative magnitudes over the sum of positive eigenvalues)."""
        self._check_fitted()
        return _report(self.eigenvalues_, max_dim)

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        arrays = {
            "training_poses": self.training_poses_,
            "eigenvectors": self.eigenvectors_,
            "eigenvalues": self.eigenvalues_,
            "gram_column_means": self.gram_column_means_,
        }
        state = {"kernel": self.kernel_.to_dict(), "gram_mean": self.gram_mean_}
        return state, {**self._standardizer_arrays(), **arrays}

    def _set_state(self, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        self._restore_standardizer(arrays)
        self.kernel_ = PoseKernel.from_dict(state["kernel"])
        self.gram_mean_ = float(state["gram_mean"])
        self.training_poses_ = np.atleast_2d(arrays["training_poses"])
        self.eigenvectors_ = np.atleast_2d(arrays["eigenvectors"])
        self.eigenvalues_ = arrays["eigenvalues"].ravel()
        self.gram_column_means_ = arrays["gram_column_means"].ravel()
        self.negative_eigenvalues_ = self.eigenvalues_[self.eigenvalues_ < 0]
        n, d = self.eigenvectors_.shape
        if (
            self.training_poses_.shape != (n, self.n_features_in_)
            or self.gram_column_means_.shape != (n,)
            or self.eigenvalues_.shape != (n,)
            or not np.all(self.eigenvalues_[:d] > 0)
        ):
            raise ValueError("inconsistent kernel PCA arrays")


def _unpack(theta: np.ndarray, m: int, d: int) -> tuple[np.ndarray, ...]:
    w1_end, b1_end, w2_end = m * d, m * d + d, 2 * m * d + d
    return (
        theta[:w1_end].reshape(m, d),
        theta[w1_end:b1_end],
        theta[b1_end:w2_end].reshape(d, m),
        theta[w2_end:],
    )


def autoencoder_loss(
    theta: np.ndarray, Y: np.ndarray, n_components: int
) -> tuple[float, np.ndarray]:
    """Mean squared reconstruction error of the tanh auto-encoder and its gradient.

    ``theta`` packs encoder weights (M x d), encoder bias (d), decoder weights
    (d x M) and decoder bias (M), in that order, row-major.
    """
    m = Y.shape[1]
    w1, b1, w2, b2 = _unpack(theta, m, n_components)
    hidden = np.tanh(Y @ w1 + b1)
    residual = hidden @ w2 + b2 - Y
    loss = float(np.mean(residual**2))
    d_output = residual * (2.0 / residual.size)
    d_pre = (d_output @ w2.T) * (1.0 - hidden**2)
    gradient = np.concatenate(
        [
            (Y.T @ d_pre).ravel(),
            d_pre.sum(axis=0),
            (hidden.T @ d_output).ravel(),
            d_output.sum(axis=0),
        ]
    )
    return loss, gradient


class AutoEncoder(_Normalising):
    """Paper §5.2 baseline: one hidden layer of ``n_components`` tanh units, linear output.

    Trained with L-BFGS-B on the mean squared error of the normalised poses,
    from a seeded random start (deterministic). ``transform`` gives the hidden
    code, ``inverse_transform`` decodes to joint angles; ``reconstruction_error_``
    is the final training MSE in normalised units.
    """

    _type = "autoencoder"

    def __init__(
        self,
        n_components: int = 3,
        max_iter: int = 2000,
        seed: int = 0,
        standardize: bool | float = True,
    ) -> None:
        self.n_components = n_components
        self.max_iter = max_iter
        self.seed = seed
        self.standardize = standardize

    def fit(self, Y: Any) -> AutoEncoder:
        poses = _check_poses(Y)
        d = _check_n_components(self.n_components, *poses.shape)
        max_iter = _check_int("max_iter", self.max_iter, 1)
        seed = _check_int("seed", self.seed, 0)
        standardizer, normalised = self._fit_standardizer(poses)
        m = poses.shape[1]
        rng = np.random.default_rng(seed)
        theta0 = np.concatenate(
            [
                rng.normal(0.0, 1.0 / np.sqrt(m), m * d),
                np.zeros(d),
                rng.normal(0.0, 1.0 / np.sqrt(d), d * m),
                np.zeros(m),
            ]
        )
        result = minimize(
            autoencoder_loss,
            theta0,
            args=(normalised, d),
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": max_iter},
        )
        if not np.all(np.isfinite(result.x)) or not np.isfinite(result.fun):
            raise ValueError(f"auto-encoder training diverged: {result.message}")
        (
            self.encoder_weights_,
            self.encoder_bias_,
            self.decoder_weights_,
            self.decoder_bias_,
        ) = (a.copy() for a in _unpack(result.x, m, d))
        self.reconstruction_error_ = float(result.fun)
        self.n_iter_ = int(result.nit)
        self.converged_ = bool(result.success)
        self._set_standardizer(standardizer)
        return self

    def transform(self, Y: Any) -> np.ndarray:
        """Hidden code (N x n_components), in (-1, 1)."""
        return np.tanh(self._normalise(Y) @ self.encoder_weights_ + self.encoder_bias_)

    def inverse_transform(self, X: Any) -> np.ndarray:
        """Joint angles decoded from hidden codes."""
        self._check_fitted()
        code = _check_poses(X, "X")
        if code.shape[1] != self.decoder_weights_.shape[0]:
            raise ValueError(
                f"X has {code.shape[1]} columns, expected {self.decoder_weights_.shape[0]}"
            )
        return self.standardizer_.inverse_transform(
            code @ self.decoder_weights_ + self.decoder_bias_
        )

    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        arrays = {
            "encoder_weights": self.encoder_weights_,
            "encoder_bias": self.encoder_bias_,
            "decoder_weights": self.decoder_weights_,
            "decoder_bias": self.decoder_bias_,
        }
        state = {
            "reconstruction_error": self.reconstruction_error_,
            "n_iter": self.n_iter_,
            "converged": self.converged_,
        }
        return state, {**self._standardizer_arrays(), **arrays}

    def _set_state(self, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        self._restore_standardizer(arrays)
        m = self.n_features_in_
        self.encoder_weights_ = np.atleast_2d(arrays["encoder_weights"])
        d = self.encoder_weights_.shape[1]
        self.encoder_bias_ = arrays["encoder_bias"].ravel()
        self.decoder_weights_ = np.atleast_2d(arrays["decoder_weights"])
        self.decoder_bias_ = arrays["decoder_bias"].ravel()
        if (
            self.encoder_weights_.shape != (m, d)
            or self.encoder_bias_.shape != (d,)
            or self.decoder_weights_.shape != (d, m)
            or self.decoder_bias_.shape != (m,)
        ):
            raise ValueError("inconsistent auto-encoder arrays")
        self.reconstruction_error_ = float(state["reconstruction_error"])
        self.n_iter_ = int(state["n_iter"])
        self.converged_ = bool(state["converged"])


_REDUCTION_TYPES: dict[str, type[Reduction]] = {
    cls._type: cls for cls in (Standardizer, PCA, KernelPCA, AutoEncoder)
}


def make_reduction(name: str, n_components: int = 3, **params: Any) -> Reduction:
    """Reduction by name: ``pca``, ``autoencoder`` or a kernel name for :class:`KernelPCA`.

    For kernel PCA, ``standardize`` and ``kernel_params`` go to the reduction and
    any other keyword is a kernel parameter (``make_reduction("rbf", sigma=2.0)``).
    Kernel parameters are checked here, so a bad one fails before fitting.
    """
    if name in ("pca", "autoencoder"):
        cls = PCA if name == "pca" else AutoEncoder
        allowed = set(inspect.signature(cls.__init__).parameters) - {
            "self",
            "n_components",
        }
        unknown = sorted(set(params) - allowed)
        if unknown:
            raise ReductionParameterError(
                "reduction_params",
                f"unknown parameter(s) {unknown} for {name!r}; allowed {sorted(allowed)}",
            )
        return cls(n_components=n_components, **params)
    if name not in KERNEL_NAMES:
        raise ReductionParameterError(
            "reduction",
            f"unknown reduction {name!r}; expected one of {REDUCTION_NAMES} or a kernel name "
            f"{KERNEL_NAMES}",
        )
    standardize = params.pop("standardize", True)
    kernel_params = dict(params.pop("kernel_params", None) or {})
    kernel_params.update(params)
    make_kernel(name, **kernel_params)
    return KernelPCA(
        n_components=n_components,
        kernel=name,
        kernel_params=kernel_params or None,
        standardize=standardize,
    )
