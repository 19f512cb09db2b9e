//! Batched Jacobi: up to [`BatchWorkspace::lanes`] matrices of one shape in lockstep, one per
//! SIMD lane.
//!
//! The engine evaluates many configurations of one mechanism, so every Jacobian in a chunk has
//! the same shape. Running them through the Jacobi kernel side by side turns each rotation into
//! a handful of vector instructions for 8 matrices at once (one `zmm`, two `ymm` or four NEON
//! registers per value; `wsmap_simd`). Each lane stops sweeping where the scalar backend
//! would and gets identity rotations while the others finish, so its bits never depend on
//! its neighbours.
//!
//! On the 2-vCPU AVX-512 Xeon this was tuned on (one thread, Gaussian inputs) AVX-512 took
//! ≈ 290 ns per matrix for 6 × 6 singular values; two interleaved batches of 8 gained nothing
//! there (the kernel is bound by instruction throughput). On AVX2 (AMD EPYC, Zen 3), 8 lanes in
//! two `ymm` registers beat 4 in one (≈ 11% per matrix, side by side), mostly because the
//! single-precision rotation then fills a whole `ymm`.
//!
//! ```
//! use wsmap_svd::BatchJacobi;
//! # use faer::Mat;
//! let jacobians: Vec<Mat<f64>> = (0..10)
//!     .map(|c| Mat::from_fn(6, 7, |i, j| ((i * 7 + j + c) % 5) as f64 - 2.0 + (i == j) as u8 as f64))
//!     .collect();
//! let mut ws = BatchJacobi::new().workspace(6, 7, true).unwrap();
//! let mut s = [0.0; 6];
//! for chunk in jacobians.chunks(ws.lanes()) {
//!     for (lane, j) in chunk.iter().enumerate() {
//!         ws.set_lane(lane, j.as_ref()).unwrap();
//!     }
//!     ws.run(chunk.len()).unwrap();
//!     for lane in 0..chunk.len() {
//!         ws.lane_singular_values(lane, &mut s);
//!         // ... ws.lane_u(lane, u.as_mut()) for the ellipsoid axes
//!     }
//! }
//! ```

use faer::{MatMut, MatRef};

use wsmap_simd::{Arch, Block, Isa, Kernel, Lane, LANES};

use crate::jacobi::map_err;
use crate::jacobi_kernel::{self, Buffers, Plan};
use crate::{SvdError, Vectors};

/// Factory for [`BatchWorkspace`]s: the batched counterpart of [`crate::JacobiSvd`].
///
/// Same algorithm and results (bitwise, up to the signs of zeros) as the scalar backend, for
/// shapes up to [`BatchJacobi::MAX_ROWS`] × [`BatchJacobi::MAX_COLS`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatchJacobi {
    arch: Arch,
}

impl Default for BatchJacobi {
    fn default() -> Self {
        Self::new()
    }
}

impl BatchJacobi {
    /// Largest `m` a batch accepts (task-space dimension).
    pub const MAX_ROWS: usize = 6;
    /// Largest `n` a batch accepts.
    pub const MAX_COLS: usize = 12;
    /// Lanes of every instruction set.
    pub const MAX_LANES: usize = LANES;
    /// Name of the batched rows in benchmark and accuracy reports.
    pub const NAME: &'static str = "jacobi-batch";

    /// Names of [`BatchJacobi::with_isa`] for each of [`Isa::ALL`], in that order, accepted
    /// by [`crate::resolve`] besides [`BatchJacobi::NAME`]: to compare the instruction sets on
    /// one machine.
    pub const ISA_NAMES: [&'static str; 4] = [
        "jacobi-batch-avx512",
        "jacobi-batch-avx2",
        "jacobi-batch-neon",
        "jacobi-batch-portable",
    ];

    /// The CPU's fastest instruction set ([`Arch::detect`]).
    pub fn new() -> Self {
        Self::with_arch(Arch::detect())
    }

    /// A specific instruction set; `None` if this CPU lacks it.
    pub fn with_isa(isa: Isa) -> Option<Self> {
        Arch::new(isa).map(Self::with_arch)
    }

    /// The instruction set of `arch`.
    pub fn with_arch(arch: Arch) -> Self {
        Self { arch }
    }

    /// The instruction set in use.
    pub fn isa(&self) -> Isa {
        self.arch.isa()
    }

    /// Matrices per [`BatchWorkspace::run`] (8 on every instruction set).
    pub fn lanes(&self) -> usize {
        LANES
    }

    /// Allocates a reusable workspace for `m × n` matrices (`1 ≤ m ≤ 6`, `1 ≤ n ≤ 12`), with or
    /// without the `m × m` left singular vectors. All allocation happens here.
    pub fn workspace(&self, m: usize, n: usize, want_u: bool) -> Result<BatchWorkspace, SvdError> {
        if !(1..=Self::MAX_ROWS).contains(&m) || !(1..=Self::MAX_COLS).contains(&n) {
            return Err(SvdError::Shape(
                "batched Jacobi takes 1 ≤ m ≤ 6 rows and 1 ≤ n ≤ 12 columns",
            ));
        }
        let uk = if want_u { Vectors::Full } else { Vectors::None };
        let (plan, tall) = crate::jacobi::plan(m, n, uk, Vectors::None);
        let lanes = self.lanes();
        let k = m.min(n);
        let arena = vec![Block::default(); plan.arena_len()];
        let mut pairs = vec![[0u32; 2]; plan.pair_count()];
        jacobi_kernel::round_robin(plan.q, &mut pairs);
        Ok(BatchWorkspace {
            arch: self.arch,
            m,
            n,
            want_u,
            plan,
            tall,
            pairs,
            arena,
            input: vec![0.0; m * n * lanes],
            s: vec![0.0; k * lanes],
            u: vec![0.0; if want_u { m * m * lanes } else { 0 }],
            sweeps: 0,
        })
    }
}

/// Reusable buffers for batches of `m × n` matrices. Structure-of-arrays throughout, lane index
/// innermost: entry `(i, j)` of lane `l` is at `(i·n + j)·lanes + l`.
///
/// Fill lanes (through [`BatchWorkspace::set_lane`] or directly in
/// [`BatchWorkspace::input_mut`]), call [`BatchWorkspace::run`], read the results. Nothing
/// allocates after construction.
pub struct BatchWorkspace {
    arch: Arch,
    m: usize,
    n: usize,
    want_u: bool,
    plan: Plan,
    tall: bool,
    pairs: Vec<[u32; 2]>,
    /// The kernel's buffers, one lane vector per block.
    arena: Vec<Block>,
    input: Vec<f64>,
    s: Vec<f64>,
    u: Vec<f64>,
    sweeps: usize,
}

impl std::fmt::Debug for BatchWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BatchWorkspace")
            .field("isa", &self.arch.isa())
            .field("m", &self.m)
            .field("n", &self.n)
            .field("want_u", &self.want_u)
            .finish()
    }
}

impl BatchWorkspace {
    /// Matrices per run.
    pub fn lanes(&self) -> usize {
        LANES
    }

    /// Instruction set in use.
    pub fn isa(&self) -> Isa {
        self.arch.isa()
    }

    /// `(m, n)` of every matrix in the batch.
    pub fn shape(&self) -> (usize, usize) {
        (self.m, self.n)
    }

    /// Whether [`BatchWorkspace::run`] computes U.
    pub fn computes_u(&self) -> bool {
        self.want_u
    }

    /// Input buffer, `m · n · lanes` values: entry `(i, j)` of lane `l` at `(i·n + j)·lanes + l`.
    /// Kept across runs (`run` reads it and does not modify lanes below `count`).
    pub fn input_mut(&mut self) -> &mut [f64] {
        &mut self.input
    }

    /// Copies `a` (`m × n`) into lane `lane`.
    pub fn set_lane(&mut self, lane: usize, a: MatRef<'_, f64>) -> Result<(), SvdError> {
        let lanes = self.lanes();
        if lane >= lanes {
            return Err(SvdError::Shape("lane index ≥ lanes()"));
        }
        if a.shape() != (self.m, self.n) {
            return Err(SvdError::Shape("matrix shape differs from the workspace's"));
        }
        for i in 0..self.m {
            for j in 0..self.n {
                self.input[(i * self.n + j) * lanes + lane] = a[(i, j)];
            }
        }
        Ok(())
    }

    /// Decomposes lanes `0..count` (`count ≤ lanes`); lanes `count..` are reset to the identity
    /// pattern first so they converge at once and never hold back the batch. Returns the number
    /// of sweeps (the maximum over the lanes).
    ///
    /// Errors: [`SvdError::NonFinite`] if any of the `count` matrices has a non-finite entry,
    /// [`SvdError::NoConvergence`] if the sweep limit is hit; outputs are unspecified then
    /// (decompose the lanes one by one with [`crate::JacobiSvd`] to find the culprit).
    pub fn run(&mut self, count: usize) -> Result<usize, SvdError> {
        let lanes = self.lanes();
        if count > lanes {
            return Err(SvdError::Shape("count > lanes()"));
        }
        self.pad_lanes(count);
        self.run_on(None)
    }

    /// Resets lanes `count..` of the input to the identity pattern, which converges at once.
    fn pad_lanes(&mut self, count: usize) {
        let lanes = self.lanes();
        for i in 0..self.m {
            for j in 0..self.n {
                let x = if i == j { 1.0 } else { 0.0 };
                let base = (i * self.n + j) * lanes;
                self.input[base + count..base + lanes].fill(x);
            }
        }
    }

    /// [`BatchWorkspace::run`] on all lanes of `input` (laid out as
    /// [`BatchWorkspace::input_mut`]) instead of the workspace's own input buffer: for callers
    /// that already hold the matrices in this layout (lockstep kinematics), no copy.
    pub fn run_from(&mut self, input: &[f64]) -> Result<usize, SvdError> {
        if input.len() != self.input.len() {
            return Err(SvdError::Shape("input must hold m · n · lanes values"));
        }
        self.run_on(Some(input))
    }

    /// The kernel's inputs and outputs (`input`: the caller's matrices, else the workspace's)
    /// and its arena.
    fn io<'a>(&'a mut self, input: Option<&'a [f64]>) -> (Io<'a>, &'a mut [Block]) {
        let io = Io {
            plan: &self.plan,
            pairs: &self.pairs,
            tall: self.tall,
            m: self.m,
            n: self.n,
            input: input.unwrap_or(&self.input),
            s: &mut self.s,
            u: &mut self.u,
        };
        (io, &mut self.arena)
    }

    fn run_on(&mut self, input: Option<&[f64]>) -> Result<usize, SvdError> {
        let arch = self.arch;
        let (io, arena) = self.io(input);
        let r = arch.dispatch(RunBatch { io, arena });
        let (m, n) = (self.m, self.n);
        self.sweeps = r.map_err(|e| map_err(e, m, n))?;
        Ok(self.sweeps)
    }

    /// [`BatchWorkspace::run`] of lanes `0..count` on a lane type that counts flops
    /// ([`wsmap_simd::Counting`]: the vector operations the SIMD paths execute, masked-off lanes
    /// included): `(f64 flops, f32 flops)` for the whole batch. Same results; slow. For
    /// benchmark reports (flop rates).
    pub fn count_flops(&mut self, count: usize) -> Result<(u64, u64), SvdError> {
        use wsmap_simd::Counting;
        let lanes = self.lanes();
        if count > lanes {
            return Err(SvdError::Shape("count > lanes()"));
        }
        self.pad_lanes(count);
        let (io, arena) = self.io(None);
        Counting::take();
        let r = run_lanes::<Counting>(io, Counting::view(arena));
        let flops = Counting::take();
        let (m, n) = (self.m, self.n);
        r.map_err(|e| map_err(e, m, n))?;
        Ok(flops)
    }

    /// Sweeps of the last successful run.
    pub fn last_sweeps(&self) -> usize {
        self.sweeps
    }

    /// Singular values of the last run, descending per lane: `σ_i` of lane `l` at `i·lanes + l`.
    pub fn singular_values(&self) -> &[f64] {
        &self.s
    }

    /// Left singular vectors (`m × m`, orthonormal columns, matching the singular values; the
    /// trailing `m − min(m, n)` columns of a tall matrix span the left null space): entry
    /// `(i, j)` of lane `l` at `(i·m + j)·lanes + l`. Empty unless the workspace computes U.
    pub fn u(&self) -> &[f64] {
        &self.u
    }

    /// Copies lane `lane`'s singular values into `out[..min(m, n)]`.
    pub fn lane_singular_values(&self, lane: usize, out: &mut [f64]) {
        let lanes = self.lanes();
        for (i, o) in out[..self.m.min(self.n)].iter_mut().enumerate() {
            *o = self.s[i * lanes + lane];
        }
    }

    /// Copies lane `lane`'s U (`m × m`) into `out`.
    pub fn lane_u(&self, lane: usize, mut out: MatMut<'_, f64>) -> Result<(), SvdError> {
        if !self.want_u {
            return Err(SvdError::Shape("workspace was created without U"));
        }
        if out.shape() != (self.m, self.m) {
            return Err(SvdError::Shape("u must be m×m"));
        }
        let lanes = self.lanes();
        for i in 0..self.m {
            for j in 0..self.m {
                out[(i, j)] = self.u[(i * self.m + j) * lanes + lane];
            }
        }
        Ok(())
    }
}

/// What one run reads and writes besides the arena.
struct Io<'a> {
    plan: &'a Plan,
    pairs: &'a [[u32; 2]],
    tall: bool,
    m: usize,
    n: usize,
    input: &'a [f64],
    s: &'a mut [f64],
    u: &'a mut [f64],
}

/// One run of the kernel, entered through [`Arch::dispatch`].
struct RunBatch<'a> {
    io: Io<'a>,
    arena: &'a mut [Block],
}

impl Kernel for RunBatch<'_> {
    type Output = Result<usize, jacobi_kernel::KernelError>;
    #[inline(always)]
    fn run<V: Lane>(self) -> Self::Output {
        run_lanes::<V>(self.io, V::view(self.arena))
    }
}

/// Loads the SoA input as `B` (`Aᵀ` for `m ≤ n`, which is the input layout itself; `A` for
/// tall inputs), runs the kernel and stores σ and U back in SoA form. Inlined into the
/// dispatch so that the whole kernel is compiled for its instruction set.
#[inline(always)]
fn run_lanes<V: Lane>(io: Io<'_>, arena: &mut [V]) -> Result<usize, jacobi_kernel::KernelError> {
    let lanes = V::LANES;
    let plan = io.plan;
    let (m, n) = (io.m, io.n);
    let mut buf = Buffers::new(plan, arena);
    if io.tall {
        let p = plan.p;
        for i in 0..m {
            for j in 0..n {
                buf.b[j * p + i] = V::load(&io.input[(i * n + j) * lanes..]);
            }
        }
    } else {
        for (idx, b) in buf.b.iter_mut().enumerate() {
            *b = V::load(&io.input[idx * lanes..]);
        }
    }
    let sweeps = jacobi_kernel::with_dims!(plan.p, plan.q, |d| jacobi_kernel::run::<V, _>(
        d, plan, io.pairs, &mut buf
    ))?;
    for (i, s) in buf.s.iter().enumerate() {
        s.store(&mut io.s[i * lanes..]);
    }
    if !io.u.is_empty() {
        // U = right factor (m ≤ n, q = m) or the full left factor (m > n, p = m); both m × m
        // row-major, like the output.
        let src: &[V] = if io.tall { buf.lb } else { buf.rb };
        for (idx, x) in src.iter().enumerate() {
            x.store(&mut io.u[idx * lanes..]);
        }
    }
    Ok(sweeps)
}
