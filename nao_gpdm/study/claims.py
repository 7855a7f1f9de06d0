"""The paper's visual judgements as numbers: table rows, rankings, claim verdicts.

:func:`summarise` gives one configuration's table row, :func:`rank_configurations`
orders a motion's configurations, and :func:`evaluate_claims` judges each of
:data:`CLAIMS` twice:

* ``holds``, the headline, at the **paper's scope**: the figures or tables, models
  and motion kinds the paper shows the claim on (:data:`CLAIM_SOURCES`), e.g. claim
  2 on GPDM only (Figs. 6 and 9-13 are GPDM), claim 4 without polynomial on
  hand-wave (Fig. 10(c): polynomial "works well" there);
* ``wider``: the rule on every motion and model studied, as ``holds_fraction``
  with the items that fail.

Motions are assigned to claims by their stated kind (:data:`~nao_gpdm.study.settings.MOTION_KINDS`),
never by name. A compared value that is NaN, or a configuration that failed,
makes its comparison "does not hold" and is listed in ``excluded``; a reduction
or model the study did not include is not a comparison at all. The two measured
equivalences (:mod:`nao_gpdm.study.equivalence`) enter where they decide a claim:
a kernel whose initial latent is PCA's is not counted as kernel PCA against PCA
(claim 2), and claim 5 names the plain kernel RBF-HT A is nearly equal to.

Everything here reads the JSON-able results of :func:`nao_gpdm.study.run_study`
(or hand-made ones), so a verdict can be recomputed from ``results.json``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from nao_gpdm.study.paper import PAPER_RATES
from nao_gpdm.study.restoration import FOLLOW_RMSE_FRACTION, MOVING_FRACTION, RANGE_MARGIN
from nao_gpdm.study.settings import MODEL_LABELS, PAPER_KINDS, configuration_label, reduction_label

__all__ = [
    "CLAIMS",
    "CLAIM_SOURCES",
    "KPCA_REDUCTIONS",
    "PAPER_GPDM_KERNELS",
    "PREDICTION_METRICS",
    "RANKING_METRICS",
    "REFERENCE_CONFIGURATION",
    "SHAPE_RATE_3D",
    "TABLE2_KERNELS",
    "describe_item",
    "evaluate_claims",
    "metric_value",
    "rank_configurations",
    "reference_configuration",
    "reference_for",
    "summarise",
]

#: The paper's claims, in its words; :func:`evaluate_claims` tests each.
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
#: Where the paper shows each claim (figure or table, and section).
CLAIM_SOURCES: tuple[str, ...] = (
    "Tables 1 and 2 (sections 5.1, 5.3)",
    "Fig. 6 against Figs. 9-13 (sections 5.1, 5.3, 5.4)",
    "Fig. 8 against Figs. 9-13 (section 5.2)",
    "Figs. 9-12 (sections 5.3, 5.4)",
    "Fig. 12(c) against Fig. 13(c) (section 5.4)",
    "Fig. 13 against Fig. 14 (section 6)",
    "Fig. 16 (section 7)",
)
#: The kernel PCA family: what "kernel PCA" means in the wider rules of claims 2 and 3.
KPCA_REDUCTIONS: tuple[str, ...] = ("linear", "polynomial", "tanh", "rbf", "rbf_ht_a", "rbf_ht_b")
#: The kernel PCA models the paper fits with GPDM (Figs. 9-13; set B only with B-GPDM, Fig. 15).
PAPER_GPDM_KERNELS: tuple[str, ...] = ("linear", "polynomial", "tanh", "rbf", "rbf_ht_a")
#: The kernels of the paper's Table 2.
TABLE2_KERNELS: tuple[str, ...] = ("linear", "polynomial", "rbf", "tanh")
#: The paper's final model (Figs. 14 and 16): RBF-HT set A kernel PCA with B-GPDM.
REFERENCE_CONFIGURATION: tuple[str, str] = ("rbf_ht_a", "bgpdm")
#: METHOD.md section 2: match the shape of Tables 1-2, "3-D above about 90 %".
SHAPE_RATE_3D = 0.90
#: The paper's own thresholds (sections 5.1 and 5.3), the wider rule of claim 1:
#: reduction table -> (2-D below, 3-D above).
PAPER_THRESHOLDS: Mapping[str, tuple[float, float]] = {
    "Table 1": (0.85, 0.90),
    "Table 2": (0.88, 0.94),
}
#: Metrics the overall ranking averages ranks over (all: lower is better).
RANKING_METRICS: tuple[str, ...] = (
    "smoothness",
    "crowding",
    "detached",
    "reconstruction_rmse",
    "skill_1",
    "skill_k",
)
#: Metrics of the prediction ranking: the skill against the simple predictors
#: (model RMSE over the best baseline's; below 1 beats them all).
PREDICTION_METRICS: tuple[str, ...] = ("skill_1", "skill_k")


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
    horizons = prediction.get("horizons") or {}
    return {
        "smoothness": metric_value(latent["smoothness"]),
        "crowding": metric_value(latent["crowding"]),
        "detached": metric_value(latent["detached"]),
        "reconstruction_rmse": metric_value(recon["rmse"]),
        "range_ratio_min": float(np.nanmin(ratios)) if any_ratio else math.nan,
        "range_ratio_mean": float(np.nanmean(ratios)) if any_ratio else math.nan,
        "onestep_rmse": metric_value(prediction.get("onestep_rmse")),
        "kstep_rmse": metric_value(prediction.get("kstep_rmse")),
        "skill_1": metric_value(prediction.get("skill_1")),
        "skill_k": metric_value(prediction.get("skill_k")),
        "skill": {h: metric_value(row.get("skill")) for h, row in horizons.items()},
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


def rank_configurations(
    rows: Sequence[Mapping[str, Any]], metrics: Sequence[str] = RANKING_METRICS
) -> list[dict[str, Any]]:
    """Order one motion's successful configurations by their mean rank over ``metrics``.

    ``rows`` carry ``reduction``, ``model`` and ``summary`` (:func:`summarise`).
    Ties share the average rank; a metric that is NaN for every row (e.g. no
    held-out frames) is left out; a NaN value ranks last.
    """
    if not rows:
        return []
    used = [
        name
        for name in metrics
        if any(math.isfinite(metric_value(row["summary"].get(name))) for row in rows)
    ]
    per_metric = {
        name: _ranks([metric_value(row["summary"].get(name)) for row in rows]) for name in used
    }
    ranked = []
    for i, row in enumerate(rows):
        ranks = {name: float(per_metric[name][i]) for name in used}
        ranked.append(
            {
                "reduction": row["reduction"],
                "model": row["model"],
                "mean_rank": float(np.mean(list(ranks.values()))) if ranks else math.nan,
                "ranks": ranks,
                "values": {name: metric_value(row["summary"].get(name)) for name in used},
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
    """The configuration record Fig. 16 uses for ``motion`` (:func:`reference_for`)."""
    rows = [r for r in results["configurations"] if r["motion"] == motion and r["status"] == "ok"]
    choice = reference_for([(r["reduction"], r["model"]) for r in rows])
    if choice is None:
        return None
    return next(r for r in rows if (r["reduction"], r["model"]) == choice)


# -- looking values up ---------------------------------------------------------------------------


class _Lookup:
    """Values of the study's configurations, and why one is missing.

    :meth:`get` returns ``(value, None)`` for a finite value, ``(nan, reason)`` for a
    configuration the study includes whose value is NaN or whose fit failed; a
    configuration the study does not include is :meth:`studied` False.
    """

    def __init__(self, results: Mapping[str, Any]) -> None:
        self.results = results
        self.rows = {
            (r["motion"], r["reduction"], r["model"]): r for r in results["configurations"]
        }
        self.reductions = tuple(results["settings"]["reductions"])
        self.models = tuple(results["settings"]["models"])

    def studied(self, reduction: str, model: str) -> bool:
        return reduction in self.reductions and model in self.models

    def row(self, motion: str, reduction: str, model: str) -> Mapping[str, Any] | None:
        return self.rows.get((motion, reduction, model))

    def get(self, motion: str, reduction: str, model: str, metric: str) -> tuple[float, str | None]:
        row = self.row(motion, reduction, model)
        if row is None:
            return math.nan, "not fitted"
        if row["status"] != "ok":
            return math.nan, f"failed: {row.get('error', 'unknown error')}"
        value = metric_value(row["summary"].get(metric))
        if not math.isfinite(value):
            return math.nan, f"{metric} is NaN"
        return value, None


def _exclusion(motion: str, reduction: str, model: str, reason: str) -> dict[str, str]:
    return {"motion": motion, "reduction": reduction, "model": model, "reason": reason}


def _motions(results: Mapping[str, Any], kinds: Sequence[str] | None = None) -> list[dict]:
    """The study's motions (of ``kinds``; all if None), each ``{name, kind}``."""
    return [
        {"name": m["name"], "kind": m.get("kind", "other")}
        for m in results["motions"]
        if kinds is None or m.get("kind", "other") in kinds
    ]


# -- one claim's result --------------------------------------------------------------------------


def _summary(items: Sequence[Mapping[str, Any]], rule: str) -> dict[str, Any]:
    """The wider rule's result: fraction of its comparisons that hold, and those that fail."""
    held = sum(bool(item["holds"]) for item in items)
    return {
        "rule": rule,
        "n_items": len(items),
        "n_holding": held,
        "holds_fraction": held / len(items) if items else None,
        "failing": [dict(item) for item in items if not item["holds"]],
    }


def _claim(
    number: int,
    rule: str,
    items: Sequence[Mapping[str, Any]],
    wider_rule: str,
    wider_items: Sequence[Mapping[str, Any]],
    untested_reason: str,
    notes: Sequence[str] = (),
) -> dict[str, Any]:
    """A claim's JSON: the paper-scope verdict, per motion, the wider rule, exclusions."""
    per_motion: dict[str, bool] = {}
    for item in items:
        per_motion[item["motion"]] = per_motion.get(item["motion"], True) and bool(item["holds"])
    excluded = []
    for item in [*items, *wider_items]:
        for exclusion in item.get("excluded", []):
            if exclusion not in excluded:
                excluded.append(exclusion)
    result: dict[str, Any] = {
        "id": number,
        "claim": CLAIMS[number - 1],
        "source": CLAIM_SOURCES[number - 1],
        "holds": all(item["holds"] for item in items) if items else None,
        "rule": rule,
        "numbers": [dict(item) for item in items],
        "per_motion": per_motion,
        "wider": _summary(wider_items, wider_rule),
        "excluded": excluded,
        "notes": list(notes),
    }
    if not items:
        result["reason"] = untested_reason
    return result


def _compare(
    lookup: _Lookup,
    motion: Mapping[str, str],
    keys: Mapping[str, tuple[str, str]],
    metric: str,
    judge: Callable[[dict[str, float]], bool],
    **fields: Any,
) -> dict[str, Any] | None:
    """One comparison of ``metric`` between configurations; None if one is not studied.

    ``keys`` maps a name in the item to ``(reduction, model)``. A NaN or failed value
    makes the item "does not hold" and is listed in its ``excluded``.
    """
    if not all(lookup.studied(*key) for key in keys.values()):
        return None
    values, excluded = {}, []
    for name, (reduction, model) in keys.items():
        value, reason = lookup.get(motion["name"], reduction, model, metric)
        values[name] = value
        if reason is not None:
            excluded.append(_exclusion(motion["name"], reduction, model, reason))
    holds = not excluded and bool(judge(values))
    item = {"motion": motion["name"], "kind": motion["kind"], **fields, **values, "holds": holds}
    if excluded:
        item["excluded"] = excluded
    return item


# -- claim 1: contribution rates -----------------------------------------------------------------


def _rate_item(
    results: Mapping[str, Any], motion: Mapping[str, str], reduction: str, judge: Callable
) -> dict[str, Any] | None:
    if reduction not in results["settings"]["reductions"]:
        return None
    table = results["contribution"].get(motion["name"], {}).get(reduction)
    item: dict[str, Any] = {"motion": motion["name"], "kind": motion["kind"], "kernel": reduction}
    rates = (table or {}).get("rates") or []
    two = metric_value(rates[1]) if len(rates) > 1 else math.nan
    three = metric_value(rates[2]) if len(rates) > 2 else math.nan
    item.update(rate_2d=two, rate_3d=three)
    paper = PAPER_RATES.get(reduction)
    if paper is not None:
        item.update(paper_2d=paper[1] / 100.0, paper_3d=paper[2] / 100.0)
    if not (math.isfinite(two) and math.isfinite(three)):
        reason = (table or {}).get("error", "no 2-D and 3-D rates")
        item.update(holds=False, excluded=[_exclusion(motion["name"], reduction, "-", reason)])
        return item
    item["holds"] = bool(judge(reduction, two, three))
    return item


def _claim_rates(results: Mapping[str, Any]) -> dict[str, Any]:
    rule = (
        "On every walk-forward recording, for PCA (Table 1) and the kernel PCA kernels of "
        f"Table 2 ({', '.join(TABLE2_KERNELS)}): the 3-D cumulative contribution rate is at "
        f"least {SHAPE_RATE_3D:.0%} (METHOD.md section 2: match the tables' shape, 3-D above "
        "about 90 %, not their digits; rates on the training frames, negative eigenvalues "
        "excluded from the denominator)."
    )
    wider_rule = (
        "On every recording of any kind, for every eigenvalue-based reduction studied "
        "(RBF-HT by Table 2's thresholds): the paper's own thresholds, PCA 2-D < 85 % and "
        "3-D > 90 % (section 5.1), kernels 2-D < 88 % and 3-D > 94 % (section 5.3)."
    )

    def shape(_reduction: str, _two: float, three: float) -> bool:
        return three >= SHAPE_RATE_3D

    def digits(reduction: str, two: float, three: float) -> bool:
        below_2d, above_3d = PAPER_THRESHOLDS["Table 1" if reduction == "pca" else "Table 2"]
        return two < below_2d and three > above_3d

    items = [
        item
        for motion in _motions(results, ("walk-forward",))
        for reduction in ("pca", *TABLE2_KERNELS)
        if (item := _rate_item(results, motion, reduction, shape)) is not None
    ]
    wider = [
        item
        for motion in _motions(results)
        for reduction in results["settings"]["reductions"]
        if reduction != "autoencoder"
        if (item := _rate_item(results, motion, reduction, digits)) is not None
    ]
    return _claim(
        1,
        rule,
        items,
        wider_rule,
        wider,
        "needs a walk-forward recording and PCA or a Table 2 kernel",
    )


# -- claims 2 and 3: PCA / auto-encoder against kernel PCA -------------------------------------


def _fit_noise_notes(results: Mapping[str, Any]) -> list[str]:
    """Per motion, how far PCA's fit and its twin's (the same computation) end apart in
    smoothness: the size of a difference the smoothness claims cannot resolve."""
    notes = []
    for motion in _motions(results):
        fits = results.get("equivalences", {}).get(motion["name"], {}).get("fits", [])
        spreads = [
            f"{100 * f['smoothness_relative_difference']:.2g} % with "
            f"{MODEL_LABELS.get(f['model'], f['model'])}"
            for f in fits
            if math.isfinite(metric_value(f.get("smoothness_relative_difference")))
        ]
        if spreads:
            notes.append(
                f"{motion['name']}: fit noise: PCA's fit and linear kPCA's (the same start, "
                f"the same computation) end with smoothness {', '.join(spreads)} apart"
            )
    return notes


def _twins(results: Mapping[str, Any], motion: str) -> list[str]:
    return list(results.get("equivalences", {}).get(motion, {}).get("pca_twins", []))


def _family_item(
    lookup: _Lookup,
    motion: Mapping[str, str],
    baseline: str,
    model: str,
    kernels: Sequence[str],
) -> dict[str, Any] | None:
    if not lookup.studied(baseline, model):
        return None
    kernels = [k for k in kernels if lookup.studied(k, model)]
    if not kernels:
        return None
    base, reason = lookup.get(motion["name"], baseline, model, "smoothness")
    excluded = [] if reason is None else [_exclusion(motion["name"], baseline, model, reason)]
    family = {}
    for kernel in kernels:
        value, why = lookup.get(motion["name"], kernel, model, "smoothness")
        family[kernel] = value
        if why is not None:
            excluded.append(_exclusion(motion["name"], kernel, model, why))
    median = float(np.median(list(family.values())))
    item = {
        "motion": motion["name"],
        "kind": motion["kind"],
        "model": model,
        baseline: base,
        "kpca_median": median,
        "kpca": family,
        "holds": bool(not excluded and base > median),
    }
    if excluded:
        item["excluded"] = excluded
    return item


def _claim_family(results: Mapping[str, Any], number: int, baseline: str) -> dict[str, Any]:
    lookup = _Lookup(results)
    label = reduction_label(baseline)
    drop_twins = baseline == "pca"
    twin_words = (
        " A kernel whose initial latent is PCA's (measured: linear kPCA, to about 1e-14) is "
        "PCA and is left out of the median."
        if drop_twins
        else ""
    )
    rule = (
        f"On every walk-forward, side-step and hand-wave recording, with GPDM (the paper's "
        f"figures are GPDM): the {label} latent's smoothness (METHOD.md section 4; lower is "
        "smoother) is higher than the median smoothness of the kernel PCA latents the paper "
        f"fits with GPDM ({', '.join(PAPER_GPDM_KERNELS)}).{twin_words}"
    )
    wider_rule = (
        f"On every recording, with each model: {label} smoothness above the median over "
        f"all kernel PCA kernels studied ({', '.join(KPCA_REDUCTIONS)})"
        + (", PCA's twins left out." if drop_twins else ".")
    )

    def kernels_for(motion: str, kernels: Sequence[str]) -> list[str]:
        twins = _twins(results, motion) if drop_twins else []
        return [k for k in kernels if k not in twins]

    items = [
        item
        for motion in _motions(results, PAPER_KINDS)
        if (
            item := _family_item(
                lookup, motion, baseline, "gpdm", kernels_for(motion["name"], PAPER_GPDM_KERNELS)
            )
        )
        is not None
    ]
    wider = [
        item
        for motion in _motions(results)
        for model in lookup.models
        if (
            item := _family_item(
                lookup, motion, baseline, model, kernels_for(motion["name"], KPCA_REDUCTIONS)
            )
        )
        is not None
    ]
    notes = []
    if drop_twins:
        for motion in _motions(results):
            twins = _twins(results, motion["name"])
            if twins:
                measured = results["equivalences"][motion["name"]].get("pca", {})
                differences = [measured[t]["max_abs_difference"] for t in twins if t in measured]
                notes.append(
                    f"{motion['name']}: {', '.join(reduction_label(t) for t in twins)} left out "
                    "(initial latent equal to PCA's"
                    + (f", largest difference {max(differences):.1e})" if differences else ")")
                )
    return _claim(
        number,
        rule,
        items,
        wider_rule,
        wider,
        f"needs {baseline} and a kernel PCA reduction with GPDM on a walk-forward, side-step "
        "or hand-wave recording",
        [*notes, *_fit_noise_notes(results)],
    )


# -- claim 4: kernels against each other --------------------------------------------------------


def _claim_kernels(results: Mapping[str, Any]) -> dict[str, Any]:
    lookup = _Lookup(results)
    rule = (
        "With GPDM (Figs. 9-12): on every walk-forward and side-step recording both the RBF "
        "and the tanh latent are smoother (lower smoothness) than both the linear and the "
        "polynomial latent; on every hand-wave recording smoother than the linear latent "
        "(Fig. 10(c): polynomial 'works well on the hand-wave model')."
    )
    wider_rule = (
        "On every recording, with each model: RBF and tanh both smoother than both linear "
        "and polynomial."
    )

    def item_for(motion: Mapping[str, str], model: str, rough: Sequence[str]) -> dict | None:
        keys = {k: (k, model) for k in ("rbf", "tanh", *rough)}
        return _compare(
            lookup,
            motion,
            keys,
            "smoothness",
            lambda v: max(v["rbf"], v["tanh"]) < min(v[k] for k in rough),
            model=model,
            against=list(rough),
        )

    def paper_rough(kind: str) -> tuple[str, ...]:
        return ("linear",) if kind == "hand-wave" else ("linear", "polynomial")

    items = [
        item
        for motion in _motions(results, PAPER_KINDS)
        if (item := item_for(motion, "gpdm", paper_rough(motion["kind"]))) is not None
    ]
    wider = [
        item
        for motion in _motions(results)
        for model in lookup.models
        if (item := item_for(motion, model, ("linear", "polynomial"))) is not None
    ]
    return _claim(
        4,
        rule,
        items,
        wider_rule,
        wider,
        "needs rbf, tanh and linear (and polynomial) with GPDM on a recording of the paper's kinds",
        _fit_noise_notes(results),
    )


# -- claim 5: crowding of the hand-wave model --------------------------------------------------


def _claim_crowding(results: Mapping[str, Any]) -> dict[str, Any]:
    lookup = _Lookup(results)
    rule = (
        "On every hand-wave recording, with GPDM (Figs. 12(c) and 13(c)): the RBF-HT set A "
        "latent has less crowding (METHOD.md section 4) than the RBF latent, strictly (equal "
        "crowding is no reduction)."
    )
    wider_rule = "On every recording, with each model, for set A and set B: less crowding than RBF."

    def item_for(motion: Mapping[str, str], model: str, combined: str) -> dict | None:
        keys = {"rbf": ("rbf", model), combined: (combined, model)}
        item = _compare(
            lookup,
            motion,
            keys,
            "crowding",
            lambda v: v[combined] < v["rbf"],
            model=model,
            set=combined,
        )
        if item is not None and lookup.studied("tanh", model):
            item["tanh"] = lookup.get(motion["name"], "tanh", model, "crowding")[0]
        return item

    items = [
        item
        for motion in _motions(results, ("hand-wave",))
        if (item := item_for(motion, "gpdm", "rbf_ht_a")) is not None
    ]
    wider = [
        item
        for motion in _motions(results)
        for model in lookup.models
        for combined in ("rbf_ht_a", "rbf_ht_b")
        if (item := item_for(motion, model, combined)) is not None
    ]
    notes = []
    for motion in _motions(results):
        nearest = results.get("equivalences", {}).get(motion["name"], {}).get("combined", {})
        for combined, entry in nearest.items():
            notes.append(
                f"{motion['name']}: {reduction_label(combined)}'s initial latent is nearest "
                f"{reduction_label(entry['nearest'])}'s (smallest canonical correlation "
                f"{entry['min_canonical_correlation']:.4f})"
                + (
                    f", so this compares, in effect, {reduction_label(entry['nearest'])} with "
                    "kPCA RBF"
                    if entry["near"] and combined == "rbf_ht_a"
                    else ""
                )
            )
    return _claim(
        5,
        rule,
        items,
        wider_rule,
        wider,
        "needs a hand-wave recording with rbf and rbf_ht_a",
        notes,
    )


# -- claim 6: B-GPDM against GPDM ----------------------------------------------------------------


def _claim_balanced(results: Mapping[str, Any]) -> dict[str, Any]:
    lookup = _Lookup(results)
    rule = (
        "On every walk-forward, side-step and hand-wave recording, with RBF-HT set A kernel "
        "PCA (Fig. 13 against Fig. 14, the paper's only GPDM / B-GPDM comparison): the B-GPDM "
        "latent is smoother (lower smoothness) than the GPDM latent."
    )
    wider_rule = "On every recording, for every reduction studied: B-GPDM smoother than GPDM."

    def item_for(motion: Mapping[str, str], reduction: str) -> dict | None:
        keys = {"gpdm": (reduction, "gpdm"), "bgpdm": (reduction, "bgpdm")}
        return _compare(
            lookup,
            motion,
            keys,
            "smoothness",
            lambda v: v["bgpdm"] < v["gpdm"],
            reduction=reduction,
        )

    items = [
        item
        for motion in _motions(results, PAPER_KINDS)
        if (item := item_for(motion, "rbf_ht_a")) is not None
    ]
    wider = [
        item
        for motion in _motions(results)
        for reduction in lookup.reductions
        if (item := item_for(motion, reduction)) is not None
    ]
    return _claim(
        6,
        rule,
        items,
        wider_rule,
        wider,
        "needs rbf_ht_a with both GPDM and B-GPDM on a recording of the paper's kinds",
        _fit_noise_notes(results),
    )


# -- claim 7: restored angles ---------------------------------------------------------------------


def _restoration_item(lookup: _Lookup, motion: Mapping[str, str], reduction: str, model: str):
    if not lookup.studied(reduction, model):
        return None
    item: dict[str, Any] = {
        "motion": motion["name"],
        "kind": motion["kind"],
        "reduction": reduction,
        "model": model,
    }
    row = lookup.row(motion["name"], reduction, model)
    if row is None or row["status"] != "ok" or "restoration" not in row:
        reason = "not fitted" if row is None else f"failed: {row.get('error', 'no restoration')}"
        item.update(
            follows=False,
            smoother=False,
            reduced_range=False,
            holds=False,
            excluded=[_exclusion(motion["name"], reduction, model, reason)],
        )
        return item
    check = row["restoration"]
    item.update({k: check[k] for k in ("follows", "smoother", "reduced_range", "holds")})
    judged = check["judged_joints"].values()
    item.update(
        n_judged=len(judged),
        worst_rmse_to_range=_extreme(max, [v["rmse_to_range"] for v in judged]),
        worst_roughness_ratio=_extreme(max, [v["roughness_ratio"] for v in judged]),
        least_range_ratio=_extreme(min, [v["range_ratio"] for v in judged]),
    )
    return item


def _extreme(pick: Callable, values: Sequence[Any]) -> float:
    """``pick`` (max or min) of the values; NaN if one is NaN (a NaN part does not hold)."""
    numbers = [metric_value(v) for v in values]
    if not numbers or any(not math.isfinite(v) for v in numbers):
        return math.nan
    return float(pick(numbers))


def _claim_restoration(results: Mapping[str, Any]) -> dict[str, Any]:
    lookup = _Lookup(results)
    reduction, model = REFERENCE_CONFIGURATION
    rule = (
        "On every walk-forward recording (the paper's Fig. 16 example), for RBF-HT A kernel "
        "PCA with B-GPDM (its final model): each judged joint (the Fig. 16 shoulder, knee and "
        f"ankle pitches that move, range >= {MOVING_FRACTION:.0%} of the largest) has "
        f"restored-vs-recorded RMSE <= {FOLLOW_RMSE_FRACTION:.0%} of its recorded range "
        "(follows); each judged joint's restored roughness (mean squared second difference) is "
        "below that of the noise-matched reference, the recording smoothed at its own noise "
        "level (smoother); and some judged joint's restored range is at most "
        f"{1 - RANGE_MARGIN:.0%} of the reference's range (reduced range)."
    )
    wider_rule = "On every recording, for every configuration studied: the same three parts."
    items = [
        item
        for motion in _motions(results, ("walk-forward",))
        if (item := _restoration_item(lookup, motion, reduction, model)) is not None
    ]
    wider = [
        item
        for motion in _motions(results)
        for r in lookup.reductions
        for m in lookup.models
        if (item := _restoration_item(lookup, motion, r, m)) is not None
    ]
    return _claim(
        7,
        rule,
        items,
        wider_rule,
        wider,
        "needs a walk-forward recording with RBF-HT A and B-GPDM",
    )


def evaluate_claims(results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each of :data:`CLAIMS` as ``{id, claim, source, holds, rule, numbers, per_motion,
    wider, excluded, notes}``.

    ``holds`` is True/False by the paper-scope ``rule`` (a claim holds when each of
    its ``numbers`` does), or None with a ``reason`` when no recording or
    configuration of its scope is in the study. ``per_motion`` gives the verdict on
    each recording in scope; ``wider`` the wider rule's ``holds_fraction`` and its
    ``failing`` items; ``excluded`` the configurations whose value was NaN or whose
    fit failed (each counted as "does not hold").
    """
    return [
        _claim_rates(results),
        _claim_family(results, 2, "pca"),
        _claim_family(results, 3, "autoencoder"),
        _claim_kernels(results),
        _claim_crowding(results),
        _claim_balanced(results),
        _claim_restoration(results),
    ]


def describe_item(claim_id: int, item: Mapping[str, Any]) -> str:
    """One comparison in words (the report's claim lines and failing lists)."""
    where = item["motion"]
    if claim_id == 1:
        return f"{where}, {reduction_label(item['kernel'])}"
    if claim_id in (2, 3, 4):
        return f"{where}, {MODEL_LABELS.get(item['model'], item['model'])}"
    if claim_id == 5:
        return f"{where}, {MODEL_LABELS.get(item['model'], item['model'])}, {reduction_label(item['set'])}"
    if claim_id == 6:
        return f"{where}, {reduction_label(item['reduction'])}"
    return f"{where}, {configuration_label(item['reduction'], item['model'])}"
