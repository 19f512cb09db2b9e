"""`wsmap._reader.read` on MCAP files written by the `wsmap` command line.

The reader is loaded by path, not through `import wsmap`: it must work without the compiled
extension (scripts/read_wsmap.py relies on that). The files come from the `wsmap` binary that
conftest.py finds; without one these tests skip (and fail under CI).
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]
READER = ROOT / "crates" / "python" / "python" / "wsmap" / "_reader.py"
SCRIPT = ROOT / "scripts" / "read_wsmap.py"
UR5 = ROOT / "data" / "robots" / "ur5.toml"


def _load_reader():
    spec = importlib.util.spec_from_file_location("_wsmap_reader_under_test", READER)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


r = _load_reader()


def _wsmap_bin() -> Path:
    """The CLI that conftest.py finds ($WSMAP_BIN, else the workspace's debug or release
    build); CI must have one, elsewhere the tests skip without it."""
    from conftest import wsmap_bin

    b = wsmap_bin()
    if b is None:
        if os.environ.get("CI"):
            pytest.fail("CI must build the wsmap CLI before pytest (cargo test does)")
        pytest.skip("no wsmap CLI: build it (cargo build -p wsmap-cli) or set WSMAP_BIN")
    return Path(b)


def _run(*args, cwd=None) -> subprocess.CompletedProcess:
    p = subprocess.run(
        [str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, f"{args}: {p.returncode}\n{p.stdout}\n{p.stderr}"
    return p


# A UR5 grid of 3375 configurations through the elbow (elbow = 0) and wrist (wrist_2 = 0)
# singularities, in chunks of 512 (so several raw batches, the last one short), with voxels,
# two slices and ellipsoids. The scalar Jacobi, as `wsmap eval` uses by default.
GRID_JOB = """\
mechanism = {mechanism}
svd = "jacobi"
threads = 1
chunk_size = 512
[sampler]
kind = "grid"
axes = [
  {{ lower = -3.0, upper = 3.0, count = 3 }},
  {{ lower = -3.0, upper = 3.0, count = 5 }},
  {{ lower = -3.0, upper = 3.0, count = 5 }},
  {{ lower = -3.0, upper = 3.0, count = 3 }},
  {{ lower = -3.0, upper = 3.0, count = 5 }},
  {{ lower = -3.0, upper = 3.0, count = 3 }},
]
[maps]
voxel_resolution = 0.1
ellipsoids = 12
[[maps.slices]]
columns = ["shoulder_lift", "elbow"]
counts = [11, 9]
[[maps.slices]]
columns = ["wrist_1", "wrist_2"]
counts = [7, 5]
"""

# Scrambled Sobol points over the joint limits: configurations near, not on, the singularities.
SOBOL_JOB = """\
mechanism = {mechanism}
threads = 1
chunk_size = 1000
[sampler]
kind = "sobol"
count = {count}
seed = 1
[maps]
voxel_resolution = 0.1
ellipsoids = 20
[[maps.slices]]
columns = ["shoulder_lift", "elbow"]
counts = [11, 9]
"""


class Files:
    """The MCAP files of the tests, written once."""

    def __init__(self, bin: Path, dir: Path):
        self.dir = dir
        mechanism = json.dumps(str(UR5))
        grid = dir / "grid.toml"
        grid.write_text(GRID_JOB.format(mechanism=mechanism))
        sobol = dir / "sobol.toml"
        sobol.write_text(SOBOL_JOB.format(mechanism=mechanism, count=3000))
        tiny = dir / "tiny.toml"
        tiny.write_text(SOBOL_JOB.format(mechanism=mechanism, count=3))
        self.raw = dir / "grid-raw.mcap"
        self.plain = dir / "grid.mcap"
        self.sobol = dir / "sobol-raw.mcap"
        self.shard = dir / "sobol-shard.mcap"
        self.empty_shard = dir / "tiny-empty-shard.mcap"
        _run(bin, "run", grid, "-o", self.raw, "--raw", "--quiet")
        _run(bin, "run", grid, "-o", self.plain, "--quiet")
        _run(bin, "run", sobol, "-o", self.sobol, "--raw", "--quiet")
        _run(bin, "run", sobol, "-o", self.shard, "--raw", "--shard", "1/3", "--quiet")
        # Shard 5 of 10 of 3 configurations holds none: a raw channel without messages.
        _run(bin, "run", tiny, "-o", self.empty_shard, "--raw", "--shard", "5/10", "--quiet")
        self.all = [self.raw, self.plain, self.sobol, self.shard, self.empty_shard]


@pytest.fixture(scope="module")
def wsmap_bin() -> Path:
    return _wsmap_bin()


@pytest.fixture(scope="module")
def files(wsmap_bin, tmp_path_factory) -> Files:
    return Files(wsmap_bin, tmp_path_factory.mktemp("wsmap-read"))


def _same(a, b) -> None:
    """Equal arrays, NaN equal to NaN, same dtype."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, (a.dtype, a.shape, b.dtype, b.shape)
    np.testing.assert_array_equal(a, b)


def _same_arrays(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        _same(a[k], b[k])


def _topics(path) -> set:
    return {c["topic"] for c in r.read_channels(str(path))}


def test_reader_imports_without_the_package_or_its_extension():
    code = (
        "import importlib.util, sys\n"
        f"spec = importlib.util.spec_from_file_location('reader', {str(READER)!r})\n"
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)\n"
        "print(sorted(n for n in sys.modules if n == 'wsmap' or n.startswith('wsmap.')))\n"
    )
    p = _run(sys.executable, "-c", code)
    assert p.stdout.strip() == "[]"


def test_configurations_are_the_summarys_and_what_eval_computes(files, wsmap_bin):
    m = r.read(files.raw)
    cfg = m.configurations
    n = m.summary["configurations"]
    assert n == 3375 and cfg["index"].size == n
    _same(cfg["index"], np.arange(n, dtype=np.uint64))
    assert cfg["q"].shape == (n, 6) and cfg["sigma"].shape == (n, 6)

    # The q column of the raw records, shortest round-trip decimals, back through `wsmap eval`.
    columns = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]
    lines = [",".join(columns)] + [",".join(repr(float(x)) for x in row) for row in cfg["q"]]
    configs = files.dir / "q.csv"
    configs.write_text("\n".join(lines) + "\n")
    out = _run(wsmap_bin, "eval", "--mechanism", UR5, "--configs", configs).stdout
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == n

    def column(name):
        return np.array([float(row[name]) for row in rows])

    sigma = np.stack([column(f"sigma_{k + 1}") for k in range(6)], axis=1)
    _same(cfg["sigma"], sigma)
    measures = [k for k in cfg if k not in ("index", "q", "sigma", *r.FIXED_U32)]
    assert {"yoshikawa", "inv_condition", "sigma_min", "condition"} <= set(measures)
    for name in measures:
        _same(cfg[name], column(name))
    singular = np.array([row["singular"] == "1" for row in rows])
    _same((cfg["flags"] & 8) != 0, singular)
    _same(cfg["case"], np.array([int(row["case"]) for row in rows], dtype=np.uint32))
    kinds = {"none": 0, "I": 1, "II": 2, "III": 3}
    want = np.array([kinds[row["singularity"]] for row in rows], dtype=np.uint32)
    _same(cfg["singularity_type"], want)
    # The grid goes through the elbow and wrist singularities.
    assert singular.sum() == m.summary["singular"] > 0


def test_maps_agree_with_the_records(files):
    m = r.read(files.raw)
    cfg, s = m.configurations, m.summary
    valid = (cfg["flags"] & 1) != 0
    assert m.complete is True and s["complete"] is True and m.run["complete"] is True

    vox = m.voxels
    assert {"x", "y", "z", "count", "yoshikawa", "best_yoshikawa"} <= set(vox)
    assert int(vox["count"].sum()) == int(valid.sum()) == s["configurations"] - s["invalid"]
    assert vox["x"].size == s["voxels"]

    sing = m.singularities
    singular = np.flatnonzero(valid & ((cfg["flags"] & 8) != 0))
    assert sing["index"].size == s["singular"]
    _same(sing["index"].astype(np.uint64), cfg["index"][singular])
    _same(sing["type"].astype(np.uint32), cfg["singularity_type"][singular])

    if r.NEAR_SINGULARITY_TOPIC in _topics(files.raw):
        near = valid & ((cfg["flags"] & 8) == 0) & (cfg["inv_condition"] < 0.001)
        _same(m.near_singularities["index"].astype(np.uint64), cfg["index"][near])
    else:
        # A binary from before the near-singularity map.
        assert m.near_singularities is None

    ell = m.ellipsoids
    assert 0 < len(ell["position"]) <= 12
    assert ell["position"].shape[1] == 3 and ell["size"].shape[1] == 3
    np.testing.assert_allclose(np.linalg.norm(ell["orientation"], axis=1), 1.0, rtol=1e-12)
    assert (ell["size"] >= 0).all()
    _same_arrays(ell, r.read_ellipsoids(str(files.raw)))


def test_slices_are_the_grids_in_index_order(files):
    m = r.read(files.raw)
    assert [s["topic"] for s in m.slices] == ["/wsmap/map/slice/0", "/wsmap/map/slice/1"]
    for i, (s, shape) in enumerate(zip(m.slices, [(9, 11), (5, 7)])):
        grid = r.read_grid(str(files.raw), i)
        assert {"yoshikawa", "inv_condition", "singularity_type"} <= set(grid)
        _same_arrays({k: s[k] for k in grid}, grid)
        assert s["yoshikawa"].shape == shape
        # Joint-space slices: a frame of their own (older binaries: `world`), cells centred on
        # the sampled values, which span the joint limits (±2π) by default.
        assert s["frame_id"] in (f"wsmap_slice_{i}", "world")
        assert s["orientation"] == (0.0, 0.0, 0.0, 1.0)
        rows, cols = shape
        for axis, count in [(0, cols), (1, rows)]:
            centres = s["origin"][axis] + (np.arange(count) + 0.5) * s["cell_size"][axis]
            want = np.linspace(-2 * np.pi, 2 * np.pi, count)
            np.testing.assert_allclose(centres, want, atol=1e-12)


def test_without_raw_records_configurations_is_none_and_the_maps_the_same(files):
    plain, raw = r.read(files.plain), r.read(files.raw)
    assert plain.configurations is None
    assert r.CONFIG_TOPIC not in _topics(files.plain)
    _same_arrays(plain.voxels, raw.voxels)
    _same_arrays(plain.singularities, raw.singularities)
    assert len(plain.slices) == len(raw.slices) == 2
    for a, b in zip(plain.slices, raw.slices):
        assert a.keys() == b.keys()
        for k in a:
            if isinstance(a[k], np.ndarray):
                _same(a[k], b[k])
            else:
                assert a[k] == b[k], k
    assert plain.summary["configurations"] == raw.summary["configurations"]


def test_read_gives_what_the_one_part_readers_give(files):
    for path in files.all:
        p = str(path)
        m = r.read(path)
        assert m.path == p
        assert m.metadata == r.read_metadata(p)
        assert m.channels == r.read_channels(p)
        cfg = r.read_configurations(p)
        if cfg:
            _same_arrays(m.configurations, cfg)
        else:
            assert m.configurations is None
        for got, topic in [
            (m.voxels, r.VOXEL_TOPIC),
            (m.singularities, r.SINGULARITY_TOPIC),
            (m.near_singularities, r.NEAR_SINGULARITY_TOPIC),
        ]:
            want = r.read_point_cloud(p, topic)
            if want:
                _same_arrays(got, want)
            else:
                assert got is None, topic
        # The typed records are the CLI's `run` and `summary`.
        s = r.summarize(p)
        assert m.run == s["run"] and m.summary == s["summary"]
        assert m.complete is s["summary"]["complete"]
        if m.configurations is not None:
            assert m.configurations["index"].size == m.summary["configurations"]


def test_each_batch_is_decoded_once_and_shard_state_never(files, monkeypatch):
    built, decoded = [], {}

    class Counting:
        """A message class that counts what it decodes."""

        def __init__(self, cls, name):
            self.cls, self.name = cls, name

        def FromString(self, data):
            decoded[self.name] = decoded.get(self.name, 0) + 1
            return self.cls.FromString(data)

    original = r.message_class

    def counting(schema):
        built.append(schema.name)
        return Counting(original(schema), schema.name)

    monkeypatch.setattr(r, "message_class", counting)
    m = r.read(files.shard)
    counts = {c["topic"]: c["count"] for c in m.channels}
    assert decoded[r.CONFIG_SCHEMA] == counts[r.CONFIG_TOPIC]
    assert "wsmap.ShardState" not in built
    # Each map topic: its one message decoded once.
    n_maps = sum(1 for t in counts if t != r.CONFIG_TOPIC and t != r.SHARD_STATE_TOPIC)
    assert sum(decoded.values()) == counts[r.CONFIG_TOPIC] + n_maps
    assert m.configurations["index"].size == m.summary["configurations"] == 1000
    _same(m.configurations["index"], np.arange(1000, 2000, dtype=np.uint64))


def test_an_empty_shard_has_zero_length_configurations(files):
    m = r.read(files.empty_shard)
    cfg = m.configurations
    assert cfg is not None and m.summary["configurations"] == 0
    assert cfg["index"].shape == (0,) and cfg["q"].shape == (0, 6) and cfg["sigma"].shape == (0, 6)
    assert m.voxels is not None and m.voxels["x"].size == 0


def test_repr_names_the_file_and_the_sizes(files):
    text = repr(r.read(files.raw))
    assert str(files.raw) in text and "complete" in text
    assert "3375 configurations (dim_q=6, dim_sigma=6)" in text
    assert "2 slices (9x11, 5x7)" in text
    assert "no raw configurations" in repr(r.read(files.plain))


def test_the_script_prints_what_summarize_gives(files):
    for path in [files.raw, files.plain, files.shard]:
        p = _run(sys.executable, SCRIPT, path, "--json", "--full")
        want = json.dumps(r.summarize(str(path), full=True), indent=None, allow_nan=False)
        assert p.stdout == want + "\n"
        assert json.loads(p.stdout)["summary"]["configurations"] > 0


def test_the_script_reexports_the_reader(files):
    code = (
        "import sys; sys.path.insert(0, sys.argv[1])\n"
        "from read_wsmap import read, read_configurations, read_grid, summarize\n"
        "print(read_configurations(sys.argv[2])['index'].size, len(read(sys.argv[2]).slices))\n"
    )
    p = _run(sys.executable, "-c", code, ROOT / "scripts", files.raw)
    assert p.stdout.split() == ["3375", "2"]


def test_the_script_points_at_its_requirements_when_a_package_is_missing(tmp_path):
    # `None` in sys.modules makes `import mcap` fail as if it were not installed.
    code = (
        "import runpy, sys\n"
        "sys.modules['mcap'] = None\n"
        "sys.argv = [sys.argv[1], 'x.mcap']\n"
        "runpy.run_path(sys.argv[0], run_name='__main__')\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code, str(SCRIPT)], cwd=ROOT, capture_output=True, text=True
    )
    assert p.returncode == 2, p.stderr
    assert "needs the Python package `mcap`" in p.stderr
    assert "python3 -m pip install -r scripts/requirements.txt" in p.stderr


def test_files_that_are_not_whole_mcap_files_get_one_clear_error(files, tmp_path):
    whole = files.raw.read_bytes()
    cases = {
        "empty.mcap": (b"", "empty file"),
        "text.mcap": (b"voxel_resolution = 0.05\n", "not an MCAP file"),
        "magic-only.mcap": (whole[:8], "not a complete MCAP file"),
        "cut-header.mcap": (whole[:20], "not a complete MCAP file"),
        "cut-half.mcap": (whole[: len(whole) // 2], "not a complete MCAP file"),
        "cut-footer.mcap": (whole[:-1], "not a complete MCAP file"),
    }
    for name, (data, what) in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        for reader in (r.read, r.read_metadata, r.read_channels, r.read_configurations):
            with pytest.raises(ValueError) as e:
                reader(str(path))
            assert str(path) in str(e.value) and what in str(e.value), (name, reader, e.value)
        p = subprocess.run(
            [sys.executable, SCRIPT, path], capture_output=True, text=True, timeout=60
        )
        assert p.returncode == 2, (name, p.stderr)
        assert p.stderr.count("\n") == 1 and what in p.stderr, (name, p.stderr)
        assert "Traceback" not in p.stderr
