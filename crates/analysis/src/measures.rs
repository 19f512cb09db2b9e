//! Scalar measures of one velocity ellipsoid.

use wsmap_mechanism::PositionLimit;
use wsmap_simd::Arch;

/// The per-configuration scalar measures, in the one order every output uses: a chunk's
/// measure columns, `wsmap eval`'s columns and the MCAP configuration messages' fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Measure {
    /// Yoshikawa's w = Π σ_i.
    Yoshikawa,
    /// 1/κ = σ_m/σ_1.
    InvCondition,
    /// σ_m.
    SigmaMin,
    /// σ_1.
    SigmaMax,
    /// κ = σ_1/σ_m.
    Condition,
    /// Geometric over arithmetic mean of the σ_i.
    Isotropy,
    /// Joint-limit penalty P.
    Penalty,
    /// P · w.
    Penalized,
}

impl Measure {
    /// Number of measures.
    pub const COUNT: usize = 8;
    /// Every measure, in output order (`m as usize` is its position).
    pub const ALL: [Measure; Self::COUNT] = [
        Self::Yoshikawa,
        Self::InvCondition,
        Self::SigmaMin,
        Self::SigmaMax,
        Self::Condition,
        Self::Isotropy,
        Self::Penalty,
        Self::Penalized,
    ];
    /// The names of [`Measure::ALL`], in the same order.
    pub const NAMES: [&'static str; Self::COUNT] = {
        let mut names = [""; Self::COUNT];
        let mut i = 0;
        while i < Self::COUNT {
            names[i] = Self::ALL[i].name();
            i += 1;
        }
        names
    };

    /// Column / field name (snake case, as in CSV headers and MCAP schemas).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Yoshikawa => "yoshikawa",
            Self::InvCondition => "inv_condition",
            Self::SigmaMin => "sigma_min",
            Self::SigmaMax => "sigma_max",
            Self::Condition => "condition",
            Self::Isotropy => "isotropy",
            Self::Penalty => "penalty",
            Self::Penalized => "penalized",
        }
    }

    /// The measure called `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// Measures from σ_1 ≥ … ≥ σ_m (`inf` first for unbounded directions); fields in
/// [`Measure::ALL`] order.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measures {
    /// Yoshikawa's w = Π σ_i (∞ when unbounded).
    pub yoshikawa: f64,
    /// 1/κ (0 at singular and unstable configurations).
    pub inv_condition: f64,
    pub sigma_min: f64,
    pub sigma_max: f64,
    /// κ = σ_1/σ_m.
    pub condition: f64,
    /// Geometric mean over arithmetic mean of the σ_i: 1 iff isotropic, 0 when degenerate.
    pub isotropy: f64,
    /// Joint-limit penalty P ∈ [0, 1] (1 without limits).
    pub penalty: f64,
    /// P · w.
    pub penalized: f64,
}

impl Measures {
    /// The value of measure `m`.
    pub fn get(&self, m: Measure) -> f64 {
        match m {
            Measure::Yoshikawa => self.yoshikawa,
            Measure::InvCondition => self.inv_condition,
            Measure::SigmaMin => self.sigma_min,
            Measure::SigmaMax => self.sigma_max,
            Measure::Condition => self.condition,
            Measure::Isotropy => self.isotropy,
            Measure::Penalty => self.penalty,
            Measure::Penalized => self.penalized,
        }
    }

    /// All values, in [`Measure::ALL`] order.
    pub fn values(&self) -> [f64; Measure::COUNT] {
        Measure::ALL.map(|m| self.get(m))
    }
}

/// Π s_i of positive finite values without spurious overflow or underflow: the exponents are
/// summed apart, so only a product beyond f64's range becomes ∞ (or 0).
fn product(s: &[f64]) -> f64 {
    let direct: f64 = s.iter().product();
    if direct.is_normal() {
        return direct;
    }
    let (mut mant, mut exp) = (1.0f64, 0i32);
    for &x in s {
        let e = crate::scale::exponent(x);
        mant *= crate::scale::ldexp(x, -e);
        exp += e;
        // mant stays in [1, 2^6) for m ≤ 6 factors of [1, 2); renormalise anyway.
        let me = crate::scale::exponent(mant);
        mant = crate::scale::ldexp(mant, -me);
        exp += me;
    }
    crate::scale::ldexp(mant, exp)
}

impl Measures {
    pub fn from_sigma(s: &[f64], penalty: f64) -> Self {
        let m = s.len();
        if m == 0 {
            return Self {
                penalty,
                ..Self::default()
            };
        }
        let (smax, smin) = (s[0], s[m - 1]);
        let unbounded = smax.is_infinite();
        let yoshikawa = if unbounded {
            f64::INFINITY
        } else if smin == 0.0 {
            0.0
        } else {
            product(s)
        };
        let inv_condition = if unbounded || smax == 0.0 {
            0.0
        } else {
            smin / smax
        };
        let condition = if inv_condition == 0.0 {
            f64::INFINITY
        } else {
            smax / smin
        };
        let isotropy = if unbounded || smin == 0.0 {
            0.0
        } else {
            let sum = s.iter().sum::<f64>();
            let mean = if sum.is_finite() {
                sum / m as f64
            } else {
                // The sum overflowed; the mean itself is in range.
                s.iter().map(|&x| x / m as f64).sum::<f64>()
            };
            // Π (σ_i/mean) ∈ (0, 1] cannot overflow; its m-th root by sqrt/cbrt is ~10× cheaper
            // than m logarithms. Only a product that underflows takes the logarithms.
            let inv = 1.0 / mean;
            let p: f64 = s.iter().map(|&x| x * inv).product();
            let root = match m {
                _ if p < f64::MIN_POSITIVE => None,
                1 => Some(p),
                2 => Some(p.sqrt()),
                3 => Some(cbrt_normal(p)),
                4 => Some(p.sqrt().sqrt()),
                6 => Some(cbrt_normal(p.sqrt())),
                _ => None,
            };
            root.unwrap_or_else(|| (s.iter().map(|x| (x * inv).ln()).sum::<f64>() / m as f64).exp())
                .min(1.0)
        };
        let penalized = if penalty == 0.0 {
            0.0
        } else {
            penalty * yoshikawa
        };
        Self {
            yoshikawa,
            condition,
            inv_condition,
            sigma_min: smin,
            sigma_max: smax,
            isotropy,
            penalty,
            penalized,
        }
    }
}

/// Lanes of [`Measures::from_sigma_lanes`].
pub const MEASURE_LANES: usize = 8;

/// [`Measures`] of up to [`MEASURE_LANES`] configurations, one array per field (structure of
/// arrays): what a chunk's measure columns take with a few whole-array copies.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeasureLanes {
    pub yoshikawa: [f64; MEASURE_LANES],
    pub inv_condition: [f64; MEASURE_LANES],
    pub sigma_min: [f64; MEASURE_LANES],
    pub sigma_max: [f64; MEASURE_LANES],
    pub condition: [f64; MEASURE_LANES],
    pub isotropy: [f64; MEASURE_LANES],
    pub penalty: [f64; MEASURE_LANES],
    pub penalized: [f64; MEASURE_LANES],
}

impl MeasureLanes {
    /// Measure `m` of every lane.
    pub fn column(&self, m: Measure) -> &[f64; MEASURE_LANES] {
        match m {
            Measure::Yoshikawa => &self.yoshikawa,
            Measure::InvCondition => &self.inv_condition,
            Measure::SigmaMin => &self.sigma_min,
            Measure::SigmaMax => &self.sigma_max,
            Measure::Condition => &self.condition,
            Measure::Isotropy => &self.isotropy,
            Measure::Penalty => &self.penalty,
            Measure::Penalized => &self.penalized,
        }
    }

    /// Lane `l` as one [`Measures`].
    pub fn lane(&self, l: usize) -> Measures {
        Measures {
            yoshikawa: self.yoshikawa[l],
            condition: self.condition[l],
            inv_condition: self.inv_condition[l],
            sigma_min: self.sigma_min[l],
            sigma_max: self.sigma_max[l],
            isotropy: self.isotropy[l],
            penalty: self.penalty[l],
            penalized: self.penalized[l],
        }
    }

    fn set_lane(&mut self, l: usize, m: &Measures) {
        self.yoshikawa[l] = m.yoshikawa;
        self.condition[l] = m.condition;
        self.inv_condition[l] = m.inv_condition;
        self.sigma_min[l] = m.sigma_min;
        self.sigma_max[l] = m.sigma_max;
        self.isotropy[l] = m.isotropy;
        self.penalty[l] = m.penalty;
        self.penalized[l] = m.penalized;
    }
}

impl Measures {
    /// [`Measures::from_sigma`] for up to [`MEASURE_LANES`] configurations at once, from
    /// structure-of-arrays singular values (`σ_i` of lane `l` at `s[i·stride + l]`, `m` per
    /// lane, descending): lanes `0..n` of `out` (the others get unspecified values). The same
    /// operations per lane in the same order, written as loops across lanes so they vectorise
    /// (divisions, square roots and the cube root become a few vector instructions per batch),
    /// so the same bits; lanes off the common path (a zero or infinite σ, a product that
    /// underflows, a dimension without a root shortcut) are recomputed by
    /// [`Measures::from_sigma`].
    ///
    /// Compiled for `arch` (8 lanes per instruction with AVX-512, 4 with AVX2, instead of
    /// SSE2's 2). Plain IEEE operations only (Rust contracts nothing into FMAs), so every path
    /// gives the same bits. (This gained from wide vectors only once its output became
    /// structure-of-arrays: writing one `Measures` per lane had stalled on store forwarding.)
    pub fn from_sigma_lanes(
        arch: Arch,
        s: &[f64],
        stride: usize,
        m: usize,
        n: usize,
        penalty: &[f64],
        out: &mut MeasureLanes,
    ) {
        assert!(
            n <= MEASURE_LANES && penalty.len() >= n && (m == 0 || s.len() >= (m - 1) * stride + n)
        );
        arch.vectorize(
            #[inline(always)]
            || from_sigma_lanes_body(s, stride, m, n, penalty, out),
        )
    }
}

/// The body of [`Measures::from_sigma_lanes`] (inlined into its instruction-set variants).
#[inline(always)]
fn from_sigma_lanes_body(
    s: &[f64],
    stride: usize,
    m: usize,
    n: usize,
    penalty: &[f64],
    out: &mut MeasureLanes,
) {
    const L: usize = MEASURE_LANES;
    let column = |l: usize, col: &mut [f64]| {
        for (i, c) in col.iter_mut().enumerate() {
            *c = s[i * stride + l];
        }
    };
    if m == 0 || !matches!(m, 1 | 2 | 3 | 4 | 6) {
        let mut col = [0.0; 64];
        for (l, &pen) in penalty[..n].iter().enumerate() {
            column(l, &mut col[..m]);
            out.set_lane(l, &Measures::from_sigma(&col[..m], pen));
        }
        return;
    }
    let lane = |i: usize| -> [f64; L] {
        let mut v = [1.0; L];
        let row = &s[i * stride..];
        if row.len() >= L {
            // Whole rows (lanes ≥ n are ignored): a fixed-size copy, not a memmove call.
            v.copy_from_slice(&row[..L]);
        } else {
            v[..n].copy_from_slice(&row[..n]);
        }
        v
    };
    let (smax, smin) = (lane(0), lane(m - 1));
    let (mut w, mut sum) = ([1.0; L], [0.0; L]);
    for i in 0..m {
        let x = lane(i);
        for l in 0..L {
            w[l] *= x[l];
            sum[l] += x[l];
        }
    }
    let mut inv = [0.0; L];
    for l in 0..L {
        inv[l] = 1.0 / (sum[l] / m as f64);
    }
    let mut p = [1.0; L];
    for i in 0..m {
        let x = lane(i);
        for l in 0..L {
            p[l] *= x[l] * inv[l];
        }
    }
    let mut pen = [0.0; L];
    pen[..n].copy_from_slice(&penalty[..n]);
    let mut common = [false; L];
    // Out-of-domain lanes are recomputed below; keep the root's input in range.
    let mut root = [1.0; L];
    for l in 0..L {
        root[l] = if p[l] >= f64::MIN_POSITIVE { p[l] } else { 1.0 };
    }
    // One loop per dimension, so that each vectorises.
    match m {
        1 => {}
        2 => root.iter_mut().for_each(|x| *x = x.sqrt()),
        3 => root.iter_mut().for_each(|x| *x = cbrt_normal(*x)),
        4 => root.iter_mut().for_each(|x| *x = x.sqrt().sqrt()),
        _ => root.iter_mut().for_each(|x| *x = cbrt_normal(x.sqrt())),
    }
    for l in 0..L {
        out.isotropy[l] = root[l].min(1.0);
        common[l] = smin[l] > 0.0
            && smax[l].is_finite()
            && p[l] >= f64::MIN_POSITIVE
            && w[l].is_normal()
            && sum[l].is_finite();
        out.yoshikawa[l] = w[l];
        out.condition[l] = smax[l] / smin[l];
        out.inv_condition[l] = smin[l] / smax[l];
        out.sigma_min[l] = smin[l];
        out.sigma_max[l] = smax[l];
        out.penalty[l] = pen[l];
        out.penalized[l] = if pen[l] == 0.0 { 0.0 } else { pen[l] * w[l] };
    }
    for l in 0..n {
        if !common[l] {
            let mut col = [0.0; 6];
            column(l, &mut col[..m]);
            out.set_lane(l, &Measures::from_sigma(&col[..m], pen[l]));
        }
    }
}

/// The lanes `l < n` (bit l) whose singular values (`σ_i` at `s[i·stride + l]`, descending) do
/// not settle a serial classification: σ_1 out of the unscaled range, or σ_m ≤ `band · σ_1`
/// (see `Analyzer::serial_decided`, which this computes across lanes).
pub(crate) fn undecided_lanes(
    arch: Arch,
    s: &[f64],
    stride: usize,
    m: usize,
    n: usize,
    band: f64,
) -> u8 {
    assert!(n <= MEASURE_LANES && (m == 0 || s.len() >= (m - 1) * stride + n));
    let mut mask = 0;
    arch.vectorize(
        #[inline(always)]
        || undecided_lanes_body(s, stride, m, n, band, &mut mask),
    );
    mask
}

#[inline(always)]
fn undecided_lanes_body(s: &[f64], stride: usize, m: usize, n: usize, band: f64, out: &mut u8) {
    const L: usize = MEASURE_LANES;
    if m == 0 {
        *out = 0;
        return;
    }
    let (mut s1, mut sm) = ([1.0; L], [1.0; L]);
    s1[..n].copy_from_slice(&s[..n]);
    sm[..n].copy_from_slice(&s[(m - 1) * stride..(m - 1) * stride + n]);
    let mut mask = 0u8;
    for l in 0..L {
        let ok = crate::serial::in_range(s1[l]) && sm[l] > band * s1[l];
        mask |= (!ok as u8) << l;
    }
    *out = mask & (((1u16 << n) - 1) as u8);
}

/// Cube root of `x ∈ [f64::MIN_POSITIVE, 1e300]` (the measures call it on (0, 1]): a first guess from the exponent bits (÷ 3), two
/// Halley steps (cubic convergence: a few percent → 1e-5 → 1e-15) and a Newton step that
/// settles the last bits; within 2 ulp of the correctly rounded root (tested). The software
/// `cbrt` std links here cost more than the whole rest of the measures.
#[inline(always)]
pub(crate) fn cbrt_normal(x: f64) -> f64 {
    debug_assert!(x.is_normal() && x > 0.0 && x <= 1e300);
    // The guess from the high word only (u32 arithmetic vectorises; u64 division does not).
    let hi = (x.to_bits() >> 32) as u32 / 3 + 0x2A9F_7893;
    let mut y = f64::from_bits((hi as u64) << 32);
    for _ in 0..2 {
        let y3 = y * y * y;
        y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
    }
    let y2 = y * y;
    y - (y * y2 - x) / (3.0 * y2)
}

/// Which joint-limit penalty `penalty` reports (docs/theory.md §4). Both are
/// `P = 1 − exp(−k Π_i f_i)` over the coordinates with position limits, 0 at and beyond any
/// limit; they differ in the per-joint factor f_i of `x_i = (q_i − l_i)/(u_i − l_i) ∈ [0, 1]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PenaltyForm {
    /// `f_i = 4 x_i (1 − x_i)`: each factor is 1 at the centre of its range, so P = 1 − e^(−k)
    /// there for any number of joints, and P ≥ 0.99 while Π f_i ≥ 4.6/k (k = 100: every joint
    /// of a six-joint arm farther than ≈ 20% of its range from a limit).
    #[default]
    Normalized,
    /// Tsai's original `f_i = x_i (1 − x_i)` (Tsai, Robot Analysis, Wiley 1999): at most
    /// `1 − exp(−k/4ⁿ)`, 0.024 for six joints with k = 100.
    Tsai,
}

impl PenaltyForm {
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "normalized" => Some(Self::Normalized),
            "tsai" => Some(Self::Tsai),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Normalized => "normalized",
            Self::Tsai => "tsai",
        }
    }

    /// `c` with `f_i = ((q − l) c) ((u − q) c)`.
    fn factor(self) -> f64 {
        match self {
            Self::Normalized => 2.0,
            Self::Tsai => 1.0,
        }
    }
}

/// The joint-limit penalty `P = 1 − exp(−k Π_i f_i)` of `form` (see [`PenaltyForm`]).
pub fn joint_limit_penalty(q: &[f64], limits: &[PositionLimit], k: f64, form: PenaltyForm) -> f64 {
    if limits.is_empty() {
        return 1.0;
    }
    let mut prod = 1.0;
    for (&x, l) in q.iter().zip(limits) {
        let f = JointFactor::new(l, form).at(x);
        if f <= 0.0 {
            return 0.0;
        }
        prod *= f;
    }
    neg_expm1(-k * prod)
}

/// One joint's factor `f = ((q − l) c)((u − q) c)`, `c = factor/(u − l)` computed once per joint
/// and batch, not per configuration (a vector division per joint had been ≈ 40% of the
/// lane-wise penalty). A range too wide for f64 (u − l = ∞) is taken in halves, so finite
/// limits never give NaN.
#[derive(Clone, Copy)]
struct JointFactor {
    lower: f64,
    upper: f64,
    c: f64,
    halves: bool,
}

impl JointFactor {
    #[inline(always)]
    fn new(l: &PositionLimit, form: PenaltyForm) -> Self {
        let range = l.upper - l.lower;
        if range.is_finite() {
            Self {
                lower: l.lower,
                upper: l.upper,
                c: form.factor() / range,
                halves: false,
            }
        } else {
            Self {
                lower: 0.5 * l.lower,
                upper: 0.5 * l.upper,
                c: form.factor() / (0.5 * l.upper - 0.5 * l.lower),
                halves: true,
            }
        }
    }

    #[inline(always)]
    fn at(&self, x: f64) -> f64 {
        let x = if self.halves { 0.5 * x } else { x };
        ((x - self.lower) * self.c) * ((self.upper - x) * self.c)
    }
}

/// [`joint_limit_penalty`] for up to [`MEASURE_LANES`] configurations: joint `i` of lane `l`
/// at `q[i·stride + l]`, lanes `0..out.len()`. The same operations per lane in the same order
/// (so the same bits), as loops across lanes that vectorise (compiled for `arch`).
pub fn joint_limit_penalty_lanes(
    arch: Arch,
    q: &[f64],
    stride: usize,
    limits: &[PositionLimit],
    k: f64,
    form: PenaltyForm,
    out: &mut [f64],
) {
    arch.vectorize(
        #[inline(always)]
        || penalty_lanes_body(q, stride, limits, k, form, out),
    )
}

#[inline(always)]
fn penalty_lanes_body(
    q: &[f64],
    stride: usize,
    limits: &[PositionLimit],
    k: f64,
    form: PenaltyForm,
    out: &mut [f64],
) {
    const L: usize = MEASURE_LANES;
    let n = out.len();
    assert!(n <= L && (limits.is_empty() || q.len() >= (limits.len() - 1) * stride + n));
    if limits.is_empty() {
        out.fill(1.0);
        return;
    }
    let (mut prod, mut dead) = ([1.0; L], [false; L]);
    for (i, l) in limits.iter().enumerate() {
        let mut x = [0.5 * l.lower + 0.5 * l.upper; L];
        if n == L {
            // Whole rows: a fixed-size copy (a runtime-length one stalls the vector loads).
            x.copy_from_slice(&q[i * stride..i * stride + L]);
        } else {
            x[..n].copy_from_slice(&q[i * stride..i * stride + n]);
        }
        let jf = JointFactor::new(l, form);
        if jf.halves {
            for j in 0..L {
                let f = jf.at(x[j]);
                dead[j] |= f <= 0.0;
                prod[j] *= f;
            }
        } else {
            let (lo, hi, c) = (jf.lower, jf.upper, jf.c);
            for j in 0..L {
                let f = ((x[j] - lo) * c) * ((hi - x[j]) * c);
                dead[j] |= f <= 0.0;
                prod[j] *= f;
            }
        }
    }
    let mut p = [0.0; L];
    for j in 0..L {
        p[j] = neg_expm1(-k * prod[j]);
    }
    for (j, o) in out.iter_mut().enumerate() {
        *o = if dead[j] { 0.0 } else { p[j] };
    }
}

/// `1 − eˣ = −expm1(x)` for `x ≤ 0` (NaN stays NaN), without libm so that the lane-wise
/// penalty vectorises (plain multiply-adds: the baseline target has no FMA, and `mul_add`
/// would be a library call): `x = n·ln 2 + r` (Cody–Waite, `|r| ≤ ln 2 / 2`), `eʳ − 1` from its
/// Taylor series to `r¹⁴` (truncation below 2⁻⁶⁰), then `1 − eˣ = (1 − 2ⁿ) − 2ⁿ(eʳ − 1)` with
/// `1 − 2ⁿ` exact. Relatively accurate for small `|x|` as well (where `1 − exp(x)` cancels);
/// within 2 ulp of libm's `exp_m1` (tested). Below `−40`, `eˣ < 2⁻⁵⁷` and the result is 1.
#[inline(always)]
pub(crate) fn neg_expm1(x: f64) -> f64 {
    // fdlibm's split of ln 2: LN2_HI has 32 significant bits, so n·LN2_HI is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5·2⁵²: adding it rounds to an integer
    let x = if x < -40.0 { -40.0 } else { x };
    let t = x * std::f64::consts::LOG2_E + ROUND;
    let n = t - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // eʳ − 1 = r·(1 + r/2! + r²/3! + … + r¹³/14!), Horner.
    let mut q: f64 = 1.0 / 87_178_291_200.0;
    for d in [
        6_227_020_800.0,
        479_001_600.0,
        39_916_800.0,
        3_628_800.0,
        362_880.0,
        40_320.0,
        5_040.0,
        720.0,
        120.0,
        24.0,
        6.0,
        2.0,
        1.0,
    ] {
        q = q * r + 1.0 / d;
    }
    let em1 = r * q;
    // 2ⁿ from the integer in t's low bits (n ∈ [−58, 0]).
    let pow2n = f64::from_bits(t.to_bits().wrapping_sub(ROUND.to_bits()).wrapping_add(1023) << 52);
    (1.0 - pow2n) - pow2n * em1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Geometric over arithmetic mean through logarithms (the definition, computed apart).
    fn isotropy_by_logs(s: &[f64]) -> f64 {
        let m = s.len() as f64;
        let mean = s.iter().sum::<f64>() / m;
        (s.iter().map(|x| x.ln()).sum::<f64>() / m).exp() / mean
    }

    #[test]
    fn isotropy_matches_the_definition_for_every_dimension() {
        let mut x = 0.5f64;
        for m in 1..=7 {
            for _ in 0..50 {
                let mut s: Vec<f64> = (0..m)
                    .map(|_| {
                        x = (x * 3.7 + 0.31).fract();
                        10f64.powf(4.0 * x - 2.0)
                    })
                    .collect();
                s.sort_by(|a, b| b.total_cmp(a));
                let got = Measures::from_sigma(&s, 1.0).isotropy;
                let want = isotropy_by_logs(&s).min(1.0);
                assert!(
                    (got - want).abs() <= 1e-13 * want,
                    "m = {m}, {s:?}: {got} vs {want}"
                );
            }
        }
        assert_eq!(Measures::from_sigma(&[2.0; 6], 1.0).isotropy, 1.0);
    }

    #[test]
    fn neg_expm1_is_within_two_ulp_of_libm() {
        let ulp = |x: f64| (f64::from_bits(x.abs().to_bits() + 1) - x.abs()).max(f64::MIN_POSITIVE);
        let check = |x: f64| {
            let (got, want) = (neg_expm1(x), -x.exp_m1());
            let err = (got - want).abs() / ulp(want);
            assert!(
                err <= 2.0,
                "1 - exp({x:e}) = {got:e}, libm {want:e}: {err} ulp"
            );
        };
        for x in [
            0.0,
            -0.0,
            -1e-300,
            -1e-20,
            -1e-8,
            -0.25,
            -0.3465,
            -0.35,
            -std::f64::consts::LN_2,
            -1.0,
            -40.0,
        ] {
            check(x);
        }
        let mut u = 0.37f64;
        for _ in 0..200_000 {
            u = (u * 3.7 + 0.31).fract();
            check(-60.0 * u);
            check(-(10f64.powf(-20.0 * u)));
        }
        assert_eq!(neg_expm1(-1e3), 1.0);
        assert!(neg_expm1(f64::NAN).is_nan());
    }

    #[test]
    fn lane_penalty_is_the_scalar_penalty_bitwise() {
        let limits = [
            PositionLimit {
                lower: -3.0,
                upper: 3.0,
            },
            PositionLimit {
                lower: -1.0,
                upper: 2.5,
            },
            PositionLimit {
                lower: 0.0,
                upper: 0.5,
            },
        ];
        let mut u = 0.61f64;
        for n in 0..=MEASURE_LANES {
            for _ in 0..200 {
                let stride = MEASURE_LANES;
                let mut q = [0.0; 3 * MEASURE_LANES];
                for (i, x) in q.iter_mut().enumerate() {
                    u = (u * 3.7 + 0.31).fract();
                    let l = limits[i / stride];
                    // Mostly inside, some at or beyond a limit.
                    *x = l.lower + (l.upper - l.lower) * (1.2 * u - 0.1);
                }
                let form = [PenaltyForm::Normalized, PenaltyForm::Tsai][n % 2];
                for arch in wsmap_simd::Isa::available()
                    .into_iter()
                    .filter_map(Arch::new)
                {
                    let mut out = [f64::NAN; MEASURE_LANES];
                    joint_limit_penalty_lanes(
                        arch,
                        &q,
                        stride,
                        &limits,
                        100.0,
                        form,
                        &mut out[..n],
                    );
                    for l in 0..n {
                        let ql = [q[l], q[stride + l], q[2 * stride + l]];
                        let want = joint_limit_penalty(&ql, &limits, 100.0, form);
                        assert_eq!(
                            out[l].to_bits(),
                            want.to_bits(),
                            "{arch:?} lane {l} of {n}: {ql:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn cube_root_is_within_two_ulp_of_libm() {
        let ulp = |x: f64| f64::from_bits(x.to_bits() + 1) - x;
        let mut worst = 0.0f64;
        let mut x = 0.37f64;
        let mut check = |v: f64| {
            let (got, want) = (cbrt_normal(v), v.cbrt());
            let err = (got - want).abs() / ulp(want);
            worst = worst.max(err);
            assert!(
                err <= 2.0,
                "cbrt({v:e}) = {got:e}, libm {want:e}: {err} ulp"
            );
        };
        for v in [f64::MIN_POSITIVE, 1.0, 8.0, 0.125, 27.0, 1e-300, 1e300] {
            check(v);
        }
        for _ in 0..200_000 {
            x = (x * 3.7 + 0.31).fract();
            check(10f64.powf(607.0 * x - 307.0));
            check(x);
        }
        // Exact cubes come out exact (isotropy of an isotropic ellipsoid is exactly 1).
        for k in 1..=100 {
            let c = (k as f64) * (k as f64) * (k as f64);
            assert_eq!(cbrt_normal(c), k as f64, "{k}³");
        }
        assert!(worst <= 2.0);
    }

    #[test]
    fn lanes_match_one_at_a_time_bitwise() {
        let mut x = 0.77f64;
        let mut next = || {
            x = (x * 3.7 + 0.31).fract();
            x
        };
        for m in 1..=7 {
            for n in 1..=MEASURE_LANES {
                for round in 0..40 {
                    let stride = MEASURE_LANES + 1;
                    let mut s = vec![f64::NAN; m * stride];
                    let mut pen = [0.0; MEASURE_LANES];
                    let mut cols = Vec::new();
                    for l in 0..n {
                        let mut c: Vec<f64> =
                            (0..m).map(|_| 10f64.powf(6.0 * next() - 3.0)).collect();
                        match (round + l) % 9 {
                            0 => c[m - 1] = 0.0,
                            1 => c.iter_mut().for_each(|v| *v = 0.0),
                            2 => c[0] = f64::INFINITY,
                            3 => c.iter_mut().skip(1).for_each(|v| *v *= 1e-70),
                            4 => c.iter_mut().for_each(|v| *v = 2.0),
                            _ => {}
                        }
                        c.sort_by(|a, b| b.total_cmp(a));
                        pen[l] = if l % 3 == 0 { 0.0 } else { next() };
                        for (i, v) in c.iter().enumerate() {
                            s[i * stride + l] = *v;
                        }
                        cols.push(c);
                    }
                    for arch in wsmap_simd::Isa::available()
                        .into_iter()
                        .filter_map(Arch::new)
                    {
                        let mut out = MeasureLanes::default();
                        Measures::from_sigma_lanes(arch, &s, stride, m, n, &pen, &mut out);
                        for l in 0..n {
                            let want = Measures::from_sigma(&cols[l], pen[l]);
                            let bits = |v: &Measures| v.values().map(f64::to_bits);
                            assert_eq!(
                                bits(&out.lane(l)),
                                bits(&want),
                                "{arch:?}, m = {m}, lane {l}: {:?}",
                                cols[l]
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn isotropy_survives_a_product_that_underflows() {
        // Π σ_i/mean ≈ 1e-300·(1e-40)^5: below f64's range, so the logarithm route is taken.
        let s = [1.0, 1e-40, 1e-40, 1e-40, 1e-40, 1e-300];
        let got = Measures::from_sigma(&s, 1.0).isotropy;
        let want = isotropy_by_logs(&s);
        assert!(
            want > 0.0 && (got - want).abs() <= 1e-13 * want,
            "{got} vs {want}"
        );
    }
}
