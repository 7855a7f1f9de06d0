"""Kernels on (normalised) pose vectors, for kernel PCA (paper eqs. 1-4 and 17).

Each kernel is a small object: parameters in ``__init__``, ``k(A, B)`` gives the
cross-kernel (``k(A)`` the Gram matrix). Parameters that default to a value
estimated from the data (``xi=None`` -> 1/M, ``sigma=None`` -> median pairwise
distance) are filled in by :meth:`PoseKernel.resolve`, which returns a *new*
kernel with concrete parameters and leaves the original untouched; calling an
unresolved kernel is an error, so a data-dependent default is never guessed
from whatever happens to be passed in.
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any, ClassVar

import numpy as np
from scipy.spatial.distance import pdist

from nao_gpdm.exceptions import ParameterError

__all__ = [
    "KERNEL_NAMES",
    "RBF_HT_SET_A",
    "RBF_HT_SET_B",
    "KernelParameterError",
    "LinearKernel",
    "PolynomialKernel",
    "PoseKernel",
    "RBFHTKernel",
    "RBFKernel",
    "TanhKernel",
    "make_kernel",
    "median_pairwise_distance",
]

RBF_HT_SET_A: dict[str, float] = {
    "xi1": 0.1,
    "sigma": 4.0,
    "xi2": 20.0,
    "xi3": 0.04,
    "c1": -1.0,
    "c2": 0.0,
}
"""Paper §5.4 parameters of the RBF-HT kernel (eq. 17)."""
RBF_HT_SET_B: dict[str, float] = {
    "xi1": 0.1,
    "sigma": 3.46,
    "xi2": 0.1,
    "xi3": 0.04,
    "c1": -0.1,
    "c2": 0.01,
}
"""Paper §6 re-configuration of the RBF-HT kernel (smoother hand-wave)."""


class KernelParameterError(ParameterError):
    """A kernel name or parameter is invalid; ``field`` names it."""


def _as_poses(array: Any, what: str) -> np.ndarray:
    poses = np.asarray(array, dtype=float)
    if poses.ndim == 1:
        poses = poses.reshape(1, -1)
    if poses.ndim != 2:
        raise ValueError(f"{what} must be a 2-D array (poses x joints), got shape {poses.shape}")
    if poses.shape[1] == 0:
        raise ValueError(f"{what} has no joints (shape {poses.shape})")
    if not np.all(np.isfinite(poses)):
        raise ValueError(f"{what} contains NaN or inf")
    return poses


def _squared_distances(A: np.ndarray, B: np.ndarray, same: bool) -> np.ndarray:
    sq = (A * A).sum(axis=1)[:, None] + (B * B).sum(axis=1)[None, :] - 2.0 * (A @ B.T)
    # Cancellation can leave tiny negatives; a point is at distance 0 from itself.
    np.maximum(sq, 0.0, out=sq)
    if same:
        np.fill_diagonal(sq, 0.0)
    return sq


def median_pairwise_distance(Y: Any) -> float:
    """Median Euclidean distance over all distinct pairs of rows of ``Y``."""
    poses = _as_poses(Y, "Y")
    if poses.shape[0] < 2:
        raise ValueError("median pairwise distance needs at least 2 poses")
    median = float(np.median(pdist(poses)))
    if median <= 0.0:
        raise ValueError(
            "median pairwise distance of Y is 0 (more than half the poses coincide); "
            "give sigma explicitly"
        )
    return median


def _check_real(name: str, value: Any, *, positive: bool = False, optional: bool = False):
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, Real):
        raise KernelParameterError(name, f"must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise KernelParameterError(name, f"must be finite, got {value}")
    if positive and value <= 0.0:
        raise KernelParameterError(name, f"must be > 0, got {value}")
    return value


class PoseKernel:
    """Base class: ``kernel(A, B=None)`` -> kernel matrix between the rows of A and B."""

    name: ClassVar[str] = ""
    is_positive_definite: ClassVar[bool] = True
    # Parameters that may be None until resolve() estimates them from data.
    _data_dependent: ClassVar[tuple[str, ...]] = ()

    @property
    def params(self) -> dict[str, Any]:
        """The kernel's parameters (None where still to be estimated from data)."""
        raise NotImplementedError

    @property
    def is_resolved(self) -> bool:
        """True when no parameter is left to be estimated from data."""
        return all(self.params[p] is not None for p in self._data_dependent)

    def resolve(self, Y: Any) -> PoseKernel:
        """A copy with the data-dependent defaults estimated from training poses ``Y``."""
        poses = _as_poses(Y, "Y")
        params = self.params
        for key in self._data_dependent:
            if params[key] is None:
                params[key] = self._estimate(key, poses)
        return type(self)(**params)

    def _estimate(self, key: str, poses: np.ndarray) -> float:
        raise NotImplementedError

    def __call__(self, A: Any, B: Any = None) -> np.ndarray:
        if not self.is_resolved:
            missing = [p for p in self._data_dependent if self.params[p] is None]
            raise ValueError(
                f"{self.name} kernel parameter(s) {missing} not set; call resolve(Y) first"
            )
        A = _as_poses(A, "A")
        same = B is None
        B = A if same else _as_poses(B, "B")
        if A.shape[1] != B.shape[1]:
            raise ValueError(f"A has {A.shape[1]} joints but B has {B.shape[1]}")
        return self._evaluate(A, B, same)

    def _evaluate(self, A: np.ndarray, B: np.ndarray, same: bool) -> np.ndarray:
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description: ``{"name": ..., "params": {...}}``."""
        return {"name": self.name, "params": self.params}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PoseKernel:
        """Inverse of :meth:`to_dict` (works on the base class and on subclasses)."""
        try:
            name, params = data["name"], data["params"]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"kernel description needs 'name' and 'params', got {data!r}") from exc
        kernel_cls = _KERNEL_CLASSES.get(name)
        if kernel_cls is None:
            raise KernelParameterError(
                "kernel", f"unknown kernel {name!r}; expected one of {KERNEL_NAMES}"
            )
        if cls is not PoseKernel and kernel_cls is not cls:
            raise ValueError(f"description is of a {name!r} kernel, not {cls.name!r}")
        return make_kernel(name, **params)

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"{type(self).__name__}({args})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.params == self.params

    def __hash__(self) -> int:
        return hash((self.name, tuple(self.params.items())))


class LinearKernel(PoseKernel):
    """k(y, y') = y.y' (paper eq. 1)."""

    name = "linear"

    @property
    def params(self) -> dict[str, Any]:
        return {}

    def _evaluate(self, A: np.ndarray, B: np.ndarray, same: bool) -> np.ndarray:
        return A @ B.T


class PolynomialKernel(PoseKernel):
    """k(y, y') = (xi y.y' + c)^degree (paper eq. 2); ``xi=None`` means 1/M."""

    name = "polynomial"
    _data_dependent = ("xi",)

    def __init__(self, xi: float | None = None, c: float = 0.0, degree: int = 3) -> None:
        self.xi = _check_real("xi", xi, positive=True, optional=True)
        self.c = _check_real("c", c)
        if isinstance(degree, bool) or not isinstance(degree, Integral) or degree < 1:
            raise KernelParameterError("degree", f"must be an integer >= 1, got {degree!r}")
        self.degree: int = int(degree)

    @property
    def params(self) -> dict[str, Any]:
        return {"xi": self.xi, "c": self.c, "degree": self.degree}

    def _estimate(self, key: str, poses: np.ndarray) -> float:
        return 1.0 / poses.shape[1]

    def _evaluate(self, A: np.ndarray, B: np.ndarray, same: bool) -> np.ndarray:
        return (self.xi * (A @ B.T) + self.c) ** self.degree


class TanhKernel(PoseKernel):
    """k(y, y') = tanh(xi y.y' + c) (paper eq. 3, "HT"/sigmoid); not PSD in general."""

    name = "tanh"
    is_positive_definite = False
    _data_dependent = ("xi",)

    def __init__(self, xi: float | None = None, c: float = -1.0) -> None:
        self.xi = _check_real("xi", xi, positive=True, optional=True)
        self.c = _check_real("c", c)

    @property
    def params(self) -> dict[str, Any]:
        return {"xi": self.xi, "c": self.c}

    def _estimate(self, key: str, poses: np.ndarray) -> float:
        return 1.0 / poses.shape[1]

    def _evaluate(self, A: np.ndarray, B: np.ndarray, same: bool) -> np.ndarray:
        return np.tanh(self.xi * (A @ B.T) + self.c)


class RBFKernel(PoseKernel):
    """k(y, y') = exp(-|y - y'|^2 / (2 sigma^2)) (paper eq. 4); ``sigma=None`` = median distance."""

    name = "rbf"
    _data_dependent = ("sigma",)

    def __init__(self, sigma: float | None = None) -> None:
        self.sigma = _check_real("sigma", sigma, positive=True, optional=True)

    @property
    def params(self) -> dict[str, Any]:
        return {"sigma": self.sigma}

    def _estimate(self, key: str, poses: np.ndarray) -> float:
        return median_pairwise_distance(poses)

    def _evaluate(self, A: np.ndarray, B: np.ndarray, same: bool) -> np.ndarray:
        return np.exp(-_squared_distances(A, B, same) / (2.0 * self.sigma**2))


class RBFHTKernel(PoseKernel):
    """Paper eq. 17: xi1 exp(-|y-y'|^2/(2 sigma^2)) + xi2 tanh(xi3 y.y' + c1) + c2.

    Defaults are the paper's set A (:data:`RBF_HT_SET_A`); ``sigma=None`` means
    the median pairwise distance, as for :class:`RBFKernel`. Not PSD in general.
    """

    name = "rbf_ht"
    is_positive_definite = False
    _data_dependent = ("sigma",)

    def __init__(
        self,
        xi1: float = 0.1,
        sigma: float | None = 4.0,
        xi2: float = 20.0,
        xi3: float = 0.04,
        c1: float = -1.0,
        c2: float = 0.0,
    ) -> None:
        self.xi1 = _check_real("xi1", xi1)
        self.sigma = _check_real("sigma", sigma, positive=True, optional=True)
        self.xi2 = _check_real("xi2", xi2)
        self.xi3 = _check_real("xi3", xi3)
        self.c1 = _check_real("c1", c1)
        self.c2 = _check_real("c2", c2)

    @property
    def params(self) -> dict[str, Any]:
        return {
            "xi1": self.xi1,
            "sigma": self.sigma,
            "xi2": self.xi2,
            "xi3": self.xi3,
            "c1": self.c1,
            "c2": self.c2,
        }

    def _estimate(self, key: str, poses: np.ndarray) -> float:
        return median_pairwise_distance(poses)

    def _evaluate(self, A: np.ndarray, B: np.ndarray, same: bool) -> np.ndarray:
        rbf = np.exp(-_squared_distances(A, B, same) / (2.0 * self.sigma**2))
        return self.xi1 * rbf + self.xi2 * np.tanh(self.xi3 * (A @ B.T) + self.c1) + self.c2


_KERNEL_CLASSES: dict[str, type[PoseKernel]] = {
    cls.name: cls for cls in (LinearKernel, PolynomialKernel, TanhKernel, RBFKernel, RBFHTKernel)
}
_PRESETS: dict[str, tuple[str, dict[str, float]]] = {
    "rbf_ht_a": ("rbf_ht", RBF_HT_SET_A),
    "rbf_ht_b": ("rbf_ht", RBF_HT_SET_B),
}
KERNEL_NAMES: tuple[str, ...] = (*_KERNEL_CLASSES, *_PRESETS)


def make_kernel(name: str, **params: Any) -> PoseKernel:
    """Kernel by name (``linear, polynomial, tanh, rbf, rbf_ht, rbf_ht_a, rbf_ht_b``).

    For the presets ``rbf_ht_a``/``rbf_ht_b``, ``params`` override single values.
    """
    if name in _PRESETS:
        name, preset = _PRESETS[name]
        params = {**preset, **params}
    kernel_cls = _KERNEL_CLASSES.get(name)
    if kernel_cls is None:
        raise KernelParameterError(
            "kernel", f"unknown kernel {name!r}; expected one of {KERNEL_NAMES}"
        )
    allowed = set(kernel_cls().params)
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise KernelParameterError(
            "kernel_params",
            f"unknown parameter(s) {unknown} for kernel {name!r}; allowed: {sorted(allowed)}",
        )
    return kernel_cls(**params)
