"""The paper's visual judgements as numbers: headline rows, rankings, claim verdicts.

:func:`summarise` gives one configuration's table row, :func:`rank_configurations`
orders a motion's configurations, and :func:`evaluate_claims` judges each of
:data:`CLAIMS` by a rule stated in its result (holds / does not hold, with the
compared numbers; not tested when the study lacks what the claim is about).
Everything here reads the JSON-able results of :func:`nao_gpdm.study.run_study`
(or hand-made ones), so a verdict can be recomputed from ``results.json``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from nao_gpdm.study.settings import reduction_label

__all__ = [
    "CLAIMS",
    "FOLLOW_RMSE_FRACTION",
    "KPCA_REDUCTIONS",
    "MOVING_FRACTION",
    "RANKING_METRICS",
    "REFERENCE_CONFIGURATION",
    "TABLE2_KERNELS",
    "evaluate_claims",
    "metric_value",
    "rank_configurations",
    "reference_configuration",
    "reference_for",
    "restoration_check",
    "summarise",
]

#: The paper's claims, as the issue states them; :func:`evaluate_claims` tests each.
CLAIMS: tuple[str, ...] = (
    "3-D kernel PCA keeps more than 94 % of the variance on walk data, 2-D less than 88 %.",
    "Standard PCA gives less smooth latent models than kernel PCA.",
    "The auto-encoder initialisation gives less smooth models than kernel PCA.",
    "RBF and tanh kernels give smoother models than linear and polynomial.",
    "RBF-HT reduces the crowding of the hand-wave model compared with RBF.",
    "B-GPDM gives smoother models than GPDM.",
    "Restored joint angles follow the recorded ones closely and are smoother, "
    "with a reduced range for some joints.",
)
#: The kernel PCA family: what "kernel PCA" means in claims 2 and 3.
KPCA_REDUCTIONS: tuple[str, ...] = ("linear", "polynomial", "tanh", "rbf", "rbf_ht_a", "rbf_ht_b")
#: The kernels of the paper's Table 2, which claim 1 is about.
TABLE2_KERNELS: tuple[str, ...] = ("linear", "polynomial", "rbf", "tanh")
#: The paper's final model (Figs. 14 and 16): RBF-HT set A kernel PCA with B-GPDM.
REFERENCE_CONFIGURATION: tuple[str, str] = ("rbf_ht_a", "bgpdm")
#: Restored angles "follow closely" when each judged joint's RMSE is at most this
#: fraction of its recorded range: in a Fig. 16 panel whose height is the joint's
#: range, 5 % is a few pixels, i.e. the two curves overlap as the paper describes.
FOLLOW_RMSE_FRACTION = 0.05
#: A joint "moves" when its range is at least this fraction of the motion's largest
#: joint range (as in :func:`nao_gpdm.metrics.rollout_report`).
MOVING_FRACTION = 0.05
#: Metrics the ranking averages ranks over (all: lower is better).
RANKING_METRICS: tuple[str, ...] = (
    "smoothness",
    "crowding",
    "detached",
    "reconstruction_rmse",
    "onestep_rmse",
    "kstep_rmse",
)


def metric_value(value: Any) -> float:
    """A metric as a float; None (how ``results.json`` writes NaN) becomes NaN."""
    return float("nan") if value is None else float(value)


# -- table rows and ranking -----------------------------------------------------------------------


def summarise(configuration: Mapping[str, Any]) -> dict[str, Any]:
    """The headline numbers of one successful configuration (the report's table row)."""
    report = configuration["metrics"]
    latent, recon, rollout = report["latent"], report["reconstruction"], report["rollout"]
    ratios = np.array([metric_value(v) for v in recon["range_ratio"]])
    any_ratio = bool(np.any(np.isfinite(ratios)))
    prediction = report.get("prediction") or {}
    return {
        "smoothness": metric_value(latent["smoothness"]),
        "crowding": metric_value(latent["crowding"]),
        "detached": metric_value(latent["detached"]),
        "reconstruction_rmse": metric_value(recon["rmse"]),
        "range_ratio_min": float(np.nanmin(ratios)) if any_ratio else math.nan,
        "range_ratio_mean": float(np.nanmean(ratios)) if any_ratio else math.nan,
        "onestep_rmse": metric_value(prediction.get("onestep_rmse")),
        "kstep_rmse": metric_value(prediction.get("kstep_rmse")),
        "rollout_settles": bool(rollout["settles"]),
        "rollout_period_ratio": metric_value(rollout["period_ratio"]),
        "rollout_amplitude_ratio": metric_value(rollout["amplitude_ratio"]),
        "fit_time_s": metric_value(report["training"]["fit_time_s"]),
        "evaluations": int(report["training"]["evaluations"]),
    }


def _ranks(values: Sequence[float]) -> np.ndarray:
    """Average ranks (1 = lowest); NaN ranks last."""
    from scipy.stats import rankdata

    array = np.array(values, dtype=float)
    filled = np.where(np.isfinite(array), array, np.inf)
    return rankdata(filled, method="average")


def rank_configurations(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Order one motion's successful configurations by their mean rank over :data:`RANKING_METRICS`.

    ``rows`` carry ``reduction``, ``model`` and ``summary`` (:func:`summarise`).
    Ties share the average rank; a metric that is NaN for every row (e.g. no
    held-out frames) is left out; a NaN value ranks last.
    """
    if not rows:
        return []
    used = [
        name for name in RANKING_METRICS if any(math.isfinite(row["summary"][name]) for row in rows)
    ]
    per_metric = {name: _ranks([row["summary"][name] for row in rows]) for name in used}
    ranked = []
    for i, row in enumerate(rows):
        ranks = {name: float(per_metric[name][i]) for name in used}
        ranked.append(
            {
                "reduction": row["reduction"],
                "model": row["model"],
                "mean_rank": float(np.mean(list(ranks.values()))) if ranks else math.nan,
                "ranks": ranks,
            }
        )
    ranked.sort(key=lambda r: (r["mean_rank"], r["reduction"], r["model"]))
    for place, row in enumerate(ranked, start=1):
        row["place"] = place
    return ranked


def reference_for(available: Sequence[tuple[str, str]]) -> tuple[str, str] | None:
    """The paper's final model (RBF-HT A, B-GPDM) if fitted, else the first fitted B-GPDM,
    else the first fitted configuration (in the study's order)."""
    if not available:
        return None
    if REFERENCE_CONFIGURATION in available:
        return REFERENCE_CONFIGURATION
    balanced = [pair for pair in available if pair[1] == "bgpdm"]
    return balanced[0] if balanced else available[0]


def reference_configuration(results: Mapping[str, Any], motion: str) -> Mapping[str, Any] | None:
    """The configuration record Fig. 16 and claim 7 use for ``motion`` (:func:`reference_for`)."""
    rows = [r for r in results["configurations"] if r["motion"] == motion and r["status"] == "ok"]
    choice = reference_for([(r["reduction"], r["model"]) for r in rows])
    if choice is None:
        return None
    return next(r for r in rows if (r["reduction"], r["model"]) == choice)


def restoration_check(
    joint_names: Sequence[str],
    recorded: np.ndarray,
    metrics_report: Mapping[str, Any],
) -> dict[str, Any]:
    """Claim 7 for one model: does the restored motion follow, smooth and shrink?

    Judged joints: the Fig. 16 joints (shoulder, knee, ankle pitches) that move
    (range >= :data:`MOVING_FRACTION` of the largest joint range); all moving
    joints if none of them does. ``follows``: every judged joint's RMSE is at most
    :data:`FOLLOW_RMSE_FRACTION` of its recorded range. ``smoother``: every judged
    joint's restored mean squared second difference is below the recorded one.
    ``reduced_range``: some moving joint has restored/recorded range < 1.
    """
    from nao_gpdm.plotting import FIG16_JOINTS

    names = list(joint_names)
    ranges = np.ptp(np.asarray(recorded, dtype=float), axis=0)
    moving = ranges >= MOVING_FRACTION * ranges.max()
    judged = [n for n in FIG16_JOINTS if n in names and moving[names.index(n)]]
    if not judged:
        judged = [n for n, m in zip(names, moving) if m]
    recon = metrics_report["reconstruction"]
    rough = metrics_report["restored_roughness"]
    joints = {}
    for name in judged:
        j = names.index(name)
        rmse = float(recon["joint_rmse"][j])
        joints[name] = {
            "rmse": rmse,
            "range": float(ranges[j]),
            "rmse_to_range": rmse / float(ranges[j]),
            "roughness_recorded": float(rough["recorded"][j]),
            "roughness_restored": float(rough["restored"][j]),
            "roughness_ratio": float(rough["restored"][j]) / float(rough["recorded"][j]),
            "range_ratio": metric_value(recon["range_ratio"][j]),
        }
    shrunk = {
        n: metric_value(recon["range_ratio"][j])
        for j, n in enumerate(names)
        if moving[j] and metric_value(recon["range_ratio"][j]) < 1.0
    }
    follows = all(v["rmse_to_range"] <= FOLLOW_RMSE_FRACTION for v in joints.values())
    smoother = all(v["roughness_ratio"] < 1.0 for v in joints.values())
    return {
        "judged_joints": joints,
        "follows": bool(follows),
        "smoother": bool(smoother),
        "reduced_range": bool(shrunk),
        "joints_with_reduced_range": shrunk,
        "holds": bool(follows and smoother and shrunk),
    }


# -- the claim judges ------------------------------------------------------------------------------


def _is_walk(name: str) -> bool:
    return "walk" in name.lower()


def _is_wave(name: str) -> bool:
    return "wave" in name.lower()


def _claim(number: int, holds: bool | None, rule: str, numbers: Any, **extra: Any) -> dict:
    return {
        "id": number,
        "claim": CLAIMS[number - 1],
        "holds": holds,
        "rule": rule,
        "numbers": numbers,
        **extra,
    }


def _untested(number: int, rule: str, reason: str) -> dict[str, Any]:
    return _claim(number, None, rule, [], reason=reason)


def _all_hold(items: Sequence[Mapping[str, Any]]) -> bool:
    return all(item["holds"] for item in items)


def _smoothness_table(results: Mapping[str, Any]) -> dict[tuple[str, str, str], float]:
    table = {}
    for row in results["configurations"]:
        if row["status"] == "ok":
            value = row["summary"]["smoothness"]
            if math.isfinite(value):
                table[(row["motion"], row["reduction"], row["model"])] = value
    return table


def _claim_rates(results: Mapping[str, Any]) -> dict[str, Any]:
    rule = (
        "For every walk motion (name contains 'walk') and every Table 2 kernel "
        f"({', '.join(TABLE2_KERNELS)}) studied: 3-D cumulative contribution rate > 94 % "
        "and 2-D < 88 %. Rates are on the training frames; RBF-HT is reported but not judged "
        "(the paper's Table 2 has no RBF-HT column)."
    )
    items = []
    for motion in results["motions"]:
        if not _is_walk(motion["name"]):
            continue
        for kernel in TABLE2_KERNELS:
            table = results["contribution"].get(motion["name"], {}).get(kernel)
            if table is None or "rates" not in table or len(table["rates"]) < 3:
                continue
            two, three = table["rates"][1], table["rates"][2]
            items.append(
                {
                    "motion": motion["name"],
                    "kernel": kernel,
                    "rate_2d": two,
                    "rate_3d": three,
                    "holds": bool(three > 0.94 and two < 0.88),
                }
            )
        for kernel in ("rbf_ht_a", "rbf_ht_b"):
            table = results["contribution"].get(motion["name"], {}).get(kernel)
            if table is not None and "rates" in table and len(table["rates"]) >= 3:
                items.append(
                    {
                        "motion": motion["name"],
                        "kernel": kernel,
                        "rate_2d": table["rates"][1],
                        "rate_3d": table["rates"][2],
                        "holds": None,
                        "judged": False,
                    }
                )
    judged = [item for item in items if item.get("judged", True)]
    if not judged:
        return _untested(1, rule, "no walk motion with a Table 2 kernel in this study")
    return _claim(1, all(item["holds"] for item in judged), rule, items)


def _claim_family(results: Mapping[str, Any], number: int, baseline: str) -> dict[str, Any]:
    rule = (
        f"On every motion, for each model: the {reduction_label(baseline)} latent's smoothness "
        "(METHOD.md section 4; lower is smoother) is higher than the median smoothness over "
        f"the kernel PCA kernels studied ({', '.join(KPCA_REDUCTIONS)})."
    )
    smooth = _smoothness_table(results)
    items = []
    for motion in results["motions"]:
        for model in results["settings"]["models"]:
            base = smooth.get((motion["name"], baseline, model))
            family = {
                kernel: smooth[(motion["name"], kernel, model)]
                for kernel in KPCA_REDUCTIONS
                if (motion["name"], kernel, model) in smooth
            }
            if base is None or not family:
                continue
            median = float(np.median(list(family.values())))
            items.append(
                {
                    "motion": motion["name"],
                    "model": model,
                    baseline: base,
                    "kpca_median": median,
                    "kpca": family,
                    "holds": bool(base > median),
                }
            )
    if not items:
        return _untested(
            number, rule, f"needs {baseline} and at least one kernel PCA reduction, both fitted"
        )
    return _claim(number, _all_hold(items), rule, items)


def _claim_kernels(results: Mapping[str, Any]) -> dict[str, Any]:
    rule = (
        "On every motion, for each model: both the RBF and the tanh latent are smoother "
        "(lower smoothness) than both the linear and the polynomial latent."
    )
    smooth = _smoothness_table(results)
    items = []
    for motion in results["motions"]:
        for model in results["settings"]["models"]:
            values = {
                k: smooth.get((motion["name"], k, model))
                for k in ("rbf", "tanh", "linear", "polynomial")
            }
            if any(v is None for v in values.values()):
                continue
            smooth_side = max(values["rbf"], values["tanh"])
            rough_side = min(values["linear"], values["polynomial"])
            items.append(
                {
                    "motion": motion["name"],
                    "model": model,
                    **values,
                    "holds": bool(smooth_side < rough_side),
                }
            )
    if not items:
        return _untested(4, rule, "needs rbf, tanh, linear and polynomial, all fitted")
    return _claim(4, _all_hold(items), rule, items)


def _claim_crowding(results: Mapping[str, Any]) -> dict[str, Any]:
    rule = (
        "On every hand-wave motion (name contains 'wave'), for each model: the RBF-HT set A "
        "latent (the paper's Fig. 13 configuration) has less crowding than the RBF latent "
        "(strictly; equal crowding is no reduction). Set B is reported, not judged."
    )
    crowd = {
        (row["motion"], row["reduction"], row["model"]): row["summary"]["crowding"]
        for row in results["configurations"]
        if row["status"] == "ok" and math.isfinite(row["summary"]["crowding"])
    }
    items = []
    for motion in results["motions"]:
        if not _is_wave(motion["name"]):
            continue
        for model in results["settings"]["models"]:
            rbf = crowd.get((motion["name"], "rbf", model))
            set_a = crowd.get((motion["name"], "rbf_ht_a", model))
            if rbf is None or set_a is None:
                continue
            items.append(
                {
                    "motion": motion["name"],
                    "model": model,
                    "rbf": rbf,
                    "rbf_ht_a": set_a,
                    "rbf_ht_b": crowd.get((motion["name"], "rbf_ht_b", model)),
                    "holds": bool(set_a < rbf),
                }
            )
    if not items:
        return _untested(5, rule, "needs a hand-wave motion with rbf and rbf_ht_a fitted")
    return _claim(5, _all_hold(items), rule, items)


def _claim_balanced(results: Mapping[str, Any]) -> dict[str, Any]:
    rule = (
        "On every motion, for every reduction: the B-GPDM latent is smoother (lower "
        "smoothness) than the GPDM latent with the same reduction."
    )
    smooth = _smoothness_table(results)
    items = []
    for motion in results["motions"]:
        for reduction in results["settings"]["reductions"]:
            plain = smooth.get((motion["name"], reduction, "gpdm"))
            balanced = smooth.get((motion["name"], reduction, "bgpdm"))
            if plain is None or balanced is None:
                continue
            items.append(
                {
                    "motion": motion["name"],
                    "reduction": reduction,
                    "gpdm": plain,
                    "bgpdm": balanced,
                    "holds": bool(balanced < plain),
                }
            )
    if not items:
        return _untested(6, rule, "needs GPDM and B-GPDM fitted with the same reduction")
    held = sum(item["holds"] for item in items)
    return _claim(6, _all_hold(items), rule, items, fraction_holding=held / len(items))


def _claim_restoration(results: Mapping[str, Any], restoration: Mapping[str, Any]) -> dict:
    rule = (
        "On every motion, for the reference model (RBF-HT A + B-GPDM, the paper's Fig. 16 "
        "model; else the first fitted B-GPDM): each judged joint (the Fig. 16 joints that "
        f"move, range >= {MOVING_FRACTION:.0%} of the largest) has restored-vs-recorded RMSE "
        f"<= {FOLLOW_RMSE_FRACTION:.0%} of its recorded range (the curves overlap at Fig. 16's "
        "scale), a lower mean squared second difference restored than recorded (smoother), "
        "and at least one moving joint has restored/recorded range ratio < 1."
    )
    items = [{"motion": motion, **check} for motion, check in restoration.items()]
    if not items:
        return _untested(7, rule, "no configuration fitted")
    return _claim(7, _all_hold(items), rule, items)


def evaluate_claims(
    results: Mapping[str, Any], restoration: Mapping[str, Any] | None = None
) -> list[dict[str, Any]]:
    """Each of :data:`CLAIMS` as ``{id, claim, holds, rule, numbers}``.

    ``holds`` is True/False by the stated ``rule`` (a claim holds when it holds on
    every motion and model it concerns), or None with a ``reason`` when this
    study's inputs cannot test it. ``numbers`` lists the compared values, each
    item with its own ``holds``. ``restoration`` maps motion -> :func:`restoration_check`
    (default: ``results["restoration"]``).
    """
    if restoration is None:
        restoration = results.get("restoration", {})
    return [
        _claim_rates(results),
        _claim_family(results, 2, "pca"),
        _claim_family(results, 3, "autoencoder"),
        _claim_kernels(results),
        _claim_crowding(results),
        _claim_balanced(results),
        _claim_restoration(results, restoration),
    ]
