"""Remake the shipped bags byte-for-byte: ``python bags/remake.py`` (from the repository root).

Each bag is exactly what ``nao-gpdm import --synth MOTION --frames 1000 --seed SEED --out
bags/MOTION`` writes. Existing bags are replaced only with ``--force``; ``--out-dir``
writes elsewhere (the test does that and compares the bytes with the shipped ones).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a checkout, installed or not

from nao_gpdm.commands.import_motion import import_synth  # noqa: E402

# motion -> synthesiser seed; 1000 frames at 100 Hz on /joint_states, 26 joints.
SHIPPED: dict[str, int] = {"walk_forward": 0, "lateral_walk": 0, "hand_wave": 0}
N_FRAMES = 1000
RATE_HZ = 100.0


def remake(out_dir: Path, *, force: bool = False) -> list[Path]:
    made = []
    for motion, seed in SHIPPED.items():
        target = out_dir / motion
        if target.exists():
            if not force:
                raise FileExistsError(f"{target} exists; pass --force to replace it")
            if not (target / "metadata.yaml").is_file():
                raise FileExistsError(f"{target} is not a bag; not removing it")
            shutil.rmtree(target)
        print(import_synth(motion, target, n_frames=N_FRAMES, seed=seed, rate_hz=RATE_HZ))
        made.append(target)
    return made


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", type=Path, default=HERE, help="where to write (bags/)")
    parser.add_argument("--force", action="store_true", help="replace existing bags")
    args = parser.parse_args(argv)
    remake(args.out_dir, force=args.force)
    return 0


if __name__ == "__main__":
    sys.exit(main())
