"""``report.md`` and ``results.json``: the study's results for people and for programs.

:func:`format_report` turns the results of :func:`nao_gpdm.study.run_study` into
markdown (settings, per motion the contribution rates, metrics, ranking and
restored angles, then the verdict on each claim with its numbers);
:func:`write_report_files` writes it beside the JSON (through
:mod:`nao_gpdm.reporting`, so NaN is ``null`` and a reader never sees half a file).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from nao_gpdm.reporting import format_duration, write_json, write_text
from nao_gpdm.study.figures import joints_figure_name, latent_grid_name
from nao_gpdm.study.settings import MODEL_LABELS, configuration_label, reduction_label

__all__ = ["format_report", "write_report_files"]


def write_report_files(out_dir: Path, results: Mapping[str, Any]) -> list[Path]:
    """``results.json`` and ``report.md`` in ``out_dir`` (created); returns their paths."""
    out_dir = Path(out_dir)
    return [
        write_json(out_dir / "results.json", results),
        write_text(out_dir / "report.md", format_report(results)),
    ]


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    value = float(value)
    if not math.isfinite(value):
        return "n/a"
    return f"{value:.{digits}g}"


def _percent(value: Any) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{100 * value:.2f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _contribution_section(results: Mapping[str, Any], motion: str) -> list[str]:
    tables = results["contribution"][motion]
    names = [n for n, t in tables.items() if t.get("applicable")]
    if not names:
        return ["No eigenvalue-based reduction in this study."]
    dims = results["settings"]["contribution_dims"]
    rows = []
    for d in range(dims):
        row = [f"{d + 1}-D"]
        for name in names:
            rates = tables[name].get("rates", [])
            row.append(_percent(rates[d]) if d < len(rates) else "n/a")
        rows.append(row)
    lines = [
        "Cumulative contribution rate (%) on the training frames, "
        "sum(lambda[:m]) / sum(lambda[lambda > 0]) (PCA: the paper's Table 1; kernels: Table 2).",
        "",
        *_table(["dims", *(reduction_label(n) for n in names)], rows),
        "",
    ]
    negatives = []
    for name in names:
        table = tables[name]
        if "error" in table:
            negatives.append(f"- {reduction_label(name)}: failed: {table['error']}")
        elif table["n_negative"]:
            negatives.append(
                f"- {reduction_label(name)}: {table['n_negative']} negative eigenvalues "
                f"(most negative {_fmt(table['most_negative'])}; their magnitudes sum to "
                f"{_percent(table['negative_to_positive'])} % of the positive sum), excluded "
                "from the rates"
            )
    if negatives:
        lines += ["Negative eigenvalues (indefinite kernels):", "", *negatives, ""]
    else:
        lines += ["No negative eigenvalues.", ""]
    return lines


def _metrics_section(results: Mapping[str, Any], motion: str) -> list[str]:
    k = results["settings"]["k"]
    header = [
        "configuration",
        "smoothness",
        "crowding",
        "detached",
        "recon RMSE (rad)",
        "range ratio min/mean",
        "1-step RMSE",
        f"{k}-step RMSE",
        "rollout settles",
        "period ratio",
        "amplitude ratio",
        "fit (s)",
        "evaluations",
    ]
    rows = []
    baseline = None
    for c in results["configurations"]:
        if c["motion"] != motion:
            continue
        if c["status"] != "ok":
            rows.append([c["label"], "FAILED", *([""] * (len(header) - 2))])
            continue
        s = c["summary"]
        prediction = c["metrics"].get("prediction") or {}
        if baseline is None and "baseline_last_pose_rmse" in prediction:
            baseline = prediction
        rows.append(
            [
                c["label"],
                _fmt(s["smoothness"]),
                _fmt(s["crowding"], 3),
                _fmt(s["detached"], 3),
                _fmt(s["reconstruction_rmse"]),
                f"{_fmt(s['range_ratio_min'], 3)} / {_fmt(s['range_ratio_mean'], 3)}",
                _fmt(s["onestep_rmse"]),
                _fmt(s["kstep_rmse"]),
                _fmt(s["rollout_settles"]),
                _fmt(s["rollout_period_ratio"], 3),
                _fmt(s["rollout_amplitude_ratio"], 3),
                _fmt(s["fit_time_s"], 3),
                str(s["evaluations"]),
            ]
        )
    lines = _table(header, rows)
    if baseline is not None:
        lines += [
            "",
            f"Baselines on the same held-out frames: last pose 1-step "
            f"{_fmt(baseline['baseline_last_pose_rmse'])}, {k}-step "
            f"{_fmt(baseline['baseline_last_pose_kstep_rmse'])} rad; PCA-3 AR(1) 1-step "
            f"{_fmt(baseline['baseline_ar1_pca3_rmse'])}, {k}-step "
            f"{_fmt(baseline['baseline_ar1_pca3_kstep_rmse'])} rad.",
        ]
    return lines


def _ranking_section(results: Mapping[str, Any], motion: str) -> list[str]:
    ranking = results["rankings"].get(motion, [])
    if not ranking:
        return ["No configuration fitted."]
    used = list(ranking[0]["ranks"])
    rows = [
        [
            str(r["place"]),
            configuration_label(r["reduction"], r["model"]),
            f"{r['mean_rank']:.2f}",
            *(f"{r['ranks'][m]:g}" for m in used),
        ]
        for r in ranking
    ]
    return [
        f"Mean rank over {', '.join(used)} (1 = best on each; ties share the average rank).",
        "",
        *_table(["place", "configuration", "mean rank", *used], rows),
    ]


def _restoration_section(results: Mapping[str, Any], motion: str) -> list[str]:
    check = results["restoration"].get(motion)
    if check is None:
        return []
    rows = [
        [
            name,
            _fmt(v["rmse"], 3),
            _fmt(v["range"], 3),
            _percent(v["rmse_to_range"]),
            _fmt(v["roughness_ratio"], 3),
            _fmt(v["range_ratio"], 3),
        ]
        for name, v in check["judged_joints"].items()
    ]
    label = configuration_label(check["reduction"], check["model"])
    return [
        f"Restored vs recorded training angles ({label}; the paper's Fig. 16):",
        "",
        *_table(
            [
                "joint",
                "RMSE (rad)",
                "recorded range (rad)",
                "RMSE / range (%)",
                "roughness restored/recorded",
                "range ratio",
            ],
            rows,
        ),
    ]


def _claims_section(results: Mapping[str, Any]) -> list[str]:
    lines = []
    for claim in results["claims"]:
        verdict = {True: "holds", False: "does not hold", None: "not tested"}[claim["holds"]]
        lines += [f"### Claim {claim['id']}: {verdict}", "", f"> {claim['claim']}", ""]
        lines += [f"Rule: {claim['rule']}", ""]
        if claim["holds"] is None:
            lines += [f"Not tested: {claim['reason']}.", ""]
            continue
        lines += _claim_numbers(claim)
        lines.append("")
    return lines


def _claim_numbers(claim: Mapping[str, Any]) -> list[str]:
    items = claim["numbers"]
    number = claim["id"]

    def mark(item: Mapping[str, Any]) -> str:
        return {True: "holds", False: "does not hold", None: "reported"}[item["holds"]]

    lines = []
    if number == 1:
        for item in items:
            lines.append(
                f"- {item['motion']}, {reduction_label(item['kernel'])}: 2-D "
                f"{_percent(item['rate_2d'])} %, 3-D {_percent(item['rate_3d'])} % ({mark(item)})"
            )
    elif number in (2, 3):
        base = "pca" if number == 2 else "autoencoder"
        for item in items:
            kernels = ", ".join(f"{k} {_fmt(v)}" for k, v in item["kpca"].items())
            lines.append(
                f"- {item['motion']}, {MODEL_LABELS[item['model']]}: {reduction_label(base)} "
                f"{_fmt(item[base])} vs kPCA median {_fmt(item['kpca_median'])} ({kernels}) "
                f"({mark(item)})"
            )
    elif number == 4:
        for item in items:
            lines.append(
                f"- {item['motion']}, {MODEL_LABELS[item['model']]}: RBF {_fmt(item['rbf'])}, "
                f"tanh {_fmt(item['tanh'])} vs linear {_fmt(item['linear'])}, polynomial "
                f"{_fmt(item['polynomial'])} ({mark(item)})"
            )
    elif number == 5:
        for item in items:
            lines.append(
                f"- {item['motion']}, {MODEL_LABELS[item['model']]}: crowding RBF "
                f"{_fmt(item['rbf'], 3)} vs RBF-HT A {_fmt(item['rbf_ht_a'], 3)} "
                f"(RBF-HT B {_fmt(item['rbf_ht_b'], 3)}) ({mark(item)})"
            )
    elif number == 6:
        for item in items:
            lines.append(
                f"- {item['motion']}, {reduction_label(item['reduction'])}: GPDM "
                f"{_fmt(item['gpdm'])} vs B-GPDM {_fmt(item['bgpdm'])} ({mark(item)})"
            )
        lines.append(
            f"- B-GPDM is smoother in {claim['fraction_holding']:.0%} of the {len(items)} pairs."
        )
    elif number == 7:
        for item in items:
            joints = item["judged_joints"]
            worst_rmse = max(v["rmse_to_range"] for v in joints.values())
            worst_rough = max(v["roughness_ratio"] for v in joints.values())
            shrunk = item["joints_with_reduced_range"]
            lines.append(
                f"- {item['motion']} ({configuration_label(item['reduction'], item['model'])}): "
                f"largest RMSE/range {_percent(worst_rmse)} % over {', '.join(joints)} "
                f"(follows: {_fmt(item['follows'])}); largest roughness ratio "
                f"{_fmt(worst_rough, 3)} (smoother: {_fmt(item['smoother'])}); "
                f"{len(shrunk)} moving joints with range ratio < 1"
                + (
                    f", smallest {min(shrunk, key=shrunk.get)} {_fmt(min(shrunk.values()), 3)}"
                    if shrunk
                    else ""
                )
                + f" ({mark(item)})"
            )
    return lines


def format_report(results: Mapping[str, Any]) -> str:
    """``report.md``: settings, per-motion tables and ranking, the claims, failures."""
    s = results["settings"]
    lines = [
        "# Kernel study: PCA, auto-encoder and kernel PCA initialisations of GPDM / B-GPDM",
        "",
        "Measured with METHOD.md section 4 (smoothness: mean |second difference|^2 over mean "
        "|step|^2 of the latent trajectory, lower is smoother; crowding: fraction of latent "
        "points with a point > 5 frames away closer than the median step while the poses "
        "differ by > 3 median pose steps; detached: fraction of steps > 3 median steps).",
        "",
        f"Settings: {s['train_frames']} training frames, {s['n_components']}-D latent, "
        f"I = {s['I']}, L = {s['L']}, seed {s['seed']}, {s['k']}-step prediction on the "
        f"held-out frames ({s['prediction']} predictions), {s['rollout_steps']}-step rollout "
        "from the last training latent (its last quarter judged); "
        f"reductions {', '.join(s['reductions'])}; models {', '.join(s['models'])}; "
        f"{s['jobs']} worker(s).",
    ]
    if "wall_time_s" in results:
        lines.append(f"Wall time: {format_duration(results['wall_time_s'])}.")
    lines += ["", "## Verdict on the paper's claims", ""]
    for claim in results["claims"]:
        verdict = {True: "holds", False: "does NOT hold", None: "not tested"}[claim["holds"]]
        lines.append(f"{claim['id']}. {claim['claim']} **{verdict}**")
    lines.append("")
    figures = set(results.get("figures", []))
    for motion in results["motions"]:
        name = motion["name"]
        lines += [
            f"## {name}",
            "",
            f"Source {motion['source']}: {motion['frames']} frames at {motion['rate_hz']:.4g} Hz, "
            f"{len(motion['joints'])} joints ({motion['train_frames']} training, "
            f"{motion['test_frames']} held out)"
            + (
                f"; dropped (not moving): {', '.join(motion['dropped_joints'])}"
                if motion["dropped_joints"]
                else ""
            )
            + ".",
            "",
            "### Contribution rates",
            "",
            *_contribution_section(results, name),
            "### Metrics",
            "",
            *_metrics_section(results, name),
            "",
            "### Ranking",
            "",
            *_ranking_section(results, name),
            "",
        ]
        restoration = _restoration_section(results, name)
        if restoration:
            lines += ["### Restored angles", "", *restoration, ""]
        for figure, caption in (
            (latent_grid_name(name), "latent trajectories (Figs. 6-15)"),
            (joints_figure_name(name), "recorded vs restored angles (Fig. 16)"),
        ):
            if figure in figures:
                lines += [f"![{name}: {caption}]({figure})", ""]
    lines += ["## The claims in detail", "", *_claims_section(results)]
    failed = results.get("failed", [])
    lines += ["## Failed configurations", ""]
    if failed:
        lines += [
            f"- {f['motion']} {configuration_label(f['reduction'], f['model'])}: {f['error']}"
            for f in failed
        ]
    else:
        lines.append("None.")
    lines.append("")
    return "\n".join(lines)
