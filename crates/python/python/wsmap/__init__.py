"""wsmap from Python: manipulability and singularity maps of robot mechanisms.

numpy in, numpy out, at the engine's speed::

    import numpy as np, wsmap
    arm = wsmap.Mechanism.load("data/robots/ur5.toml")
    lo, hi = arm.limits.T
    q = np.random.default_rng(0).uniform(lo, hi, size=(100_000, len(arm.columns)))
    r = arm.evaluate(q)            # wsmap eval's columns: r["yoshikawa"], r["sigma"], ...
    summary = wsmap.run("data/jobs/ur5.toml", output="ur5.mcap")
    maps = wsmap.read("ur5.mcap")   # voxels, slices, singularities, raw records

`Mechanism.evaluate` is the function behind ``wsmap eval`` (the same bits) and `run` the one
behind ``wsmap run``; both release the GIL while they work. See docs/python.md.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Optional

from ._reader import Maps, read
from ._wsmap import DEFAULT_SVD, Mechanism, __version__, measure_names, run, svd_backends

__all__ = [
    "DEFAULT_SVD",
    "Maps",
    "Mechanism",
    "SINGULARITY_LABELS",
    "__version__",
    "measure_names",
    "read",
    "run",
    "svd_backends",
]

#: Labels of the ``singularity`` codes that `Mechanism.evaluate` returns (``wsmap eval``'s
#: ``singularity`` column): 0 none, 1 type I, 2 type II, 3 type III (docs/theory.md).
SINGULARITY_LABELS = ("none", "I", "II", "III")

_DH_KEYS = ("a", "d", "alpha", "offset")


def _row(link: Any, i: int) -> dict:
    """One DH row as a dict: a mapping, or an object with DH attributes (an RTB link)."""
    if isinstance(link, dict):
        get = link.get
    else:

        def get(key, default=None):
            return getattr(link, key, default)

    if get("flip", False):
        # RTB's θ = −q + offset: a sign the mechanism format does not express.
        raise ValueError(
            f"from_dh: joint {i + 1} is flipped (θ = −q + offset), which wsmap's DH rows do "
            "not express: negate that column of the configurations and unflip the link"
        )
    row = {}
    for key in _DH_KEYS:
        v = get(key, 0.0)
        row[key] = float(v if v is not None else 0.0)
    name = get("name")
    if name:
        row["name"] = str(name)
    prismatic = get("type") == "prismatic" or bool(get("isprismatic", False))
    if prismatic:
        row["type"] = "prismatic"
        # A prismatic joint's fixed angle (RTB: `theta`).
        row["theta"] = float(get("theta", 0.0) or 0.0)
    lower, upper = get("lower"), get("upper")
    qlim = get("qlim")
    if lower is None and upper is None and qlim is not None:
        lower, upper = qlim[0], qlim[1]
    if lower is not None and upper is not None:
        if not (math.isnan(float(lower)) or math.isnan(float(upper))):
            row["lower"], row["upper"] = float(lower), float(upper)
    for key in ("velocity", "effort"):
        v = get(key)
        if v is not None:
            row[key] = float(v)
    return row


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    # repr() of a float round-trips exactly (and TOML reads `inf`/`nan` the same way).
    return repr(float(v))


def _pose(value: Any, what: str) -> Optional[dict]:
    """``base``/``tool`` as the mechanism format's pose table ``{xyz, rpy}``: from a 4 × 4
    homogeneous transform (array-like, or an object with ``.A`` such as spatialmath's ``SE3``)
    or from a dict with ``xyz`` and/or ``rpy``. ``None`` is the identity."""
    if value is None:
        return None
    if isinstance(value, dict):
        unknown = set(value) - {"xyz", "rpy"}
        if unknown:
            raise ValueError(f"from_dh: {what}: unknown keys {sorted(unknown)} (xyz, rpy)")
        table = {}
        for key in ("xyz", "rpy"):
            if key in value:
                v = [float(x) for x in value[key]]
                if len(v) != 3 or not all(math.isfinite(x) for x in v):
                    raise ValueError(f"from_dh: {what}.{key} = {value[key]!r}: 3 finite numbers")
                table[key] = v
        return table
    m = getattr(value, "A", value)
    try:
        t = [[float(m[i][j]) for j in range(4)] for i in range(4)]
        if len(m) != 4 or any(len(m[i]) != 4 for i in range(4)):
            raise IndexError
    except (TypeError, IndexError, ValueError, KeyError):
        raise ValueError(
            f"from_dh: {what} must be a 4 × 4 homogeneous transform or a dict with xyz/rpy, "
            f"not {value!r}"
        ) from None
    if not all(math.isfinite(x) for row in t for x in row):
        raise ValueError(f"from_dh: {what} has a non-finite entry: {t}")
    r = [row[:3] for row in t[:3]]
    ortho = max(
        abs(sum(r[k][i] * r[k][j] for k in range(3)) - (i == j)) for i in range(3) for j in range(3)
    )
    det = (
        r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
    )
    if t[3] != [0.0, 0.0, 0.0, 1.0] or ortho > 1e-9 or det < 0:
        raise ValueError(
            f"from_dh: {what} is not a rigid transform (rotation part orthonormal with "
            f"determinant +1, last row 0 0 0 1): {t}"
        )
    # R = Rz(yaw) Ry(pitch) Rx(roll) (docs/mechanism-format.md); at pitch = ±90° only
    # yaw ∓ roll is defined: yaw = 0 then.
    c = math.hypot(r[0][0], r[1][0])
    pitch = math.atan2(-r[2][0], c)
    if c > 1e-12:
        roll, yaw = math.atan2(r[2][1], r[2][2]), math.atan2(r[1][0], r[0][0])
    else:
        roll, yaw = math.atan2(-r[1][2], r[1][1]), 0.0
    return {"xyz": [t[0][3], t[1][3], t[2][3]], "rpy": [roll, pitch, yaw]}


def _from_dh(
    cls,
    rows: Iterable[Any],
    convention: str = "dh",
    name: str = "DH arm",
    task: Optional[str] = None,
    base: Any = None,
    tool: Any = None,
) -> "Mechanism":
    """A serial arm from a DH table.

    ``rows``: one entry per joint, a dict with ``a``, ``d``, ``alpha``, ``offset`` (metres,
    radians; missing ones are 0) and optionally ``name``, ``type`` ("revolute" or
    "prismatic"), ``lower``/``upper`` (or ``qlim``), ``velocity``, ``effort`` — or any object
    with those attributes, such as the links of a Robotics Toolbox ``DHRobot``::

        arm = wsmap.Mechanism.from_dh(robot.links, convention="mdh" if robot.mdh else "dh",
                                      base=robot.base, tool=robot.tool)

    ``convention``: "dh" (standard, distal: Rz(θ) Tz(d) Tx(a) Rx(α)) or "mdh" (modified,
    Craig: Rx(α) Tx(a) Rz(θ) Tz(d)). ``base`` (frame 0 in the world) and ``tool`` (the tool
    frame in the last joint's frame; its origin is the task point): 4 × 4 homogeneous
    transforms (or spatialmath ``SE3``), or dicts with ``xyz``/``rpy``; the identity if not
    given.
    """
    if convention not in ("dh", "mdh"):
        raise ValueError(f'convention = {convention!r}: must be "dh" or "mdh"')
    lines = [f"name = {_toml_value(name)}"]
    if task is not None:
        lines.append(f"task = {_toml_value(task)}")
    lines += ["", "[serial]", f'convention = "{convention}"']
    for key, value in (("base", base), ("tool", tool)):
        table = _pose(value, key)
        if table:
            inner = ", ".join(
                f"{k} = [{', '.join(_toml_value(x) for x in v)}]" for k, v in table.items()
            )
            lines.append(f"{key} = {{ {inner} }}")
    count = 0
    for i, link in enumerate(rows):
        lines += ["", "[[serial.joints]]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in _row(link, i).items()]
        count += 1
    if count == 0:
        raise ValueError("from_dh: the DH table has no rows")
    return cls.from_toml("\n".join(lines) + "\n", "<dh table>")


Mechanism.from_dh = classmethod(_from_dh)
