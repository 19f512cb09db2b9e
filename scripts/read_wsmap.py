#!/usr/bin/env python3
"""Read wsmap MCAP files into numpy arrays.

Needs only the PyPI packages ``mcap``, ``protobuf`` and ``numpy``. The reader itself is the
``wsmap`` Python package's, ``crates/python/python/wsmap/_reader.py``: this script loads that
file by path (so it works from a clone, with nothing built or installed), re-exports its public
names and runs its command line.

As a module::

    from read_wsmap import read, read_configurations, read_point_cloud, read_metadata
    m = read("run.mcap")                    # everything: m.configurations, m.voxels, m.slices, ...
    cfg = read_configurations("run.mcap")  # {"index": (N,), "q": (N, dim_q), ...}
    vox = read_point_cloud("run.mcap")      # {"x": (M,), "y": ..., "yoshikawa": ...}

As a script::

    python3 scripts/read_wsmap.py run.mcap                 # short summary
    python3 scripts/read_wsmap.py run.mcap --json          # summary as JSON
    python3 scripts/read_wsmap.py run.mcap --json --full   # ... plus every array (small files)

Install what it needs with ``python3 -m pip install -r scripts/requirements.txt``. The JSON
output is described in the reader's docstring.
"""

from __future__ import annotations

import importlib.util
import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
REQUIREMENTS = os.path.join(_HERE, "requirements.txt")
READER = os.path.normpath(
    os.path.join(_HERE, os.pardir, "crates", "python", "python", "wsmap", "_reader.py")
)


def _fail(message: str, cause: BaseException) -> None:
    """Exit with ``message`` when run as the script; raise ImportError when imported."""
    if __name__ == "__main__":
        print(message, file=sys.stderr)
        sys.exit(2)
    raise ImportError(message) from cause


def _load_reader():
    # A private module name: an installed `wsmap` package keeps its own `wsmap._reader`.
    spec = importlib.util.spec_from_file_location("_read_wsmap_reader", READER)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[spec.name]
        raise
    return module


try:
    _reader = _load_reader()
except FileNotFoundError as _gone:
    _fail(
        f"read_wsmap: the reader {READER} is missing (this script runs the wsmap package's "
        "reader from the repository: keep scripts/ and crates/python/ together)",
        _gone,
    )
except ImportError as _error:
    _package = getattr(_error, "package", None)
    if _package is None:
        raise
    # The reader's error names the package; this one points at the script's requirements.
    _missing = _error.__cause__ or _error
    _where = os.path.relpath(REQUIREMENTS)
    if _where.startswith(".."):
        _where = REQUIREMENTS
    _fail(
        f"read_wsmap: needs the Python package `{_package}` ({_missing}); install what it "
        f"needs with: python3 -m pip install -r {_where}",
        _missing,
    )

__all__ = list(_reader.__all__)
globals().update({_name: getattr(_reader, _name) for _name in __all__})


if __name__ == "__main__":
    try:
        sys.exit(_reader.main())
    except BrokenPipeError:
        # Output piped into `head` and the like: stop quietly, as other command-line tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
