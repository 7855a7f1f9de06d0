"""Sim recordings as benchmark cases: the kinematic sim, recorded over DDS, following motions.

:func:`sim_cases` returns them as :class:`_cases.Case` objects, cut as every other
case is (:func:`_cases.split_recording`: the first ``min(500, N // 2)`` frames to
train, up to 500 after to test):

- ``sim:walk_forward`` and ``sim:hand_wave``: the shipped sim bags
  (``bags/sim_walk_forward``, ``bags/sim_hand_wave``, made by ``bags/record_sim.py``)
  at the sim's 100 Hz, the trainer's default joints; held joints jitter by one or
  two encoder counts, the moving ones lag their commands by the servo's 40 ms;
- ``sim:webots:Forwards50`` and ``sim:webots:SideStepLeft``: the shared Webots walk
  and side step commanded at their 25 Hz keyframe rate and looped
  (:data:`WEBOTS_LOOPS`, so that 1000 frames at 25 Hz exist), read back at 25 Hz
  like the ``webots:`` cases, every recorded joint (the 14 or 6 joints the file
  does not name hold still and jitter). The Webots data are not shipped, so these
  are recorded the first time (about 40 s each, with ``ROS_DOMAIN_ID``
  :data:`SIM_DOMAIN_ID` on loopback) into a cache directory
  (``$XDG_CACHE_HOME/nao_gpdm/sim_bags``, else ``~/.cache/nao_gpdm/sim_bags``), keyed
  by the motion file, the loops and the code that records them (record_sim.py,
  the servo core, the sim node), and reused after.

Each recording is used from its first command on (``record_sim.lead_in_s``: the
recorder may start a fraction of a second before the motion).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from types import ModuleType

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cases import REPO_ROOT, SHARED_DATA, WEBOTS_RATE_HZ, Case, split_recording  # noqa: E402

from nao_gpdm.datasets import load_motion  # noqa: E402
from nao_gpdm.motion import Motion  # noqa: E402
from nao_gpdm.training import TrainingConfig  # noqa: E402

__all__ = [
    "SHIPPED_SIM_BAGS",
    "SIM_DOMAIN_ID",
    "SIM_RATE_HZ",
    "WEBOTS_LOOPS",
    "default_cache_dir",
    "record_sim_module",
    "recorded_motion",
    "sim_cases",
    "webots_recording",
]

#: The ROS domain the Webots recordings are made on (73 and 74 are predict.py's).
SIM_DOMAIN_ID = 75
#: The sim's publishing rate, at which its shipped recordings are read.
SIM_RATE_HZ = 100.0
#: Shipped sim bag -> case name.
SHIPPED_SIM_BAGS = {"sim_walk_forward": "sim:walk_forward", "sim_hand_wave": "sim:hand_wave"}
#: Loops of each Webots motion: at least 1000 frames at 25 Hz (170 and 124 frames a loop).
WEBOTS_LOOPS = {"Forwards50": 6, "SideStepLeft": 9}
# What a cached recording depends on besides the motion file.
_RECORDING_CODE = ("bags/record_sim.py", "nao_gpdm/servo.py", "nodes/sim.py")

Progress = Callable[[str], None]


def record_sim_module() -> ModuleType:
    """``bags/record_sim.py``, imported from the source tree."""
    name = "record_sim"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, REPO_ROOT / "bags" / "record_sim.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/nao_gpdm/sim_bags`` (``~/.cache`` when the variable is unset)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "nao_gpdm" / "sim_bags"


def recorded_motion(bag: Path, rate_hz: float) -> Motion:
    """The bag's joint states at ``rate_hz`` from its first command on (times from 0).

    Raises:
        TrainingInputError: the bag cannot be read (see :func:`nao_gpdm.datasets.load_motion`).
    """
    motion = load_motion(bag, rate_hz=rate_hz)
    skip = max(0, int(round(record_sim_module().lead_in_s(bag) * rate_hz)))
    times = motion.times[skip:] - motion.times[skip]
    return Motion(motion.joint_names, motion.positions[skip:], times, source=motion.source)


def _key(motion_file: Path, loops: int) -> str:
    digest = hashlib.sha256()
    digest.update(motion_file.read_bytes())
    digest.update(f"loops={loops}".encode())
    for path in _RECORDING_CODE:
        digest.update((REPO_ROOT / path).read_bytes())
    return digest.hexdigest()[:12]


def webots_recording(
    stem: str,
    *,
    cache_dir: Path | None = None,
    domain_id: int = SIM_DOMAIN_ID,
    progress: Progress | None = None,
) -> Path:
    """The sim's recording of the shared Webots ``stem`` motion, made once into the cache.

    Raises:
        FileNotFoundError: the shared motion file is missing.
        RuntimeError: the recording failed (the message has the nodes' output).
    """
    say = progress or (lambda _message: None)
    motion_file = SHARED_DATA / "webots_nao" / f"{stem}.motion"
    if not motion_file.is_file():
        raise FileNotFoundError(f"{motion_file}: the shared Webots motion is missing")
    loops = WEBOTS_LOOPS[stem]
    folder = cache_dir or default_cache_dir()
    bag = folder / f"{stem}_loops{loops}_{_key(motion_file, loops)}"
    if (bag / "metadata.yaml").is_file():
        return bag
    folder.mkdir(parents=True, exist_ok=True)
    record_sim = record_sim_module()
    plan = record_sim.webots_plan(motion_file, loops=loops)
    partial = folder / f"{bag.name}.partial-{os.getpid()}"
    shutil.rmtree(partial, ignore_errors=True)
    say(f"recording the sim following {stem} x{loops} ({plan.commands.duration:.0f} s) into {bag}")
    try:
        record_sim.record(plan, partial, domain_id=domain_id)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    partial.rename(bag)  # so a cached bag is always a complete one
    return bag


def sim_cases(
    config: TrainingConfig,
    *,
    quick: bool = False,
    cache_dir: Path | None = None,
    domain_id: int = SIM_DOMAIN_ID,
    progress: Progress | None = None,
) -> list[Case]:
    """The sim cases (``quick``: the shipped sim walk only, nothing recorded).

    ``config`` as for the other cases (its rate and joints are set per case).

    Raises:
        FileNotFoundError: a shipped sim bag or a shared Webots motion is missing.
        RuntimeError: recording a Webots motion failed.
    """
    cases = []
    shipped = dict(list(SHIPPED_SIM_BAGS.items())[:1]) if quick else SHIPPED_SIM_BAGS
    for bag_name, case_name in shipped.items():
        bag = REPO_ROOT / "bags" / bag_name
        if not (bag / "metadata.yaml").is_file():
            raise FileNotFoundError(f"{bag}: the shipped sim bag is missing (bags/record_sim.py)")
        case_config = replace(config, rate_hz=SIM_RATE_HZ)
        cases.append(split_recording(case_name, recorded_motion(bag, SIM_RATE_HZ), case_config))
    if quick:
        return cases
    for stem in WEBOTS_LOOPS:
        bag = webots_recording(stem, cache_dir=cache_dir, domain_id=domain_id, progress=progress)
        case_config = replace(config, rate_hz=WEBOTS_RATE_HZ, joint_names=())
        motion = recorded_motion(bag, WEBOTS_RATE_HZ)
        cases.append(split_recording(f"sim:webots:{stem}", motion, case_config))
    return cases
