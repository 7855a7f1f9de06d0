"""The study's PNG figures: latent grids (the paper's Figs. 6-15) and joint traces (Fig. 16).

Drawn with :mod:`nao_gpdm.plotting` (matplotlib, the ``plot`` extra); without it
the study runs and reports, and writes no figures.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nao_gpdm.study.claims import metric_value
from nao_gpdm.study.settings import StudyMotion, configuration_label

log = logging.getLogger(__name__)

__all__ = ["joints_figure_name", "latent_grid_columns", "latent_grid_name", "write_figures"]


def _file_stem(motion: str) -> str:
    """``motion`` with every character a file name could trip on replaced by ``_``."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in motion)


def latent_grid_name(motion: str) -> str:
    """File name of ``motion``'s latent grid (Figs. 6-15)."""
    return f"{_file_stem(motion)}_latent_grid.png"


def joints_figure_name(motion: str) -> str:
    """File name of ``motion``'s recorded-vs-restored joint traces (Fig. 16)."""
    return f"{_file_stem(motion)}_joints.png"


def latent_grid_columns(n_models: int) -> int:
    """Panels per row of a latent grid: two reductions side by side when there are few models."""
    return 2 * n_models if 2 * n_models <= 4 else n_models


def write_figures(
    out_dir: Path,
    results: Mapping[str, Any],
    motions: Sequence[StudyMotion],
    outcomes: Sequence[Mapping[str, Any]],
) -> list[str]:
    """Per motion: :func:`latent_grid_name` (Figs. 6-15) and :func:`joints_figure_name` (Fig. 16).

    ``outcomes`` are :func:`~nao_gpdm.study.run_configuration`'s (with the
    arrays). Returns the written file names (relative to ``out_dir``). A latent
    grid needs a latent dimension of at least 3 (the first three coordinates are
    drawn). Without matplotlib no figures are written (logged).
    """
    try:
        from nao_gpdm import plotting
    except ImportError as exc:  # pragma: no cover - depends on the environment
        log.warning("figures skipped (%s); install the 'plot' extra", exc)
        return []
    written: list[str] = []
    n_models = len(results["settings"]["models"])
    for motion in motions:
        mine = [o for o in outcomes if o["motion"] == motion.name and o["status"] == "ok"]
        if not mine:
            log.warning("%s: every configuration failed; no figures", motion.name)
            continue
        if results["settings"]["n_components"] >= 3:
            panels = {}
            for outcome in mine:
                smooth = outcome["metrics"]["latent"]["smoothness"]
                label = configuration_label(outcome["reduction"], outcome["model"])
                panels[f"{label} (s={metric_value(smooth):.3g})"] = outcome["latent"][:, :3]
            name = latent_grid_name(motion.name)
            try:
                plotting.plot_latent_grid(
                    panels,
                    out_dir / name,
                    ncols=latent_grid_columns(n_models),
                    title=f"{motion.name}: latent trajectories coloured by frame "
                    "(s = smoothness, lower is smoother)",
                )
                written.append(name)
            except ValueError as exc:
                log.warning("%s: latent grid not drawn: %s", motion.name, exc)
        reference = results["reference"].get(motion.name)
        if reference is not None:
            outcome = next(
                o
                for o in mine
                if (o["reduction"], o["model"]) == (reference["reduction"], reference["model"])
            )
            name = joints_figure_name(motion.name)
            times = np.arange(len(motion.train)) / motion.rate_hz
            try:
                plotting.plot_joint_traces(
                    times,
                    motion.train,
                    outcome["restored"],
                    list(motion.joint_names),
                    path=out_dir / name,
                    title=f"{motion.name}: recorded (purple) vs restored (green), "
                    f"{configuration_label(reference['reduction'], reference['model'])}",
                )
                written.append(name)
            except ValueError as exc:
                log.warning("%s: joint traces not drawn: %s", motion.name, exc)
    return written
