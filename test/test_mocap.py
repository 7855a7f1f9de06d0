"""ASF/AMC reader on CMU subject 07 trial 01 and on malformed files."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from nao_gpdm.mocap import MocapFormatError, read_amc, read_asf


@pytest.fixture(scope="module")
def cmu(shared_data: Path) -> Path:
    return shared_data / "cmu_mocap"


@pytest.fixture(scope="module")
def skeleton(cmu: Path):
    return read_asf(cmu / "07-walk.asf")


@pytest.fixture(scope="module")
def walk(cmu: Path, skeleton):
    return read_amc(cmu / "07_01.amc", skeleton)


def frame_block(path: Path, frame: int) -> dict[str, list[float]]:
    """The bone lines of one frame, read with plain string handling."""
    lines = path.read_text().splitlines()
    start = lines.index(str(frame)) + 1
    block: dict[str, list[float]] = {}
    for line in lines[start:]:
        if line.strip().isdigit():
            break
        name, *values = line.split()
        block[name] = [float(v) for v in values]
    return block


def test_skeleton(skeleton) -> None:
    assert skeleton.root_order == ("tx", "ty", "tz", "rx", "ry", "rz")
    assert skeleton.angle_unit == "deg"
    assert skeleton.units["length"] == "0.45"
    assert len(skeleton.bones) == 30
    assert skeleton.bones["lfemur"].dof == ("rx", "ry", "rz")
    assert skeleton.bones["lfoot"].dof == ("rx", "rz")
    assert skeleton.bones["lfoot"].limits == ((-45.0, 90.0), (-70.0, 20.0))
    assert skeleton.bones["lhipjoint"].dof == ()
    assert skeleton.bones["rtibia"].length == pytest.approx(7.12949)
    assert skeleton.hierarchy["root"] == ("lhipjoint", "rhipjoint", "lowerback")


def test_frames_and_channels(cmu: Path, walk) -> None:
    text = (cmu / "07_01.amc").read_text()
    n_frames = len(re.findall(r"^\s*\d+\s*$", text, flags=re.MULTILINE))
    assert walk.n_frames == n_frames
    assert walk.positions.shape == (n_frames, 62)
    assert walk.joint_names[:6] == (
        "root_tx",
        "root_ty",
        "root_tz",
        "root_rx",
        "root_ry",
        "root_rz",
    )
    assert {"lfemur_rx", "lfemur_ry", "lfemur_rz", "ltibia_rx", "rthumb_rz"} <= set(
        walk.joint_names
    )
    assert walk.times[0] == 0.0
    assert walk.rate_hz == pytest.approx(120.0)
    assert walk.duration == pytest.approx((n_frames - 1) / 120.0)


@pytest.mark.parametrize("frame", [1, 2, 316])
def test_values_of_a_frame(cmu: Path, walk, frame: int) -> None:
    block = frame_block(cmu / "07_01.amc", frame)
    row = dict(zip(walk.joint_names, walk.positions[frame - 1]))
    # Root translations stay in the file's units; every angle becomes radians.
    for axis, value in zip(("tx", "ty", "tz"), block["root"][:3]):
        assert row[f"root_{axis}"] == value
    for axis, value in zip(("rx", "ry", "rz"), block["root"][3:]):
        assert row[f"root_{axis}"] == pytest.approx(math.radians(value), rel=1e-12)
    assert row["lfemur_rx"] == pytest.approx(math.radians(block["lfemur"][0]), rel=1e-12)
    assert row["lfemur_rz"] == pytest.approx(math.radians(block["lfemur"][2]), rel=1e-12)
    assert row["rfoot_rz"] == pytest.approx(math.radians(block["rfoot"][1]), rel=1e-12)
    assert row["lthumb_rx"] == pytest.approx(math.radians(block["lthumb"][0]), rel=1e-12)
    # Every channel comes from exactly one value of the block.
    assert sum(len(values) for values in block.values()) == 62


def test_first_frame_known_values(walk) -> None:
    row = dict(zip(walk.joint_names, walk.positions[0]))
    assert row["root_tx"] == 8.87208
    assert row["root_rz"] == pytest.approx(3.70117 * math.pi / 180)
    assert row["lfemur_rx"] == pytest.approx(24.5842 * math.pi / 180)
    assert row["rtibia_rx"] == pytest.approx(30.0014 * math.pi / 180)


def test_walk_is_periodic(walk) -> None:
    # A human walk: the femur flexion swings by tens of degrees.
    femur = walk.select(["lfemur_rx"])[:, 0]
    assert np.ptp(femur) > math.radians(30)


MINI_ASF = """# a two-bone skeleton
:version 1.10
:name mini
:units
  mass 1.0
  length 1.0
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name hip
     direction 0 -1 0
     length 1.0
     axis 0 0 0  XYZ
  end
  begin
     id 2
     name knee
     direction 0 -1 0
     length 2.0
     axis 0 0 0  XYZ
    dof rx rz
    limits (-10.0 170.0)
           (-5.0 5.0)
  end
:hierarchy
  begin
    root hip
    hip knee
  end
"""


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_mini_round_trip(tmp_path: Path) -> None:
    skeleton = read_asf(write(tmp_path, "mini.asf", MINI_ASF))
    assert skeleton.channel_names == (
        "root_tx",
        "root_ty",
        "root_tz",
        "root_rx",
        "root_ry",
        "root_rz",
        "knee_rx",
        "knee_rz",
    )
    amc = (
        ":FULLY-SPECIFIED\n:DEGREES\n"
        "5\nknee 90 -180\nroot 1 2 3 0 45 180\n"
        "6\nroot 4 5 6 0 0 0\nknee 0 0\n"
    )
    motion = read_amc(write(tmp_path, "mini.amc", amc), skeleton, rate_hz=60.0)
    np.testing.assert_allclose(
        motion.positions[0], [1, 2, 3, 0, math.pi / 4, math.pi, math.pi / 2, -math.pi]
    )
    np.testing.assert_allclose(motion.times, [0.0, 1 / 60])
    radians = ":RADIANS\n1\nroot 0 0 0 0.5 0 0\nknee 1 2\n"
    in_rad = read_amc(write(tmp_path, "rad.amc", radians), skeleton)
    np.testing.assert_allclose(in_rad.positions[0, 3], 0.5)
    np.testing.assert_allclose(in_rad.positions[0, 6:], [1.0, 2.0])


@pytest.mark.parametrize(
    ("amc", "line", "message"),
    [
        ("1\nroot 0 0 0 0 0 0\nfoot 1\n", 3, "'foot' is not in the skeleton"),
        ("1\nroot 0 0 0 0 0 0\nhip 1\n", 3, "'hip' has no degrees of freedom"),
        ("1\nroot 0 0 0 0 0 0\nknee 1\n", 3, "knee: expected 2 numbers, got 1"),
        ("1\nroot 0 0 0 0 0\nknee 1 2\n", 2, "root: expected 6 numbers"),
        ("1\nroot 0 0 0 0 0 0\nknee 1 x\n", 3, "not a number"),
        ("1\nroot 0 0 0 0 0 0\nknee 1 2\n2\nroot 0 0 0 0 0 0\n", 4, "frame 2 is truncated.*knee"),
        ("1\nroot 0 0 0 0 0 0\n2\nroot 0 0 0 0 0 0\nknee 1 2\n", 1, "frame 1 is truncated"),
        ("root 0 0 0 0 0 0\n", 1, "before the first frame"),
        ("1\nroot 0 0 0 0 0 0\nroot 0 0 0 0 0 0\n", 3, "twice"),
        ("2\nroot 0 0 0 0 0 0\nknee 1 2\n1\n", 4, "does not follow"),
        (":DEGREES\n", 1, "no frames"),
    ],
)
def test_malformed_amc(tmp_path: Path, amc: str, line: int, message: str) -> None:
    skeleton = read_asf(write(tmp_path, "mini.asf", MINI_ASF))
    path = write(tmp_path, "bad.amc", amc)
    with pytest.raises(MocapFormatError, match=message) as info:
        read_amc(path, skeleton)
    assert info.value.line == line
    assert str(info.value).startswith(f"{path}:{line}:")
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("   order TX TY TZ RX RY RZ\n", "", "no ':root' section"),
        ("   order TX TY TZ RX RY RZ", "   order TX TQ", "root order"),
        ("     length 2.0\n", "     length two\n", "length: not a number"),
        ("    dof rx rz\n", "    dof rx spin\n", "bad dof"),
        ("           (-5.0 5.0)\n", "", "1 limits for 2 dofs"),
        ("     name knee", "     name hip", "duplicate bone 'hip'"),
        ("  end\n:hierarchy", ":hierarchy", "inside an unfinished bone"),
        ("  angle deg", "  angle grad", "unknown angle unit"),
    ],
)
def test_malformed_asf(tmp_path: Path, old: str, new: str, message: str) -> None:
    assert old in MINI_ASF
    path = write(tmp_path, "bad.asf", MINI_ASF.replace(old, new, 1))
    with pytest.raises(MocapFormatError, match=message) as info:
        read_asf(path)
    assert str(info.value).startswith(f"{path}:")
