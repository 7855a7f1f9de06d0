"""Pose kernels: Gram matrices against an element-by-element evaluation of the formulas."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from nao_gpdm.kernels import (
    KERNEL_NAMES,
    RBF_HT_SET_A,
    RBF_HT_SET_B,
    LinearKernel,
    PolynomialKernel,
    PoseKernel,
    RBFHTKernel,
    RBFKernel,
    TanhKernel,
    make_kernel,
    median_pairwise_distance,
)

M = 23


@pytest.fixture(scope="module")
def poses() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    return rng.normal(size=(30, M)), rng.normal(size=(12, M))


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    return sum(float(x) * float(y) for x, y in zip(a, b, strict=True))


def _sqdist(a: np.ndarray, b: np.ndarray) -> float:
    return sum((float(x) - float(y)) ** 2 for x, y in zip(a, b, strict=True))


# The paper's formulas (eqs. 1-4, 17), written out for one pair of poses.
FORMULAS = {
    "linear": (LinearKernel(), lambda a, b: _dot(a, b)),
    "polynomial": (
        PolynomialKernel(xi=0.2, c=0.5, degree=3),
        lambda a, b: (0.2 * _dot(a, b) + 0.5) ** 3,
    ),
    "tanh": (TanhKernel(xi=0.05, c=-1.0), lambda a, b: math.tanh(0.05 * _dot(a, b) - 1.0)),
    "rbf": (RBFKernel(sigma=2.5), lambda a, b: math.exp(-_sqdist(a, b) / (2 * 2.5**2))),
    "rbf_ht_a": (
        make_kernel("rbf_ht_a"),
        lambda a, b: (
            0.1 * math.exp(-_sqdist(a, b) / (2 * 4.0**2))
            + 20.0 * math.tanh(0.04 * _dot(a, b) - 1.0)
            + 0.0
        ),
    ),
    "rbf_ht_b": (
        make_kernel("rbf_ht_b"),
        lambda a, b: (
            0.1 * math.exp(-_sqdist(a, b) / (2 * 3.46**2))
            + 0.1 * math.tanh(0.04 * _dot(a, b) - 0.1)
            + 0.01
        ),
    ),
}


@pytest.mark.parametrize("name", sorted(FORMULAS))
def test_gram_and_cross_kernel_match_formula(name, poses):
    kernel, formula = FORMULAS[name]
    A, B = poses
    expected_cross = np.array([[formula(a, b) for b in B] for a in A])
    expected_gram = np.array([[formula(a, b) for b in A] for a in A])
    np.testing.assert_allclose(kernel(A, B), expected_cross, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(kernel(A), expected_gram, rtol=1e-12, atol=1e-12)


def test_one_pose_is_a_row(poses):
    A, B = poses
    kernel = RBFKernel(sigma=3.0)
    np.testing.assert_allclose(kernel(A[0], B), kernel(A[:1], B), rtol=0, atol=0)


def test_rbf_gram_has_unit_diagonal_even_for_large_vectors():
    # Large norms make |a|^2 + |b|^2 - 2ab cancel badly; the diagonal must still be exp(0).
    far = np.full((3, M), 1e4) + np.arange(3)[:, None]
    np.testing.assert_array_equal(np.diag(RBFKernel(sigma=1.0)(far)), np.ones(3))


def test_data_dependent_defaults_resolve_to_paper_values(poses):
    A, _ = poses
    pairs = [math.sqrt(_sqdist(A[i], A[j])) for i, j in itertools.combinations(range(len(A)), 2)]
    median = float(np.median(pairs))
    assert median_pairwise_distance(A) == pytest.approx(median, rel=1e-12)

    rbf = RBFKernel()
    resolved = rbf.resolve(A)
    assert resolved.sigma == pytest.approx(median, rel=1e-12)
    assert rbf.sigma is None and not rbf.is_resolved and resolved.is_resolved
    assert PolynomialKernel().resolve(A).xi == pytest.approx(1.0 / M)
    assert TanhKernel().resolve(A).params == pytest.approx({"xi": 1.0 / M, "c": -1.0})
    # Explicit values are kept.
    assert RBFKernel(sigma=0.7).resolve(A).sigma == 0.7
    assert RBFHTKernel(sigma=None).resolve(A).sigma == pytest.approx(median, rel=1e-12)


def test_unresolved_kernel_refuses_to_evaluate(poses):
    with pytest.raises(ValueError, match="resolve"):
        RBFKernel()(poses[0])
    with pytest.raises(ValueError, match="xi"):
        TanhKernel()(poses[0])


def test_presets_are_the_papers_parameters():
    assert RBF_HT_SET_A == {
        "xi1": 0.1,
        "sigma": 4.0,
        "xi2": 20.0,
        "xi3": 0.04,
        "c1": -1.0,
        "c2": 0.0,
    }
    assert RBF_HT_SET_B == {
        "xi1": 0.1,
        "sigma": 3.46,
        "xi2": 0.1,
        "xi3": 0.04,
        "c1": -0.1,
        "c2": 0.01,
    }
    assert make_kernel("rbf_ht_a").params == RBF_HT_SET_A
    assert make_kernel("rbf_ht_b").params == RBF_HT_SET_B
    assert make_kernel("rbf_ht_b", sigma=2.0).params == {**RBF_HT_SET_B, "sigma": 2.0}
    assert make_kernel("polynomial").params == {"xi": None, "c": 0.0, "degree": 3}
    assert make_kernel("tanh").params == {"xi": None, "c": -1.0}


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_positive_definiteness_flag_matches_the_spectrum(name):
    # A kernel flagged positive definite never gives a Gram eigenvalue below rounding level;
    # the two flagged indefinite do give clearly negative ones on this data.
    rng = np.random.default_rng(3)
    A = rng.normal(size=(80, M)) * 1.5
    kernel = make_kernel(name).resolve(A)
    eigenvalues = np.linalg.eigvalsh(kernel(A))
    floor = -80 * np.finfo(float).eps * np.abs(eigenvalues).max()
    assert kernel.is_positive_definite == (name not in ("tanh", "rbf_ht", "rbf_ht_a", "rbf_ht_b"))
    if kernel.is_positive_definite:
        assert eigenvalues.min() >= floor
    else:
        assert eigenvalues.min() < -1e3 * abs(floor)


@pytest.mark.parametrize("name", KERNEL_NAMES)
def test_to_dict_round_trip_through_json(name, poses):
    A, B = poses
    kernel = make_kernel(name).resolve(A)
    data = json.loads(json.dumps(kernel.to_dict()))
    restored = PoseKernel.from_dict(data)
    assert type(restored) is type(kernel) and restored == kernel
    np.testing.assert_array_equal(restored(A, B), kernel(A, B))
    # An unresolved kernel keeps its None through the round trip.
    assert PoseKernel.from_dict(json.loads(json.dumps(make_kernel(name).to_dict()))) == (
        make_kernel(name)
    )


def test_from_dict_on_a_subclass_checks_the_kind():
    with pytest.raises(ValueError, match="rbf"):
        TanhKernel.from_dict(RBFKernel(sigma=1.0).to_dict())
    with pytest.raises(ValueError, match="unknown kernel"):
        PoseKernel.from_dict({"name": "laplace", "params": {}})
    with pytest.raises(ValueError, match="name"):
        PoseKernel.from_dict({"params": {}})


@pytest.mark.parametrize(
    ("name", "params", "named"),
    [
        ("gaussian", {}, "gaussian"),
        ("rbf", {"sigma": -1.0}, "sigma"),
        ("rbf", {"sigma": 0.0}, "sigma"),
        ("rbf", {"sigma": float("nan")}, "sigma"),
        ("rbf", {"width": 1.0}, "width"),
        ("polynomial", {"degree": 2.5}, "degree"),
        ("polynomial", {"degree": 0}, "degree"),
        ("polynomial", {"degree": True}, "degree"),
        ("polynomial", {"xi": float("nan")}, "xi"),
        ("tanh", {"c": float("inf")}, "c"),
        ("tanh", {"c": "one"}, "c"),
        ("rbf_ht", {"xi2": float("nan")}, "xi2"),
        ("rbf_ht_a", {"sigma": -4.0}, "sigma"),
        ("linear", {"xi": 1.0}, "xi"),
    ],
)
def test_bad_name_or_parameter_is_a_value_error_naming_it(name, params, named):
    with pytest.raises(ValueError, match=named):
        make_kernel(name, **params)


def test_bad_poses_are_rejected(poses):
    A, B = poses
    kernel = RBFKernel(sigma=1.0)
    bad = A.copy()
    bad[2, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        kernel(bad)
    with pytest.raises(ValueError, match="NaN"):
        kernel(A, np.where(B > 1.0, np.inf, B))
    with pytest.raises(ValueError, match="joints"):
        kernel(A, B[:, :5])
    with pytest.raises(ValueError, match="2-D"):
        kernel(A[None])
    with pytest.raises(ValueError, match="median"):
        median_pairwise_distance(np.zeros((5, M)))
    with pytest.raises(ValueError, match="2 poses"):
        median_pairwise_distance(A[:1])
