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


def test_base_and_tool_agree_with_robotics_toolbox():
    import numpy as np
    from spatialmath import SE3

    import wsmap

    robot = rtb.models.DH.Puma560()
    robot.base = SE3(0.1, -0.2, 0.5) * SE3.RPY(0.3, -0.2, 1.1)
    robot.tool = SE3(0.0, 0.05, 0.12) * SE3.Ry(0.4)
    arm = wsmap.Mechanism.from_dh(robot.links, base=robot.base, tool=robot.tool)
    q = np.random.default_rng(5).uniform(*robot.qlim, size=(200, robot.n))
    ours = arm.evaluate(q, axes=True)
    for i, qi in enumerate(q):
        # The ellipsoid of J = U Σ Vᵀ (RTB's world-frame Jacobian): semi-axes σ along U's columns.
        u, s, _ = np.linalg.svd(robot.jacob0(qi))
        np.testing.assert_allclose(ours["sigma"][i], s, rtol=1e-9, atol=1e-12)
        if np.min(np.abs(np.diff(s))) < 1e-6 * s[0]:
            continue  # repeated semi-axes: their axes are not unique
        dots = np.abs(np.sum(ours["axes"][i] * u.T, axis=1))  # axes[i, k]: semi-axis k
        np.testing.assert_allclose(dots, 1.0, atol=1e-8)
