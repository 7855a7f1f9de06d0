"""Reductions that start the fit from the same latent, measured (so the claims can say so).

Two equivalences decide claims if nobody says them:

* **Linear-kernel kernel PCA is PCA.** On z-scored poses the centred linear Gram
  matrix ``Z Z^T`` has the covariance's eigenvalues (scaled by N) and its scaled
  eigenvectors are the PCA projections, so after whitening the two initial latents
  are equal up to each dimension's sign (measured: 1e-14 to 8e-14 on the shipped
  bags). "Linear kernel PCA is smoother than PCA" is no claim about kernels, and a
  kernel-PCA median that counts the linear kernel counts PCA's twin. The two fits
  are the same computation from the same start, so how far apart they end
  (:func:`compare_fits`) measures the fit's own numerical noise: on the shipped
  bags (I=50, L=10) the 1e-14 difference grows to latents 2e-3 to 2e-2 apart and
  smoothness 0.07-7.5 % apart, so smoothness differences of that size between two
  reductions say nothing about the reductions.
* **RBF-HT is close to one plain kernel.** Set A (0.1 RBF + 20 tanh(0.04 y.y' - 1))
  is dominated by its tanh term: its initial latent's canonical correlations with
  the tanh kernel's are 0.993-1.0 on the shipped bags; set B's with the RBF
  kernel's are 0.989-0.9997. A claim about set A is, in effect, one about tanh.

The latents compared are the fit's own starting points
(:meth:`nao_gpdm.gpdm.GPDM.initial_latent`: the reduction's projection, centred
and whitened per dimension). Two numbers per pair: the per-dimension absolute
correlation (dimensions in eigenvalue order) and the canonical correlations of the
two 3-D latents, which do not depend on a rotation: the GPDM's kernels and latent
prior are isotropic, so whitened latents related by a rotation give the same fit,
rotated. The auto-encoder is not compared (no kernel; its latent is a trained net's).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "EQUAL_LATENT_TOLERANCE",
    "NEAR_CORRELATION",
    "PLAIN_KERNELS",
    "compare_fits",
    "compare_latents",
    "initial_latents",
    "measure_equivalences",
]

#: Whitened initial latents (unit variance per dimension) whose largest difference,
#: after matching each dimension's sign, is at most this are the same latent.
EQUAL_LATENT_TOLERANCE = 1e-8
#: A reduction is "nearly" a plain kernel when every canonical correlation of their
#: initial latents is at least this.
NEAR_CORRELATION = 0.99
#: The paper's plain kernels, which RBF-HT is compared with.
PLAIN_KERNELS: tuple[str, ...] = ("linear", "polynomial", "tanh", "rbf")
#: The combined kernels (paper eq. 17) whose nearest plain kernel is measured.
COMBINED_KERNELS: tuple[str, ...] = ("rbf_ht_a", "rbf_ht_b")


def initial_latents(
    train: np.ndarray, reductions: Sequence[str], n_components: int, seed: int = 0
) -> dict[str, np.ndarray | str]:
    """Each reduction's whitened initial latent on ``train`` (PCA and kernel PCA only).

    A reduction that fails gets its error text instead of an array.
    """
    from nao_gpdm.gpdm import GPDM

    latents: dict[str, np.ndarray | str] = {}
    for name in reductions:
        if name == "autoencoder":
            continue
        try:
            model = GPDM(n_components=n_components, reduction=name, seed=seed)
            latents[name] = model.initial_latent([np.asarray(train, dtype=float)])
        except Exception as exc:  # recorded, like a failed configuration
            latents[name] = f"{type(exc).__name__}: {exc}"
    return latents


def _canonical_correlations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cosines of the principal angles between the column spaces of the centred latents."""
    qa, _ = np.linalg.qr(a - a.mean(axis=0))
    qb, _ = np.linalg.qr(b - b.mean(axis=0))
    return np.clip(np.linalg.svd(qa.T @ qb, compute_uv=False), 0.0, 1.0)


def compare_latents(a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    """How close two initial latents (N x d, same frames) are.

    Returns ``correlations`` (per dimension, absolute), ``signs`` (the sign that
    matches each dimension of ``b`` to ``a``), ``max_abs_difference`` (after that
    sign), ``canonical_correlations`` (descending), ``min_canonical_correlation``,
    ``equal`` (difference <= :data:`EQUAL_LATENT_TOLERANCE`) and ``near`` (every
    canonical correlation >= :data:`NEAR_CORRELATION`).

    Raises:
        ValueError: the latents differ in shape.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 2:
        raise ValueError(f"latents must have one shape (N, d), got {a.shape} and {b.shape}")
    correlations, signs = [], []
    for j in range(a.shape[1]):
        r = float(np.corrcoef(a[:, j], b[:, j])[0, 1])
        correlations.append(abs(r) if math.isfinite(r) else math.nan)
        signs.append(-1.0 if r < 0 else 1.0)
    difference = float(np.max(np.abs(a - b * np.array(signs))))
    canonical = _canonical_correlations(a, b)
    return {
        "correlations": correlations,
        "signs": signs,
        "max_abs_difference": difference,
        "canonical_correlations": [float(c) for c in canonical],
        "min_canonical_correlation": float(canonical.min()),
        "equal": bool(difference <= EQUAL_LATENT_TOLERANCE),
        "near": bool(canonical.min() >= NEAR_CORRELATION),
    }


def measure_equivalences(latents: Mapping[str, np.ndarray | str]) -> dict[str, Any]:
    """PCA against every kernel PCA, and each RBF-HT set against the plain kernels.

    ``latents`` as :func:`initial_latents` returns them. Returns ``pca`` (kernel ->
    :func:`compare_latents` against PCA), ``pca_twins`` (the kernels whose latent
    equals PCA's), ``combined`` (set -> ``{"against": {kernel: comparison},
    "nearest": kernel, "min_canonical_correlation": ..., "near": ...}``, nearest
    being the plain kernel with the highest smallest canonical correlation) and
    ``errors`` (reduction -> why it has no latent).
    """
    arrays = {k: v for k, v in latents.items() if isinstance(v, np.ndarray)}
    errors = {k: v for k, v in latents.items() if not isinstance(v, np.ndarray)}
    result: dict[str, Any] = {"pca": {}, "pca_twins": [], "combined": {}, "errors": errors}
    if "pca" in arrays:
        for name, latent in arrays.items():
            if name == "pca":
                continue
            comparison = compare_latents(arrays["pca"], latent)
            result["pca"][name] = comparison
            if comparison["equal"]:
                result["pca_twins"].append(name)
    for combined in COMBINED_KERNELS:
        if combined not in arrays:
            continue
        against = {
            kernel: compare_latents(arrays[combined], arrays[kernel])
            for kernel in PLAIN_KERNELS
            if kernel in arrays
        }
        if not against:
            continue
        nearest = max(against, key=lambda k: against[k]["min_canonical_correlation"])
        result["combined"][combined] = {
            "against": against,
            "nearest": nearest,
            "min_canonical_correlation": against[nearest]["min_canonical_correlation"],
            "near": against[nearest]["near"],
        }
    return result


def _agreement_digits(a: float, b: float) -> float:
    """Significant decimal digits two numbers share (16 if equal)."""
    scale = max(abs(a), abs(b))
    if a == b:
        return 16.0
    if scale == 0 or not (math.isfinite(a) and math.isfinite(b)):
        return math.nan
    return float(min(16.0, -math.log10(abs(a - b) / scale)))


def compare_fits(
    latent_a: np.ndarray,
    latent_b: np.ndarray,
    signs: Sequence[float],
    objective_a: float,
    objective_b: float,
    smoothness_a: float,
    smoothness_b: float,
) -> dict[str, Any]:
    """Two fits started from equal latents (up to ``signs``): how far apart they ended.

    Returns the fitted latents' largest difference (``b`` sign-matched), the digits
    the objectives and the smoothness share, and the smoothness's relative difference.
    """
    difference = float(np.max(np.abs(np.asarray(latent_a) - np.asarray(latent_b) * signs)))
    scale = max(abs(smoothness_a), abs(smoothness_b))
    return {
        "max_abs_latent_difference": difference,
        "objective_digits": _agreement_digits(objective_a, objective_b),
        "smoothness_digits": _agreement_digits(smoothness_a, smoothness_b),
        "smoothness_relative_difference": abs(smoothness_a - smoothness_b) / scale
        if scale > 0
        else math.nan,
    }
