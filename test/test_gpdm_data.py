"""The model on motion data: the synthetic walk (paper protocol) and the real recordings in ../shared."""

from __future__ import annotations

import numpy as np
import pytest

from nao_gpdm.baselines import LastPoseBaseline, evaluate_onestep
from nao_gpdm.evaluation import evaluate
from nao_gpdm.gpdm import GPDM
from nao_gpdm.joints import DEFAULT_JOINT_NAMES
from nao_gpdm.synth import synthesize


@pytest.fixture(scope="module")
def walk_report():
    """B-GPDM, RBF-HT set A, I=50, L=10, trained on frames 1-500, scored on 501-1000."""
    poses = synthesize("walk_forward", n_frames=1000, seed=0).select(DEFAULT_JOINT_NAMES)
    train, test = poses[:500], poses[500:]
    model = GPDM(reduction="rbf_ht_a", balanced=True, n_outer=50, n_inner=10).fit(
        train, DEFAULT_JOINT_NAMES
    )
    return model, train, test, evaluate(model, train, test, k=10, rollout_steps=1000)


def test_walk_one_step_beats_last_pose_and_linear_ar(walk_report):
    _, _, _, report = walk_report
    p = report["prediction"]
    # Measured on the synthesiser of issue 10 (stride variation, held joints): 0.90 and
    # 0.61 of the last pose's (0.65 and 0.32 on the old sum-of-harmonics walk).
    assert p["onestep_rmse"] < p["baseline_last_pose_rmse"]
    assert p["onestep_rmse"] < p["baseline_ar1_pca3_rmse"]
    assert p["kstep_rmse"] < 0.75 * p["baseline_last_pose_kstep_rmse"]


def test_walk_rollout_report_sees_where_the_rollout_goes(walk_report):
    """The report's ``bounded`` asks both where the restored poses and where the
    *latent* went, by the rule of ``metrics.rollout_report`` recomputed here.

    Whether this fit's rollout keeps cycling is not asserted (issue #11 is about that;
    ``benchmarks/generate.py`` measures it): it depends on which MAP optimum the fit
    reaches. On the shipped walk the paper's model rolls out of the training latent
    (to 3.8 times its extent), where every kernel vanishes and the restored pose drifts
    to the mean pose, a little outside the recorded range of two joints.
    """
    model, train, _, report = walk_report
    latent = model.rollout(model.latent_[-1], 1000)
    rollout = model.latent_to_pose(latent)
    assert np.all(np.isfinite(rollout))
    # the report judges the last half: poses within the data's range widened by one
    # span (floored at 5 % of the largest), latent within its box widened by half
    tail, poses = latent[500:], rollout[500:]
    span = np.ptp(train, axis=0)
    scale = np.maximum(span, 0.05 * span.max())
    lo, hi = train.min(axis=0) - scale, train.max(axis=0) + scale
    poses_inside = bool(np.all((poses >= lo) & (poses <= hi)))
    box_lo, box_hi = model.latent_.min(axis=0), model.latent_.max(axis=0)
    margin = 0.5 * (box_hi - box_lo)
    latent_inside = bool(np.all((tail >= box_lo - margin) & (tail <= box_hi + margin)))
    assert report["rollout"]["bounded"] == (poses_inside and latent_inside)


def test_walk_latent_is_smooth_and_restores_the_angles(walk_report):
    _, train, _, report = walk_report
    assert report["latent"]["smoothness"] < 0.1
    assert report["latent"]["detached"] < 0.02
    assert report["reconstruction"]["rmse"] < 0.2 * train.std(axis=0).mean()


def _fit_and_score(poses: np.ndarray, train_fraction: float, n_outer: int = 20):
    n_train = int(len(poses) * train_fraction)
    moving = poses[:n_train].std(axis=0) > 1e-6
    poses = poses[:, moving]
    train, test = poses[:n_train], poses[n_train:]
    model = GPDM(reduction="rbf_ht_a", n_outer=n_outer, n_inner=10).fit(train)
    last = LastPoseBaseline().fit(train)
    return (
        model,
        train,
        evaluate_onestep(model.predict_next, test),
        evaluate_onestep(last.predict_next, test),
    )


# The Webots files are keyframes every 40 ms: scored at that native 25 Hz, not at an
# upsampled 100 Hz whose in-between frames are straight lines (there, repeating the
# last pose is hard to beat by construction, and the model loses).
@pytest.mark.parametrize("filename", ["Forwards50.motion", "SideStepLeft.motion"])
def test_real_webots_motion_beats_last_pose(shared_data, filename):
    from nao_gpdm.webots import read_webots_motion

    motion = read_webots_motion(shared_data / "webots_nao" / filename).to_motion(rate_hz=25.0)
    _, _, model_rmse, last_rmse = _fit_and_score(motion.positions, 0.6)
    assert model_rmse < last_rmse


def test_real_webots_hand_wave_fits_and_restores(shared_data):
    """HandWave moves for 1.4 s (35 keyframes, two joints), then holds: too short to
    hold any frames out, so the fit is checked on what it restores."""
    from nao_gpdm.webots import read_webots_motion

    poses = (
        read_webots_motion(shared_data / "webots_nao" / "HandWave.motion").to_motion(25.0).positions
    )
    moving = np.flatnonzero(np.any(np.abs(np.diff(poses, axis=0)) > 1e-9, axis=1))
    poses = poses[: moving.max() + 2]
    poses = poses[:, poses.std(axis=0) > 1e-6]
    model = GPDM(reduction="rbf_ht_a", n_outer=20).fit(poses)
    restored = model.reconstruct()
    assert np.sqrt(np.mean((restored - poses) ** 2)) < 0.1 * np.ptp(poses, axis=0).mean()


def test_real_cmu_walk_beats_last_pose(shared_data):
    from nao_gpdm.mocap import read_amc, read_asf

    skeleton = read_asf(shared_data / "cmu_mocap" / "07-walk.asf")
    motion = read_amc(shared_data / "cmu_mocap" / "07_01.amc", skeleton)
    # Joint angles only (the root translation is in inches and drifts with the walk),
    # at 30 Hz: every 4th frame of the 120 Hz capture.
    keep = [i for i, n in enumerate(motion.joint_names) if not n.startswith("root_t")]
    _, _, model_rmse, last_rmse = _fit_and_score(motion.positions[::4, keep], 0.7)
    assert model_rmse < last_rmse
