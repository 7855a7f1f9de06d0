"""Figures: valid PNG files of the documented size that actually show something."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.image import imread

from nao_gpdm.plotting import (
    plot_joint_traces,
    plot_latent_3d,
    plot_latent_grid,
    plot_objective,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    """Width and height from the IHDR chunk, which must directly follow the signature."""
    header = path.read_bytes()[:24]
    assert header[:8] == PNG_SIGNATURE
    length, chunk_type = struct.unpack(">I4s", header[8:16])
    assert (length, chunk_type) == (13, b"IHDR")
    return struct.unpack(">II", header[16:24])


def drawn_fraction(path: Path) -> float:
    """Fraction of pixels that differ from the white background."""
    image = imread(path)[..., :3]
    assert image.std() > 0.01
    return float(np.mean(np.any(image < 0.95, axis=-1)))


def count_pixels_near(path: Path, rgb: tuple[float, float, float], tol: float = 0.12) -> int:
    image = imread(path)[..., :3]
    return int(np.sum(np.all(np.abs(image - np.array(rgb)) < tol, axis=-1)))


def distinct_colours(path: Path) -> int:
    image = (imread(path)[..., :3] * 255).astype(np.uint8).reshape(-1, 3)
    return len(np.unique(image, axis=0))


def spiral(n: int = 150, turns: float = 2.0) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi * turns, n)
    return np.column_stack([np.cos(t), np.sin(t), t / (2 * np.pi)])


def test_latent_3d_png_size_content_and_overlay(tmp_path: Path) -> None:
    plain = plot_latent_3d(
        spiral(), tmp_path / "plain.png", title="walk", ax_labels=("a", "b", "c")
    )
    with_overlay = plot_latent_3d(
        spiral(), tmp_path / "sub" / "overlay.png", overlay=1.3 * spiral()
    )
    for path in (plain, with_overlay):
        assert path.is_file()
        assert png_size(path) == (800, 600)
        assert drawn_fraction(path) > 0.02
    # The red overlay line adds many red pixels beyond the small start marker.
    red = (1.0, 0.0, 0.0)
    assert count_pixels_near(with_overlay, red) > count_pixels_near(plain, red) + 300


def test_latent_3d_colour_by_time_uses_a_colour_map(tmp_path: Path) -> None:
    coloured = plot_latent_3d(spiral(), tmp_path / "c.png", color_by_time=True)
    flat = plot_latent_3d(spiral(), tmp_path / "f.png", color_by_time=False)
    # Viridis points and the colourbar add many hues that a single-colour plot lacks.
    assert distinct_colours(coloured) > distinct_colours(flat) + 100
    # viridis starts at dark purple (68, 1, 84); it is absent from the flat figure.
    purple = (68 / 255, 1 / 255, 84 / 255)
    assert count_pixels_near(coloured, purple, 0.06) > 20
    assert count_pixels_near(flat, purple, 0.06) == 0


def test_latent_3d_accepts_several_sequences(tmp_path: Path) -> None:
    path = plot_latent_3d([spiral(80), spiral(120) + 2.0], tmp_path / "two.png")
    assert png_size(path) == (800, 600)
    assert drawn_fraction(path) > 0.02


def test_latent_grid_size_follows_panel_count(tmp_path: Path) -> None:
    panels = {"walk": spiral(), "side step": [spiral(50), 0.5 * spiral(60)], "wave": spiral(90, 1)}
    three = plot_latent_grid(panels, tmp_path / "grid3.png", ncols=3, title="RBF")
    assert png_size(three) == (1200, 360)
    two_rows = plot_latent_grid(panels, tmp_path / "grid2.png", ncols=2)
    assert png_size(two_rows) == (800, 720)
    # The empty fourth cell of the 2 x 2 grid stays background.
    image = imread(two_rows)[..., :3]
    assert np.all(image[400:, 420:] > 0.95)
    assert drawn_fraction(two_rows) > 0.02


def test_joint_traces_draw_recorded_and_restored(tmp_path: Path) -> None:
    names = ["HeadYaw", "LShoulderPitch", "RShoulderPitch", "LKneePitch", "RKneePitch"]
    times = np.arange(300) / 100.0
    recorded = np.sin(2 * np.pi * times[:, None] * np.arange(1, 6))
    restored = 0.8 * recorded
    path = plot_joint_traces(times, recorded, restored, names, path=tmp_path / "fig16.png")
    # HeadYaw is not a Fig. 16 joint: 4 panels in 2 columns -> 2 rows.
    assert png_size(path) == (1000, 440)
    purple, green = (148 / 255, 103 / 255, 189 / 255), (44 / 255, 160 / 255, 44 / 255)
    assert count_pixels_near(path, purple, 0.08) > 500
    assert count_pixels_near(path, green, 0.08) > 500
    single = plot_joint_traces(
        times, recorded, restored, names, selected=["HeadYaw"], path=tmp_path / "one.png"
    )
    assert png_size(single) == (1000, 220)


def test_joint_traces_reject_unknown_joints_and_shapes(tmp_path: Path) -> None:
    times = np.arange(10) / 100.0
    data = np.zeros((10, 2))
    with pytest.raises(ValueError, match="RKneePitch"):
        plot_joint_traces(
            times, data, data, ["A", "B"], selected=["RKneePitch"], path=tmp_path / "x.png"
        )
    with pytest.raises(ValueError, match="differ"):
        plot_joint_traces(times, data, data[:5], ["A", "B"], path=tmp_path / "x.png")
    with pytest.raises(ValueError, match="one column per joint"):
        plot_joint_traces(times, data, data, ["A"], path=tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_objective_plot(tmp_path: Path) -> None:
    history = 1000.0 / np.arange(1, 51) + 50.0
    path = plot_objective(history, tmp_path / "objective.png", title="B-GPDM")
    assert png_size(path) == (640, 480)
    blue = (31 / 255, 119 / 255, 180 / 255)
    assert count_pixels_near(path, blue, 0.08) > 300
    with pytest.raises(ValueError, match="NaN"):
        plot_objective([3.0, np.nan], tmp_path / "bad.png")


def test_latent_plots_reject_wrong_dimension(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="3 columns"):
        plot_latent_3d(np.zeros((10, 2)), tmp_path / "bad.png")
    with pytest.raises(ValueError, match="empty"):
        plot_latent_grid({}, tmp_path / "bad.png")


def test_core_imports_without_matplotlib() -> None:
    # A None entry in sys.modules makes "import matplotlib" raise ImportError.
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "import numpy as np\n"
        "import nao_gpdm.metrics, nao_gpdm.baselines, nao_gpdm.plotting as p\n"
        "try:\n"
        "    p.plot_objective([1.0, 2.0], 'never.png')\n"
        "except ImportError as e:\n"
        "    assert 'plot' in str(e), e\n"
        "    print('ok')\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"
