//! Accuracy harness: test matrices with known structure, extended-precision reference singular
//! values, and per-backend error reports.
//!
//! Reference values come from a double-double one-sided Jacobi run on the f64 matrix exactly as
//! stored ([`reference_singular_values`]), so they are the true singular values of the input
//! that every backend actually sees (rounding the construction `U Σ Vᵀ` to f64 already moves
//! small singular values; comparing against the prescribed `Σ` would blame the backends for
//! that).
//!
//! Error measure, per singular value: `|σ̂ᵢ − σᵢ| / σᵢ`. A reference value below
//! [`ZERO_THRESHOLD`]` · σ_max` counts as an exact zero (rank-deficient inputs); its error is
//! `|σ̂ᵢ| / σ_max` instead, since no f64 method can do better than that.

use faer::Mat;
use wsmap_svd::{Backend, SvdError, SvdWorkspace, UnknownBackend, Vectors};

use crate::bench::{check_names, resolve_checked};
pub use crate::dd::{reference_singular_values, DoubleDouble};

/// Reference values at or below this fraction of σ_max are treated as exact zeros.
pub const ZERO_THRESHOLD: f64 = 1e-28;

/// SplitMix64: tiny, seeded, reproducible across platforms.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]: keeps ln finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Uniform integer in `0..n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.uniform() * n as f64) as usize % n.max(1)
    }

    /// `m × n` matrix of independent standard normals.
    pub fn gaussian(&mut self, m: usize, n: usize) -> Mat<f64> {
        Mat::from_fn(m, n, |_, _| self.normal())
    }

    /// Random orthogonal `n × n` matrix: the product of `n` Householder reflections
    /// `I − 2wwᵀ/(wᵀw)` with Gaussian `w`.
    pub fn orthogonal(&mut self, n: usize) -> Mat<f64> {
        let mut q = Mat::<f64>::identity(n, n);
        for _ in 0..n {
            let w: Vec<f64> = (0..n).map(|_| self.normal()).collect();
            let ww: f64 = w.iter().map(|x| x * x).sum();
            for i in 0..n {
                let dot: f64 = (0..n).map(|j| q[(i, j)] * w[j]).sum();
                let f = 2.0 * dot / ww;
                for j in 0..n {
                    q[(i, j)] -= f * w[j];
                }
            }
        }
        q
    }

    /// A random permutation of `0..n` (Fisher–Yates).
    pub fn permutation(&mut self, n: usize) -> Vec<usize> {
        let mut p: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            p.swap(i, self.below(i + 1));
        }
        p
    }
}

/// `U[:, :k] diag(s) V[:, :k]ᵀ` with random orthogonal `U` (`m × m`), `V` (`n × n`) and
/// `k = s.len() = min(m, n)`, rounded to f64.
pub fn with_spectrum(rng: &mut Rng, m: usize, n: usize, s: &[f64]) -> Mat<f64> {
    assert_eq!(s.len(), m.min(n), "need min(m, n) singular values");
    let u = rng.orthogonal(m);
    let v = rng.orthogonal(n);
    Mat::from_fn(m, n, |i, j| {
        (0..s.len()).map(|l| u[(i, l)] * s[l] * v[(j, l)]).sum()
    })
}

/// `k` values from 1 down to `smallest`, geometrically spaced.
pub fn graded_spectrum(k: usize, smallest: f64) -> Vec<f64> {
    if k == 1 {
        return vec![1.0];
    }
    (0..k)
        .map(|i| smallest.powf(i as f64 / (k - 1) as f64))
        .collect()
}

/// Kinds of test matrices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// Independent standard normal entries (well conditioned).
    Random,
    /// `U diag(s) Vᵀ`, `s` geometric from 1 to 1e-12.
    Graded,
    /// `U diag(s) Vᵀ` with two tight clusters: around 1 and around 1e-6, spacing 1e-10
    /// relative.
    Clustered,
    /// Exact rank `min(m, n) − 1`: a product of small integer matrices (exact in f64), so the
    /// smallest singular value is exactly 0.
    RankDeficient,
    /// `D G`: Gaussian `G`, rows scaled by 1 … 1e-10 in random order (mixed units per task
    /// coordinate). Well conditioned up to the scaling.
    RowScaled,
    /// `G D`: columns scaled by 1 … 1e-10 in random order (mixed joint types).
    ColScaled,
    /// `D₁ G D₂`, both scalings 1 … 1e-5: a Jacobian with mixed units on both sides. Not
    /// covered by the one-sided Jacobi accuracy theory; reported for information.
    TwoSided,
    /// Supplied by the caller ([`Suite::push_given`]), e.g. robot Jacobians near
    /// singularities.
    Given,
}

impl Family {
    /// The generated families (everything but [`Family::Given`]).
    pub const GENERATED: [Family; 7] = [
        Family::Random,
        Family::Graded,
        Family::Clustered,
        Family::RankDeficient,
        Family::RowScaled,
        Family::ColScaled,
        Family::TwoSided,
    ];

    /// Short name for reports.
    pub const fn name(self) -> &'static str {
        match self {
            Family::Random => "random",
            Family::Graded => "graded",
            Family::Clustered => "clustered",
            Family::RankDeficient => "rank-deficient",
            Family::RowScaled => "row-scaled",
            Family::ColScaled => "col-scaled",
            Family::TwoSided => "two-sided",
            Family::Given => "given",
        }
    }

    /// Generates one `m × n` matrix of this family (`Given` is not generated: panics).
    pub fn generate(self, rng: &mut Rng, m: usize, n: usize) -> Mat<f64> {
        let k = m.min(n);
        let scales = |rng: &mut Rng, len: usize, decades: f64| -> Vec<f64> {
            let perm = rng.permutation(len);
            (0..len)
                .map(|i| {
                    let t = if len > 1 {
                        perm[i] as f64 / (len - 1) as f64
                    } else {
                        0.0
                    };
                    10f64.powf(-decades * t)
                })
                .collect()
        };
        match self {
            Family::Random => rng.gaussian(m, n),
            Family::Graded => with_spectrum(rng, m, n, &graded_spectrum(k, 1e-12)),
            Family::Clustered => {
                let s: Vec<f64> = (0..k)
                    .map(|i| {
                        let base = if i < k.div_ceil(2) { 1.0 } else { 1e-6 };
                        base * (1.0 - 1e-10 * i as f64)
                    })
                    .collect();
                with_spectrum(rng, m, n, &s)
            }
            Family::RankDeficient => {
                let r = k.saturating_sub(1);
                let mut int =
                    |rows, cols| Mat::from_fn(rows, cols, |_, _| rng.below(7) as f64 - 3.0);
                let b = int(m, r);
                let c = int(r, n);
                // Integer products: exact, hence exact rank ≤ r.
                Mat::from_fn(m, n, |i, j| (0..r).map(|l| b[(i, l)] * c[(l, j)]).sum())
            }
            Family::RowScaled => {
                let d = scales(rng, m, 10.0);
                let g = rng.gaussian(m, n);
                Mat::from_fn(m, n, |i, j| d[i] * g[(i, j)])
            }
            Family::ColScaled => {
                let d = scales(rng, n, 10.0);
                let g = rng.gaussian(m, n);
                Mat::from_fn(m, n, |i, j| g[(i, j)] * d[j])
            }
            Family::TwoSided => {
                let dr = scales(rng, m, 5.0);
                let dc = scales(rng, n, 5.0);
                let g = rng.gaussian(m, n);
                Mat::from_fn(m, n, |i, j| dr[i] * g[(i, j)] * dc[j])
            }
            Family::Given => panic!("Family::Given matrices come from the caller"),
        }
    }
}

/// One test matrix with its reference singular values.
#[derive(Clone, Debug)]
pub struct Case {
    /// Where it came from.
    pub family: Family,
    /// Free-form description (seed and index for generated cases).
    pub label: String,
    /// The matrix.
    pub a: Mat<f64>,
    /// Its singular values in double-double, descending.
    pub reference: Vec<DoubleDouble>,
}

impl Case {
    /// Wraps `a`, computing the reference (milliseconds for the largest engine shapes).
    pub fn new(family: Family, label: impl Into<String>, a: Mat<f64>) -> Self {
        let reference = reference_singular_values(a.as_ref());
        Self {
            family,
            label: label.into(),
            a,
            reference,
        }
    }
}

/// Errors of one decomposition against its reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaseError {
    /// Largest error over all singular values.
    pub max_rel: f64,
    /// Error of the smallest singular value.
    pub min_rel: f64,
}

/// Relative errors of `computed` (descending) against `reference`, per the module's measure.
pub fn case_error(computed: &[f64], reference: &[DoubleDouble]) -> CaseError {
    assert_eq!(computed.len(), reference.len());
    if reference.is_empty() {
        return CaseError {
            max_rel: 0.0,
            min_rel: 0.0,
        };
    }
    let smax = reference[0].to_f64();
    let err = |got: f64, want: DoubleDouble| -> f64 {
        if want.to_f64() <= ZERO_THRESHOLD * smax {
            if smax == 0.0 {
                got.abs()
            } else {
                got.abs() / smax
            }
        } else {
            ((DoubleDouble::from_f64(got) - want).abs() / want).to_f64()
        }
    };
    let mut max_rel: f64 = 0.0;
    for (&g, &w) in computed.iter().zip(reference) {
        max_rel = max_rel.max(err(g, w));
    }
    let last = computed.len() - 1;
    CaseError {
        max_rel,
        min_rel: err(computed[last], reference[last]),
    }
}

/// A collection of cases.
#[derive(Clone, Debug, Default)]
pub struct Suite {
    /// The cases, in insertion order.
    pub cases: Vec<Case>,
}

impl Suite {
    /// An empty suite.
    pub fn new() -> Self {
        Self::default()
    }

    /// `per_family` matrices of each of `families` for each size, reproducible from `seed`.
    pub fn generated(
        sizes: &[(usize, usize)],
        families: &[Family],
        per_family: usize,
        seed: u64,
    ) -> Self {
        let mut suite = Self::new();
        for &(m, n) in sizes {
            for &family in families {
                for i in 0..per_family {
                    // One stream per (size, family, index): adding sizes does not change others.
                    let stream = seed
                        ^ ((m as u64) << 48)
                        ^ ((n as u64) << 32)
                        ^ ((family as u64) << 16)
                        ^ i as u64;
                    let mut rng = Rng::new(stream);
                    let a = family.generate(&mut rng, m, n);
                    suite.push(family, format!("{}/{m}x{n}/{i}", family.name()), a);
                }
            }
        }
        suite
    }

    /// Adds `a` (reference computed now).
    pub fn push(&mut self, family: Family, label: impl Into<String>, a: Mat<f64>) {
        self.cases.push(Case::new(family, label, a));
    }

    /// Adds a caller's matrix, e.g. a robot Jacobian near a singularity (the CLI's hook).
    pub fn push_given(&mut self, label: impl Into<String>, a: Mat<f64>) {
        self.push(Family::Given, label, a);
    }
}

/// Aggregated accuracy of one backend on one family and size.
#[derive(Clone, Debug, PartialEq)]
pub struct AccuracyRow {
    /// Backend name, as given to [`evaluate`].
    pub backend: String,
    /// Matrix family.
    pub family: Family,
    /// What the row aggregates: the family's name for generated matrices, the case label
    /// for given ones (so each caller-supplied group, e.g. one robot at one distance from a
    /// singularity, gets its own row).
    pub group: String,
    /// Rows.
    pub m: usize,
    /// Columns.
    pub n: usize,
    /// Cases evaluated successfully.
    pub cases: usize,
    /// Smallest and largest `σ_min/σ_max` of the group's matrices (from the references): how
    /// close to singular they are.
    pub ratio: [f64; 2],
    /// Largest relative error over every singular value of every case.
    pub max_rel: f64,
    /// Largest relative error of σ_min.
    pub max_rel_min: f64,
    /// Cases where the backend returned an error (first message kept).
    pub failures: usize,
    /// First error message, if any.
    pub error: Option<String>,
}

/// `SvdError` is not `Clone`; a failed batch reports its error for every lane.
fn dup(e: &SvdError) -> SvdError {
    match e {
        SvdError::NoConvergence { m, n } => SvdError::NoConvergence { m: *m, n: *n },
        SvdError::NonFinite => SvdError::NonFinite,
        SvdError::Shape(s) => SvdError::Shape(s),
    }
}

/// Computes `backend`'s singular values for every case with the given shape (in batches for
/// the batched Jacobi); `Err` per case on failure.
fn run_cases(backend: Backend, cases: &[&Case]) -> Result<Vec<Result<Vec<f64>, SvdError>>, String> {
    if let Backend::Batched(bj) = backend {
        let (m, n) = cases[0].a.shape();
        let mut ws = bj.workspace(m, n, false).map_err(|e| e.to_string())?;
        let mut out = Vec::with_capacity(cases.len());
        for chunk in cases.chunks(ws.lanes()) {
            for (l, c) in chunk.iter().enumerate() {
                ws.set_lane(l, c.a.as_ref()).map_err(|e| e.to_string())?;
            }
            match ws.run(chunk.len()) {
                Ok(_) => {
                    for l in 0..chunk.len() {
                        let mut s = vec![0.0; m.min(n)];
                        ws.lane_singular_values(l, &mut s);
                        out.push(Ok(s));
                    }
                }
                Err(e) => out.extend((0..chunk.len()).map(|_| Err(dup(&e)))),
            }
        }
        return Ok(out);
    }
    let b = backend.per_matrix();
    let mut out = Vec::with_capacity(cases.len());
    for c in cases {
        let (m, n) = c.a.shape();
        let mut ws = SvdWorkspace::new(b.scratch_req(m, n, Vectors::None, Vectors::None));
        let mut s = vec![0.0; m.min(n)];
        out.push(
            b.singular_values(c.a.as_ref(), &mut s, ws.stack())
                .map(|()| s),
        );
    }
    Ok(out)
}

/// Evaluates `backends` (names [`wsmap_svd::resolve`] takes) on `suite`: one row per backend,
/// family and size, in first-appearance order. Unknown names are an error; shapes a backend
/// cannot take (the batch beyond 6 × 12) and batch variants for an instruction set this CPU
/// lacks produce rows with `failures` set.
pub fn evaluate(suite: &Suite, backends: &[&str]) -> Result<Vec<AccuracyRow>, UnknownBackend> {
    check_names(backends)?;
    // Group cases by (family, shape, group), keeping first-appearance order.
    type Group<'a> = ((Family, usize, usize, String), Vec<&'a Case>);
    let mut groups: Vec<Group> = Vec::new();
    for c in &suite.cases {
        let group = match c.family {
            Family::Given => c.label.clone(),
            f => f.name().to_string(),
        };
        let key = (c.family, c.a.nrows(), c.a.ncols(), group);
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(c),
            None => groups.push((key, vec![c])),
        }
    }
    let mut rows = Vec::new();
    for &backend in backends {
        for ((family, m, n, group), cases) in &groups {
            let mut row = AccuracyRow {
                backend: backend.to_string(),
                family: *family,
                group: group.clone(),
                m: *m,
                n: *n,
                cases: 0,
                ratio: cases.iter().fold([f64::INFINITY, 0.0], |[lo, hi], c| {
                    let r = match (c.reference.first(), c.reference.last()) {
                        (Some(a), Some(b)) if a.to_f64() > 0.0 => b.to_f64() / a.to_f64(),
                        _ => 0.0,
                    };
                    [lo.min(r), hi.max(r)]
                }),
                max_rel: 0.0,
                max_rel_min: 0.0,
                failures: 0,
                error: None,
            };
            let results = resolve_checked(backend)
                .map_err(|e| e.to_string())
                .and_then(|b| run_cases(b, cases));
            match results {
                Err(msg) => {
                    row.failures = cases.len();
                    row.error = Some(msg);
                }
                Ok(results) => {
                    for (c, r) in cases.iter().zip(results) {
                        match r {
                            Ok(s) => {
                                let e = case_error(&s, &c.reference);
                                row.cases += 1;
                                row.max_rel = row.max_rel.max(e.max_rel);
                                row.max_rel_min = row.max_rel_min.max(e.min_rel);
                            }
                            Err(e) => {
                                row.failures += 1;
                                row.error.get_or_insert_with(|| e.to_string());
                            }
                        }
                    }
                }
            }
            rows.push(row);
        }
    }
    Ok(rows)
}

/// Aligned text table of accuracy rows.
pub fn accuracy_table(rows: &[AccuracyRow]) -> String {
    let header = [
        "backend",
        "matrices",
        "size",
        "cases",
        "σ_min/σ_max",
        "max rel err",
        "σ_min rel err",
        "failures",
    ];
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.backend.clone(),
                r.group.clone(),
                format!("{}x{}", r.m, r.n),
                r.cases.to_string(),
                if r.ratio[0] == r.ratio[1] {
                    format!("{:.1e}", r.ratio[0])
                } else {
                    format!("{:.1e}–{:.1e}", r.ratio[0], r.ratio[1])
                },
                format!("{:.1e}", r.max_rel),
                format!("{:.1e}", r.max_rel_min),
                match &r.error {
                    Some(e) => format!("{} ({e})", r.failures),
                    None => r.failures.to_string(),
                },
            ]
        })
        .collect();
    crate::align(&header, &body)
}

/// Accuracy rows as CSV (one line per backend, group and size).
pub fn accuracy_csv(rows: &[AccuracyRow]) -> String {
    let mut s = String::from(
        "backend,family,matrices,m,n,cases,min_ratio,max_ratio,max_rel_err,sigma_min_rel_err,\
         failures,error\n",
    );
    for r in rows {
        let quote = |t: &str| format!("\"{}\"", t.replace('"', "\"\""));
        s.push_str(&format!(
            "{},{},{},{},{},{},{:e},{:e},{:e},{:e},{},{}\n",
            r.backend,
            r.family.name(),
            quote(&r.group),
            r.m,
            r.n,
            r.cases,
            r.ratio[0],
            r.ratio[1],
            r.max_rel,
            r.max_rel_min,
            r.failures,
            quote(r.error.as_deref().unwrap_or("")),
        ));
    }
    s
}

/// Accuracy rows as JSON (`{"rows": [...]}`).
pub fn accuracy_json(rows: &[AccuracyRow]) -> String {
    use serde_json::json;
    let rows: Vec<serde_json::Value> = rows
        .iter()
        .map(|r| {
            json!({
                "backend": r.backend,
                "family": r.family.name(),
                "matrices": r.group,
                "m": r.m,
                "n": r.n,
                "cases": r.cases,
                "min_ratio": r.ratio[0],
                "max_ratio": r.ratio[1],
                "max_rel_err": r.max_rel,
                "sigma_min_rel_err": r.max_rel_min,
                "failures": r.failures,
                "error": r.error,
            })
        })
        .collect();
    serde_json::to_string_pretty(&json!({ "rows": rows })).expect("plain values")
}
