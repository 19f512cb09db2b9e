//! Preconditioned one-sided (Hestenes) Jacobi SVD, written once for every [`Lane`] type.
//!
//! The kernel works on a tall `p × q` matrix `B` (`p ≥ q`; callers pass `A` or `Aᵀ`):
//!
//! 1. scale by a power of two (exact) so that `max |b| ∈ [1, 4)`: the squared norms in the
//!    convergence test can then neither overflow nor underflow for any practical grading;
//! 2. sort rows by decreasing ∞-norm, then Householder QR with column pivoting,
//!    `Π B P = Q R`. Row sorting plus column pivoting make Householder QR row-wise backward
//!    stable (Cox & Higham), which is what keeps row-scaled inputs relatively accurate;
//! 3. one-sided Jacobi on the `q × q` factor `W = Rᵀ` (Drmač & Veselić: on the transposed
//!    factor of a column-pivoted QR Jacobi needs fewer sweeps, and the relative accuracy for
//!    column-scaled inputs carries over): rotate columns `(i, j)` while
//!    `|wᵢᵀwⱼ| > tol‖wᵢ‖‖wⱼ‖` (Demmel & Veselić), pairs in round-robin order so each round is
//!    `⌊q/2⌋` independent rotations, until a sweep rotates nothing or all its rotations were
//!    tiny ([`FINE`]: then the next one would rotate nothing);
//! 4. `σ = ‖wᵢ‖`, sorted descending.
//!
//! With `W V_W = U_W Σ`: `B = (Πᵀ Q V_W) Σ (P U_W)ᵀ`. The right factor `P U_W` (called `rb`)
//! needs only normalised columns; the left factor `Πᵀ Q V_W` (`lb`) needs the rotations
//! accumulated and the reflectors applied, so it is only computed on request.
//!
//! Every step is branch-free per lane: lanes run the same number of sweeps (the maximum), and a
//! lane that has met its own stopping rule receives identity rotations (`c = 1`, `s = 0`),
//! which leave it bitwise unchanged; so every lane is the scalar algorithm on its matrix,
//! whatever its neighbours. Uniform branches on "any lane needs this" skip work, which for one
//! lane (`f64`) is simply the scalar algorithm.

use wsmap_simd::{Lane, LaneF32};

/// Sweep limit. The maximum over 8 lanes averages 5.00 sweeps for Gaussian 6 × 6 and 6 × 7
/// inputs and 4.27 for UR5 task Jacobians (`svd_quick`; 5.64, 5.76 and 5.02 before the
/// quadratic stop, [`FINE`], skipped most checking sweeps); hitting the limit means
/// non-convergence (an error). One UR5 lane alone takes 4.04 on average (95.6% exactly 4,
/// 4.4% 5; 65,536 random configurations): refilling converged lanes with new matrices
/// could save at most 6% of the sweeps, before its own costs.
pub(crate) const MAX_SWEEPS: usize = 40;

/// Pairs of a round processed together (a round has `⌊q/2⌋` pairs; larger rounds are split).
const GROUP: usize = 8;

/// Dimensions and requested outputs of one kernel run (shared by all lanes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Plan {
    /// Rows of `B` (`p ≥ q`).
    pub p: usize,
    /// Columns of `B`.
    pub q: usize,
    /// Compute the `q × q` right factor `P U_W`.
    pub want_rb: bool,
    /// Columns of the left factor `Πᵀ Q [V_W ⊕ I]` to compute: 0, `q` (thin) or `p` (full).
    pub lb_cols: usize,
    /// Stop after a sweep whose rotations were all tiny (see [`FINE`]) instead of confirming
    /// with one more sweep that rotates nothing. The same bits either way (tested); off only
    /// in that test.
    pub quadratic_stop: bool,
}

impl Plan {
    fn lens(&self) -> [usize; 15] {
        let (p, q, c) = (self.p, self.q, self.lb_cols);
        [
            p * q,                                // b
            q,                                    // hv0
            q,                                    // hinv (1/β of each reflector)
            p,                                    // rownorm
            p,                                    // rperm
            q,                                    // cperm
            q,                                    // colnorm
            q * q,                                // w
            if c > 0 { q * q } else { 0 },        // vw
            p * c,                                // x
            q,                                    // s
            1,                                    // scale
            if self.want_rb { q * q } else { 0 }, // rb
            p * c,                                // lb
            if self.want_rb { 2 * q } else { 0 }, // tmp (basis completion)
        ]
    }

    /// Number of lane values the kernel's arena needs.
    pub fn arena_len(&self) -> usize {
        self.lens().iter().sum()
    }

    /// Number of round-robin pairs (`q(q−1)/2`).
    pub fn pair_count(&self) -> usize {
        self.q * self.q.saturating_sub(1) / 2
    }
}

/// The kernel's working set, carved out of one arena.
pub(crate) struct Buffers<'a, V> {
    /// In: `B`, column-major `b[c·p + r]` (unscaled). Out: reflector tails and `R`.
    pub b: &'a mut [V],
    hv0: &'a mut [V],
    hinv: &'a mut [V],
    rownorm: &'a mut [V],
    rperm: &'a mut [V],
    cperm: &'a mut [V],
    colnorm: &'a mut [V],
    w: &'a mut [V],
    vw: &'a mut [V],
    x: &'a mut [V],
    /// Out: singular values, descending.
    pub s: &'a mut [V],
    scale: &'a mut [V],
    /// Out: right factor `P U_W`, row-major `q × q`.
    pub rb: &'a mut [V],
    /// Out: left factor, row-major `p × lb_cols`.
    pub lb: &'a mut [V],
    tmp: &'a mut [V],
}

impl<'a, V: Lane> Buffers<'a, V> {
    /// Splits `arena` (at least [`Plan::arena_len`] long) into the kernel's buffers.
    #[inline(always)]
    pub fn new(plan: &Plan, arena: &'a mut [V]) -> Self {
        let mut rest = arena;
        let mut take = |n: usize| {
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(n);
            rest = tail;
            head
        };
        let l = plan.lens();
        Buffers {
            b: take(l[0]),
            hv0: take(l[1]),
            hinv: take(l[2]),
            rownorm: take(l[3]),
            rperm: take(l[4]),
            cperm: take(l[5]),
            colnorm: take(l[6]),
            w: take(l[7]),
            vw: take(l[8]),
            x: take(l[9]),
            s: take(l[10]),
            scale: take(l[11]),
            rb: take(l[12]),
            lb: take(l[13]),
            tmp: take(l[14]),
        }
    }
}

/// Writes the round-robin ("circle method") schedule for `q` columns into `out`
/// (`q(q−1)/2` pairs, round by round). Pairs within a round are disjoint, so their rotations
/// are independent: instruction-level parallelism for one lane, and the classic parallel
/// Jacobi ordering, which converges like the cyclic one.
pub(crate) fn round_robin(q: usize, out: &mut [[u32; 2]]) {
    let mut idx = 0;
    for round in 0..rounds(q) {
        for k in 0..q.div_ceil(2) {
            if let Some(pair) = rr_pair(q, round, k) {
                out[idx] = pair;
                idx += 1;
            }
        }
    }
}

/// Rounds of the circle method for `q` columns.
const fn rounds(q: usize) -> usize {
    (q + (q & 1)).saturating_sub(1)
}

/// Pair `k` of round `round` for `q` columns (an odd `q` gets a dummy column `q`, whose pair
/// is `None`): column `qe − 1` stays put, the others rotate.
const fn rr_pair(q: usize, round: usize, k: usize) -> Option<[u32; 2]> {
    let qe = q + (q & 1);
    let (i, j) = if k == 0 {
        (round, qe - 1)
    } else {
        ((round + k) % (qe - 1), (round + qe - 1 - k) % (qe - 1))
    };
    if i >= q || j >= q {
        None
    } else if i < j {
        Some([i as u32, j as u32])
    } else {
        Some([j as u32, i as u32])
    }
}

/// Largest `q` with a precomputed schedule.
const TABLE_Q: usize = 12;

/// Schedules for `q ≤ 12`, built at compile time (the scalar backend would otherwise spend a
/// few percent of a 6 × 6 call generating one).
static SCHEDULES: [[[u32; 2]; TABLE_Q * (TABLE_Q - 1) / 2]; TABLE_Q + 1] = {
    let mut t = [[[0u32; 2]; TABLE_Q * (TABLE_Q - 1) / 2]; TABLE_Q + 1];
    let mut q = 0;
    while q <= TABLE_Q {
        let (mut idx, mut round) = (0, 0);
        while round < rounds(q) {
            let mut k = 0;
            while k < q.div_ceil(2) {
                if let Some(pair) = rr_pair(q, round, k) {
                    t[q][idx] = pair;
                    idx += 1;
                }
                k += 1;
            }
            round += 1;
        }
        q += 1;
    }
    t
};

/// The precomputed schedule for `q ≤ 12`.
pub(crate) fn static_schedule(q: usize) -> Option<&'static [[u32; 2]]> {
    (q <= TABLE_Q).then(|| &SCHEDULES[q][..q * q.saturating_sub(1) / 2])
}

/// Dimensions of `B` (`p × q`), either run-time values or compile-time constants. With
/// constants every loop bound is known, so LLVM unrolls the short row loops of the common
/// engine shapes completely.
pub(crate) trait Dims: Copy {
    fn p(self) -> usize;
    fn q(self) -> usize;
}

/// Run-time dimensions.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Dyn(pub usize, pub usize);

impl Dims for Dyn {
    #[inline(always)]
    fn p(self) -> usize {
        self.0
    }
    #[inline(always)]
    fn q(self) -> usize {
        self.1
    }
}

/// Compile-time dimensions.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Fixed<const P: usize, const Q: usize>;

impl<const P: usize, const Q: usize> Dims for Fixed<P, Q> {
    #[inline(always)]
    fn p(self) -> usize {
        P
    }
    #[inline(always)]
    fn q(self) -> usize {
        Q
    }
}

/// Calls `$f::<Fixed<P, Q>>` for the engine's common `B` shapes (6×6 and 6×7 Jacobians give
/// `B` = 6×6 and 7×6; 3×3 and 3×6 positional ones 3×3 and 6×3), `$f::<Dyn>` otherwise.
macro_rules! with_dims {
    ($p:expr, $q:expr, |$d:ident| $body:expr) => {{
        use $crate::jacobi_kernel::{Dyn, Fixed};
        match ($p, $q) {
            (6, 6) => {
                let $d = Fixed::<6, 6>;
                $body
            }
            (7, 6) => {
                let $d = Fixed::<7, 6>;
                $body
            }
            (3, 3) => {
                let $d = Fixed::<3, 3>;
                $body
            }
            (6, 3) => {
                let $d = Fixed::<6, 3>;
                $body
            }
            (p, q) => {
                let $d = Dyn(p, q);
                $body
            }
        }
    }};
}
pub(crate) use with_dims;

/// Kernel failure, mapped to [`crate::SvdError`] by the callers (which know `m × n`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum KernelError {
    NonFinite,
    NoConvergence,
}

/// `2^-e` with `max |b| ∈ [2^e, 2^(e+1))`, clamped to `[2^-1022, 2^1022]` so the factor is a
/// normal number (zero and subnormal maxima get `2^1022`), in every lane at once.
#[inline(always)]
fn pow2_scale<V: Lane>(maxabs: V) -> V {
    let hi = V::splat(f64::from_bits(2045 << 52));
    let sc = maxabs.pow2_recip().max(V::splat(f64::MIN_POSITIVE));
    V::select(sc.gt(hi), hi, sc)
}

/// Runs the kernel on `buf.b`; returns the number of sweeps (maximum over lanes).
#[inline(always)]
pub(crate) fn run<V: Lane, D: Dims>(
    dims: D,
    plan: &Plan,
    pairs: &[[u32; 2]],
    buf: &mut Buffers<'_, V>,
) -> Result<usize, KernelError> {
    let (p, q) = (dims.p(), dims.q());
    debug_assert_eq!((p, q), (plan.p, plan.q));
    debug_assert!(p >= q && q >= 1);
    let zero = V::splat(0.0);
    let one = V::splat(1.0);
    let lanes = V::LANES;

    // 0. Finiteness (x·0 is NaN exactly for ±inf and NaN) and power-of-two scaling.
    {
        // Four chains each, not one through all p·q entries: the maximum is exact in any
        // order, and the poison sum is ±0 unless an entry is ±inf or NaN (then NaN) in any.
        let (mut maxabs, mut poison) = ([zero; 4], [zero; 4]);
        for i in 0..p * q {
            let x = buf.b[i];
            maxabs[i % 4] = maxabs[i % 4].max(x.abs());
            poison[i % 4] = poison[i % 4] + x * zero;
        }
        let maxabs = maxabs[0].max(maxabs[1]).max(maxabs[2].max(maxabs[3]));
        let poison = (poison[0] + poison[1]) + (poison[2] + poison[3]);
        if V::any(V::mask_andnot(zero.eq(zero), poison.eq(zero))) {
            return Err(KernelError::NonFinite);
        }
        let scale = pow2_scale(maxabs);
        for x in buf.b.iter_mut() {
            *x = *x * scale;
        }
        buf.scale[0] = scale;
    }

    // 1. Row sorting by decreasing ∞-norm. Only the leading row of each Householder step
    //    matters (the rest are treated symmetrically), so a partial selection sort of the first
    //    q positions is the full effect.
    for r in 0..p {
        let mut nr = zero;
        for c in 0..q {
            nr = nr.max(buf.b[c * p + r].abs());
        }
        buf.rownorm[r] = nr;
        buf.rperm[r] = V::splat(r as f64);
    }
    for k in 0..q.min(p - 1) {
        let mut best = buf.rownorm[k];
        let mut idx = V::splat(k as f64);
        for r in k + 1..p {
            let m = buf.rownorm[r].gt(best);
            best = V::select(m, buf.rownorm[r], best);
            idx = V::select(m, V::splat(r as f64), idx);
        }
        // Masked swaps (vector blends, no per-lane scalar stores that would stall the next
        // vector load); for one lane this is one plain swap.
        if V::any(idx.gt(V::splat(k as f64))) {
            for r in k + 1..p {
                let m = idx.eq(V::splat(r as f64));
                if V::any(m) {
                    for c in 0..q {
                        swap_masked(buf.b, c * p + k, c * p + r, m);
                    }
                    swap_masked(buf.rownorm, k, r, m);
                    swap_masked(buf.rperm, k, r, m);
                }
            }
        }
    }

    // 2. Householder QR with column pivoting. Trailing column norms are recomputed at every
    //    step (cheap at these sizes, and immune to the cancellation of norm downdating).
    for c in 0..q {
        buf.cperm[c] = V::splat(c as f64);
    }
    for k in 0..q {
        for c in k..q {
            let col = &buf.b[c * p + k..c * p + p];
            let mut acc = zero;
            for &x in col {
                acc = x.mul_add(x, acc);
            }
            buf.colnorm[c] = acc;
        }
        let mut best = buf.colnorm[k];
        let mut idx = V::splat(k as f64);
        for c in k + 1..q {
            let m = buf.colnorm[c].gt(best);
            best = V::select(m, buf.colnorm[c], best);
            idx = V::select(m, V::splat(c as f64), idx);
        }
        if V::any(idx.gt(V::splat(k as f64))) {
            for c in k + 1..q {
                let m = idx.eq(V::splat(c as f64));
                if V::any(m) {
                    for r in 0..p {
                        swap_masked(buf.b, k * p + r, c * p + r, m);
                    }
                    swap_masked(buf.colnorm, k, c, m);
                    swap_masked(buf.cperm, k, c, m);
                }
            }
        }
        if k == p - 1 {
            // A 1-element column: H = I (v = 0) keeps R[k][k] as it is.
            buf.hv0[k] = zero;
            buf.hinv[k] = one;
            continue;
        }
        // H = I − v vᵀ/β with v = x − α e₀, α = −sign(x₀)‖x‖ (no cancellation in v₀), and
        // β = vᵀv/2 = ‖x‖(‖x‖ + |x₀|). A zero column gets v = 0, β = 1: H = I. So does a
        // column whose squared norm is subnormal (entries below 2^-511 of the matrix's
        // largest, itself in [1, 2)): its β would underflow and 1/β overflow, and what it
        // holds is far below any singular value the kernel resolves.
        let x0 = buf.b[k * p + k];
        let nrm = buf.colnorm[k].sqrt();
        let alpha = zero - nrm.copysign(x0);
        let is_zero = V::splat(f64::MIN_POSITIVE).gt(buf.colnorm[k]);
        let alpha = V::select(is_zero, x0, alpha);
        let v0 = V::select(is_zero, zero, x0 - alpha);
        let beta = V::select(is_zero, one, nrm * (nrm + x0.abs()));
        let inv_beta = one / beta;
        let (head, tail) = buf.b.split_at_mut((k + 1) * p);
        let vt = &head[k * p + k + 1..k * p + p];
        for j in 0..q - k - 1 {
            let y = &mut tail[j * p + k..j * p + p];
            let mut dot = v0 * y[0];
            for (&v, &yy) in vt.iter().zip(&y[1..]) {
                dot = v.mul_add(yy, dot);
            }
            let nf = zero - dot * inv_beta;
            y[0] = nf.mul_add(v0, y[0]);
            for (&v, yy) in vt.iter().zip(&mut y[1..]) {
                *yy = nf.mul_add(v, *yy);
            }
        }
        buf.b[k * p + k] = alpha;
        buf.hv0[k] = v0;
        buf.hinv[k] = inv_beta;
    }

    // 3. W = Rᵀ (lower triangular), column-major.
    for c in 0..q {
        for r in 0..q {
            buf.w[c * q + r] = if r >= c { buf.b[r * p + c] } else { zero };
        }
    }
    let accumulate = plan.lb_cols > 0;
    if accumulate {
        for c in 0..q {
            for r in 0..q {
                buf.vw[c * q + r] = if r == c { one } else { zero };
            }
        }
    }

    // 4. One-sided Jacobi sweeps.
    let tol = q as f64 * f64::EPSILON;
    let tol2 = V::splat(tol * tol);
    let mut sweeps = 0;
    let mut converged = false;
    // Pairs of one round are disjoint: their dots, rotation parameters and updates are
    // computed phase by phase across the round (a const-sized group, so the per-pair values
    // stay in registers), and the long dependency chains (dot, sqrt, division) of different
    // pairs overlap instead of running back to back.
    let per_round = (q / 2).max(1);
    let ctx = SweepCtx {
        q,
        tol2,
        accumulate,
    };
    // Lanes still sweeping. Each lane stops where the scalar algorithm would, after a sweep
    // without rotations or (quadratic stop) with tiny ones only, and gets identity rotations
    // from then on: a converged lane swept again could still rotate where rounding puts a
    // computed γ just above the threshold, and its bits would depend on its neighbours.
    let mut active = zero.eq(zero);
    while sweeps < MAX_SWEEPS {
        sweeps += 1;
        let mut rotated = V::mask_none();
        let mut fine = if plan.quadratic_stop {
            active
        } else {
            V::mask_none()
        };
        for round in pairs.chunks(per_round) {
            for group in round.chunks(GROUP) {
                let (r, f) = match group.len() {
                    1 => ctx.step::<1>(buf.w, buf.vw, group, active, fine),
                    2 => ctx.step::<2>(buf.w, buf.vw, group, active, fine),
                    3 => ctx.step::<3>(buf.w, buf.vw, group, active, fine),
                    4 => ctx.step::<4>(buf.w, buf.vw, group, active, fine),
                    5 => ctx.step::<5>(buf.w, buf.vw, group, active, fine),
                    6 => ctx.step::<6>(buf.w, buf.vw, group, active, fine),
                    7 => ctx.step::<7>(buf.w, buf.vw, group, active, fine),
                    _ => ctx.step::<8>(buf.w, buf.vw, group, active, fine),
                };
                rotated = V::mask_or(rotated, r);
                fine = f;
            }
        }
        active = V::mask_andnot(V::mask_and(active, rotated), fine);
        if !V::any(active) {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(KernelError::NoConvergence);
    }

    // 5. σ = column norms, sorted descending by a bubble network (stable for ties, so equal
    //    values keep their order in every lane alike).
    for c in 0..q {
        let mut acc = zero;
        for &x in &buf.w[c * q..c * q + q] {
            acc = x.mul_add(x, acc);
        }
        buf.s[c] = acc.sqrt();
    }
    for pass in 0..q.saturating_sub(1) {
        for j in 0..q - 1 - pass {
            let m = buf.s[j + 1].gt(buf.s[j]);
            if !V::any(m) {
                continue;
            }
            swap_masked(buf.s, j, j + 1, m);
            // The columns only matter for the factors (singular values alone are the common
            // case; its sort is then 2 blends per comparison instead of 2 + 2q).
            if plan.want_rb {
                swap_cols_masked(buf.w, q, j, m);
            }
            if accumulate {
                swap_cols_masked(buf.vw, q, j, m);
            }
        }
    }

    // 6. Right factor P U_W: normalised columns, completed where σ = 0, rows permuted back.
    if plan.want_rb {
        let mut any_zero = false;
        for c in 0..q {
            let sc = buf.s[c];
            let pos = sc.gt(zero);
            any_zero |= V::any(sc.eq(zero));
            let inv = V::select(pos, one / sc, zero);
            for x in &mut buf.w[c * q..c * q + q] {
                *x = *x * inv;
            }
        }
        if any_zero {
            complete_basis(buf.w, buf.s, buf.tmp, q);
        }
        if lanes == 1 {
            for k in 0..q {
                let r = buf.cperm[k].lane0() as usize;
                for j in 0..q {
                    buf.rb[r * q + j] = buf.w[j * q + k];
                }
            }
        } else {
            // Masked gather: row r of P U_W is row k of U_W where cperm[k] = r (built in a
            // register, not by masked updates of the destination).
            for r in 0..q {
                let rv = V::splat(r as f64);
                for j in 0..q {
                    let mut acc = zero;
                    for k in 0..q {
                        acc = V::select(buf.cperm[k].eq(rv), buf.w[j * q + k], acc);
                    }
                    buf.rb[r * q + j] = acc;
                }
            }
        }
    }

    // 7. Left factor Πᵀ Q [V_W ⊕ I]: reflectors applied in reverse order, rows permuted back.
    let c_cols = plan.lb_cols;
    if c_cols > 0 {
        for j in 0..c_cols {
            for r in 0..p {
                buf.x[j * p + r] = if j < q && r < q {
                    buf.vw[j * q + r]
                } else if r == j {
                    one
                } else {
                    zero
                };
            }
        }
        for k in (0..q.min(p - 1)).rev() {
            let v0 = buf.hv0[k];
            let inv_beta = buf.hinv[k];
            let vt = &buf.b[k * p + k + 1..k * p + p];
            for j in 0..c_cols {
                let y = &mut buf.x[j * p + k..j * p + p];
                let mut dot = v0 * y[0];
                for (&v, &yy) in vt.iter().zip(&y[1..]) {
                    dot = dot + v * yy;
                }
                let f = dot * inv_beta;
                y[0] = y[0] - f * v0;
                for (&v, yy) in vt.iter().zip(&mut y[1..]) {
                    *yy = *yy - f * v;
                }
            }
        }
        if lanes == 1 {
            for r in 0..p {
                let dst = buf.rperm[r].lane0() as usize;
                for j in 0..c_cols {
                    buf.lb[dst * c_cols + j] = buf.x[j * p + r];
                }
            }
        } else {
            // Masked gather: row d of the result is row r of X where rperm[r] = d.
            for d in 0..p {
                let dv = V::splat(d as f64);
                for j in 0..c_cols {
                    let mut acc = zero;
                    for r in 0..p {
                        acc = V::select(buf.rperm[r].eq(dv), buf.x[j * p + r], acc);
                    }
                    buf.lb[d * c_cols + j] = acc;
                }
            }
        }
    }

    // 8. Undo the scaling (exact: a power of two).
    let scale = buf.scale[0];
    for x in buf.s.iter_mut() {
        *x = *x / scale;
    }
    Ok(sweeps)
}

/// Loop-invariant parameters of the Jacobi sweeps.
#[derive(Clone, Copy)]
struct SweepCtx<V> {
    q: usize,
    tol2: V,
    accumulate: bool,
}

/// A sweep whose every rotation (every pair, every lane) had `|γ| ≤ FINE·√(αβ)` and sine
/// `|s| ≤ 2·FINE` is the last one that rotates: a later rotation of columns `(i, k)` changes
/// another pair's `γ_ij` by `s·γ_kj`, which relative to `√(α_i α_j)` is at most
/// `|s|·√(max(α_i, α_k)/min(α_i, α_k))·FINE ≤ 2√2·FINE²` (for column norms apart by more
/// than √2, |s| ≈ |t| ≤ |γ_ik|/|α_k − α_i| gives the bound; closer ones have |s| ≤ 2·FINE), and
/// each pair meets at most `2(q − 2)` later rotations in a sweep: `2(q − 2)·2√2·FINE² <
/// 0.36·q·ε`, under the stopping threshold `q·ε` with room for rounding. So the checking
/// sweep, which would rotate nothing, is skipped (Drmač's `dgesvj` stops on a test of the same
/// kind).
const FINE: f64 = 1.0 / (1u64 << 28) as f64;

/// Approximate Jacobi rotation for `τ`, `2γ` of moderate size (`|2γ|² ≥ 2^-100` where it
/// matters), in single precision (correctly rounded IEEE operations, so the same in every lane
/// type): `(e/h, sign(τ)·2γ/h)` with `d = √(τ² + 4γ²)`, `e = d + |τ|`, `h = √(2de)`, widened
/// back to `f64` (relative error a few `f32` ulps).
#[inline(always)]
fn rot_f32<V: Lane>(tau: V, g2: V) -> (V, V) {
    let (t, g) = (tau.to_f32(), g2.to_f32());
    let d = (t * t + g * g).sqrt();
    let e = d + t.abs();
    let r = V::F32::splat(1.0) / ((d + d) * e).sqrt();
    let sg = V::F32::splat(1.0).copysign(t);
    (V::from_f32(e * r), V::from_f32(sg * g * r))
}

/// Below this `|u| = |2γ/τ|` the rotation comes from a short series (one division, no square root).
const SMALL_ANGLE: f64 = 1.0 / 16.0;

/// `t/(u/2) = 2(√(1 + v) − 1)/v` in powers of `v = u²`, up to `v⁶` (`|u| < 1/16`: the next
/// term is below 2⁻⁵⁴).
const TAN_SERIES: [f64; 7] = [
    1.0,
    -0.25,
    0.125,
    -5.0 / 64.0,
    7.0 / 128.0,
    -21.0 / 512.0,
    33.0 / 1024.0,
];

/// `1/√(1 + x)` in powers of `x = t²`, up to `x⁵` (`|t| < 1/32`: the next term is below 2⁻⁵⁴).
const COS_SERIES: [f64; 6] = [1.0, -0.5, 0.375, -5.0 / 16.0, 35.0 / 128.0, -63.0 / 256.0];

/// `Σ coef[k]·xᵏ` by Horner's rule.
#[inline(always)]
fn horner<V: Lane, const N: usize>(x: V, coef: &[f64; N]) -> V {
    let mut acc = V::splat(coef[N - 1]);
    for &k in coef[..N - 1].iter().rev() {
        acc = acc.mul_add(x, V::splat(k));
    }
    acc
}

impl<V: Lane> SweepCtx<V> {
    /// One group of `G` disjoint pairs: dots, stopping test, rotation parameters, updates, in
    /// the `active` lanes only. Returns the lanes that rotated and, of the lanes in `fine`
    /// (every rotation of theirs in the sweep so far was tiny), those whose rotations in this
    /// group were too (see [`FINE`]).
    #[inline(always)]
    fn step<const G: usize>(
        &self,
        w: &mut [V],
        vw: &mut [V],
        group: &[[u32; 2]],
        active: V::Mask,
        mut fine: V::Mask,
    ) -> (V::Mask, V::Mask) {
        let q = self.q;
        let zero = V::splat(0.0);
        let one = V::splat(1.0);
        let tol2 = self.tol2;
        let group: &[[u32; 2]; G] = group.try_into().expect("group of G pairs");
        // Plain loops over const-sized arrays, not `array::from_fn`: its closures are not
        // `inline(always)` and, left as calls, would lose the caller's target features.
        let mut abg = [(zero, zero, zero); G];
        for (t, slot) in abg.iter_mut().enumerate() {
            let [i, j] = group[t];
            let (i, j) = (i as usize, j as usize);
            let wi = &w[i * q..i * q + q];
            let wj = &w[j * q..j * q + q];
            let (mut a, mut b, mut g) = (zero, zero, zero);
            for (&x, &y) in wi.iter().zip(wj) {
                a = x.mul_add(x, a);
                b = y.mul_add(y, b);
                g = x.mul_add(y, g);
            }
            *slot = (a, b, g);
        }
        let mut masks = [V::mask_none(); G];
        for (m, &(a, b, g)) in masks.iter_mut().zip(&abg) {
            *m = V::mask_and((g * g).gt(tol2 * a * b), active);
        }
        let mut rotated = V::mask_none();
        for &m in &masks {
            rotated = V::mask_or(rotated, m);
        }
        if !V::any(rotated) {
            return (rotated, fine);
        }
        // Rotation zeroing the (i, j) entry of the Gram matrix: t = tan θ is the smaller root
        // of t² + 2ζt − 1 = 0, ζ = τ/(2γ), τ = β − α; with u = 2γ/τ, t = u/(1 + √(1 + u²)).
        // Inactive lanes get c = 1, s = 0: an exact identity.
        let mut cs = [(one, zero); G];
        for t in 0..G {
            let (a, b, g) = abg[t];
            let m = masks[t];
            let tau = b - a;
            let g2 = g + g;
            // Small angles (|u| < SMALL_ANGLE, most rotations after the first sweeps): t and
            // c = 1/√(1 + t²) from their series, truncated below ε, with one division and no
            // square root; c² + s² = c²(1 + t²) = 1 to rounding.
            let small = V::mask_and(m, (V::splat(SMALL_ANGLE) * tau.abs()).gt(g2.abs()));
            let (mut c, mut s) = (one, zero);
            if V::any(small) {
                let u = g2 / tau;
                let tt = u * V::splat(0.5) * horner(u * u, &TAN_SERIES);
                let cc = horner(tt * tt, &COS_SERIES);
                c = V::select(small, cc, c);
                s = V::select(small, cc * tt, s);
            }
            // General angles: with d = √(τ² + 4γ²), e = d + |τ|, h = √(2de): c = e/h and
            // s = sign(τ)·2γ/h. No division by γ or τ, and active lanes have 4γ² > 0, so h > 0.
            // The angle need not be exact (a slightly-off rotation leaves a tiny γ' that the
            // following sweeps remove; their small angles are exact), only the rotation exactly
            // orthogonal: (c₀, s₀) come from single precision (the two square roots and the
            // division at a fraction of the double-precision cost, which had made the divider
            // the bottleneck; the same in every lane type), then c₀² + s₀² = 1 + δ, |δ| ≲ 1e-6,
            // is fixed in double precision by 1/√(1 + δ) = 1 − δ/2 + 3δ²/8 (+ O(δ³) ≪ ε).
            //
            // Range: τ and 2γ are scaled by a power of two that puts max(α, β) in [1, 2), so
            // |τ|, |2γ| < 4. A big-angle lane has |2γ| ≥ |τ|/16, and it rotates at all only if
            // |γ| > q·ε·√(αβ); either way (2γ)² stays far above the single-precision underflow
            // threshold, and d, e, h are normal.
            let big = V::mask_andnot(m, small);
            if V::any(fine) {
                // Tiny: |γ| ≤ FINE·√(αβ) and |s| ≤ 2·FINE (big angles never are).
                let f2 = V::splat(FINE * FINE);
                let coarse = V::mask_or((g * g).gt(f2 * a * b), (s * s).gt(V::splat(4.0) * f2));
                fine = V::mask_andnot(fine, V::mask_or(big, V::mask_and(small, coarse)));
            }
            if V::any(big) {
                let sc = a.max(b).pow2_recip();
                let (c0, s0) = rot_f32(tau * sc, g2 * sc);
                let dl = c0 * c0 + s0 * s0 - one;
                let r = one - dl * V::splat(0.5) + dl * dl * V::splat(0.375);
                c = V::select(big, c0 * r, c);
                s = V::select(big, s0 * r, s);
            }
            cs[t] = (c, s);
        }
        for t in 0..G {
            if !V::any(masks[t]) {
                continue;
            }
            let (c, s) = cs[t];
            let [i, j] = group[t];
            let (i, j) = (i as usize, j as usize);
            rotate(w, q, i, j, c, s);
            if self.accumulate {
                rotate(vw, q, i, j, c, s);
            }
        }
        (rotated, fine)
    }
}

/// Applies the plane rotation `[xᵢ xⱼ] ← [c·xᵢ − s·xⱼ, s·xᵢ + c·xⱼ]` to columns `i < j` (length
/// `q`, column-major).
#[inline(always)]
fn rotate<V: Lane>(a: &mut [V], q: usize, i: usize, j: usize, c: V, s: V) {
    let (lo, hi) = a.split_at_mut(j * q);
    for (x, y) in lo[i * q..i * q + q].iter_mut().zip(hi[..q].iter_mut()) {
        let (xv, yv) = (*x, *y);
        *x = c.mul_sub(xv, s * yv);
        *y = s.mul_add(xv, c * yv);
    }
}

/// Placed between the loads and the stores of a masked update: LLVM would otherwise turn
/// `*p = select(m, x, *p)` into a masked store (`vmaskmovpd` on AVX2), slow on AMD cores and
/// not forwarded to the next load of `*p`. A compiler-only fence: it emits no instruction.
#[inline(always)]
fn keep_stores_plain() {
    std::sync::atomic::compiler_fence(std::sync::atomic::Ordering::SeqCst);
}

/// Swaps `a[i]` and `a[j]` in the lanes selected by `m`.
#[inline(always)]
fn swap_masked<V: Lane>(a: &mut [V], i: usize, j: usize, m: V::Mask) {
    let (x, y) = (a[i], a[j]);
    keep_stores_plain();
    a[i] = V::select(m, y, x);
    a[j] = V::select(m, x, y);
}

/// Swaps columns `j` and `j + 1` (length `q`, column-major) in the lanes selected by `m`.
#[inline(always)]
fn swap_cols_masked<V: Lane>(a: &mut [V], q: usize, j: usize, m: V::Mask) {
    let (lo, hi) = a.split_at_mut((j + 1) * q);
    for (x, y) in lo[j * q..].iter_mut().zip(hi[..q].iter_mut()) {
        let (xv, yv) = (*x, *y);
        keep_stores_plain();
        *x = V::select(m, yv, xv);
        *y = V::select(m, xv, yv);
    }
}

/// Replaces the columns of `u` (column-major `q × q`) whose `σ` is zero by unit vectors
/// orthogonal to the columns before them. Zero σ sort last, so in every lane the earlier
/// columns are already orthonormal. Per column, each candidate `e_k` is orthogonalised twice
/// (classical Gram–Schmidt, repeated) and the longest residual is kept: at least one has norm
/// ≥ √((q − c)/q), so normalising it is safe.
#[inline(always)]
fn complete_basis<V: Lane>(u: &mut [V], s: &[V], tmp: &mut [V], q: usize) {
    let zero = V::splat(0.0);
    let one = V::splat(1.0);
    let (cand, best) = tmp.split_at_mut(q);
    for c in 0..q {
        let need = s[c].eq(zero);
        if !V::any(need) {
            continue;
        }
        let mut best_n2 = V::splat(-1.0);
        for k in 0..q {
            for (r, x) in cand.iter_mut().enumerate() {
                *x = if r == k { one } else { zero };
            }
            for _ in 0..2 {
                for i in 0..c {
                    let ui = &u[i * q..i * q + q];
                    let mut d = zero;
                    for (&a, &b) in ui.iter().zip(cand.iter()) {
                        d = d + a * b;
                    }
                    for (x, &a) in cand.iter_mut().zip(ui) {
                        *x = *x - d * a;
                    }
                }
            }
            let mut n2 = zero;
            for &x in cand.iter() {
                n2 = n2 + x * x;
            }
            let m = n2.gt(best_n2);
            best_n2 = V::select(m, n2, best_n2);
            for (b, &x) in best.iter_mut().zip(cand.iter()) {
                let old = *b;
                keep_stores_plain();
                *b = V::select(m, x, old);
            }
        }
        let inv = one / best_n2.sqrt();
        for (x, &b) in u[c * q..c * q + q].iter_mut().zip(best.iter()) {
            let old = *x;
            keep_stores_plain();
            *x = V::select(need, b * inv, old);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vectors;
    // A dev-dependency on the harness crate, which depends on this one: its test matrices
    // are plain faer matrices, so the two builds of wsmap-svd never meet.
    use wsmap_svd_bench::harness::{Family, Rng};

    /// Singular values from the `f64` kernel with or without the quadratic stop, and sweeps.
    fn kernel_sigma(a: &faer::Mat<f64>, quadratic_stop: bool) -> (Vec<u64>, usize) {
        let (m, n) = a.shape();
        let (mut plan, tall) = crate::jacobi::plan(m, n, Vectors::None, Vectors::None);
        plan.quadratic_stop = quadratic_stop;
        let mut arena = vec![0.0; plan.arena_len()];
        let mut pairs = vec![[0u32; 2]; plan.pair_count()];
        round_robin(plan.q, &mut pairs);
        let mut buf = Buffers::new(&plan, &mut arena);
        let p = plan.p;
        for c in 0..plan.q {
            for r in 0..p {
                buf.b[c * p + r] = if tall { a[(r, c)] } else { a[(c, r)] };
            }
        }
        let sweeps = run::<f64, Dyn>(Dyn(p, plan.q), &plan, &pairs, &mut buf).unwrap();
        (buf.s.iter().map(|x| x.to_bits()).collect(), sweeps)
    }

    #[test]
    fn quadratic_stop_gives_the_same_bits_without_the_checking_sweep() {
        let mut rng = Rng::new(0x0DD5);
        let (mut all_saved, mut all_total) = (0, 0);
        for family in Family::GENERATED {
            let (mut saved, mut total) = (0, 0);
            for (m, n) in [(3, 3), (6, 6), (6, 7), (7, 6), (3, 6), (6, 12), (12, 12)] {
                for _ in 0..150 {
                    let a = family.generate(&mut rng, m, n);
                    let (s1, k1) = kernel_sigma(&a, true);
                    let (s0, k0) = kernel_sigma(&a, false);
                    assert_eq!(s1, s0, "{} {m}x{n}: {a:?}", family.name());
                    assert!(k1 <= k0);
                    saved += k0 - k1;
                    total += 1;
                }
            }
            eprintln!(
                "{}: {saved} sweeps saved over {total} matrices",
                family.name()
            );
            all_saved += saved;
            all_total += total;
        }
        // One lane alone ends a sweep sooner for about a third of these (34% when written).
        assert!(4 * all_saved > all_total, "{all_saved} of {all_total}");
    }

    #[test]
    fn round_robin_covers_every_pair_once_in_disjoint_rounds() {
        for q in 0..=17usize {
            let count = q * q.saturating_sub(1) / 2;
            let mut pairs = vec![[0u32; 2]; count];
            round_robin(q, &mut pairs);
            if let Some(table) = static_schedule(q) {
                assert_eq!(table, &pairs[..], "q = {q}");
            }
            let mut seen = vec![false; q * q];
            for &[i, j] in &pairs {
                let (i, j) = (i as usize, j as usize);
                assert!(i < j && j < q, "q = {q}: ({i}, {j})");
                assert!(!seen[i * q + j], "q = {q}: ({i}, {j}) twice");
                seen[i * q + j] = true;
            }
            for round in pairs.chunks((q / 2).max(1)) {
                let mut used = vec![false; q];
                for &[i, j] in round {
                    assert!(
                        !used[i as usize] && !used[j as usize],
                        "q = {q}: round {round:?}"
                    );
                    used[i as usize] = true;
                    used[j as usize] = true;
                }
            }
        }
    }

    #[test]
    fn small_angle_series_give_the_exact_orthogonal_rotation() {
        // t = u/(1 + √(1 + u²)) and c = 1/√(1 + t²) in closed form (both well conditioned
        // here) against the series, over |u| < SMALL_ANGLE up to the threshold itself.
        for k in 0..=4000 {
            let u = SMALL_ANGLE * (k as f64 / 4000.0) * if k % 2 == 0 { 1.0 } else { -1.0 };
            let t = u * 0.5 * horner(u * u, &TAN_SERIES);
            let c = horner(t * t, &COS_SERIES);
            let t_ref = u / (1.0 + (1.0 + u * u).sqrt());
            let c_ref = 1.0 / (1.0 + t_ref * t_ref).sqrt();
            assert!(
                (t - t_ref).abs() <= 4.0 * f64::EPSILON * t_ref.abs(),
                "u = {u}"
            );
            assert!((c - c_ref).abs() <= 2.0 * f64::EPSILON, "u = {u}");
            let s = c * t;
            assert!((c * c + s * s - 1.0).abs() <= 4.0 * f64::EPSILON, "u = {u}");
        }
    }

    #[test]
    fn pow2_scale_is_exact_and_normal() {
        // The exponent-field arithmetic against the exponent, clamped, in integers.
        let reference = |x: f64| {
            let biased = ((x.to_bits() >> 52) & 0x7ff) as i64;
            let e = (biased - 1023).clamp(-1022, 1022);
            f64::from_bits(((1023 - e) as u64) << 52)
        };
        let mut xs = vec![
            1.0,
            1.5,
            3.9,
            1e-300,
            1e300,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::MIN_POSITIVE * 2.0,
            f64::MAX / 2.0,
            5e-324,
            0.0,
        ];
        xs.extend((-1074..=1023).map(|e| 2f64.powi(e) * 1.75));
        for x in xs {
            let s = pow2_scale(x);
            assert_eq!(s.to_bits(), reference(x).to_bits(), "{x:e}");
            assert!(s.is_normal(), "{x}: {s}");
            assert_eq!(s.to_bits() & ((1 << 52) - 1), 0, "{x}: not a power of two");
            if (1e-300..=1e300).contains(&x) {
                assert!((1.0..2.0).contains(&(x * s)), "{x}: {}", x * s);
            }
        }
    }
}
