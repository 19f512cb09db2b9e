//! Lockstep kinematics: up to [`BATCH_LANES`] configurations evaluated together, structure of
//! arrays, so every arithmetic operation covers all lanes (one AVX-512 register, two AVX2, four
//! NEON; `wsmap_simd`).
//!
//! Each lane performs exactly the IEEE operations of the scalar path (`LoweredChain::
//! forward_jacobian` + `rotate_rows`, in glam's order of operations; Rust never contracts
//! into FMA), so every lane's results are bitwise those of `Mechanism::compute`. The joint
//! structure (revolute/prismatic, the DH shortcut) is the same for every lane, so the only
//! branches are per joint, never per lane.

use glam::{DAffine3, DMat3, DVec3};
use std::ops::{Add, Sub};
use wsmap_simd::{Arch, Kernel, Lane};

use crate::chain::LoweredChain;
use crate::sincos;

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

/// Lane vectors ([`Lane`], 8 lanes on every instruction set), with the two conversions the
/// kernels need. Intrinsic-backed lane types matter here: with plain arrays LLVM's SLP
/// vectoriser packs the x, y, z components of one lane instead of the lanes.
trait Lanes: Lane {
    #[inline(always)]
    fn from_array(a: [f64; L]) -> Self {
        Self::load(&a)
    }
    #[inline(always)]
    fn to_array(self) -> [f64; L] {
        let mut a = [0.0; L];
        self.store(&mut a);
        a
    }
}

impl<V: Lane> Lanes for V {}

/// A `DVec3` per lane.
#[derive(Clone, Copy)]
struct V3<S> {
    x: S,
    y: S,
    z: S,
}

impl<S: Lanes> V3<S> {
    #[inline(always)]
    fn splat(v: DVec3) -> Self {
        V3 {
            x: S::splat(v.x),
            y: S::splat(v.y),
            z: S::splat(v.z),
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
    fn scale(self, b: S) -> Self {
        V3 {
            x: self.x * b,
            y: self.y * b,
            z: self.z * b,
        }
    }
    #[inline(always)]
    fn scale_c(self, b: f64) -> Self {
        self.scale(S::splat(b))
    }
    /// `(a·v.x + b·v.y) + c·v.z`: glam's `DMat3 * DVec3` with the matrix columns `self`, `b`,
    /// `c` and a constant vector `v`.
    #[inline(always)]
    fn combine_c(self, b: Self, c: Self, v: DVec3) -> Self {
        self.scale_c(v.x) + b.scale_c(v.y) + c.scale_c(v.z)
    }
    /// `self · v` (glam's `DVec3::dot`, left to right).
    #[inline(always)]
    fn dot(self, v: Self) -> S {
        self.x * v.x + self.y * v.y + self.z * v.z
    }
}

impl<S: Lanes> Add for V3<S> {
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

impl<S: Lanes> Sub for V3<S> {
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
struct Frame<S> {
    x: V3<S>,
    y: V3<S>,
    z: V3<S>,
    t: V3<S>,
}

/// The serial batch kernel: `LoweredChain::forward_jacobian` (+ `rotate_rows` into the tool
/// frame) lane by lane, inlined into each ISA's entry point.
#[inline(always)]
fn serial_lanes<S: Lanes>(
    chain: &LoweredChain,
    tool_frame: bool,
    limited: &[usize],
    qs: &[&[f64]],
    out: &mut BatchData,
) {
    let n = chain.dof();
    // Lanes past the batch repeat its first configuration, so they stay finite.
    let rows: [&[f64]; L] = std::array::from_fn(|l| &qs[if l < qs.len() { l } else { 0 }][..n]);
    let jt = &mut out.jt[..6 * n * L];
    // The joints' motions first, each column's (sin, cos) or (x, 0) in its rows 0 and 1 (the
    // kinematics pass reads them before staging the joint there): the sin/cos, with their many
    // temporaries and the rare libm calls, then never share registers with the frame
    // recursion, which stays free of spills.
    for (i, j) in chain.joints().iter().enumerate() {
        let mut x = [0.0; L];
        for (x, row) in x.iter_mut().zip(&rows) {
            *x = row[i] + j.offset;
        }
        if j.prismatic {
            S::from_array(x).store(&mut jt[i * L..]);
        } else {
            let (s, c) = if x.iter().any(|&x| sincos::needs_libm(x)) {
                sincos::sin_cos_lanes(&x)
            } else {
                sincos::sin_cos_reduced_lanes(&x)
            };
            S::from_array(s).store(&mut jt[i * L..]);
            S::from_array(c).store(&mut jt[(n + i) * L..]);
        }
    }
    chain_lanes::<S>(chain, tool_frame, jt, &mut out.task_pose);
    for (k, &i) in limited.iter().enumerate() {
        for (dst, row) in out.joint_positions[k * L..][..L].iter_mut().zip(&rows) {
            *dst = row[i];
        }
    }
}

/// The kinematics pass over `jt` holding the lanes' joint motions (see `serial_lanes`).
#[inline(always)]
fn chain_lanes<S: Lanes>(
    chain: &LoweredChain,
    tool_frame: bool,
    jt: &mut [f64],
    task_pose: &mut [DAffine3; L],
) {
    let n = chain.dof();
    let first = chain.first();
    let mut f: Frame<S> = Frame {
        x: V3::splat(first.matrix3.x_axis),
        y: V3::splat(first.matrix3.y_axis),
        z: V3::splat(first.matrix3.z_axis),
        t: V3::splat(first.translation),
    };
    for (i, j) in chain.joints().iter().enumerate() {
        let slot = |r: usize| (r * n + i) * L;
        let (ms, mc) = (S::load(&jt[slot(0)..]), S::load(&jt[slot(1)..]));
        // Stage the joint's world origin and axis in its Jacobian column (rows 0..3, 3..6),
        // as the scalar pass does, and turn them into the column once the tool point is known.
        f.t.x.store(&mut jt[slot(0)..]);
        f.t.y.store(&mut jt[slot(1)..]);
        f.t.z.store(&mut jt[slot(2)..]);
        f.z.x.store(&mut jt[slot(3)..]);
        f.z.y.store(&mut jt[slot(4)..]);
        f.z.z.store(&mut jt[slot(5)..]);

        // `LoweredJoint::step` with `motions`' (sin, cos) or (x, 0).
        let (gx, gy, gt) = if j.prismatic {
            (f.x, f.y, f.t + f.z.scale(ms))
        } else {
            (
                f.x.scale(mc) + f.y.scale(ms),
                f.y.scale(mc) - f.x.scale(ms),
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
            x: S::load(&jt[slot(0)..]),
            y: S::load(&jt[slot(1)..]),
            z: S::load(&jt[slot(2)..]),
        };
        let z = V3 {
            x: S::load(&jt[slot(3)..]),
            y: S::load(&jt[slot(4)..]),
            z: S::load(&jt[slot(5)..]),
        };
        let (mut v, mut w) = if j.prismatic {
            (z, V3::<S>::splat(DVec3::ZERO))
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

    let a = |v: &V3<S>| [v.x.to_array(), v.y.to_array(), v.z.to_array()];
    let (fx, fy, fz, ft) = (a(&f.x), a(&f.y), a(&f.z), a(&f.t));
    for (l, pose) in task_pose.iter_mut().enumerate() {
        let g = |v: &[[f64; L]; 3]| DVec3::new(v[0][l], v[1][l], v[2][l]);
        *pose = DAffine3 {
            matrix3: DMat3::from_cols(g(&fx), g(&fy), g(&fz)),
            translation: g(&ft),
        };
    }
}

/// [`serial_lanes`] entered through [`Arch::dispatch`].
struct SerialBatch<'a> {
    chain: &'a LoweredChain,
    tool_frame: bool,
    limited: &'a [usize],
    qs: &'a [&'a [f64]],
    out: &'a mut BatchData,
}

impl Kernel for SerialBatch<'_> {
    type Output = ();
    #[inline(always)]
    fn run<V: Lane>(self) {
        if V::LANES == L {
            serial_lanes::<V>(self.chain, self.tool_frame, self.limited, self.qs, self.out)
        } else {
            unreachable!("every batched lane type has {L} lanes")
        }
    }
}

/// A serial chain's batch on `arch`.
pub(crate) fn serial_batch(
    arch: Arch,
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
    arch.dispatch(SerialBatch {
        chain,
        tool_frame,
        limited,
        qs,
        out,
    });
}
