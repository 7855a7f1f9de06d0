"""GPDM(dynamics_schedule=...): holding the dynamics hyper-parameters, and freeing them."""

from __future__ import annotations

import numpy as np
import pytest

from nao_gpdm.gpdm import FIXED_DYNAMICS, GPDM, GPDMObjective
from nao_gpdm.latent_kernels import DynamicsKernel, ReconstructionKernel


def _walk(n: int = 60, m: int = 6, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 2 * np.pi / 20.0  # three cycles of 20 frames
    base = np.c_[np.sin(t), np.cos(t), np.sin(2 * t), np.cos(t + 1), np.sin(t) ** 2, np.cos(2 * t)]
    return base[:, :m] + 0.02 * rng.normal(size=(n, m))


def test_gradient_with_held_dynamics_matches_central_differences():
    """With every dynamics hyper-parameter held, the packed vector is the latent and
    the reconstruction's free parameters, and the gradient still matches L."""
    rng = np.random.default_rng(4)
    poses = _walk(30)
    poses = poses - poses.mean(axis=0)
    obj = GPDMObjective(
        poses,
        [30],
        3,
        ReconstructionKernel(beta2=1.2, beta3=0.1),
        DynamicsKernel(**FIXED_DYNAMICS, fixed=DynamicsKernel.names),
        poses.shape[1] / 3,
        kappa=3.0,
    )
    obj.weights = rng.uniform(0.5, 2.0, size=poses.shape[1])
    vector = obj.pack(rng.normal(size=(30, 3)))
    assert len(vector) == 30 * 3 + 2  # beta2, beta3; no alpha
    _, grad = obj(vector)

    def f(v):
        return obj(v)[0]

    # L is ~1e7 here (the held dynamics noise is 2e-6), so a two-point difference's
    # round-off (~eps L / h) and truncation meet near 1e-5 relative: the five-point
    # stencil (truncation O(h^4)) at a larger step keeps both ~1e-7.
    h = 3e-4
    numeric = np.array(
        [
            (8 * (f(vector + e) - f(vector - e)) - (f(vector + 2 * e) - f(vector - 2 * e)))
            / (12 * h)
            for e in np.eye(len(vector)) * h
        ]
    )
    rel = np.abs(grad - numeric) / np.maximum(np.abs(numeric), np.max(np.abs(numeric)) * 1e-3)
    assert np.max(rel) < 1e-5


def test_fixed_schedule_holds_the_dynamics_and_free_moves_them():
    poses = _walk()
    fixed = GPDM(reduction="pca", n_outer=4, n_inner=5, dynamics_schedule="fixed").fit(poses)
    assert fixed.dynamics_kernel_.as_dict() == FIXED_DYNAMICS
    history = fixed.objective_history_
    assert history[-1] < history[0]  # the latent and the reconstruction still move
    free = GPDM(reduction="pca", n_outer=4, n_inner=5).fit(poses)
    start = DynamicsKernel().as_dict()
    assert all(free.dynamics_kernel_.as_dict()[n] != start[n] for n in start)
    # A given kernel is the start, and is held at its values.
    given = DynamicsKernel(alpha1=0.05, alpha2=2.0, alpha3=0.01, alpha4=1e-3)
    held = GPDM(
        reduction="pca", n_outer=2, n_inner=3, dynamics_schedule="fixed", dynamics_kernel=given
    ).fit(poses)
    assert held.dynamics_kernel_.as_dict() == given.as_dict()
    assert given.fixed == ()  # the object given is not changed


def test_anneal_is_a_fixed_fit_then_a_free_fit_from_where_it_stopped():
    """The anneal schedule with I = 2k: k outer iterations held, then k free from there."""
    poses = _walk()
    annealed = GPDM(reduction="pca", n_outer=6, n_inner=5, dynamics_schedule="anneal").fit(poses)
    first = GPDM(reduction="pca", n_outer=3, n_inner=5, dynamics_schedule="fixed").fit(poses)
    second = GPDM(
        n_outer=3,
        n_inner=5,
        reconstruction_kernel=first.reconstruction_kernel_,
        dynamics_kernel=DynamicsKernel(**first.dynamics_kernel_.as_dict()),
    ).fit(poses, initial_latent=first.latent_)
    np.testing.assert_allclose(annealed.latent_, second.latent_, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        annealed.objective_history_,
        np.r_[first.objective_history_, second.objective_history_],
        rtol=1e-12,
    )
    # freed: the dynamics hyper-parameters moved from the held values
    assert annealed.dynamics_kernel_.as_dict() != FIXED_DYNAMICS
    assert annealed.objective() == pytest.approx(annealed.objective_history_[-1], rel=1e-9)


def test_anneal_keeps_a_name_the_given_kernel_fixes():
    poses = _walk()
    given = DynamicsKernel(alpha3=0.05, fixed=("alpha3",))
    model = GPDM(
        reduction="pca", n_outer=4, n_inner=5, dynamics_schedule="anneal", dynamics_kernel=given
    ).fit(poses)
    values = model.dynamics_kernel_.as_dict()
    assert values["alpha3"] == 0.05 and values["alpha1"] != given.as_dict()["alpha1"]


def test_bad_schedule_is_a_clear_error():
    with pytest.raises(ValueError, match="dynamics_schedule must be one of"):
        GPDM(dynamics_schedule="annealed").fit(_walk())
