"""The Robotics Toolbox example (examples/rtb_compare.py): wsmap's Yoshikawa index against RTB's
own `manipulability` on the same configurations, where RTB is installable."""

import sys
from pathlib import Path

import pytest

rtb = pytest.importorskip("roboticstoolbox", reason="roboticstoolbox-python is not installed")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
from rtb_compare import compare  # noqa: E402


@pytest.mark.parametrize("name", ["Puma560", "UR5", "Panda"])
def test_yoshikawa_agrees_with_robotics_toolbox(name):
    robot = getattr(rtb.models.DH, name)()
    r = compare(robot, n=400, seed=1)
    assert r["all_ok"] and r["trans_ok"], r


def test_flipped_joints_are_refused():
    import wsmap

    robot = rtb.models.DH.Puma560()
    robot.links[2].flip = True
    with pytest.raises(ValueError, match="joint 3 is flipped"):
        wsmap.Mechanism.from_dh(robot.links)
