"""Compare wsmap's Yoshikawa index with the Robotics Toolbox for Python's.

    pip install roboticstoolbox-python
    python rtb_compare.py [Puma560|UR5|Panda|...]   # a model in roboticstoolbox.models.DH

Both use the geometric Jacobian of the tool-frame origin with rows [v; w] in the base (world)
frame (RTB's jacob0), so "all" (6 rows) and "trans" (3 rows) must agree. The robot's base and
tool transforms are passed on (a tool moves that origin and changes the "trans" index).
"""

import sys

import numpy as np
import roboticstoolbox as rtb

import wsmap


def compare(robot, n=1000, seed=0):
    """Max relative difference of wsmap's Yoshikawa index from RTB's, per task."""
    mech = wsmap.Mechanism.from_dh(
        robot.links,
        convention="mdh" if robot.mdh else "dh",
        base=robot.base,
        tool=robot.tool,
    )
    lower, upper = robot.qlim
    Q = np.random.default_rng(seed).uniform(lower, upper, size=(n, robot.n))
    result = {}
    for task in ("all", "trans"):
        ours = mech.evaluate(Q, task=task)
        theirs = robot.manipulability(Q, method="yoshikawa", axes=task)
        rel = np.abs(ours["yoshikawa"] - theirs) / np.maximum(theirs, np.finfo(float).tiny)
        # RTB computes sqrt(det(J Jᵀ)), whose rounding error grows like eps·κ² near singularities.
        tol = 1e-9 + 100 * np.finfo(float).eps * ours["condition"] ** 2
        result[task] = float(rel.max())
        result[task + "_ok"] = bool(np.all(rel <= tol))
    return result


if __name__ == "__main__":
    names = sys.argv[1:] or ["Puma560", "UR5", "Panda"]
    ok = True
    for name in names:
        robot = getattr(rtb.models.DH, name)()
        r = compare(robot)
        ok &= r["all_ok"] and r["trans_ok"]
        print(f"{name:8} ({'modified' if robot.mdh else 'standard'} DH): max relative difference "
              f"all {r['all']:.1e}, trans {r['trans']:.1e}"
              f"{'' if r['all_ok'] and r['trans_ok'] else '  MISMATCH'}")
    sys.exit(0 if ok else 1)
