"""Read wsmap MCAP files into numpy arrays.

Needs only the PyPI packages ``mcap``, ``protobuf`` and ``numpy``. Every channel is decoded
from the schema stored in the file (a serialized ``google.protobuf.FileDescriptorSet``), so no
generated ``_pb2`` modules are needed.

This module is the ``wsmap`` package's reader, ``wsmap._reader``. It imports neither the
package nor its compiled extension, so ``scripts/read_wsmap.py`` loads it by path from a clone
in which nothing is built.

Everything at once::

    m = read("run.mcap")          # a Maps: m.configurations, m.voxels, m.slices, m.summary, ...

One part at a time::

    cfg = read_configurations("run.mcap")  # {"index": (N,), "q": (N, dim_q), ...}
    vox = read_point_cloud("run.mcap")      # {"x": (M,), "y": ..., "yoshikawa": ...}

As a script::

    python3 scripts/read_wsmap.py run.mcap                 # short summary
    python3 scripts/read_wsmap.py run.mcap --json          # summary as JSON
    python3 scripts/read_wsmap.py run.mcap --json --full   # ... plus every array (small files)

JSON output: numbers are JSON numbers. JSON has no infinities or NaN, so a non-finite value is
the string ``"inf"``, ``"-inf"`` or ``"nan"`` (``float(x)`` reads each back); ``null`` means
"no value" (e.g. the minimum of an array without finite entries). ``metadata`` holds the file's
metadata records verbatim (MCAP metadata values are strings); ``run`` and ``summary`` are the
``wsmap`` and ``wsmap_summary`` records with numbers as numbers and ``true``/``false`` as
booleans.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import struct
import sys
from typing import Any, Dict, Iterable, List, Optional, Union

try:
    import numpy as np
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from google.protobuf.message import DecodeError
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
except ImportError as _missing:
    # The PyPI package that provides each top-level module.
    _package = {"google": "protobuf", "numpy": "numpy", "mcap": "mcap"}.get(
        (_missing.name or "").split(".")[0], _missing.name or "?"
    )
    _error = ImportError(
        f"wsmap: reading MCAP files needs the Python package `{_package}` ({_missing}); "
        "install what it needs with: python3 -m pip install mcap protobuf numpy",
        name=_missing.name,
    )
    # For scripts/read_wsmap.py, which words its own message (pointing at its requirements).
    _error.package = _package
    raise _error from _missing

__all__ = [
    "CONFIG_SCHEMA",
    "CONFIG_TOPIC",
    "VOXEL_TOPIC",
    "SLICE_TOPIC",
    "SINGULARITY_TOPIC",
    "NEAR_SINGULARITY_TOPIC",
    "ELLIPSOID_TOPIC",
    "SHARD_STATE_TOPIC",
    "FIRST_MEASURE_FIELD",
    "FIXED_U32",
    "NUMERIC_TYPES",
    "Maps",
    "read",
    "message_class",
    "measure_names",
    "read_configurations",
    "decode_point_cloud",
    "read_point_cloud",
    "decode_ellipsoids",
    "read_ellipsoids",
    "slice_topics",
    "read_grid",
    "read_metadata",
    "read_channels",
    "summarize",
    "main",
]

CONFIG_SCHEMA = "wsmap.ConfigurationBatch"
CONFIG_TOPIC = "/wsmap/configurations"
VOXEL_TOPIC = "/wsmap/map/voxels"
# Slices are on SLICE_TOPIC/<i>, one channel each.
SLICE_TOPIC = "/wsmap/map/slice"
SINGULARITY_TOPIC = "/wsmap/singularities"
NEAR_SINGULARITY_TOPIC = "/wsmap/near_singularities"
ELLIPSOID_TOPIC = "/wsmap/ellipsoids"
# A shard's aggregate for `wsmap merge`: an internal binary encoding, not protobuf.
SHARD_STATE_TOPIC = "/wsmap/shard/state"

# Field numbers below this are fixed fields; measures are numbered from here in order.
FIRST_MEASURE_FIELD = 16
FIXED_U32 = ("flags", "case", "singularity_type")

# foxglove.PackedElementField.NumericType -> little-endian numpy dtype.
NUMERIC_TYPES = {
    1: "u1",
    2: "i1",
    3: "<u2",
    4: "<i2",
    5: "<u4",
    6: "<i4",
    7: "<f4",
    8: "<f8",
}


def message_class(schema):
    """Build a protobuf message class from an MCAP schema (encoding ``protobuf``)."""
    if schema is None or schema.encoding != "protobuf":
        raise ValueError(f"not a protobuf schema: {schema!r}")
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    # A fresh pool: the file's descriptors must not clash with anything already loaded.
    pool = descriptor_pool.DescriptorPool()
    pending = list(fds.file)
    added = set()
    # Files must be added after their dependencies; the set's order is not guaranteed.
    while pending:
        ready = [f for f in pending if all(d in added for d in f.dependency)]
        if not ready:
            missing = sorted({d for f in pending for d in f.dependency} - added)
            raise ValueError(f"schema {schema.name}: unresolved imports {missing}")
        for f in ready:
            pool.AddSerializedFile(f.SerializeToString())
            added.add(f.name)
            pending.remove(f)
    descriptor = pool.FindMessageTypeByName(schema.name)
    if hasattr(message_factory, "GetMessageClass"):
        return message_factory.GetMessageClass(descriptor)
    return message_factory.MessageFactory(pool).GetPrototype(descriptor)  # protobuf < 4.22


MCAP_MAGIC = b"\x89MCAP0\r\n"


class NotMcapError(ValueError):
    """A file that is not a whole MCAP file (empty, another format, or cut short)."""


def _open_mcap(path: str):
    """``open(path, "rb")`` after checking MCAP's magic at both ends, so that a file of another
    kind or one cut short gets one clear error instead of the reader's low-level one."""
    f = open(path, "rb")
    try:
        size = os.fstat(f.fileno()).st_size
        head = f.read(len(MCAP_MAGIC))
        if size == 0:
            raise NotMcapError(f"{path}: empty file (0 bytes), not an MCAP file")
        if head != MCAP_MAGIC[: len(head)] or size < len(MCAP_MAGIC):
            raise NotMcapError(
                f"{path}: not an MCAP file (it starts with {head[:8]!r}, not MCAP's magic)"
            )
        f.seek(size - len(MCAP_MAGIC))
        if size < 2 * len(MCAP_MAGIC) or f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise NotMcapError(
                f"{path}: not a complete MCAP file: {size} bytes ending without MCAP's closing "
                "magic (cut short, or still being written)"
            )
        f.seek(0)
        return f
    except BaseException:
        f.close()
        raise


def _iter_schema_messages(path: str, schema_name: str, topic: Optional[str]):
    """Yield (channel, decoded message) for every message whose schema is ``schema_name``."""
    classes: Dict[int, type] = {}
    with _open_mcap(path) as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(
            topics=[topic] if topic else None
        ):
            if schema is None or schema.name != schema_name:
                continue
            cls = classes.get(schema.id)
            if cls is None:
                cls = classes[schema.id] = message_class(schema)
            yield channel, cls.FromString(message.data)


def _array(values, dtype) -> np.ndarray:
    return np.fromiter(values, dtype=dtype, count=len(values))


def measure_names(cls) -> List[str]:
    """The measure field names of a ConfigurationBatch class, in field-number order."""
    fields = sorted(cls.DESCRIPTOR.fields, key=lambda f: f.number)
    return [f.name for f in fields if f.number >= FIRST_MEASURE_FIELD]


class _Batches:
    """Concatenates ConfigurationBatch messages as they come (each message is dropped once
    its columns are arrays): what read_configurations and read share."""

    def __init__(self) -> None:
        self.parts: Dict[str, list] = {}
        self.dims = None
        self.measures: Optional[List[str]] = None

    def add(self, msg) -> None:
        parts = self.parts
        n = len(msg.index)
        if self.measures is None:
            self.measures = measure_names(type(msg))
            self.dims = (msg.dim_q, msg.dim_sigma)
            parts.update({k: [] for k in ["index", "q", "sigma", *self.measures, *FIXED_U32]})
        elif (msg.dim_q, msg.dim_sigma) != self.dims:
            raise ValueError("batches with different dimensions; pass topic= to pick one")
        parts["index"].append(_array(msg.index, np.uint64))
        parts["q"].append(_array(msg.q, np.float64).reshape(n, msg.dim_q))
        parts["sigma"].append(_array(msg.sigma, np.float64).reshape(n, msg.dim_sigma))
        for name in self.measures:
            parts[name].append(_array(getattr(msg, name), np.float64))
        for name in FIXED_U32:
            values = getattr(msg, name)
            parts[name].append(_array(values, np.uint32) if len(values) else None)

    def result(self) -> Optional[Dict[str, np.ndarray]]:
        """The concatenated columns, or None when no batch was added."""
        if self.measures is None:
            return None
        parts = self.parts
        out: Dict[str, np.ndarray] = {}
        for name, chunks in parts.items():
            if name in FIXED_U32:
                if all(c is None for c in chunks):
                    out[name] = np.zeros(0, dtype=np.uint32)
                    continue
                sizes = [len(i) for i in parts["index"]]
                chunks = [
                    np.zeros(s, np.uint32) if c is None else c for c, s in zip(chunks, sizes)
                ]
            out[name] = np.concatenate(chunks)
        return out


def read_configurations(path: str, topic: Optional[str] = None) -> Dict[str, np.ndarray]:
    """Read every per-configuration batch (schema ``wsmap.ConfigurationBatch``) of the file.

    Returns ``index`` (N,) uint64, ``q`` (N, dim_q) and ``sigma`` (N, dim_sigma) float64, one
    float64 (N,) array per measure (named as in the schema), and ``flags``, ``case``,
    ``singularity_type`` as uint32 (N,) arrays. A u32 column that no batch recorded is an
    empty array; batches that omit a column others have are filled with zeros.
    """
    batches = _Batches()
    for _channel, msg in _iter_schema_messages(path, CONFIG_SCHEMA, topic):
        batches.add(msg)
    out = batches.result()
    if out is None:
        return _empty_configurations(path, topic)
    return out


def _empty_configurations(path: str, topic: Optional[str]) -> Dict[str, np.ndarray]:
    """Zero-length arrays for a configurations channel without messages (an empty shard), shaped
    from the channel's metadata; ``{}`` when the file has no such channel (no ``--raw``)."""
    with _open_mcap(path) as f:
        summary = make_reader(f).get_summary()
    return _empty_configurations_in(summary, topic)


def _empty_configurations_in(summary, topic: Optional[str]) -> Dict[str, np.ndarray]:
    """:func:`_empty_configurations` from an already read MCAP summary (or None)."""
    if summary is None:
        return {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        if schema is None or schema.name != CONFIG_SCHEMA:
            continue
        if topic is not None and channel.topic != topic:
            continue
        meta = channel.metadata
        dim_q, dim_sigma = int(meta["dim_q"]), int(meta["dim_sigma"])
        names = [m for m in meta.get("measures", "").split(",") if m]
        out: Dict[str, np.ndarray] = {
            "index": np.zeros(0, np.uint64),
            "q": np.zeros((0, dim_q), np.float64),
            "sigma": np.zeros((0, dim_sigma), np.float64),
        }
        out.update({name: np.zeros(0, np.float64) for name in names})
        out.update({name: np.zeros(0, np.uint32) for name in FIXED_U32})
        return out
    return {}


def _packed_to_arrays(data: bytes, fields, stride: int, count: int) -> Dict[str, np.ndarray]:
    dtype = np.dtype(
        {
            "names": [f.name for f in fields],
            "formats": [NUMERIC_TYPES[f.type] for f in fields],
            "offsets": [f.offset for f in fields],
            "itemsize": stride,
        }
    )
    records = np.frombuffer(data, dtype=dtype, count=count)
    return {f.name: records[f.name].copy() for f in fields}


def decode_point_cloud(msg) -> Dict[str, np.ndarray]:
    """Unpack a decoded ``foxglove.PointCloud`` into one array per field (x, y, z, ...)."""
    stride = msg.point_stride
    count = len(msg.data) // stride if stride else 0
    return _packed_to_arrays(msg.data, msg.fields, stride, count)


def read_point_cloud(path: str, topic: str = VOXEL_TOPIC, which: int = -1) -> Dict[str, np.ndarray]:
    """Read message ``which`` (default: the last) of a ``foxglove.PointCloud`` topic."""
    clouds = [m for _c, m in _iter_schema_messages(path, "foxglove.PointCloud", topic)]
    if not clouds:
        return {}
    return decode_point_cloud(clouds[which])


def decode_ellipsoids(msg) -> Dict[str, np.ndarray]:
    """The spheres of a decoded ``foxglove.SceneUpdate`` (all its entities), as arrays:
    ``position`` (N, 3), ``orientation`` (N, 4) unit quaternions ``x, y, z, w`` whose rotation
    takes the sphere's local axes to the principal axes, ``size`` (N, 3) the full lengths along
    those axes (twice the semi-axes: Foxglove sizes are diameters), ``color`` (N, 4) RGBA in
    0..1. All float64."""
    spheres = [s for e in msg.entities for s in e.spheres]
    rows = {
        "position": [(s.pose.position.x, s.pose.position.y, s.pose.position.z) for s in spheres],
        "orientation": [
            (s.pose.orientation.x, s.pose.orientation.y, s.pose.orientation.z,
             s.pose.orientation.w)
            for s in spheres
        ],
        "size": [(s.size.x, s.size.y, s.size.z) for s in spheres],
        "color": [(s.color.r, s.color.g, s.color.b, s.color.a) for s in spheres],
    }
    width = {"position": 3, "orientation": 4, "size": 3, "color": 4}
    # reshape: zero spheres still give (0, k) arrays.
    return {k: np.array(v, dtype=np.float64).reshape(-1, width[k]) for k, v in rows.items()}


def read_ellipsoids(
    path: str, topic: str = ELLIPSOID_TOPIC, which: int = -1
) -> Dict[str, np.ndarray]:
    """Read message ``which`` (default: the last) of a ``foxglove.SceneUpdate`` topic (the
    ellipsoids) as :func:`decode_ellipsoids` arrays; ``{}`` when the topic has no message."""
    scenes = [m for _c, m in _iter_schema_messages(path, "foxglove.SceneUpdate", topic)]
    if not scenes:
        return {}
    return decode_ellipsoids(scenes[which])


def slice_topics(path: str) -> List[str]:
    """The slice topics of the file (``foxglove.Grid`` channels on ``.../slice/<i>``), by index."""
    found = []
    for ch in read_channels(path):
        head, _, index = ch["topic"].rpartition("/")
        if ch["schema"] == "foxglove.Grid" and head.endswith("slice") and index.isdigit():
            found.append((head, int(index), ch["topic"]))
    return [t for _h, _i, t in sorted(found)]


def _grid_arrays(g) -> Dict[str, np.ndarray]:
    """One (rows, columns) array per field of a decoded ``foxglove.Grid``."""
    cols = g.column_count
    rows = len(g.data) // g.row_stride if g.row_stride else 0
    out: Dict[str, list] = {f.name: [] for f in g.fields}
    for r in range(rows):
        row = g.data[r * g.row_stride : r * g.row_stride + cols * g.cell_stride]
        for name, values in _packed_to_arrays(row, g.fields, g.cell_stride, cols).items():
            out[name].append(values)
    return {name: np.stack(v) if v else np.zeros((0, cols)) for name, v in out.items()}


def read_grid(
    path: str, topic: Union[str, int, None] = None, which: int = -1
) -> Dict[str, np.ndarray]:
    """Read message ``which`` (default: the last) of a ``foxglove.Grid`` topic: one
    (rows, columns) array per field; row ``r``, column ``c`` is the cell at local
    ``(x, y) = (c, r)``.

    ``topic`` is a topic name, or an int ``i`` for slice ``i`` (``/wsmap/map/slice/<i>``), or
    ``None`` for the file's first slice. Raises ``LookupError`` naming the file and the slices
    it has when there is no such slice or the topic holds no grid.
    """
    slices = slice_topics(path)
    if topic is None:
        if not slices:
            raise LookupError(f"{path}: no slice (no foxglove.Grid on {SLICE_TOPIC}/<i>)")
        topic = slices[0]
    elif isinstance(topic, int):
        topic = f"{SLICE_TOPIC}/{topic}"
    grids = [m for _c, m in _iter_schema_messages(path, "foxglove.Grid", topic)]
    if not grids:
        have = ", ".join(slices) if slices else "none"
        raise LookupError(f"{path}: no foxglove.Grid on {topic} (slices: {have})")
    return _grid_arrays(grids[which])


def read_metadata(path: str) -> Dict[str, Dict[str, str]]:
    """All metadata records, by name (``wsmap``, ``wsmap_summary``, ...)."""
    with _open_mcap(path) as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


def read_channels(path: str) -> List[dict]:
    """``{"topic", "schema", "count"}`` per channel, from the summary section."""
    with _open_mcap(path) as f:
        summary = make_reader(f).get_summary()
    return _channels_in(summary)


def _channels_in(summary) -> List[dict]:
    """:func:`read_channels` from an already read MCAP summary (or None)."""
    if summary is None:
        return []
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out = []
    for cid in sorted(summary.channels):
        ch = summary.channels[cid]
        schema = summary.schemas.get(ch.schema_id)
        out.append(
            {
                "topic": ch.topic,
                "schema": schema.name if schema else "",
                "count": int(counts.get(cid, 0)),
            }
        )
    return out


def _finite(x: float):
    """A float for JSON, which has no NaN or infinities: those become "nan", "inf", "-inf"."""
    x = float(x)
    if math.isfinite(x):
        return x
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")


_INT = re.compile(r"[+-]?[0-9]+")
_FLOAT = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?|[+-]?(inf|infinity|nan)", re.I)


def _typed(value: str, json: bool = True):
    """A metadata value typed: integers, floats, true/false as booleans, anything else the
    string itself. For JSON (``json``) non-finite floats are strings, as in _finite; otherwise
    they stay floats, as ``wsmap.run`` returns them."""
    if value in ("true", "false"):
        return value == "true"
    if _INT.fullmatch(value):
        return int(value)
    if _FLOAT.fullmatch(value):
        return _finite(float(value)) if json else float(value)
    return value


# Fields of the `wsmap` record that hold numbers or booleans; the others (the job file, the
# version, the host name, ...) stay strings whatever they look like.
_RUN_TYPED = ("threads", "complete", "start_time_unix_ns")


def _typed_run(record: Dict[str, str], json: bool = True) -> dict:
    """The ``wsmap`` record with its numeric and boolean fields typed."""
    return {k: _typed(v, json) if k in _RUN_TYPED else v for k, v in record.items()}


def _typed_summary(record: Dict[str, str], json: bool = True) -> dict:
    """The ``wsmap_summary`` record typed; ``first_error`` is a message, whatever it says."""
    return {k: v if k == "first_error" else _typed(v, json) for k, v in record.items()}


class Maps:
    """A whole wsmap MCAP file as numpy arrays (from :func:`read`).

    Attributes:
        path (str): the file read.
        metadata (dict[str, dict[str, str]]): every metadata record, verbatim.
        run (dict): the ``wsmap`` record (job text, version, host, ...), ``threads``,
            ``start_time_unix_ns`` as int and ``complete`` as bool; ``{}`` if absent.
        summary (dict): the ``wsmap_summary`` record, numbers as int/float, ``true``/``false``
            as bool (as ``wsmap.run`` returns it); ``{}`` if absent.
        complete (bool): whether the run finished (the summary's ``complete``, else the run
            record's).
        configurations (dict[str, ndarray] | None): the raw per-configuration records, as
            :func:`read_configurations` gives them (zero-length arrays for an empty shard);
            None for a file written without ``--raw``.
        voxels (dict[str, ndarray] | None): the voxel map (``x``, ``y``, ``z``, ``count``,
            ``yoshikawa``, ...: one (M,) array per point field); None without one.
        slices (list[dict]): slice ``i`` of ``/wsmap/map/slice/<i>`` at position ``i`` in index
            order: one (rows, columns) array per grid field (``yoshikawa``, ``inv_condition``,
            ``singularity_type``, ``unbounded``; row ``r``, column ``c`` is the cell at local
            ``(x, y) = (c, r)``), plus ``topic`` (str), ``frame_id`` (str), ``origin`` (the
            corner of cell (0, 0), 3 floats), ``orientation`` (quaternion ``x, y, z, w``) and
            ``cell_size`` (2 floats): cell ``(r, c)`` is centred at local
            ``origin + ((c + 0.5) * cell_size[0], (r + 0.5) * cell_size[1])``.
        singularities (dict[str, ndarray] | None): singular or unstable configurations'
            points: ``x``, ``y``, ``z``, ``type`` (1, 2, 3 = type I, II, III), ``index``.
        near_singularities (dict[str, ndarray] | None): near-singular points: ``x``, ``y``,
            ``z``, ``index``; None in files that have no such channel.
        ellipsoids (dict[str, ndarray] | None): the drawn velocity ellipsoids, as
            :func:`decode_ellipsoids` gives them.
        channels (list[dict]): ``{"topic", "schema", "count"}`` per channel
            (:func:`read_channels`).
    """

    path: str
    metadata: Dict[str, Dict[str, str]]
    run: Dict[str, Any]
    summary: Dict[str, Any]
    complete: bool
    configurations: Optional[Dict[str, np.ndarray]]
    voxels: Optional[Dict[str, np.ndarray]]
    slices: List[Dict[str, Any]]
    singularities: Optional[Dict[str, np.ndarray]]
    near_singularities: Optional[Dict[str, np.ndarray]]
    ellipsoids: Optional[Dict[str, np.ndarray]]
    channels: List[Dict[str, Any]]

    __slots__ = (
        "path",
        "metadata",
        "run",
        "summary",
        "complete",
        "configurations",
        "voxels",
        "slices",
        "singularities",
        "near_singularities",
        "ellipsoids",
        "channels",
    )

    def __init__(self, **fields) -> None:
        for name in self.__slots__:
            setattr(self, name, fields.pop(name))
        if fields:
            raise TypeError(f"Maps: unknown fields {sorted(fields)}")

    def __repr__(self) -> str:
        def points(cloud, what):
            if cloud is None:
                return None
            return f"{len(next(iter(cloud.values()), ()))} {what}"

        cfg = self.configurations
        if cfg is None:
            configurations = "no raw configurations"
        else:
            configurations = (
                f"{cfg['index'].size} configurations (dim_q={cfg['q'].shape[1]}, "
                f"dim_sigma={cfg['sigma'].shape[1]})"
            )
        shapes = ", ".join("x".join(map(str, _grid_shape(s))) for s in self.slices)
        parts = [
            "complete" if self.complete else "incomplete",
            configurations,
            points(self.voxels, "voxels"),
            f"{len(self.slices)} slices" + (f" ({shapes})" if shapes else ""),
            points(self.singularities, "singularities"),
            points(self.near_singularities, "near-singularities"),
            None if self.ellipsoids is None else f"{len(self.ellipsoids['position'])} ellipsoids",
        ]
        return f"<Maps {self.path!r}: {', '.join(p for p in parts if p)}>"


def _grid_shape(s: dict):
    """(rows, columns) of a slice dict."""
    arrays = [v for v in s.values() if isinstance(v, np.ndarray)]
    return arrays[0].shape if arrays else (0, 0)


def _slice_index(topic: str) -> Optional[int]:
    """``i`` for ``/wsmap/map/slice/<i>``, else None."""
    head, _, index = topic.rpartition("/")
    return int(index) if head == SLICE_TOPIC and index.isdigit() else None


def read(path) -> Maps:
    """Read a whole wsmap MCAP file (a run, a shard or a merge) into a :class:`Maps`.

    One pass over the messages: each raw configuration batch is decoded once, and of each map
    topic only its last message (the one :func:`read_point_cloud` and :func:`read_grid` read by
    default). ``/wsmap/shard/state`` (a shard's aggregate for ``wsmap merge``) is skipped.
    """
    path = os.fspath(path)
    batches = _Batches()
    # The last message of each map topic, decoded after the pass.
    last: Dict[str, tuple] = {}
    classes: Dict[int, type] = {}
    wanted = {
        VOXEL_TOPIC: "foxglove.PointCloud",
        SINGULARITY_TOPIC: "foxglove.PointCloud",
        NEAR_SINGULARITY_TOPIC: "foxglove.PointCloud",
        ELLIPSOID_TOPIC: "foxglove.SceneUpdate",
    }

    def decode(schema, data: bytes):
        cls = classes.get(schema.id)
        if cls is None:
            cls = classes[schema.id] = message_class(schema)
        return cls.FromString(data)

    with _open_mcap(path) as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        # Naming the topics lets the reader skip chunks that hold only shard state.
        topics = None
        if summary is not None:
            topics = [c.topic for c in summary.channels.values() if c.topic != SHARD_STATE_TOPIC]
        for schema, channel, message in reader.iter_messages(topics=topics):
            if schema is None or channel.topic == SHARD_STATE_TOPIC:
                continue
            # Batches on any topic, as read_configurations(path) reads them.
            if schema.name == CONFIG_SCHEMA:
                batches.add(decode(schema, message.data))
            elif wanted.get(channel.topic) == schema.name or (
                schema.name == "foxglove.Grid" and _slice_index(channel.topic) is not None
            ):
                last[channel.topic] = (schema, message.data)

    configurations = batches.result()
    if configurations is None:
        configurations = _empty_configurations_in(summary, None) or None

    def cloud(topic):
        if topic not in last:
            return None
        return decode_point_cloud(decode(*last[topic]))

    slices = []
    for topic in sorted((t for t in last if _slice_index(t) is not None), key=_slice_index):
        g = decode(*last[topic])
        s: dict = _grid_arrays(g)
        p = g.pose
        s.update(
            topic=topic,
            frame_id=g.frame_id,
            origin=(p.position.x, p.position.y, p.position.z),
            orientation=(p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w),
            cell_size=(g.cell_size.x, g.cell_size.y),
        )
        slices.append(s)

    run = _typed_run(metadata.get("wsmap", {}), json=False)
    typed_summary = _typed_summary(metadata.get("wsmap_summary", {}), json=False)
    complete = typed_summary.get("complete", run.get("complete", False))
    return Maps(
        path=path,
        metadata=metadata,
        run=run,
        summary=typed_summary,
        complete=complete is True,
        configurations=configurations,
        voxels=cloud(VOXEL_TOPIC),
        slices=slices,
        singularities=cloud(SINGULARITY_TOPIC),
        near_singularities=cloud(NEAR_SINGULARITY_TOPIC),
        ellipsoids=(
            decode_ellipsoids(decode(*last[ELLIPSOID_TOPIC])) if ELLIPSOID_TOPIC in last else None
        ),
        channels=_channels_in(summary),
    )


def _stats(a: np.ndarray) -> dict:
    a = np.asarray(a, dtype=np.float64)
    finite = a[np.isfinite(a)]
    if finite.size == 0:
        return {"count": int(a.size), "finite": 0, "min": None, "max": None, "mean": None, "sum": None}
    # Sums of huge finite values may overflow: they are reported as "inf", quietly.
    with np.errstate(over="ignore", invalid="ignore"):
        return {
            "count": int(a.size),
            "finite": int(finite.size),
            "min": _finite(finite.min()),
            "max": _finite(finite.max()),
            "mean": _finite(finite.mean()),
            "sum": _finite(finite.sum()),
        }


def _to_json(a: np.ndarray):
    if a.dtype.kind == "f":
        return [[_finite(v) for v in row] for row in a.tolist()] if a.ndim == 2 else [
            _finite(v) for v in a.tolist()
        ]
    return a.tolist()


def summarize(path: str, full: bool = False) -> dict:
    """Everything the CLI prints, as a JSON-ready dict (arrays only when ``full``)."""
    metadata = read_metadata(path)
    out: dict = {
        "file": path,
        "metadata": metadata,
        "channels": read_channels(path),
    }
    if "wsmap" in metadata:
        out["run"] = _typed_run(metadata["wsmap"])
    if "wsmap_summary" in metadata:
        out["summary"] = _typed_summary(metadata["wsmap_summary"])
    cfg = read_configurations(path)
    if cfg:
        fixed = {"index", "q", "sigma", *FIXED_U32}
        names = [k for k in cfg if k not in fixed]
        c = {
            "count": int(cfg["index"].size),
            "dim_q": int(cfg["q"].shape[1]),
            "dim_sigma": int(cfg["sigma"].shape[1]),
            "measures": names,
            "stats": {k: _stats(cfg[k]) for k in ["q", "sigma", *names]},
        }
        if full:
            c["arrays"] = {k: _to_json(v) for k, v in cfg.items()}
        out["configurations"] = c
    for key, topic in (("voxels", VOXEL_TOPIC), ("singularities", SINGULARITY_TOPIC)):
        cloud = read_point_cloud(path, topic)
        if cloud:
            entry = {
                "count": int(next(iter(cloud.values())).size),
                "fields": list(cloud),
                "stats": {k: _stats(v) for k, v in cloud.items()},
            }
            if full:
                entry["arrays"] = {k: _to_json(v) for k, v in cloud.items()}
            out[key] = entry
    return out


def _print_summary(s: dict, out=None) -> None:
    # Looked up at call time, so that a replaced sys.stdout (pytest's capture) is used.
    out = sys.stdout if out is None else out
    run = s["metadata"].get("wsmap", {})
    print(f"{s['file']}", file=out)
    print(
        f"  wsmap {run.get('wsmap_version', '?')}  svd={run.get('svd_backend', '?')}  "
        f"host={run.get('host', '?')}  start={run.get('start_time', '?')}  "
        f"complete={run.get('complete', '?')}",
        file=out,
    )
    for ch in s["channels"]:
        print(f"  {ch['topic']:<28} {ch['schema']:<26} {ch['count']:>8} messages", file=out)
    summary = s["metadata"].get("wsmap_summary")
    if summary:
        for k, v in summary.items():
            print(f"  summary {k} = {v}", file=out)
    c = s.get("configurations")
    if c:
        print(
            f"  configurations: {c['count']}  dim_q={c['dim_q']}  dim_sigma={c['dim_sigma']}",
            file=out,
        )
        for name in c["measures"]:
            st = c["stats"][name]
            print(
                f"    {name:<20} min={st['min']} mean={st['mean']} max={st['max']}",
                file=out,
            )
    for key in ("voxels", "singularities"):
        v = s.get(key)
        if v:
            print(f"  {key}: {v['count']} points, fields {', '.join(v['fields'])}", file=out)


def main(argv: Optional[Iterable[str]] = None) -> int:
    """The ``read_wsmap`` command line: ``FILE [--json] [--full]``; returns the exit status."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("file", help="wsmap MCAP file")
    p.add_argument(
        "--json",
        action="store_true",
        help='print the summary as JSON: numbers as JSON numbers, non-finite values as the '
        'strings "inf", "-inf", "nan", null for no value; `metadata` verbatim (strings), '
        "`run` and `summary` typed",
    )
    p.add_argument("--full", action="store_true", help="with --json: include all arrays")
    args = p.parse_args(None if argv is None else list(argv))
    try:
        s = summarize(args.file, full=args.full)
    except NotMcapError as e:
        print(f"read_wsmap: {e}", file=sys.stderr)
        return 2
    except (OSError, ValueError, McapError, DecodeError, struct.error) as e:
        print(f"read_wsmap: {args.file}: {e}", file=sys.stderr)
        return 2
    if args.json:
        json.dump(s, sys.stdout, indent=None, allow_nan=False)
        print()
    else:
        _print_summary(s)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:
        # Output piped into `head` and the like: stop quietly, as other command-line tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
