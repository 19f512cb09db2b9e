//! Lockstep kinematics: up to [`BATCH_LANES`] configurations evaluated together, structure of
//! arrays, so every arithmetic operation covers all lanes in one AVX-512 register (two on AVX2).
//!
//! Each lane performs exactly the IEEE operations of the scalar path (`LoweredChain::
//! forward_jacobian` + `rotate_rows`, in glam's order of operations; Rust never contracts
//! into FMA), so every lane's results are bitwise those of `Mechanism::compute`. The joint
//! structure (revolute/prismatic, the DH shortcut) is the same for every lane, so the only
//! branches are per joint, never per lane.

use glam::{DAffine3, DMat3, DVec3};
use std::ops::{Add, Mul, Sub};

use crate::serial::LoweredChain;
use crate::sincos;
use crate::ConfigError;

/// Configurations per kinematics batch.
pub const BATCH_LANES: usize = 8;
const L: usize = BATCH_LANES;

/// Structure-of-arrays results for up to BATCH_LANES configurations (allocated once, reused).
#[derive(Clone, Debug)]
pub struct BatchData {
    /// Task Jacobian (6 × n, same rows/frame as `Data::jt`): entry (r, c) of lane l at
    /// `jt[(r * n + c) * BATCH_LANES + l]`.
    pub jt: Vec<f64>,
    /// Task-frame pose of each lane (as `Data::task_pose`).
    pub task_pose: [DAffine3; BATCH_LANES],
    /// As `Data::joint_positions`, lane-major: element k of lane l at `joint_positions[k * BATCH_LANES + l]`.
    pub joint_positions: Vec<f64>,
}

impl BatchData {
    /// Buffers for `n` Jacobian columns and `n_pos` joint positions per lane.
    pub fn new(n: usize, n_pos: usize) -> Self {
        Self {
            jt: vec![0.0; 6 * n * L],
            task_pose: [DAffine3::IDENTITY; L],
            joint_positions: vec![0.0; n_pos * L],
        }
    }
}

/// Models that can evaluate configurations in lockstep batches.
pub trait BatchKinematics: Send + Sync {
    /// The validity check `Mechanism::compute` performs (same errors), without computing.
    fn check(&self, q: &[f64]) -> Result<(), ConfigError>;
    fn new_batch_data(&self) -> BatchData;
    /// Evaluate `qs.len() ≤ BATCH_LANES` configurations that passed `check`; lane l ← qs[l].
    /// Lanes ≥ qs.len() hold unspecified (finite) values. Must not allocate.
    fn compute_batch(&self, qs: &[&[f64]], out: &mut BatchData);
}

/// Instruction set of a batch kernel. Every variant gives the same bits; forcing one is for
/// tests and benchmarks.
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    Portable,
    Avx2,
    Avx512,
}

impl Isa {
    /// The widest variant this CPU runs.
    #[inline]
    pub fn detect() -> Self {
        if Isa::Avx512.is_available() {
            Isa::Avx512
        } else if Isa::Avx2.is_available() {
            Isa::Avx2
        } else {
            Isa::Portable
        }
    }

    /// Whether this CPU runs the variant.
    #[inline]
    pub fn is_available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

/// One value per lane. Element-wise ops on an aligned array, inlined into a `target_feature`
/// entry point, become single vector instructions across the lanes.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Lanes([f64; L]);

impl Lanes {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Lanes([x; L])
    }
    #[inline(always)]
    fn load(s: &[f64]) -> Self {
        let mut a = [0.0; L];
        a.copy_from_slice(&s[..L]);
        Lanes(a)
    }
    #[inline(always)]
    fn store(self, s: &mut [f64]) {
        s[..L].copy_from_slice(&self.0);
    }
}

impl Add for Lanes {
    type Output = Self;
    #[inline(always)]
    fn add(self, b: Self) -> Self {
        let mut r = [0.0; L];
        for i in 0..L {
            r[i] = self.0[i] + b.0[i];
        }
        Lanes(r)
    }
}

impl Sub for Lanes {
    type Output = Self;
    #[inline(always)]
    fn sub(self, b: Self) -> Self {
        let mut r = [0.0; L];
        for i in 0..L {
            r[i] = self.0[i] - b.0[i];
        }
        Lanes(r)
    }
}

impl Mul for Lanes {
    type Output = Self;
    #[inline(always)]
    fn mul(self, b: Self) -> Self {
        let mut r = [0.0; L];
        for i in 0..L {
            r[i] = self.0[i] * b.0[i];
        }
        Lanes(r)
    }
}

/// Lanes times a constant shared by all lanes (a fixed transform's entry), in that order.
impl Mul<f64> for Lanes {
    type Output = Self;
    #[inline(always)]
    fn mul(self, b: f64) -> Self {
        let mut r = [0.0; L];
        for i in 0..L {
            r[i] = self.0[i] * b;
        }
        Lanes(r)
    }
}

/// A `DVec3` per lane.
#[derive(Clone, Copy)]
struct V3 {
    x: Lanes,
    y: Lanes,
    z: Lanes,
}

impl V3 {
    #[inline(always)]
    fn splat(v: DVec3) -> Self {
        V3 {
            x: Lanes::splat(v.x),
            y: Lanes::splat(v.y),
            z: Lanes::splat(v.z),
        }
    }
    /// glam's `DVec3::cross`, operand order included.
    #[inline(always)]
    fn cross(self, r: Self) -> Self {
        V3 {
            x: self.y * r.z - r.y * self.z,
            y: self.z * r.x - r.z * self.x,
            z: self.x * r.y - r.x * self.y,
        }
    }
    /// `self · b` (glam's `DVec3 * f64`).
    #[inline(always)]
    fn scale(self, b: Lanes) -> Self {
        V3 {
            x: self.x * b,
            y: self.y * b,
            z: self.z * b,
        }
    }
    #[inline(always)]
    fn scale_c(self, b: f64) -> Self {
        V3 {
            x: self.x * b,
            y: self.y * b,
            z: self.z * b,
        }
    }
    /// `(a.x·v.x + a.y·v.y) + a.z·v.z` for each component: glam's `DMat3 * DVec3` with the
    /// matrix columns `self`, `b`, `c` and a constant vector `v`.
    #[inline(always)]
    fn combine_c(self, b: Self, c: Self, v: DVec3) -> Self {
        self.scale_c(v.x) + b.scale_c(v.y) + c.scale_c(v.z)
    }
    /// `self · v` (glam's `DVec3::dot`, left to right).
    #[inline(always)]
    fn dot(self, v: Self) -> Lanes {
        self.x * v.x + self.y * v.y + self.z * v.z
    }
}

impl Add for V3 {
    type Output = Self;
    #[inline(always)]
    fn add(self, b: Self) -> Self {
        V3 {
            x: self.x + b.x,
            y: self.y + b.y,
            z: self.z + b.z,
        }
    }
}

impl Sub for V3 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, b: Self) -> Self {
        V3 {
            x: self.x - b.x,
            y: self.y - b.y,
            z: self.z - b.z,
        }
    }
}

/// A `DAffine3` per lane: rotation columns and translation.
#[derive(Clone, Copy)]
struct Frame {
    x: V3,
    y: V3,
    z: V3,
    t: V3,
}

/// Where lane `l`'s configuration comes from: lanes past the batch repeat its first
/// configuration, so they stay finite.
#[inline(always)]
fn source(qs: &[&[f64]], l: usize) -> usize {
    if l < qs.len() {
        l
    } else {
        0
    }
}

/// The serial batch kernel: `LoweredChain::forward_jacobian` (+ `rotate_rows` into the tool
/// frame) lane by lane, inlined into each ISA's entry point.
#[inline(always)]
fn serial_lanes(
    chain: &LoweredChain,
    tool_frame: bool,
    limited: &[usize],
    qs: &[&[f64]],
    out: &mut BatchData,
) {
    let n = chain.dof();
    let jt = &mut out.jt[..6 * n * L];
    let first = chain.first();
    let mut f = Frame {
        x: V3::splat(first.matrix3.x_axis),
        y: V3::splat(first.matrix3.y_axis),
        z: V3::splat(first.matrix3.z_axis),
        t: V3::splat(first.translation),
    };
    for (i, j) in chain.joints().iter().enumerate() {
        // Stage the joint's world origin and axis in its Jacobian column (rows 0..3, 3..6),
        // as the scalar pass does, and turn them into the column once the tool point is known.
        let slot = |r: usize| (r * n + i) * L;
        f.t.x.store(&mut jt[slot(0)..]);
        f.t.y.store(&mut jt[slot(1)..]);
        f.t.z.store(&mut jt[slot(2)..]);
        f.z.x.store(&mut jt[slot(3)..]);
        f.z.y.store(&mut jt[slot(4)..]);
        f.z.z.store(&mut jt[slot(5)..]);

        let mut x = [0.0; L];
        for (l, x) in x.iter_mut().enumerate() {
            *x = qs[source(qs, l)][i] + j.offset;
        }
        // `LoweredJoint::step`, with `motions`' (sin, cos) or (x, 0) per lane.
        let (gx, gy, gt) = if j.prismatic {
            (f.x, f.y, f.t + f.z.scale(Lanes(x)))
        } else {
            let (s, c) = sincos::sin_cos_lanes(&x);
            let (s, c) = (Lanes(s), Lanes(c));
            (
                f.x.scale(c) + f.y.scale(s),
                f.y.scale(c) - f.x.scale(s),
                f.t,
            )
        };
        let gz = f.z;
        let nx = &j.next;
        let (ny, nz, nt) = (nx.matrix3.y_axis, nx.matrix3.z_axis, nx.translation);
        f = if j.dh {
            Frame {
                x: gx,
                y: gy.scale_c(ny.y) + gz.scale_c(ny.z),
                z: gy.scale_c(nz.y) + gz.scale_c(nz.z),
                t: gx.scale_c(nt.x) + gz.scale_c(nt.z) + gt,
            }
        } else {
            Frame {
                x: gx.combine_c(gy, gz, nx.matrix3.x_axis),
                y: gx.combine_c(gy, gz, ny),
                z: gx.combine_c(gy, gz, nz),
                t: gx.combine_c(gy, gz, nt) + gt,
            }
        };
    }

    let p = f.t;
    for (c, j) in chain.joints().iter().enumerate() {
        let slot = |r: usize| (r * n + c) * L;
        let o = V3 {
            x: Lanes::load(&jt[slot(0)..]),
            y: Lanes::load(&jt[slot(1)..]),
            z: Lanes::load(&jt[slot(2)..]),
        };
        let z = V3 {
            x: Lanes::load(&jt[slot(3)..]),
            y: Lanes::load(&jt[slot(4)..]),
            z: Lanes::load(&jt[slot(5)..]),
        };
        let (mut v, mut w) = if j.prismatic {
            (z, V3::splat(DVec3::ZERO))
        } else {
            (z.cross(p - o), z)
        };
        if tool_frame {
            // `rotate_rows`: Rᵀ·v is, per component k, column k of R dotted with v.
            v = V3 {
                x: f.x.dot(v),
                y: f.y.dot(v),
                z: f.z.dot(v),
            };
            w = V3 {
                x: f.x.dot(w),
                y: f.y.dot(w),
                z: f.z.dot(w),
            };
        }
        for (r, x) in [v.x, v.y, v.z, w.x, w.y, w.z].into_iter().enumerate() {
            x.store(&mut jt[slot(r)..]);
        }
    }

    for (l, pose) in out.task_pose.iter_mut().enumerate() {
        let g = |v: &V3| DVec3::new(v.x.0[l], v.y.0[l], v.z.0[l]);
        *pose = DAffine3 {
            matrix3: DMat3::from_cols(g(&f.x), g(&f.y), g(&f.z)),
            translation: g(&f.t),
        };
    }
    for (k, &i) in limited.iter().enumerate() {
        for l in 0..L {
            out.joint_positions[k * L + l] = qs[source(qs, l)][i];
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn serial_avx512(
    chain: &LoweredChain,
    tool_frame: bool,
    limited: &[usize],
    qs: &[&[f64]],
    out: &mut BatchData,
) {
    serial_lanes(chain, tool_frame, limited, qs, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn serial_avx2(
    chain: &LoweredChain,
    tool_frame: bool,
    limited: &[usize],
    qs: &[&[f64]],
    out: &mut BatchData,
) {
    serial_lanes(chain, tool_frame, limited, qs, out)
}

fn serial_portable(
    chain: &LoweredChain,
    tool_frame: bool,
    limited: &[usize],
    qs: &[&[f64]],
    out: &mut BatchData,
) {
    serial_lanes(chain, tool_frame, limited, qs, out)
}

/// A serial chain's batch with the kernel `isa` (which must be available).
pub(crate) fn serial_batch(
    isa: Isa,
    chain: &LoweredChain,
    tool_frame: bool,
    limited: &[usize],
    qs: &[&[f64]],
    out: &mut BatchData,
) {
    let n = chain.dof();
    assert!(
        qs.len() <= L,
        "{} configurations in a batch of {L}",
        qs.len()
    );
    assert!(qs.iter().all(|q| q.len() == n), "configuration arity");
    assert!(out.jt.len() >= 6 * n * L && out.joint_positions.len() >= limited.len() * L);
    if qs.is_empty() {
        return;
    }
    match isa {
        Isa::Portable => serial_portable(chain, tool_frame, limited, qs, out),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => {
            assert!(isa.is_available(), "the CPU lacks AVX2 and FMA");
            // SAFETY: the CPU has AVX2 and FMA (checked just above).
            unsafe { serial_avx2(chain, tool_frame, limited, qs, out) }
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            assert!(isa.is_available(), "the CPU lacks AVX-512F");
            // SAFETY: the CPU has AVX-512F (checked just above).
            unsafe { serial_avx512(chain, tool_frame, limited, qs, out) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        _ => panic!("{isa:?} is not available on this architecture"),
    }
}
