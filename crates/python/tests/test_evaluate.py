"""`Mechanism.evaluate` against `wsmap eval` (the same bits), errors, determinism."""

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

import wsmap

ROOT = Path(__file__).resolve().parents[3]
ROBOTS = sorted((ROOT / "data/robots").glob("*.toml"))


def configurations(mech, n=400, seed=7):
    """Configurations across the mechanism's range: within limits, around the home pose
    where a column has no limits (parallel mechanisms), else over a full turn; plus exact
    corners (zeros, the home pose itself) where singularities live."""
    rng = np.random.default_rng(seed)
    lo, hi = mech.limits.T
    home = mech.home
    k = len(mech.columns)
    q = np.empty((n, k))
    for j in range(k):
        if np.isfinite(lo[j]):
            q[:, j] = rng.uniform(lo[j], hi[j], n)
        elif home is not None:
            q[:, j] = home[j] + rng.normal(0.0, 0.02, n)
        else:
            q[:, j] = rng.uniform(-np.pi, np.pi, n)
    if home is not None:
        q[0] = home
    else:
        q[0] = np.clip(0.0, np.nan_to_num(lo, nan=-np.inf), np.nan_to_num(hi, nan=np.inf))
    # Rows with one joint at zero: the elbow and wrist singularities of the arms.
    for j in range(min(k, 8)):
        if home is None and (not np.isfinite(lo[j]) or lo[j] <= 0.0 <= hi[j]):
            q[1 + j, j] = 0.0
    return q


def run_eval(cli, mech_path, q, tmp_path, *flags):
    csv = tmp_path / "q.csv"
    # repr() of a Python float round-trips exactly.
    csv.write_text("".join(",".join(repr(float(x)) for x in row) + "\n" for row in q))
    out = subprocess.run(
        [cli, "eval", "--mechanism", str(mech_path), "--configs", str(csv), *flags],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    return {h: [r[i] for r in rows] for i, h in enumerate(header)}


def bits(a):
    return np.asarray(a, dtype=np.float64).view(np.uint64)


def assert_same_columns(csv, r, m, axes=False):
    """Every column of `wsmap eval`'s CSV equals the dict's, float columns bit for bit."""
    n = len(r["index"])
    assert len(csv["index"]) == n
    np.testing.assert_array_equal(np.array(csv["index"], dtype=np.int64), r["index"])
    labels = np.array(wsmap.SINGULARITY_LABELS)
    assert list(labels[r["singularity"]]) == csv["singularity"]
    for key in ("case", "rank", "unbounded", "passive_motions", "feasible_dim"):
        np.testing.assert_array_equal(np.array(csv[key], dtype=np.int64), r[key], err_msg=key)
    for key in ("stable", "manipulable", "singular"):
        np.testing.assert_array_equal(np.array(csv[key]) == "1", r[key], err_msg=key)
    floats = {f"sigma_{i + 1}": r["sigma"][:, i] for i in range(m)}
    floats.update({f"force_{i + 1}": r["force"][:, i] for i in range(m)})
    floats.update({name: r[name] for name in wsmap.measure_names()})
    if axes:
        names = [h for h in csv if re.match(r"u\d+_", h)]
        assert len(names) == m * m
        flat = r["axes"].reshape(n, m * m)
        floats.update({h: flat[:, i] for i, h in enumerate(names)})
    for key, col in floats.items():
        want = np.array([float(x) for x in csv[key]])
        np.testing.assert_array_equal(bits(want), bits(col), err_msg=key)
    assert r["valid"].all()


@pytest.mark.parametrize("path", ROBOTS, ids=lambda p: p.stem)
def test_evaluate_equals_wsmap_eval_on_every_robot(cli, path, tmp_path):
    mech = wsmap.Mechanism.load(path)
    q = configurations(mech)
    r = mech.evaluate(q)
    m = r["sigma"].shape[1]
    assert r["sigma"].shape == (len(q), m) and r["force"].shape == (len(q), m)
    assert_same_columns(run_eval(cli, path, q, tmp_path), r, m)
    # The principal axes (the general path, one configuration at a time).
    r = mech.evaluate(q[:60], axes=True)
    assert r["axes"].shape == (60, m, m)
    assert_same_columns(run_eval(cli, path, q[:60], tmp_path, "--axes"), r, m, axes=True)


@pytest.mark.parametrize(
    "robot, kwargs, flags",
    [
        ("ur5", dict(task="trans"), ["--task", "trans"]),
        ("panda", dict(weight="velocity"), ["--weight", "velocity"]),
        ("puma560", dict(length=0.4, svd="faer"), ["--length", "0.4", "--svd", "faer"]),
        ("iiwa14", dict(penalty="tsai", weight="both"), ["--penalty", "tsai", "--weight", "both"]),
        ("hexapod", dict(task="trans", svd="jacobi"), ["--task", "trans", "--svd", "jacobi"]),
    ],
)
def test_evaluate_options_equal_wsmap_eval_flags(cli, robot, kwargs, flags, tmp_path):
    path = ROOT / f"data/robots/{robot}.toml"
    mech = wsmap.Mechanism.load(path)
    q = configurations(mech, n=300, seed=3)
    r = mech.evaluate(q, **kwargs)
    assert_same_columns(run_eval(cli, path, q, tmp_path, *flags), r, r["sigma"].shape[1])


def test_same_numbers_for_any_thread_count_and_batch_split():
    mech = wsmap.Mechanism.load(ROOT / "data/robots/ur5.toml")
    q = configurations(mech, n=5000, seed=11)
    one = mech.evaluate(q, threads=1)
    two = mech.evaluate(q, threads=2)
    parts = [mech.evaluate(q[i : i + 777]) for i in range(0, len(q), 777)]
    for key, a in one.items():
        if key == "index":
            continue
        np.testing.assert_array_equal(a, two[key], err_msg=key)
        np.testing.assert_array_equal(a, np.concatenate([p[key] for p in parts]), err_msg=key)
    # One configuration as a 1-D array; lists and integer arrays are converted.
    single = mech.evaluate(q[5])
    assert single["sigma"].shape == (1, 6)
    np.testing.assert_array_equal(single["sigma"][0], one["sigma"][5])
    np.testing.assert_array_equal(mech.evaluate(q[5].tolist())["sigma"], single["sigma"])
    ints = mech.evaluate(np.zeros((3, 6), dtype=np.int32))
    np.testing.assert_array_equal(ints["sigma"], mech.evaluate(np.zeros((3, 6)))["sigma"])
    # A strided view is read as its values.
    wide = np.zeros((50, 12))
    wide[:, ::2] = q[:50]
    np.testing.assert_array_equal(mech.evaluate(wide[:, ::2])["sigma"], one["sigma"][:50])
    assert mech.evaluate(np.empty((0, 6)))["sigma"].shape == (0, 6)


def test_singular_corners_are_classified():
    mech = wsmap.Mechanism.load(ROOT / "data/robots/ur5.toml")
    q = np.zeros((3, 6))
    q[0] = [0.3, -1.0, 0.0, 0.5, 1.0, 0.0]  # elbow straight
    q[1] = [0.3, -1.0, 1.2, 0.5, 0.0, 0.0]  # wrist 2 at zero: wrist axes aligned
    q[2] = [0.3, -1.0, 1.2, 0.5, 1.0, 0.0]  # generic
    r = mech.evaluate(q)
    assert list(r["singular"]) == [True, True, False]
    assert list(r["singularity"]) == [1, 1, 0]
    assert list(r["rank"]) == [5, 5, 6]
    assert r["yoshikawa"][0] == 0.0 and r["yoshikawa"][2] > 0.0
    assert np.isinf(r["condition"][0]) and np.isinf(r["force"][0, -1])


def test_dh_table_matches_the_mechanism_file():
    # data/robots/puma560.toml is Corke's standard-DH Puma 560; the same table as dicts.
    d = [0.67183, 0, 0.15005, 0.4318, 0, 0]
    a = [0, 0.4318, 0.0203, 0, 0, 0]
    alpha = [np.pi / 2, 0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0]
    file = wsmap.Mechanism.load(ROOT / "data/robots/puma560.toml")
    lo, hi = file.limits.T
    rows = [
        dict(d=d[i], a=a[i], alpha=alpha[i], lower=lo[i], upper=hi[i]) for i in range(6)
    ]
    dh = wsmap.Mechanism.from_dh(rows, name="Puma 560")
    assert dh.columns == [f"q{i + 1}" for i in range(6)] == file.columns
    np.testing.assert_array_equal(dh.limits, file.limits)
    q = configurations(file, n=500)
    x, y = dh.evaluate(q), file.evaluate(q)
    for key in x:
        np.testing.assert_array_equal(x[key], y[key], err_msg=key)

    class Link:  # what a Robotics Toolbox link offers
        def __init__(self, row):
            self.a, self.d, self.alpha = row["a"], row["d"], row["alpha"]
            self.offset, self.qlim = 0.0, np.array([row["lower"], row["upper"]])
            self.isprismatic = False

    linked = wsmap.Mechanism.from_dh([Link(r) for r in rows])
    np.testing.assert_array_equal(linked.evaluate(q)["sigma"], y["sigma"])
    # Modified DH is another arm (same numbers, other frames).
    mdh = wsmap.Mechanism.from_dh(rows, convention="mdh")
    assert not np.array_equal(mdh.evaluate(q)["sigma"], y["sigma"])


def _rpy_matrix(roll, pitch, yaw):
    """R = Rz(yaw) Ry(pitch) Rx(roll), the mechanism format's convention."""
    cr, sr, cp, sp, cy, sy = (f(x) for x in (roll, pitch, yaw) for f in (np.cos, np.sin))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _transform(xyz, rpy):
    t = np.eye(4)
    t[:3, :3] = _rpy_matrix(*rpy)
    t[:3, 3] = xyz
    return t


def test_dh_base_and_tool_are_the_mechanism_files():
    puma = (ROOT / "data/robots/puma560.toml").read_text()
    d = [0.67183, 0, 0.15005, 0.4318, 0, 0]
    a = [0, 0.4318, 0.0203, 0, 0, 0]
    alpha = [np.pi / 2, 0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0]
    base = {"xyz": [0.1, -0.2, 0.5], "rpy": [0.3, -0.2, 1.1]}
    tool = {"xyz": [0.0, 0.05, 0.12], "rpy": [0.0, 0.4, -0.7853981633974483]}
    pose = lambda p: f"{{ xyz = {p['xyz']}, rpy = {p['rpy']} }}"  # noqa: E731
    text = puma.replace(
        'convention = "dh"\n',
        f'convention = "dh"\nbase = {pose(base)}\ntool = {pose(tool)}\n',
        1,
    )
    file = wsmap.Mechanism.from_toml(text, ROOT / "data/robots/puma-posed.toml")
    lo, hi = file.limits.T
    rows = [dict(d=d[i], a=a[i], alpha=alpha[i], lower=lo[i], upper=hi[i]) for i in range(6)]
    q = configurations(file, n=300)
    want = file.evaluate(q, axes=True)
    # As pose tables: the same file, the same bits.
    got = wsmap.Mechanism.from_dh(rows, base=base, tool=tool).evaluate(q, axes=True)
    for key in want:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    # As 4 × 4 transforms: roll, pitch, yaw recovered to rounding.
    posed = wsmap.Mechanism.from_dh(
        rows,
        base=_transform(base["xyz"], base["rpy"]),
        tool=_transform(tool["xyz"], tool["rpy"]).tolist(),
    )
    got = posed.evaluate(q, axes=True)
    np.testing.assert_allclose(got["sigma"], want["sigma"], rtol=1e-12, atol=1e-15)
    # Semi-axis k's unit vector, axes[i, k], up to its sign.
    dots = np.abs(np.sum(got["axes"] * want["axes"], axis=2))
    np.testing.assert_allclose(dots, 1.0, rtol=0, atol=1e-9)
    # The tool moves the task point: the translational ellipsoid differs without it.
    bare = wsmap.Mechanism.from_dh(rows, base=base).evaluate(q, task="trans")
    assert not np.allclose(bare["sigma"], posed.evaluate(q, task="trans")["sigma"])
    # A base rotation turns the principal axes and nothing else.
    turned = wsmap.Mechanism.from_dh(rows, tool=tool).evaluate(q, axes=True)
    r = _rpy_matrix(*base["rpy"])
    np.testing.assert_allclose(want["sigma"], turned["sigma"], rtol=1e-12)
    for i in range(len(q)):
        if np.any(np.diff(want["sigma"][i]) > -1e-6 * want["sigma"][i, 0]):
            continue  # repeated semi-axes: their axes are not unique
        rotated = turned["axes"][i] @ np.kron(np.eye(2), r).T  # each row (a semi-axis) turned
        dots = np.abs(np.sum(rotated * want["axes"][i], axis=1))
        np.testing.assert_allclose(dots, 1.0, atol=1e-9)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, 0.7, -1.3])
def test_dh_pose_from_a_transform_round_trips(pitch):
    rng = np.random.default_rng(3)
    for _ in range(20):
        roll, yaw = rng.uniform(-np.pi, np.pi, 2)
        t = _transform(rng.normal(size=3), (roll, pitch, yaw))
        p = wsmap._pose(t, "tool")
        np.testing.assert_allclose(p["xyz"], t[:3, 3], rtol=0, atol=0)
        np.testing.assert_allclose(_rpy_matrix(*p["rpy"]), t[:3, :3], rtol=0, atol=1e-14)

    class SE3:  # spatialmath's transforms offer their matrix as `.A`
        A = _transform([1, 2, 3], (0.1, pitch, 0.3))

    assert wsmap._pose(SE3(), "base") == wsmap._pose(SE3.A, "base")


@pytest.mark.parametrize(
    "pose, message",
    [
        (np.eye(3), "4 × 4 homogeneous transform"),
        ("tool0", "4 × 4 homogeneous transform"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "not a rigid transform"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), "not a rigid transform"),
        (np.vstack([np.eye(4)[:3], [0, 0, 1, 1]]), "not a rigid transform"),
        (np.full((4, 4), np.nan), "non-finite"),
        ({"xyz": [0, 0]}, "tool.xyz"),
        ({"rpy": [0, 0, float("inf")]}, "tool.rpy"),
        ({"pos": [0, 0, 0]}, "unknown keys"),
    ],
)
def test_bad_dh_poses_are_refused(pose, message):
    rows = [dict(a=1.0), dict(a=1.0)]
    with pytest.raises(ValueError, match=re.escape(message)):
        wsmap.Mechanism.from_dh(rows, tool=pose)


def test_bad_rows_raise_or_are_flagged():
    mech = wsmap.Mechanism.load(ROOT / "data/robots/ur5.toml")
    q = configurations(mech, n=3000, seed=5)
    good = mech.evaluate(q)
    bad = q.copy()
    bad[1234, 2] = np.nan
    bad[2500, 4] = 2e6
    with pytest.raises(ValueError, match=r"^row 1234: configuration value elbow = NaN is not finite$"):
        mech.evaluate(bad)
    with pytest.raises(ValueError, match=r"^row 2500: configuration value wrist_2 = 2000000.0 is outside \[-1e6, 1e6\]$"):
        mech.evaluate(np.where(np.isnan(bad), 0.0, bad))
    r = mech.evaluate(bad, errors="flag")
    assert r["valid"].sum() == len(q) - 2
    assert not r["valid"][1234] and not r["valid"][2500]
    assert np.isnan(r["sigma"][1234]).all() and r["case"][2500] == 0
    keep = r["valid"]
    for key in good:
        np.testing.assert_array_equal(good[key][keep], r[key][keep], err_msg=key)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(task="xyz"), r"^task `xyz`"),
        (dict(weight="heavy"), r'^weight = .heavy.: must be "none", "velocity", "effort" or "both"$'),
        (dict(length=-1.0), r"^length = -1.0: the characteristic length must be"),
        (dict(svd="nope"), r'^svd "nope": '),
        (dict(errors="ignore"), r'^errors = .ignore.: must be "raise" or "flag"$'),
        (dict(penalty="soft"), r'^penalty = .soft.: must be "normalized" or "tsai"$'),
        (dict(threads=100000), r"^threads = 100000: at most"),
    ],
)
def test_bad_options_raise_value_errors(kwargs, message):
    mech = wsmap.Mechanism.load(ROOT / "data/robots/ur5.toml")
    with pytest.raises(ValueError, match=message):
        mech.evaluate(np.zeros((2, 6)), **kwargs)


def test_bad_shapes_name_the_columns():
    mech = wsmap.Mechanism.load(ROOT / "data/robots/ur5.toml")
    with pytest.raises(ValueError, match=r"q has shape \[4, 5\]; UR5 has 6 columns \(shoulder_pan, "):
        mech.evaluate(np.zeros((4, 5)))
    with pytest.raises(ValueError):
        mech.evaluate(np.zeros((2, 3, 6)))
    with pytest.raises(ValueError):
        mech.evaluate("not numbers")


def test_mechanism_errors_have_the_cli_messages(cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[serial]\nconvention = "dh"\n[[serial.joints]]\na = "long"\n')
    csv = tmp_path / "q.csv"
    csv.write_text("0\n")
    for path, exc in ((tmp_path / "missing.toml", OSError), (bad, ValueError)):
        out = subprocess.run(
            [cli, "eval", "--mechanism", str(path), "--configs", str(csv)],
            capture_output=True,
            text=True,
        )
        assert out.returncode == 2
        cli_message = out.stderr.strip().removeprefix("wsmap: error: ")
        with pytest.raises(exc) as e:
            wsmap.Mechanism.load(path)
        assert str(e.value) == cli_message
    with pytest.raises(ValueError, match="convention"):
        wsmap.Mechanism.from_dh([dict(a=1.0)], convention="craig")
    with pytest.raises(ValueError, match="no rows"):
        wsmap.Mechanism.from_dh([])


def test_mechanism_attributes():
    ur5 = wsmap.Mechanism.load(ROOT / "data/robots/ur5.toml")
    assert ur5.name == "UR5" and ur5.units == ["rad"] * 6 and ur5.home is None
    assert ur5.limits.shape == (6, 2) and (ur5.limits[:, 0] < ur5.limits[:, 1]).all()
    hexapod = wsmap.Mechanism.load(ROOT / "data/robots/hexapod.toml")
    assert hexapod.home.shape == (6,) and np.isnan(hexapod.limits).all()
    assert "m" in hexapod.units and "rad" in hexapod.units
    planar = wsmap.Mechanism.from_toml((ROOT / "data/robots/planar_2r.toml").read_text())
    assert planar.default_task == "vx,vy" and planar.evaluate([0.3, 0.4])["sigma"].shape == (1, 2)
    assert "UR5" in repr(ur5)


def test_evaluate_releases_the_gil():
    import threading

    mech = wsmap.Mechanism.load(ROOT / "data/robots/ur5.toml")
    q = configurations(mech, n=400_000, seed=2)
    started, done = threading.Event(), threading.Event()

    def work():
        started.set()
        mech.evaluate(q, threads=1)
        done.set()

    worker = threading.Thread(target=work)
    ticks = 0
    worker.start()
    started.wait()
    # This thread runs Python while the other evaluates only if evaluate let go of the GIL
    # (else it gets the GIL back when the call is over, and `done` is already set).
    while not done.is_set():
        ticks += 1
    worker.join()
    assert ticks > 1000, ticks
