"""``nao-gpdm sweep``: fit a grid of training configurations and say which predicts best.

``nao-gpdm sweep BAG [BAG|DIR ...] --param n_components=2,3,4 --param model=gpdm,bgpdm``
fits every combination of the swept values (the Cartesian product) over the
configuration the other options describe (``nao-gpdm train``'s options and
defaults; ``--paper`` for the paper's model), scores each on the held-out frames
against the simple predictors, and writes ``sweep.json``, ``sweep.md`` and
``sweep_skill.png`` into ``--out``. It prints the ``nao-gpdm train`` command of the
best cell (the lowest skill at ``--horizon`` steps). The sweep itself is
:mod:`nao_gpdm.sweep`; this module turns the options into its grid.
"""

from __future__ import annotations

import argparse
import datetime
import logging
import os
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from nao_gpdm.commands import add_workers_arguments, check_scheduler_option

if TYPE_CHECKING:
    from nao_gpdm.sweep import SweepGrid
    from nao_gpdm.training import TrainingConfig

log = logging.getLogger(__name__)

# SweepParameterError fields that are options of this command, not swept names.
_OPTION_FOR_FIELD = {"max_cells": "--max-cells", "horizon": "--horizon", "parameters": "--param"}


def register(subparsers: argparse._SubParsersAction) -> None:
    from nao_gpdm.commands.fit import add_model_arguments
    from nao_gpdm.sweep import DEFAULT_HORIZON, DEFAULT_MAX_CELLS

    parser = subparsers.add_parser(
        "sweep",
        help="fit a grid of training configurations; report which predicts best",
        description=__doc__.split("\n\n")[1].replace("\n", " "),
    )
    parser.add_argument(
        "inputs",
        nargs="+",
        type=Path,
        metavar="INPUT",
        help="bag directories, .mcap files, motion files or directories holding bags",
    )
    parser.add_argument(
        "--param",
        action="append",
        required=True,
        metavar="NAME=V1,V2,...",
        help="a swept parameter and its values (repeat for a product): a TrainingConfig "
        "field (n_components, dynamics_order, reduction, n_outer, n_frames, "
        "joint_noise_floor, ...), model (gpdm, bgpdm) or reduction_params.NAME "
        "(sigma, xi2, degree, standardize, ...). It overrides the option that sets the "
        "same field",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("sweep_output"),
        help="report folder (default: sweep_output)",
    )
    parser.add_argument(
        "--horizon",
        type=int,
        default=DEFAULT_HORIZON,
        metavar="K",
        help="steps ahead whose skill chooses the best cell; ties by the one-step skill "
        f"(default: {DEFAULT_HORIZON})",
    )
    parser.add_argument(
        "--max-cells",
        type=int,
        default=DEFAULT_MAX_CELLS,
        metavar="N",
        help=f"refuse a grid of more cells (fits) than N (default: {DEFAULT_MAX_CELLS})",
    )
    parser.add_argument(
        "--no-figures", action="store_true", help="write sweep.json and sweep.md only"
    )
    add_workers_arguments(
        parser,
        "the cells",
        "its workers need nao_gpdm, not the recordings (the data is read here and sent with each cell)",
    )
    add_model_arguments(parser)
    parser.set_defaults(func=run)


def model_options(config: TrainingConfig, strict: bool = False) -> list[str]:
    """The fitting options (``commands.fit.add_model_arguments``) that give ``config``.

    ``config_from_args`` of these options is ``config``, with one exception: a
    configuration with neither the paper's floors and schedule (``--paper``) nor a
    ``standardize`` reduction parameter gets ``--kernel-param standardize=true``,
    the reductions' own default, so the same model. Every field is spelled out, in
    the order of ``commands.fit.OPTION_FOR_FIELD``.
    """
    from nao_gpdm.commands.fit import OPTION_FOR_FIELD
    from nao_gpdm.joints import DEFAULT_JOINT_NAMES
    from nao_gpdm.sweep import value_text

    params = dict(config.reduction_params)
    paper = (
        "standardize" not in params
        and config.joint_noise_floor is None
        and config.dynamics_schedule == "free"
    )
    if not paper:
        # Without --paper the options merge into the product's standardize floor.
        params.setdefault("standardize", True)
    words: list[str] = []
    for name, option in OPTION_FOR_FIELD.items():
        value = getattr(config, name)
        if name == "joint_names":
            if value == DEFAULT_JOINT_NAMES:
                words += [option, "default"]
            else:
                words += [option, ",".join(value) if value else "all"]
        elif name == "reduction_params":
            for key, item in params.items():
                words += [option, f"{key}={value_text(item)}"]
        elif name == "balanced":
            words += [option, "bgpdm" if value else "gpdm"]
        elif name == "cycle_check":
            words.append(option if value else f"--no-{option[2:]}")
        elif name in ("joint_noise_floor", "dynamics_schedule"):
            if not paper:  # --paper sets both
                words += [option, repr(value or 0.0) if name == "joint_noise_floor" else value]
        else:
            words += [option, value_text(value)]
    if paper:
        words.append("--paper")
    if strict:
        words.append("--strict")
    return words


def train_command(
    inputs: Sequence[os.PathLike | str], config: TrainingConfig, output: Path, strict: bool = False
) -> str:
    """The ``nao-gpdm train`` command line that fits ``config`` on ``inputs`` into ``output``."""
    return shlex.join(
        ["nao-gpdm", "train", *map(str, inputs), "-o", str(output), *model_options(config, strict)]
    )


def sweep_command(args: argparse.Namespace, grid: SweepGrid) -> str:
    """This sweep's command with every setting spelled out: running it reproduces the sweep."""
    from nao_gpdm.sweep import value_text

    words = ["nao-gpdm", "sweep", *map(str, args.inputs)]
    for name, values in grid.parameters.items():
        words += ["--param", f"{name}={','.join(value_text(v) for v in values)}"]
    words += ["--out", str(args.out), "--horizon", str(args.horizon)]
    words += ["--max-cells", str(grid.max_cells), *model_options(grid.base, args.strict)]
    if args.jobs is not None:
        words += ["--jobs", str(args.jobs)]
    if args.scheduler is not None:
        words += ["--scheduler", args.scheduler]
    if args.no_figures:
        words.append("--no-figures")
    return shlex.join(words)


def grid_from_args(args: argparse.Namespace) -> SweepGrid:
    """The checked grid of ``--param`` over the options' configuration.

    Raises:
        ParameterError: a bad option or parameter; ``field`` is the option to change
            (``--param NAME`` for a swept name).
    """
    from nao_gpdm.commands.fit import config_from_args
    from nao_gpdm.exceptions import ParameterError
    from nao_gpdm.sweep import SweepGrid, SweepParameterError

    base = config_from_args(args)
    try:
        return SweepGrid.parse(args.param, base, max_cells=args.max_cells)
    except SweepParameterError as exc:
        option = _OPTION_FOR_FIELD.get(exc.field, f"--param {exc.field}")
        raise ParameterError(option, exc.reason) from None


def run(args: argparse.Namespace) -> int:
    from nao_gpdm.exceptions import ParameterError
    from nao_gpdm.sweep import (
        DATA_FIELDS,
        cell_label,
        cell_skill,
        run_sweep,
        write_sweep_report,
    )

    if args.jobs is not None and args.jobs < 1:
        raise ParameterError("--jobs", f"must be >= 1, got {args.jobs}")
    if args.horizon < 1:
        raise ParameterError("--horizon", f"must be >= 1, got {args.horizon}")
    grid = grid_from_args(args)
    if args.scheduler is not None:
        check_scheduler_option(args.scheduler)
    settings = len({cell.data_key for cell in grid.cells})
    sizes = " x ".join(f"{len(v)} {name}" for name, v in grid.parameters.items())
    print(
        f"sweep: {len(grid)} cells ({sizes}), {len(grid)} fits of at most "
        f"{max(c.config.n_frames for c in grid.cells)} frames; the recordings read "
        f"{settings} time(s) (once per setting of {', '.join(DATA_FIELDS)})",
        flush=True,
    )
    gpdm_log = logging.getLogger("nao_gpdm.gpdm")
    level = gpdm_log.level
    if not getattr(args, "verbose", False):
        # One progress line per cell says what a fit's per-iteration log would.
        gpdm_log.setLevel(logging.WARNING)
    try:
        results = run_sweep(
            grid,
            args.inputs,
            horizon=args.horizon,
            strict=args.strict,
            jobs=args.jobs,
            scheduler=args.scheduler,
        )
    except KeyboardInterrupt:
        print("nao-gpdm sweep: interrupted; no report written", file=sys.stderr)
        return 130
    finally:
        gpdm_log.setLevel(level)
    results["command"] = sweep_command(args, grid)
    results["date"] = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    best = results["best"]
    if best is not None:
        config = grid.cells[best["index"]].config
        best["train_command"] = train_command(
            args.inputs, config, args.out / "best.npz", args.strict
        )
    written = write_sweep_report(results, args.out, figures=not args.no_figures)
    n_ok = len(results["cells"]) - results["failed"]
    print(f"sweep: {n_ok} of {len(results['cells'])} cells fitted and scored")
    for cell in results["cells"]:
        if cell["status"] != "ok":
            print(f"  failed: {cell_label(cell['params'])}: {cell['error']}")
    if best is None:
        print(f"no cell was scored at {args.horizon} steps: no best cell")
    else:
        print(
            f"best at {args.horizon} steps: {cell_label(best['params'])} (skill "
            f"{cell_skill(best, args.horizon):.3g}, one-step {cell_skill(best, 1):.3g}); train it with:"
        )
        print(f"  {best['train_command']}")
    print(f"report: {args.out / 'sweep.md'} ({', '.join(p.name for p in written)})")
    # Every cell failing is a failed sweep; some failing is a result (in the report).
    return 0 if n_ok else 1
