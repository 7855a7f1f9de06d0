"""``nao-gpdm study`` on a tiny configuration: every table, figure and JSON field, checked.

The study itself is run once per module (two synthetic motions, two reductions,
both models, I=2, L=3) and the tests read what it wrote. Contribution rates are
recomputed here from the kernel formula and numpy's eigenvalues; the claim rules
and the ranking are checked on constructed numbers whose verdicts are known.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from nao_gpdm import metrics
from nao_gpdm.cli import main
from nao_gpdm.datasets import load_motion, save_motion
from nao_gpdm.study import (
    CLAIMS,
    evaluate_claims,
    latent_grid_columns,
    rank_configurations,
    restoration_check,
    summarise,
)
from nao_gpdm.synth import synthesize

pytest.importorskip("matplotlib")
from matplotlib.image import imread  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# What the study reports as the workers' BLAS thread count (None without threadpoolctl).
ONE_BLAS_THREAD = 1 if importlib.util.find_spec("threadpoolctl") else None
FRAMES, TRAIN = 130, 100
MOTIONS = ("walk_forward", "hand_wave")
REDUCTIONS = ("pca", "rbf_ht_a")
TINY = ["--train-frames", str(TRAIN), "-I", "2", "-L", "3"]
FIG16 = (
    "LShoulderPitch",
    "RShoulderPitch",
    "LKneePitch",
    "RKneePitch",
    "LAnklePitch",
    "RAnklePitch",
)


def write_motions(folder: Path, frames: int = FRAMES) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    return [
        save_motion(synthesize(m, n_frames=frames, seed=3), folder / f"{m}.npz") for m in MOTIONS
    ]


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("study")
    inputs = write_motions(root / "in")
    out = root / "out"
    argv = ["study", *map(str, inputs), "--out", str(out), "--reductions", ",".join(REDUCTIONS)]
    code = main([*argv, "--models", "gpdm,bgpdm", *TINY, "--jobs", "1"])
    # Strict JSON: NaN/Infinity tokens would make this raise.
    text = (out / "results.json").read_text()
    results = json.loads(text, parse_constant=lambda token: pytest.fail(f"JSON has {token}"))
    return {"code": code, "out": out, "inputs": inputs, "results": results}


def png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == PNG_SIGNATURE, f"{path.name} is not a PNG"
    length, chunk = struct.unpack(">I4s", header[8:16])
    assert (length, chunk) == (13, b"IHDR")
    return struct.unpack(">II", header[16:24])


def assert_png(path: Path, size: tuple[int, int]) -> None:
    assert path.is_file(), f"{path.name} missing"
    assert png_size(path) == size
    pixels = imread(path)[..., :3]
    assert pixels.var() > 0, f"{path.name} is blank"
    # Something beyond the title is drawn: well over 1 % of the pixels are not white.
    assert np.mean(np.any(pixels < 0.9, axis=-1)) > 0.01


# --- the written study ---------------------------------------------------------------------------


def test_study_writes_report_json_and_figures(study: dict) -> None:
    out, results = study["out"], study["results"]
    assert study["code"] == 0
    assert (out / "report.md").is_file()
    expected = {f"{m}_latent_grid.png" for m in MOTIONS} | {f"{m}_joints.png" for m in MOTIONS}
    assert set(results["figures"]) == expected
    # 2 reductions x 2 models = 4 panels in one row of latent_grid_columns(2) = 4.
    assert latent_grid_columns(2) == 4
    for motion in MOTIONS:
        assert_png(out / f"{motion}_latent_grid.png", (4 * 400, 360))
        # Six Fig. 16 joints in two columns: 3 rows of 220 px.
        assert_png(out / f"{motion}_joints.png", (1000, 3 * 220))


def test_results_have_every_configuration_with_its_metrics(study: dict) -> None:
    results = study["results"]
    assert results["settings"]["train_frames"] == TRAIN
    assert results["settings"]["n_components"] == 3
    assert (results["settings"]["I"], results["settings"]["L"]) == (2, 3)
    assert [m["name"] for m in results["motions"]] == list(MOTIONS)
    configurations = results["configurations"]
    assert [(c["motion"], c["reduction"], c["model"]) for c in configurations] == [
        (m, r, k) for m in MOTIONS for r in REDUCTIONS for k in ("gpdm", "bgpdm")
    ]
    for c in configurations:
        assert c["status"] == "ok", c.get("error")
        motion = next(m for m in results["motions"] if m["name"] == c["motion"])
        n_joints = len(motion["joints"])
        report = c["metrics"]
        assert set(report["latent"]) == {"smoothness", "crowding", "detached"}
        assert report["latent"]["smoothness"] > 0
        assert 0 <= report["latent"]["crowding"] <= 1 and 0 <= report["latent"]["detached"] <= 1
        assert len(report["reconstruction"]["joint_rmse"]) == n_joints
        assert len(report["reconstruction"]["range_ratio"]) == n_joints
        assert report["prediction"]["test_frames"] == FRAMES - TRAIN
        assert report["prediction"]["k"] == 10
        assert report["prediction"]["method"] == "filter"
        assert report["prediction"]["onestep_rmse"] > 0 and report["prediction"]["kstep_rmse"] > 0
        assert {"period", "amplitude_ratio", "settles"} <= set(report["rollout"])
        assert report["training"]["evaluations"] > 0 and report["training"]["fit_time_s"] > 0
        assert report["training"]["balanced"] == (c["model"] == "bgpdm")
        assert list(c["per_joint"]) == motion["joints"]
        assert c["summary"]["smoothness"] == report["latent"]["smoothness"]
        rough = report["restored_roughness"]
        assert len(rough["recorded"]) == len(rough["restored"]) == n_joints
        assert min(rough["recorded"]) > 0 and min(rough["restored"]) > 0


def test_restored_roughness_is_measured_on_the_training_angles(study: dict) -> None:
    results = study["results"]
    walk = load_motion(study["inputs"][0])
    joints = results["motions"][0]["joints"]
    train = walk.positions[:TRAIN, [walk.joint_names.index(j) for j in joints]]
    direct = np.mean(np.diff(train, n=2, axis=0) ** 2, axis=0)
    recorded = results["configurations"][0]["metrics"]["restored_roughness"]["recorded"]
    np.testing.assert_allclose(recorded, direct, rtol=1e-10)


def standardise(train: np.ndarray) -> np.ndarray:
    std = train.std(axis=0)
    return (train - train.mean(axis=0)) / np.where(std >= 1e-8, std, 1.0)


def cumulative(eigenvalues: np.ndarray) -> np.ndarray:
    positive = np.clip(np.sort(eigenvalues)[::-1], 0, None)
    return np.cumsum(positive[:6]) / positive.sum()


@pytest.mark.parametrize("index", [0, 1])
def test_contribution_rates_equal_the_direct_eigenvalues(study: dict, index: int) -> None:
    results = study["results"]
    motion = load_motion(study["inputs"][index])
    entry = results["motions"][index]
    train = motion.positions[:TRAIN, [motion.joint_names.index(j) for j in entry["joints"]]]
    z = standardise(train)
    tables = results["contribution"][entry["name"]]

    # Table 1: eigenvalues of the covariance of the z-scored poses.
    pca = np.linalg.eigvalsh(np.cov(z, rowvar=False))
    np.testing.assert_allclose(tables["pca"]["rates"], cumulative(pca), rtol=1e-9)
    assert tables["pca"]["n_negative"] == 0

    # Table 2: the double-centred Gram matrix of eq. 17 with the paper's set A.
    sq = np.sum((z[:, None, :] - z[None, :, :]) ** 2, axis=-1)
    gram = 0.1 * np.exp(-sq / (2 * 4.0**2)) + 20.0 * np.tanh(0.04 * z @ z.T - 1.0)
    n = len(z)
    centring = np.eye(n) - np.full((n, n), 1.0 / n)
    eigenvalues = np.linalg.eigvalsh(centring @ gram @ centring)
    np.testing.assert_allclose(tables["rbf_ht_a"]["rates"], cumulative(eigenvalues), rtol=1e-8)
    tol = n * np.finfo(float).eps * np.abs(eigenvalues).max()
    negative = eigenvalues[eigenvalues < -tol]
    assert tables["rbf_ht_a"]["n_negative"] == negative.size
    if negative.size:
        assert tables["rbf_ht_a"]["most_negative"] == pytest.approx(negative.min(), rel=1e-6)


def test_rankings_reference_and_claims_are_complete(study: dict) -> None:
    results = study["results"]
    for motion in MOTIONS:
        ranking = results["rankings"][motion]
        assert [r["place"] for r in ranking] == [1, 2, 3, 4]
        assert [r["mean_rank"] for r in ranking] == sorted(r["mean_rank"] for r in ranking)
        # The paper's final model is in the study, so Fig. 16 shows it.
        assert results["reference"][motion] == {"reduction": "rbf_ht_a", "model": "bgpdm"}
    claims = results["claims"]
    assert [c["id"] for c in claims] == list(range(1, 8))
    assert [c["claim"] for c in claims] == list(CLAIMS)
    for claim in claims:
        assert {"claim", "holds", "rule", "numbers"} <= set(claim)
        assert claim["holds"] in (True, False, None)
        if claim["holds"] is None:
            assert claim["reason"]
        for item in claim["numbers"]:
            assert item["holds"] in (True, False, None)
    by_id = {c["id"]: c for c in claims}
    # Testable with PCA + RBF-HT A on both motions and both models:
    assert isinstance(by_id[2]["holds"], bool) and len(by_id[2]["numbers"]) == 4
    assert isinstance(by_id[6]["holds"], bool) and len(by_id[6]["numbers"]) == 4
    assert isinstance(by_id[7]["holds"], bool) and len(by_id[7]["numbers"]) == 2
    # ... and not testable: no Table 2 kernel, no auto-encoder, no RBF/tanh/linear/poly.
    for number in (1, 3, 4, 5):
        assert by_id[number]["holds"] is None
    # Claim 2's verdict is the conjunction of its per-motion comparisons, as stated.
    items = by_id[2]["numbers"]
    assert by_id[2]["holds"] == all(i["pca"] > i["kpca_median"] for i in items)
    smooth = {
        (c["motion"], c["reduction"], c["model"]): c["metrics"]["latent"]["smoothness"]
        for c in results["configurations"]
    }
    for item in items:
        assert item["pca"] == smooth[(item["motion"], "pca", item["model"])]
        assert item["kpca_median"] == smooth[(item["motion"], "rbf_ht_a", item["model"])]


def test_report_has_tables_ranking_claims_and_figures(study: dict) -> None:
    report = (study["out"] / "report.md").read_text()
    results = study["results"]
    assert "## Verdict on the paper's claims" in report
    for claim in CLAIMS:
        assert claim in report
    for motion in MOTIONS:
        assert f"## {motion}" in report
        assert f"![{motion}: latent trajectories (Figs. 6-15)]({motion}_latent_grid.png)" in report
        tables = results["contribution"][motion]
        pca, kpca = tables["pca"]["rates"][2], tables["rbf_ht_a"]["rates"][2]
        assert f"| 3-D | {100 * pca:.2f} | {100 * kpca:.2f} |" in report
    assert report.count("### Ranking") == len(MOTIONS)
    assert "## Failed configurations\n\nNone." in report


# --- parallel run, failures, inputs ---------------------------------------------------------------


def test_two_jobs_run_in_single_threaded_workers_and_match_one_job(
    study: dict, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    before = os.environ.get("OPENBLAS_NUM_THREADS")
    argv = ["study", str(study["inputs"][1]), "--out", str(out), "--reductions", "rbf_ht_a"]
    assert main([*argv, "--jobs", "2", *TINY]) == 0
    assert os.environ.get("OPENBLAS_NUM_THREADS") == before  # the parent's is restored
    results = json.loads((out / "results.json").read_text())
    assert results["settings"]["jobs"] == 2
    parallel = results["configurations"]
    assert [c["model"] for c in parallel] == ["gpdm", "bgpdm"]  # task order, not finish order
    serial = {
        c["model"]: c
        for c in study["results"]["configurations"]
        if (c["motion"], c["reduction"]) == ("hand_wave", "rbf_ht_a")
    }
    for c in parallel:
        assert c["status"] == "ok", c.get("error")
        assert c["worker"]["pid"] != os.getpid()
        assert c["worker"]["blas_threads"] == ONE_BLAS_THREAD
        one_job = serial[c["model"]]
        assert one_job["worker"]["pid"] == os.getpid()
        assert one_job["worker"]["blas_threads"] == ONE_BLAS_THREAD  # limited in-process too
        assert c["metrics"]["latent"]["smoothness"] == pytest.approx(
            one_job["metrics"]["latent"]["smoothness"], rel=1e-6
        )
        np.testing.assert_allclose(
            c["metrics"]["reconstruction"]["joint_rmse"],
            one_job["metrics"]["reconstruction"]["joint_rmse"],
            rtol=1e-6,
        )
    # 2 panels: one row of two.
    assert_png(out / "hand_wave_latent_grid.png", (2 * 400, 360))


def test_a_failing_configuration_is_recorded_not_fatal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    import nao_gpdm.reduction as reduction

    original = reduction.make_reduction

    def broken(name: str, *args, **kwargs):
        if name == "rbf":
            raise ValueError("constructed failure of the rbf reduction")
        return original(name, *args, **kwargs)

    monkeypatch.setattr(reduction, "make_reduction", broken)
    inputs = write_motions(tmp_path / "in")
    out = tmp_path / "out"
    argv = ["study", str(inputs[0]), "--out", str(out), "--reductions", "pca,rbf"]
    assert main([*argv, "--models", "bgpdm", "--jobs", "1", *TINY]) == 0
    results = json.loads((out / "results.json").read_text())
    status = {c["reduction"]: c for c in results["configurations"]}
    assert status["pca"]["status"] == "ok"
    assert status["rbf"]["status"] == "failed"
    assert "constructed failure" in status["rbf"]["error"]
    assert results["failed"] == [
        {
            "motion": "walk_forward",
            "reduction": "rbf",
            "model": "bgpdm",
            "error": status["rbf"]["error"],
        }
    ]
    assert "constructed failure" in results["contribution"]["walk_forward"]["rbf"]["error"]
    report = (out / "report.md").read_text()
    assert "walk_forward kPCA RBF / B-GPDM: ValueError: constructed failure" in report
    assert "| kPCA RBF / B-GPDM | FAILED |" in report
    # Fig. 16 falls back to the fitted B-GPDM; the grid has the one fitted panel.
    assert results["reference"]["walk_forward"] == {"reduction": "pca", "model": "bgpdm"}
    assert_png(out / "walk_forward_latent_grid.png", (400, 360))
    assert "failed: walk_forward rbf bgpdm" in capsys.readouterr().out


def test_default_inputs_are_the_shipped_bags_or_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    import nao_gpdm.launch
    from nao_gpdm.commands.study import default_inputs

    paths = default_inputs()
    assert [p.name for p in paths] == ["walk_forward", "lateral_walk", "hand_wave"]
    assert all((p / "metadata.yaml").is_file() for p in paths)
    # As if installed without the bags: no source tree, an empty prefix.
    monkeypatch.setattr(nao_gpdm.launch, "SOURCE_ROOT", None)
    monkeypatch.setattr("nao_gpdm.shipped.SOURCE_ROOT", None)
    monkeypatch.setattr("sys.prefix", str(tmp_path / "prefix"))
    assert main(["study", "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert "shipped bags are not found" in error and "pass bag directories" in error
    assert not (tmp_path / "out").exists()


def test_bad_options_are_rejected(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["study", "--reductions", "pca,nonsense"])
    assert exit_info.value.code == 2
    assert "nonsense" in capsys.readouterr().err
    inputs = write_motions(tmp_path / "in", frames=60)
    assert main(["study", str(inputs[0]), "--out", str(tmp_path / "o"), *TINY]) == 2
    assert "fewer than the 100 training frames" in capsys.readouterr().err
    assert main(["study", str(inputs[0]), "--jobs", "0"]) == 2
    # A bad setting is reported with the option that sets it.
    assert main(["study", str(inputs[0]), "--out", str(tmp_path / "o"), "-I", "0"]) == 2
    assert "--iterations: must be an integer >= 1, got 0" in capsys.readouterr().err


# --- metrics, ranking and claim rules on constructed numbers -----------------------------------


def circle(n: int = 120) -> np.ndarray:
    a = 2 * np.pi * np.arange(n) / n
    return np.column_stack([np.cos(a), np.sin(a), np.zeros(n)])


def hairpin(n: int = 60) -> np.ndarray:
    out = np.column_stack([np.arange(n + 1.0), np.zeros(n + 1), np.zeros(n + 1)])
    back = np.column_stack([np.arange(n, -1.0, -1), np.full(n + 1, 0.1), np.zeros(n + 1)])
    return np.vstack([out, back])


def with_jump(n: int = 120) -> np.ndarray:
    latent = circle(n)
    latent[n // 2 :] += np.array([5.0, 0.0, 0.0])
    return latent


def pose_along(latent: np.ndarray) -> np.ndarray:
    # A pose that changes monotonically along the trajectory (never repeats).
    angle = 0.9 * 2 * np.pi * np.arange(len(latent)) / len(latent)
    return np.column_stack([np.cos(angle), np.sin(angle)])


def test_constructed_trajectories_have_the_known_metrics() -> None:
    smooth_circle = circle()
    assert metrics.smoothness(smooth_circle) == pytest.approx(2 * (1 - np.cos(2 * np.pi / 120)))
    assert metrics.crowding(smooth_circle, pose_along(smooth_circle)) == 0.0
    assert metrics.detached_fraction(smooth_circle) == 0.0
    doubled = hairpin()
    assert metrics.crowding(doubled, pose_along(doubled)) > 0.8
    jumped = with_jump()
    assert metrics.detached_fraction(jumped) == pytest.approx(1 / 119)
    assert metrics.crowding(jumped, pose_along(jumped)) == 0.0
    assert metrics.smoothness(jumped) > 10 * metrics.smoothness(smooth_circle)


def fake_configuration(motion: str, reduction: str, model: str, latent: np.ndarray) -> dict:
    poses = pose_along(latent)
    report = {
        "latent": {
            "smoothness": metrics.smoothness(latent),
            "crowding": metrics.crowding(latent, poses),
            "detached": metrics.detached_fraction(latent),
        },
        "reconstruction": {"rmse": 0.01, "joint_rmse": [0.01, 0.01], "range_ratio": [0.9, 1.0]},
        "rollout": {"settles": True, "period_ratio": 1.0, "amplitude_ratio": 1.0},
        "training": {"fit_time_s": 1.0, "evaluations": 10},
        "prediction": {"onestep_rmse": 0.01, "kstep_rmse": 0.02},
    }
    row = {
        "motion": motion,
        "reduction": reduction,
        "model": model,
        "status": "ok",
        "metrics": report,
    }
    row["summary"] = summarise(row)
    return row


def test_ranking_puts_the_smooth_uncrowded_trajectory_first() -> None:
    rows = [
        fake_configuration("m", "linear", "gpdm", hairpin()),
        fake_configuration("m", "rbf", "gpdm", circle()),
        fake_configuration("m", "tanh", "gpdm", with_jump()),
    ]
    ranking = rank_configurations(rows)
    # smoothness: circle < hairpin (one U-turn) < jump; crowding: circle = jump = 0 <
    # hairpin; detached: circle = hairpin = 0 < jump; the other metrics tie (rank 2).
    assert [r["reduction"] for r in ranking] == ["rbf", "linear", "tanh"]
    expected = {"rbf": (1 + 1.5 + 1.5 + 6) / 6, "linear": (2 + 3 + 1.5 + 6) / 6}
    expected["tanh"] = (3 + 1.5 + 3 + 6) / 6
    for row in ranking:
        assert row["mean_rank"] == pytest.approx(expected[row["reduction"]])
    assert ranking[0]["ranks"]["smoothness"] == 1.0 and ranking[0]["ranks"]["crowding"] == 1.5
    # Equal prediction errors share the average rank.
    assert {r["ranks"]["onestep_rmse"] for r in ranking} == {2.0}


def constructed_results(smooth: dict, crowd: dict | None = None, rates=None) -> dict:
    """A results dict with the given smoothness (and crowding) per (motion, reduction, model)."""
    crowd = crowd or {}
    motions = sorted({key[0] for key in smooth})
    configurations = []
    for (motion, reduction, model), value in smooth.items():
        summary = {"smoothness": value, "crowding": crowd.get((motion, reduction, model), 0.0)}
        configurations.append(
            {
                "motion": motion,
                "reduction": reduction,
                "model": model,
                "status": "ok",
                "summary": summary,
            }
        )
    return {
        "settings": {
            "models": [m for m in ("gpdm", "bgpdm") if any(k[2] == m for k in smooth)],
            "reductions": sorted({k[1] for k in smooth}),
        },
        "motions": [{"name": m} for m in motions],
        "contribution": rates or {},
        "configurations": configurations,
        "restoration": {},
    }


def claim(results: dict, number: int) -> dict:
    return evaluate_claims(results)[number - 1]


def test_claim_rules_on_constructed_numbers() -> None:
    smooth = {}
    for motion in ("walk_forward", "hand_wave"):
        for model in ("gpdm", "bgpdm"):
            base = 0.1 if model == "bgpdm" else 0.2
            smooth |= {
                (motion, "pca", model): 3 * base,
                (motion, "autoencoder", model): 0.5 * base,  # smoother than kPCA
                (motion, "linear", model): 2 * base,
                (motion, "polynomial", model): 2.5 * base,
                (motion, "tanh", model): base,
                (motion, "rbf", model): 1.1 * base,
                (motion, "rbf_ht_a", model): 1.2 * base,
            }
    crowd = {("hand_wave", "rbf", m): 0.2 for m in ("gpdm", "bgpdm")}
    crowd |= {("hand_wave", "rbf_ht_a", "gpdm"): 0.05, ("hand_wave", "rbf_ht_a", "bgpdm"): 0.2}
    results = constructed_results(smooth, crowd)
    # kPCA medians per model: median(2, 2.5, 1, 1.1, 1.2) x base = 1.2 x base.
    two = claim(results, 2)
    assert two["holds"] is True
    assert sorted(i["kpca_median"] for i in two["numbers"]) == pytest.approx(
        [0.12, 0.12, 0.24, 0.24]
    )
    assert claim(results, 3)["holds"] is False
    assert claim(results, 4)["holds"] is True
    assert claim(results, 6)["holds"] is True
    assert claim(results, 6)["fraction_holding"] == 1.0
    five = claim(results, 5)  # reduced with GPDM, equal (not reduced) with B-GPDM
    assert five["holds"] is False
    assert [i["holds"] for i in five["numbers"]] == [True, False]
    # One motion where tanh is rougher than linear breaks claim 4 for all.
    results = constructed_results(smooth | {("walk_forward", "tanh", "gpdm"): 0.45})
    assert claim(results, 4)["holds"] is False
    assert sum(not i["holds"] for i in claim(results, 4)["numbers"]) == 1
    # Without a hand-wave motion claim 5 cannot be tested.
    walk_only = {k: v for k, v in smooth.items() if k[0] == "walk_forward"}
    assert claim(constructed_results(walk_only), 5)["holds"] is None


def test_claim_one_uses_the_walk_motions_and_table_two_kernels() -> None:
    def table(two: float, three: float) -> dict:
        return {"rates": [0.5, two, three, 0.97, 0.98, 0.99]}

    good = {k: table(0.87, 0.95) for k in ("linear", "polynomial", "rbf", "tanh")}
    rates = {"walk_forward": good, "hand_wave": {"rbf": table(0.99, 0.999)}}
    smooth = {("walk_forward", "rbf", "gpdm"): 0.1, ("hand_wave", "rbf", "gpdm"): 0.1}
    one = claim(constructed_results(smooth, rates=rates), 1)
    assert one["holds"] is True  # hand_wave is not walk data: not judged
    assert {i["motion"] for i in one["numbers"]} == {"walk_forward"}
    rates["walk_forward"] = good | {"tanh": table(0.87, 0.93)}
    assert claim(constructed_results(smooth, rates=rates), 1)["holds"] is False
    rates["walk_forward"] = good | {"linear": table(0.89, 0.95)}
    assert claim(constructed_results(smooth, rates=rates), 1)["holds"] is False


def test_restoration_check_thresholds() -> None:
    t = np.arange(200)
    names = ["LKneePitch", "RKneePitch", "HeadYaw"]
    recorded = np.column_stack(
        [0.5 * np.sin(t / 10), 0.5 * np.cos(t / 10), 1e-4 * np.sin(t)]  # HeadYaw barely moves
    )
    recorded = recorded + np.random.default_rng(0).normal(scale=0.002, size=recorded.shape)
    close = 0.95 * np.column_stack([0.5 * np.sin(t / 10), 0.5 * np.cos(t / 10), np.zeros(200)])

    def report_for(restored: np.ndarray) -> dict:
        errors = metrics.reconstruction_errors(recorded, restored)
        return {
            "reconstruction": {
                "joint_rmse": list(errors["joint_rmse"]),
                "range_ratio": list(errors["range_ratio"]),
            },
            "restored_roughness": {
                "recorded": list(metrics.joint_roughness(recorded)),
                "restored": list(metrics.joint_roughness(restored)),
            },
        }

    check = restoration_check(names, recorded, report_for(close))
    assert list(check["judged_joints"]) == ["LKneePitch", "RKneePitch"]  # HeadYaw is not Fig. 16
    assert check["follows"] and check["smoother"] and check["reduced_range"] and check["holds"]
    rmse = check["judged_joints"]["LKneePitch"]["rmse"]
    assert rmse == pytest.approx(np.sqrt(np.mean((close[:, 0] - recorded[:, 0]) ** 2)))
    # An offset of 10 % of the range is not "following closely" (threshold 5 %).
    shifted = close + np.array([0.1, 0.0, 0.0])
    assert not restoration_check(names, recorded, report_for(shifted))["follows"]
    # Restoring the noisy recording itself is neither smoother nor shrunk.
    same = restoration_check(names, recorded, report_for(recorded.copy()))
    assert not same["smoother"] and not same["reduced_range"] and not same["holds"]
    assert math.isclose(same["judged_joints"]["RKneePitch"]["roughness_ratio"], 1.0)
