"""``nao-gpdm demo``: the main job on the shipped default data (``make demo``).

For each of the three synthetic NAO motions: fit the paper's final model (RBF-HT
set A kernel PCA -> B-GPDM, I=50, L=10) on frames 1-500, score it on the held-out
frames 501-1000 against the baselines, and write the figures and a summary.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    from nao_gpdm.commands.fit import add_model_arguments

    parser = subparsers.add_parser(
        "demo",
        help="fit and score the three shipped motions; write demo_output/",
        description=__doc__.splitlines()[0],
    )
    parser.add_argument(
        "--out", type=Path, default=Path("demo_output"), help="report folder (default: demo_output)"
    )
    add_model_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from nao_gpdm.commands.fit import fit_motion, format_report, write_report
    from nao_gpdm.evaluation import evaluate
    from nao_gpdm.model_io import save_model
    from nao_gpdm.synth import MOTIONS, synthesize

    args.out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, dict] = {}
    start = time.perf_counter()
    for name in MOTIONS:
        motion = synthesize(name, n_frames=1000, seed=args.seed)
        print(
            f"== {name}: fitting {args.reduction} -> {args.model} on frames 1-{args.train_frames} ...",
            flush=True,
        )
        model, train, test, _ = fit_motion(motion, args, name)
        report = evaluate(model, train, test)
        save_model(
            model, args.out / f"{name}.npz", metadata={"source": f"synth:{name}:seed={args.seed}"}
        )
        write_report(args.out, name, model, train, report, motion.rate_hz)
        print(format_report(name, report), flush=True)
        summary[name] = report
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    rows = [
        "| motion | one-step RMSE (rad) | last pose | AR(1) PCA-3 | 10-step RMSE | last pose 10-step | smoothness |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, report in summary.items():
        p = report["prediction"]
        rows.append(
            f"| {name} | {p['onestep_rmse']:.4f} | {p['baseline_last_pose_rmse']:.4f} | "
            f"{p['baseline_ar1_pca3_rmse']:.4f} | {p['kstep_rmse']:.4f} | "
            f"{p['baseline_last_pose_kstep_rmse']:.4f} | {report['latent']['smoothness']:.4f} |"
        )
    table = "\n".join(rows)
    (args.out / "summary.md").write_text(f"# nao_gpdm demo\n\n{table}\n")
    print(f"\n{table}\n\nwrote {args.out}/ in {time.perf_counter() - start:.0f} s")
    return 0
