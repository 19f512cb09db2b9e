//! Serial-chain kinematics, shared by serial arms, closed chains and the batch kernels.
//!
//! Every serial family (DH, modified DH, URDF) builds a [`Chain`] in one joint model,
//! `T_i(q) = pre_i · motion(axis_i, q_i + offset_i) · post_i`. Models evaluate it through
//! [`LoweredChain`], the same kinematics with every joint on z, which is cheaper per joint.

use faer::MatMut;
use glam::{DAffine3, DMat3, DVec3};
use serde::Deserialize;

use crate::sincos;

/// A joint's motion; files name it in a joint's `type`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// One joint of a chain, in the unified form.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainJoint {
    pub name: String,
    pub kind: JointKind,
    /// Fixed transform from the previous joint's output frame to this joint's frame.
    pub pre: DAffine3,
    /// Unit motion axis in this joint's frame.
    pub axis: DVec3,
    /// Fixed transform after the motion.
    pub post: DAffine3,
    /// Added to the configuration value (θ = q + offset, or d = q + offset).
    pub offset: f64,
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    pub velocity: Option<f64>,
    pub effort: Option<f64>,
    pub active: bool,
}

/// A serial chain from its base frame to its tool frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    pub base: DAffine3,
    pub joints: Vec<ChainJoint>,
    pub tool: DAffine3,
}

impl Chain {
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Forward kinematics: writes each joint's frame (after `pre`, in the world frame) into
    /// `frames[..dof]` and returns the tool pose.
    pub fn forward(&self, q: &[f64], frames: &mut [DAffine3]) -> DAffine3 {
        let mut t = self.base;
        for ((j, &qi), frame) in self.joints.iter().zip(q).zip(frames.iter_mut()) {
            let f = t * j.pre;
            *frame = f;
            let x = qi + j.offset;
            let motion = match j.kind {
                JointKind::Revolute => DAffine3::from_mat3(DMat3::from_axis_angle(j.axis, x)),
                JointKind::Prismatic => DAffine3::from_translation(j.axis * x),
            };
            t = f * motion * j.post;
        }
        t * self.tool
    }

    /// A bound on the distance of the tool point from the world origin when each joint value
    /// `q_i` lies in `ranges[i]`: rotations keep lengths, so it is the sum of every fixed
    /// translation's length and of each prismatic joint's largest extension.
    pub fn reach(&self, ranges: &[(f64, f64)]) -> f64 {
        let t = |a: &DAffine3| a.translation.length();
        let mut r = t(&self.base) + t(&self.tool);
        for (j, &(lo, hi)) in self.joints.iter().zip(ranges) {
            r += t(&j.pre) + t(&j.post);
            if j.kind == JointKind::Prismatic {
                r += (lo + j.offset).abs().max((hi + j.offset).abs());
            }
        }
        r
    }

    /// Tool pose only (allocation-free for chains up to 16 joints; longer chains allocate).
    pub fn tool_pose(&self, q: &[f64]) -> DAffine3 {
        let mut buf = [DAffine3::IDENTITY; 16];
        if self.dof() <= buf.len() {
            self.forward(q, &mut buf)
        } else {
            self.forward(q, &mut vec![DAffine3::IDENTITY; self.dof()])
        }
    }

    /// Geometric Jacobian of the point `point` (world frame) rigidly attached to the last link:
    /// rows `[v; ω]` in the world frame, written into `out` (6 × dof). `frames` from `forward`.
    pub fn jacobian(&self, frames: &[DAffine3], point: DVec3, mut out: MatMut<'_, f64>) {
        for (c, (j, f)) in self.joints.iter().zip(frames).enumerate() {
            let z = f.matrix3 * j.axis;
            let (v, w) = match j.kind {
                JointKind::Revolute => (z.cross(point - f.translation), z),
                JointKind::Prismatic => (z, DVec3::ZERO),
            };
            for (r, x) in [v.x, v.y, v.z, w.x, w.y, w.z].into_iter().enumerate() {
                out[(r, c)] = x;
            }
        }
    }
}

/// A [`Chain`] lowered once for evaluation: each joint's axis is rotated onto +z and the fixed
/// transforms between consecutive joints are folded into one, so a joint costs one sin and cos
/// (vectorised across joints), a z rotation (or translation) and one fixed affine product.
/// Same kinematics as
/// [`Chain::forward`] up to round-off (the fixed products are associated differently).
#[derive(Clone, Debug, PartialEq)]
pub struct LoweredChain {
    /// `base · pre_0 · A_0`: world pose of joint 0's z-aligned frame.
    first: DAffine3,
    joints: Vec<LoweredJoint>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LoweredJoint {
    pub(crate) prismatic: bool,
    pub(crate) offset: f64,
    /// `A_iᵀ · post_i · pre_{i+1} · A_{i+1}` (the last joint: `A_iᵀ · post_i · tool`), where
    /// `A_i` is a rotation taking +z to `axis_i` (the identity for z axes: DH joints).
    pub(crate) next: DAffine3,
    /// `next` is a rotation about x and a translation in the xz plane, exactly (zeros and
    /// ones), as between (modified) DH joints: `step` skips the products by 0 and 1.
    pub(crate) dh: bool,
}

/// A rotation whose z column is the unit vector `axis` (exactly the identity for +z).
fn z_to_axis(axis: DVec3) -> DMat3 {
    let z = axis.normalize();
    let (x, y) = z.any_orthonormal_pair();
    // Pixar's basis is right-handed: x × y = z.
    DMat3::from_cols(x, y, z)
}

impl LoweredChain {
    pub fn new(chain: &Chain) -> Self {
        let a: Vec<DAffine3> = chain
            .joints
            .iter()
            .map(|j| DAffine3::from_mat3(z_to_axis(j.axis)))
            .collect();
        let n = chain.joints.len();
        let first = match chain.joints.first() {
            Some(j) => chain.base * j.pre * a[0],
            None => chain.base * chain.tool,
        };
        let joints = (0..n)
            .map(|i| {
                let j = &chain.joints[i];
                let after = match chain.joints.get(i + 1) {
                    Some(k) => k.pre * a[i + 1],
                    None => chain.tool,
                };
                let next = a[i].inverse() * j.post * after;
                let m = &next.matrix3;
                LoweredJoint {
                    prismatic: j.kind == JointKind::Prismatic,
                    offset: j.offset,
                    next,
                    dh: m.x_axis == DVec3::X
                        && m.y_axis.x == 0.0
                        && m.z_axis.x == 0.0
                        && next.translation.y == 0.0,
                }
            })
            .collect();
        Self { first, joints }
    }

    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    pub(crate) fn first(&self) -> &DAffine3 {
        &self.first
    }

    pub(crate) fn joints(&self) -> &[LoweredJoint] {
        &self.joints
    }

    /// Forward kinematics: writes each joint's z-aligned frame (world pose; motion axis = z
    /// column, a point on it = translation) into `frames[..dof]`, returns the tool pose.
    #[inline]
    pub fn forward(&self, q: &[f64], frames: &mut [DAffine3]) -> DAffine3 {
        let mut f = self.first;
        for ((js, qs), fs) in self
            .joints
            .chunks(CHUNK)
            .zip(q.chunks(CHUNK))
            .zip(frames.chunks_mut(CHUNK))
        {
            let m = motions(js, qs);
            for ((j, &m), frame) in js.iter().zip(&m).zip(fs) {
                *frame = f;
                f = j.step(&f, m);
            }
        }
        f
    }

    /// Tool pose only.
    pub fn tool_pose(&self, q: &[f64]) -> DAffine3 {
        let mut f = self.first;
        for (js, qs) in self.joints.chunks(CHUNK).zip(q.chunks(CHUNK)) {
            let m = motions(js, qs);
            for (j, &m) in js.iter().zip(&m) {
                f = j.step(&f, m);
            }
        }
        f
    }

    /// Geometric Jacobian of `point` (world frame) on the last link, rows `[v; ω]`, into `out`
    /// (6 × dof), from the frames of [`LoweredChain::forward`].
    pub fn jacobian(&self, frames: &[DAffine3], point: DVec3, mut out: MatMut<'_, f64>) {
        for (c, (j, f)) in self.joints.iter().zip(frames).enumerate() {
            let col = jacobian_column(j.prismatic, f.matrix3.z_axis, f.translation, point);
            for (r, x) in col.into_iter().enumerate() {
                out[(r, c)] = x;
            }
        }
    }

    /// Forward kinematics and the Jacobian of the tool point in one pass, without frames:
    /// the joint axes and origins are staged in `out` (6 × dof) and then turned into columns.
    /// Returns the tool pose. Same values as `forward` + `jacobian` at the tool point.
    /// Allocation-free when `out` is column-major (a `Mat`'s view); otherwise it allocates.
    pub fn forward_jacobian(&self, q: &[f64], mut out: MatMut<'_, f64>) -> DAffine3 {
        assert!(out.nrows() == 6 && out.ncols() == self.dof() && q.len() == self.dof());
        let Some(mut out) = out.as_mut().try_as_col_major_mut() else {
            let mut frames = vec![DAffine3::IDENTITY; self.dof()];
            let tool = self.forward(q, &mut frames);
            self.jacobian(&frames, tool.translation, out);
            return tool;
        };
        let mut f = self.first;
        for (k, (js, qs)) in self.joints.chunks(CHUNK).zip(q.chunks(CHUNK)).enumerate() {
            let m = motions(js, qs);
            for (i, (j, &m)) in js.iter().zip(&m).enumerate() {
                let (z, o) = (f.matrix3.z_axis, f.translation);
                out.as_mut()
                    .col_mut(k * CHUNK + i)
                    .as_slice_mut()
                    .copy_from_slice(&[o.x, o.y, o.z, z.x, z.y, z.z]);
                f = j.step(&f, m);
            }
        }
        let p = f.translation;
        for (c, j) in self.joints.iter().enumerate() {
            let col = out.as_mut().col_mut(c).as_slice_mut();
            let o = DVec3::new(col[0], col[1], col[2]);
            let z = DVec3::new(col[3], col[4], col[5]);
            col.copy_from_slice(&jacobian_column(j.prismatic, z, o, p));
        }
        f
    }
}

/// Column `[v; ω]` of a joint with world axis `z` through `o`, at the point `p`.
#[inline(always)]
fn jacobian_column(prismatic: bool, z: DVec3, o: DVec3, p: DVec3) -> [f64; 6] {
    if prismatic {
        [z.x, z.y, z.z, 0.0, 0.0, 0.0]
    } else {
        let v = z.cross(p - o);
        [v.x, v.y, v.z, z.x, z.y, z.z]
    }
}

/// Joints whose sines and cosines are computed together (vectorised across the joints).
const CHUNK: usize = 8;

/// `(sin x, cos x)` of each revolute joint, `(x, 0)` of each prismatic one (x = q + offset),
/// for up to [`CHUNK`] joints.
#[inline(always)]
fn motions(js: &[LoweredJoint], qs: &[f64]) -> [(f64, f64); CHUNK] {
    let mut x = [0.0; CHUNK];
    for ((x, j), &qi) in x.iter_mut().zip(js).zip(qs) {
        *x = qi + j.offset;
    }
    let (s, c) = sincos::sin_cos(&x);
    let mut m = [(0.0, 0.0); CHUNK];
    for (i, (m, j)) in m.iter_mut().zip(js).enumerate() {
        *m = if j.prismatic {
            (x[i], 0.0)
        } else {
            (s[i], c[i])
        };
    }
    m
}

impl LoweredJoint {
    /// `f · Rz(x) · next` (or `f · Tz(x) · next`), from `motion`: the next joint's frame.
    #[inline(always)]
    fn step(&self, f: &DAffine3, (s, c): (f64, f64)) -> DAffine3 {
        let m = &f.matrix3;
        let (gx, gy, gt) = if self.prismatic {
            (m.x_axis, m.y_axis, f.translation + m.z_axis * s)
        } else {
            (
                m.x_axis * c + m.y_axis * s,
                m.y_axis * c - m.x_axis * s,
                f.translation,
            )
        };
        let gz = m.z_axis;
        let n = &self.next;
        if self.dh {
            // The general product below with n's zeros and ones dropped: the same values.
            let (ny, nz, nt) = (n.matrix3.y_axis, n.matrix3.z_axis, n.translation);
            DAffine3 {
                matrix3: DMat3::from_cols(gx, gy * ny.y + gz * ny.z, gy * nz.y + gz * nz.z),
                translation: gx * nt.x + gz * nt.z + gt,
            }
        } else {
            DAffine3 {
                matrix3: DMat3::from_cols(gx, gy, gz),
                translation: gt,
            } * *n
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spatial::pose;

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            2.0 * ((self.0 >> 11) as f64 / (1u64 << 53) as f64) - 1.0
        }
        fn pose(&mut self) -> DAffine3 {
            pose(
                [self.next(), self.next(), self.next()],
                [3.0 * self.next(), 3.0 * self.next(), 3.0 * self.next()],
            )
        }
    }

    fn random_chain(rng: &mut Rng, n: usize) -> Chain {
        let axes = [
            DVec3::Z,
            DVec3::NEG_Z,
            DVec3::X,
            DVec3::NEG_X,
            DVec3::Y,
            DVec3::NEG_Y,
        ];
        let joints = (0..n)
            .map(|i| ChainJoint {
                name: format!("j{i}"),
                kind: if rng.next() > 0.4 {
                    JointKind::Revolute
                } else {
                    JointKind::Prismatic
                },
                pre: rng.pose(),
                axis: if i < axes.len() {
                    axes[i]
                } else {
                    DVec3::new(rng.next(), rng.next(), rng.next()).normalize()
                },
                post: rng.pose(),
                offset: rng.next(),
                lower: None,
                upper: None,
                velocity: None,
                effort: None,
                active: true,
            })
            .collect();
        Chain {
            base: rng.pose(),
            joints,
            tool: rng.pose(),
        }
    }

    #[test]
    fn z_to_axis_is_a_rotation() {
        let mut rng = Rng(7);
        for k in 0..200 {
            let axis = match k {
                0 => DVec3::Z,
                1 => DVec3::NEG_Z,
                _ => DVec3::new(rng.next(), rng.next(), rng.next()).normalize(),
            };
            let a = z_to_axis(axis);
            assert!((a * a.transpose()).abs_diff_eq(DMat3::IDENTITY, 1e-15));
            assert!((a.determinant() - 1.0).abs() < 1e-15);
            assert!((a.z_axis - axis).length() < 1e-15);
        }
        assert_eq!(z_to_axis(DVec3::Z), DMat3::IDENTITY);
    }

    #[test]
    fn lowered_chain_matches_the_joint_model() {
        let mut rng = Rng(0x5eed_1234_abcd_0042);
        for n in 1..10 {
            let chain = random_chain(&mut rng, n);
            let low = LoweredChain::new(&chain);
            let mut frames = vec![DAffine3::IDENTITY; n];
            let mut lframes = vec![DAffine3::IDENTITY; n];
            let (mut j, mut lj, mut fused) = (
                faer::Mat::<f64>::zeros(6, n),
                faer::Mat::<f64>::zeros(6, n),
                faer::Mat::<f64>::zeros(6, n),
            );
            let mut strided = faer::Mat::<f64>::zeros(n, 6);
            for _ in 0..20 {
                let q: Vec<f64> = (0..n).map(|_| 3.0 * rng.next()).collect();
                let tool = chain.forward(&q, &mut frames);
                let ltool = low.forward(&q, &mut lframes);
                assert!(tool.matrix3.abs_diff_eq(ltool.matrix3, 1e-13));
                assert!((tool.translation - ltool.translation).length() < 1e-13);
                for ((f, lf), cj) in frames.iter().zip(&lframes).zip(&chain.joints) {
                    assert!((f.matrix3 * cj.axis - lf.matrix3.z_axis).length() < 1e-13);
                    assert!((f.translation - lf.translation).length() < 1e-13);
                }
                chain.jacobian(&frames, tool.translation, j.as_mut());
                low.jacobian(&lframes, ltool.translation, lj.as_mut());
                for c in 0..n {
                    for r in 0..6 {
                        assert!((j[(r, c)] - lj[(r, c)]).abs() < 1e-12, "J[{r},{c}]");
                    }
                }
                // The fused pass and the strided fallback give the same bits.
                assert_eq!(low.forward_jacobian(&q, fused.as_mut()), ltool);
                assert_eq!(low.tool_pose(&q), ltool);
                assert_eq!(fused, lj);
                low.forward_jacobian(&q, strided.as_mut().transpose_mut());
                assert_eq!(strided.transpose().to_owned(), lj);
            }
        }
    }

    #[test]
    fn dh_links_match_the_general_product() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/robots");
        let mut rng = Rng(99);
        for file in ["ur5.toml", "panda.toml", "puma560.toml"] {
            let crate::Model::Serial(arm) = crate::load_mechanism(dir.join(file)).unwrap().model
            else {
                panic!("{file}")
            };
            let fast = arm.lowered();
            assert!(fast.joints.iter().any(|j| j.dh), "{file}");
            let mut general = fast.clone();
            for j in &mut general.joints {
                j.dh = false;
            }
            for _ in 0..50 {
                let q: Vec<f64> = (0..fast.dof()).map(|_| 3.0 * rng.next()).collect();
                assert_eq!(fast.tool_pose(&q), general.tool_pose(&q), "{file}");
            }
        }
    }
}
