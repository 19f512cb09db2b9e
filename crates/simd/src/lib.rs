//! wsmap's one SIMD layer: one lane trait ([`Lane`]), one instruction-set choice ([`Arch`],
//! detected once and carried by each worker), one dispatch ([`Arch::dispatch`]).
//!
//! Kernels are written once, generic over `V: Lane` (8 matrices or configurations side by side,
//! one per lane), and entered through [`Arch::dispatch`], which compiles and runs them for the
//! chosen instruction set:
//!
//! | [`Isa`]      | lane type          | registers                        | built on                 |
//! |--------------|--------------------|----------------------------------|--------------------------|
//! | `Avx512`     | 8 × f64            | one `zmm`                        | `std::arch` (see below)  |
//! | `Avx2`       | 8 × f64            | two `ymm` (AVX2 + FMA, x86-64-v3) | `pulp::x86::V3`          |
//! | `Neon`       | 8 × f64            | four `q` (aarch64)               | `pulp::aarch64::Neon`    |
//! | `Portable`   | 8 × f64            | plain values, any CPU            | `pulp::Scalar`           |
//!
//! Every lane type does the same IEEE operations in the same order, with fused multiply-adds
//! only where asked for ([`Lane::mul_add`]), so a kernel's lane `l` is bitwise equal to the
//! kernel run on `f64` (which implements [`Lane`] with one lane) for lane `l`'s inputs.
//!
//! Plain code (loops over arrays, no `Lane`) can be entered through [`Arch::dispatch`] too: it
//! is then compiled with the instruction set's target features and vectorised by LLVM.
//!
//! Why AVX-512 is hand-written: pulp's AVX-512 token (`x86-v4` feature) would, by feature
//! unification, also switch faer's own kernels to AVX-512 and change the bits of every faer
//! result on AVX-512 machines. The AVX-512 lane type here uses `std::arch` intrinsics directly;
//! it is the only per-ISA arithmetic besides the f64 ↔ f32 conversions.

mod avx512;
mod counting;
mod lane;
mod pack;
mod peak;

pub use counting::{Counting, CountingF32};
pub use lane::{Block, Lane, LaneF32};
pub use peak::fma_peak;

use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction-set path. Lanes per vector are [`LANES`] on every one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Isa {
    /// AVX-512 F + DQ (with AVX2 + FMA), x86-64.
    Avx512,
    /// AVX2 + FMA (x86-64-v3).
    Avx2,
    /// Advanced SIMD, aarch64.
    Neon,
    /// No SIMD instructions assumed; runs on any CPU.
    Portable,
}

/// Lanes of every batched lane type.
pub const LANES: usize = 8;

impl Isa {
    /// All paths, fastest first.
    pub const ALL: [Isa; 4] = [Isa::Avx512, Isa::Avx2, Isa::Neon, Isa::Portable];

    /// Short name for flags and reports (`avx512`, `avx2`, `neon`, `portable`).
    pub const fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Neon => "neon",
            Isa::Portable => "portable",
        }
    }

    /// The path named `name` ([`Isa::name`]).
    pub fn from_name(name: &str) -> Option<Isa> {
        Self::ALL.into_iter().find(|i| i.name() == name)
    }

    /// Whether this CPU runs it (run-time detection).
    pub fn is_available(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                pulp::x86::V3::is_available()
                    && std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512dq")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => pulp::x86::V3::is_available(),
            #[cfg(target_arch = "aarch64")]
            Isa::Neon => pulp::aarch64::Neon::is_available(),
            Isa::Portable => true,
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    /// Names of the paths this CPU runs, fastest first.
    pub fn available() -> Vec<Isa> {
        Self::ALL.into_iter().filter(|i| i.is_available()).collect()
    }
}

impl std::fmt::Display for Isa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An instruction-set path this CPU is known to run: detected once ([`Arch::detect`],
/// [`Arch::new`]) and then carried, so that kernels never re-detect.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Arch(Isa);

impl Default for Arch {
    fn default() -> Self {
        Self::detect()
    }
}

impl Arch {
    /// The fastest path of this CPU (detected on the first call, then remembered).
    pub fn detect() -> Self {
        static DETECTED: AtomicU8 = AtomicU8::new(u8::MAX);
        let i = DETECTED.load(Ordering::Relaxed) as usize;
        if let Some(&isa) = Isa::ALL.get(i) {
            return Arch(isa);
        }
        let i = Isa::ALL
            .iter()
            .position(|i| i.is_available())
            .unwrap_or(Isa::ALL.len() - 1);
        DETECTED.store(i as u8, Ordering::Relaxed);
        Arch(Isa::ALL[i])
    }

    /// `isa` if this CPU runs it.
    pub fn new(isa: Isa) -> Option<Self> {
        isa.is_available().then_some(Arch(isa))
    }

    /// The portable path (any CPU).
    pub const fn portable() -> Self {
        Arch(Isa::Portable)
    }

    /// The path.
    pub const fn isa(self) -> Isa {
        self.0
    }

    /// Runs `kernel` compiled for this path, with its lane type.
    #[inline(always)]
    pub fn dispatch<K: Kernel>(self, kernel: K) -> K::Output {
        match self.0 {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                // SAFETY: an `Arch` holds only paths this CPU runs (`Arch::new` / `detect`).
                unsafe { avx512::dispatch(kernel) }
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                // SAFETY: as above.
                let simd = unsafe { pulp::x86::V3::new_unchecked() };
                pulp::Simd::vectorize(simd, Enter::<K, pack::Avx2x8>::new(kernel))
            }
            #[cfg(target_arch = "aarch64")]
            Isa::Neon => {
                // SAFETY: as above.
                let simd = unsafe { pulp::aarch64::Neon::new_unchecked() };
                pulp::Simd::vectorize(simd, Enter::<K, pack::Neon8>::new(kernel))
            }
            _ => kernel.run::<pack::Portable8>(),
        }
    }
}

impl Arch {
    /// Runs plain code (loops over arrays) compiled for this path, so that LLVM vectorises it
    /// with the path's instructions. Mark the closure `#[inline(always)]`, as well as the
    /// functions it calls, or they are compiled for the baseline instead.
    #[inline(always)]
    pub fn vectorize<R>(self, f: impl FnOnce() -> R) -> R {
        self.dispatch(Plain(f))
    }
}

/// [`Arch::vectorize`]'s kernel: ignores the lane type.
struct Plain<F>(F);

impl<R, F: FnOnce() -> R> Kernel for Plain<F> {
    type Output = R;
    #[inline(always)]
    fn run<V: Lane>(self) -> R {
        (self.0)()
    }
}

/// A computation written once over a lane type, run by [`Arch::dispatch`].
///
/// `run` should be `#[inline(always)]` (and so should everything it calls in its hot loops),
/// so that the whole computation is compiled inside the dispatch's target features.
pub trait Kernel {
    type Output;
    fn run<V: Lane>(self) -> Self::Output;
}

/// Adapter from [`Kernel`] to pulp's entry point.
struct Enter<K, V>(K, std::marker::PhantomData<V>);

impl<K, V> Enter<K, V> {
    #[inline(always)]
    fn new(k: K) -> Self {
        Enter(k, std::marker::PhantomData)
    }
}

impl<K: Kernel, V: Lane> pulp::WithSimd for Enter<K, V> {
    type Output = K::Output;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> K::Output {
        self.0.run::<V>()
    }
}
