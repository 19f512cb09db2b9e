"""`wsmap.run` and `wsmap.read`: a job run from Python reads back as what `evaluate` computes."""

import json
from pathlib import Path

import numpy as np
import pytest

import wsmap

ROOT = Path(__file__).resolve().parents[3]
UR5 = str(ROOT / "data/robots/ur5.toml")


def job(**extra):
    j = {
        "mechanism": UR5,
        "chunk_size": 256,
        "sampler": {"kind": "sobol", "count": 3000, "seed": 4},
        "maps": {
            "voxel_resolution": 0.1,
            "slices": [
                {
                    "columns": ["shoulder_lift", "elbow"],
                    "counts": [9, 11],
                    "ranges": [[-3.0, 3.0], [-3.0, 3.0]],
                }
            ],
        },
    }
    j.update(extra)
    return j


def test_run_then_read_round_trips(tmp_path):
    out = tmp_path / "ur5.mcap"
    summary = wsmap.run(job(), output=out, raw=True, threads=2)
    assert summary["complete"] is True and summary["path"] == str(out)
    assert summary["configurations"] == 3000 and summary["evaluated"] == 3000
    maps = wsmap.read(out)
    assert maps.complete and maps.summary["configurations"] == 3000
    for key in ("gci", "fraction_singular", "mean_yoshikawa", "voxels"):
        assert maps.summary[key] == summary[key], key
    # Every summary value typed alike by `run` and `read` (`seconds` is the run's own clock).
    for key, value in maps.summary.items():
        if key != "seconds":
            assert value == summary[key] or (value != value and summary[key] != summary[key]), key
    # The raw records are what `evaluate` gives for their configurations, bit for bit.
    cfg = maps.configurations
    r = wsmap.Mechanism.load(UR5).evaluate(cfg["q"])
    np.testing.assert_array_equal(cfg["sigma"], r["sigma"])
    for name in ("yoshikawa", "inv_condition", "condition", "penalized"):
        np.testing.assert_array_equal(cfg[name], r[name], err_msg=name)
    np.testing.assert_array_equal(cfg["case"], r["case"])
    # Voxel counts cover every valid configuration once; the slice is the grid asked for.
    assert maps.voxels["count"].sum() == r["valid"].sum()
    assert len(maps.slices) == 1
    # The same job from a file, and a shard of it, give the same summary / its rows.
    path = tmp_path / "job.toml"
    path.write_text(
        "\n".join(
            [
                f"mechanism = {json.dumps(UR5)}",
                "chunk_size = 256",
                "[sampler]",
                'kind = "sobol"',
                "count = 3000",
                "seed = 4",
                "[maps]",
                "voxel_resolution = 0.1",
            ]
        )
        + "\n"
    )
    again = wsmap.run(path, output=tmp_path / "again.mcap")
    assert again["gci"] == summary["gci"] and again["voxels"] == summary["voxels"]
    shard = wsmap.run(path, output=tmp_path / "s1.mcap", shard=(1, 3), raw=True)
    rows = wsmap.read(tmp_path / "s1.mcap").configurations
    assert shard["evaluated"] == len(rows["index"]) == 1000
    np.testing.assert_array_equal(rows["sigma"], cfg["sigma"][rows["index"]])


def test_run_errors_name_the_field(tmp_path):
    with pytest.raises(ValueError, match=r"^job field `sampler.kind`: unknown variant `dice`"):
        wsmap.run(job(sampler={"kind": "dice"}), output=tmp_path / "x.mcap")
    with pytest.raises(ValueError, match=r"^job field `chunk_size`: invalid type"):
        wsmap.run(job(chunk_size="big"), output=tmp_path / "x.mcap")
    with pytest.raises(ValueError, match=r"^job: missing field `mechanism`"):
        wsmap.run({"sampler": {"kind": "sobol", "count": 10}}, output=tmp_path / "x.mcap")
    with pytest.raises(ValueError, match=r"job field `maps.voxel_resolution`: NoneType"):
        wsmap.run(job(maps={"voxel_resolution": None}), output=tmp_path / "x.mcap")
    with pytest.raises(OSError, match=r"nope.toml: cannot read"):
        wsmap.run(tmp_path / "nope.toml")
    with pytest.raises(ValueError, match=r"field `mechanism`"):
        wsmap.run(job(mechanism=str(tmp_path / "missing.toml")), output=tmp_path / "x.mcap")
    with pytest.raises(ValueError, match=r'svd "nope"'):
        wsmap.run(job(), output=tmp_path / "x.mcap", svd="nope")
    assert not (tmp_path / "x.mcap").exists()


def test_ctrl_c_finishes_a_valid_file_marked_incomplete(tmp_path):
    import os
    import signal
    import threading

    out = tmp_path / "big.mcap"
    big = job(sampler={"kind": "sobol", "count": 50_000_000})
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            wsmap.run(big, output=out, threads=1)
    finally:
        timer.cancel()
    maps = wsmap.read(out)
    assert maps.complete is False
    assert 0 < maps.summary["configurations"] < 50_000_000


def test_no_job_runs_the_built_in_example(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the example's relative output path, away from the clone
    summary = wsmap.run(output=tmp_path / "ur5.mcap", threads=2)
    assert summary["configurations"] == 1_000_000 and summary["complete"] is True
    # The same job read from its file gives the same indices.
    again = wsmap.run(ROOT / "data/jobs/ur5.toml", output=tmp_path / "file.mcap", threads=2)
    for key in ("gci", "mean_yoshikawa", "fraction_singular", "voxels", "workspace_volume"):
        assert summary[key] == again[key], key
