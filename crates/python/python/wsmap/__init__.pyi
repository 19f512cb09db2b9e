"""Type stubs of `wsmap` (the extension module `wsmap._wsmap` and the pure-Python parts)."""

from os import PathLike
from typing import Any, Dict, Iterable, List, Mapping, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

from ._reader import Maps as Maps

__version__: str
#: The SVD backend `evaluate` and `run` use when none is named ("jacobi-batch").
DEFAULT_SVD: str
#: Labels of the ``singularity`` codes: 0 "none", 1 "I", 2 "II", 3 "III".
SINGULARITY_LABELS: Tuple[str, str, str, str]

_Path = Union[str, PathLike]

class Mechanism:
    """A mechanism model (serial arm, closed chain, parallel mechanism, grasp or a direct
    Jacobian): immutable, safe to share between threads."""

    @staticmethod
    def load(path: _Path) -> "Mechanism":
        """Load a mechanism file (TOML, docs/mechanism-format.md). Raises OSError if it cannot
        be read, ValueError (the CLI's message: file, field, value) if it is not valid."""
    @staticmethod
    def from_toml(text: str, path: Optional[_Path] = None) -> "Mechanism":
        """A mechanism from a mechanism file's text; ``path`` names it in messages and anchors
        relative paths (default: the current directory)."""
    @classmethod
    def from_dh(
        cls,
        rows: Iterable[Any],
        convention: str = "dh",
        name: str = "DH arm",
        task: Optional[str] = None,
        base: Any = None,
        tool: Any = None,
    ) -> "Mechanism":
        """A serial arm from a DH table: dicts with ``a``, ``d``, ``alpha``, ``offset`` (and
        optionally ``name``, ``type``, ``lower``/``upper`` or ``qlim``, ``velocity``,
        ``effort``), or objects with those attributes (a Robotics Toolbox ``DHRobot``'s
        ``links``). ``convention``: "dh" (standard) or "mdh" (modified). ``base``, ``tool``:
        4 × 4 homogeneous transforms (or spatialmath ``SE3``) or dicts with ``xyz``/``rpy``;
        identity if not given."""
    @property
    def name(self) -> str: ...
    @property
    def source(self) -> Optional[str]: ...
    @property
    def columns(self) -> List[str]:
        """Configuration columns, in the order of `evaluate`'s rows."""
    @property
    def units(self) -> List[str]:
        """"rad" or "m" per column."""
    @property
    def limits(self) -> npt.NDArray[np.float64]:
        """(n, 2) lower and upper limit per column; NaN where a column has none."""
    @property
    def home(self) -> Optional[npt.NDArray[np.float64]]:
        """The reference configuration (parallel mechanisms' home pose), or None."""
    @property
    def default_task(self) -> str:
        """Task rows used when `evaluate` gets none."""
    def evaluate(
        self,
        q: npt.ArrayLike,
        task: Optional[str] = None,
        weight: str = "none",
        length: Optional[float] = None,
        svd: Optional[str] = None,
        axes: bool = False,
        threads: int = 0,
        errors: str = "raise",
        penalty: str = "normalized",
    ) -> Dict[str, np.ndarray]:
        """Evaluate configurations ``q``, (N, n) or (n,), in `columns` order (radians,
        metres), with the GIL released, on ``threads`` threads (0: every core; the numbers do
        not depend on it). Returns ``wsmap eval``'s columns (docs/cli.md), bit for bit:

        - ``index`` (N,) int64; ``valid`` (N,) bool (False only with ``errors="flag"``);
        - ``case`` (N,) uint8 (1, 2, 3; 0 invalid); ``stable``, ``manipulable``,
          ``singular`` (N,) bool; ``singularity`` (N,) uint8 (`SINGULARITY_LABELS`);
          ``rank`` (N,) uint8;
        - ``sigma`` (N, m) velocity semi-axes, descending (``inf`` along unbounded ones);
        - one (N,) float64 array per measure (`measure_names()`: ``yoshikawa``,
          ``inv_condition``, ``sigma_min``, ``sigma_max``, ``condition``, ``isotropy``,
          ``penalty``, ``penalized``);
        - ``force`` (N, m) force semi-axes; ``unbounded``, ``passive_motions``,
          ``feasible_dim`` (N,) uint32;
        - ``axes`` (N, m, m) when ``axes=True``: ``axes[i, k]`` is semi-axis k's unit task
          vector.

        ``task``: "all", "trans", "rot", "planar" or rows like "vx,vy,wz" (default: the
        mechanism's); ``weight``: "none", "velocity", "effort", "both"; ``length``: the
        characteristic length (m) multiplying the rotation rows; ``svd``: a backend of
        `svd_backends()` (default `DEFAULT_SVD`); ``penalty``: "normalized" or "tsai".
        A row that cannot be evaluated raises ValueError naming the row and the reason, or
        with ``errors="flag"`` is marked invalid (NaN values) and the rest evaluated."""

def run(
    job: Union[_Path, Mapping[str, Any], None] = None,
    output: Optional[_Path] = None,
    shard: Optional[Tuple[int, int]] = None,
    threads: Optional[int] = None,
    raw: bool = False,
    svd: Optional[str] = None,
) -> Dict[str, Any]:
    """Run a map job (``wsmap run``): a job file's path, or the job as a dict (the job
    file's tables as nested dicts; relative paths from the current directory), or none: the
    built-in UR5 example (10⁶ Sobol configurations, written to wsmap-out/ur5.mcap). ``output``
    overrides the job's path, ``shard=(k, n)`` evaluates shard k of n (0-based), ``raw``
    adds every configuration's record. Returns the summary (the file's ``wsmap_summary``
    with numbers as numbers) plus ``path`` and ``evaluated``. Ctrl-C stops the run, leaves a
    valid file marked incomplete and raises KeyboardInterrupt."""

def read(path: _Path) -> Maps:
    """The maps of a wsmap MCAP file as numpy arrays: voxels, slices, singularities, raw
    records, metadata."""

def measure_names() -> List[str]:
    """The measure columns of `Mechanism.evaluate`, in ``wsmap eval``'s order."""

def svd_backends() -> List[str]:
    """The SVD backends of this build on this CPU."""
