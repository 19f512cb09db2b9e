//! The oracle: the classification of `docs/theory.md` (version 2, issue 11) and the ellipsoid of
//! the source chapter (Wen & Wilfinger 1999), written again with plain faer dense algebra
//! (`Mat`, its `svd`/`singular_values`/`self_adjoint_eigen`), independent of wsmap-svd and of
//! wsmap-analysis' internals.
//!
//! Where the code takes bases from singular vectors, the oracle takes them from eigenvectors:
//! K1 (a basis of R(S_a'ᵀ)) and K2 (of N(S_a')) are the eigenvectors of S_a'ᵀ S_a' for its
//! r_a largest and k − r_a smallest eigenvalues, and the ellipsoid matrix is the chapter's
//! `M' = J_T S K1 [(S_a' K1)ᵀ (S_a' K1)]^{-1/2}`, which is `M Q` for an orthogonal Q (same σ,
//! same left singular vectors). Every rank decision uses the spec's singular values and
//! scales: equilibrated J_c rows against `tol.constraint`, σ(S_a') against
//! `tol.active · max w`, σ(T_2) and σ(Qᵀ N) against `tol.{unstable,singular} · ‖J_T,sel‖₂`.

use faer::{Mat, MatRef, Side};

pub const TOL_CONSTRAINT: f64 = 1e-10;
pub const TOL_ACTIVE: f64 = 1e-10;
pub const TOL_UNSTABLE: f64 = 1e-9;
pub const TOL_SINGULAR: f64 = 1e-9;

/// One configuration as the spec sees it.
#[derive(Clone, Debug)]
pub struct Problem {
    /// J_T,sel (m × n): selected task rows, each already multiplied by its task weight.
    pub jt: Mat<f64>,
    /// J_c (c × n) as given (the oracle equilibrates it).
    pub jc: Mat<f64>,
    /// Active coordinates (column indices), in order.
    pub active: Vec<usize>,
    /// Positive row weights of S_a (1, 1/q̇max or τmax), one per active coordinate.
    pub w: Vec<f64>,
}

/// The distance of the closest rank decision from its threshold.
#[derive(Clone, Copy, Debug)]
pub struct Margin {
    /// min |log10(value / threshold)| over every nonzero value compared (∞ if none).
    pub decades: f64,
    pub at: &'static str,
}

impl Margin {
    fn new() -> Self {
        Self {
            decades: f64::INFINITY,
            at: "-",
        }
    }
    fn see(&mut self, at: &'static str, values: &[f64], threshold: f64) {
        for &x in values {
            // An exact zero, or any value against a zero scale (then every value is an exact
            // zero too: J_T,sel = 0), is unambiguous.
            if x == 0.0 || threshold == 0.0 {
                continue;
            }
            let dec = (x / threshold).log10().abs();
            if dec < self.decades {
                self.decades = dec;
                self.at = at;
            }
        }
    }
}

/// The oracle's ellipsoid and classification of one pass (one weighting).
#[derive(Clone, Debug)]
pub struct Ellipsoid {
    pub m: usize,
    pub feasible_dim: usize,
    pub passive_motions: usize,
    /// d: unbounded directions.
    pub unbounded: usize,
    /// r_b: finite nonzero semi-axes.
    pub finite: usize,
    pub case: u8,
    /// [∞ × d, finite nonzero descending, 0 …] (m values).
    pub sigma: Vec<f64>,
    /// m × m, column i is the unit axis of `sigma[i]`.
    pub axes: Mat<f64>,
    pub margin: Margin,
}

impl Ellipsoid {
    pub fn rank(&self) -> usize {
        self.unbounded + self.finite
    }
    pub fn stable(&self) -> bool {
        self.unbounded == 0
    }
    pub fn manipulable(&self) -> bool {
        self.rank() == self.m
    }
    /// Force semi-axes, the polar: 0 along unbounded directions, 1/σ, ∞ along zero axes.
    pub fn force(&self) -> Vec<f64> {
        self.sigma
            .iter()
            .map(|&s| {
                if s == f64::INFINITY {
                    0.0
                } else if s == 0.0 {
                    f64::INFINITY
                } else {
                    1.0 / s
                }
            })
            .collect()
    }
}

/// Every nonzero row times 2^-e so that its largest |entry| is in [1, 2) (exact).
pub fn equilibrate(jc: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = jc.to_owned();
    for i in 0..out.nrows() {
        let big = (0..out.ncols())
            .map(|j| out[(i, j)].abs())
            .fold(0.0, f64::max);
        if big == 0.0 {
            continue;
        }
        assert!(
            big.is_normal(),
            "row {i} of J_c: subnormal or non-finite scale {big}"
        );
        let e = ((big.to_bits() >> 52) & 0x7ff) as i64 - 1023;
        let scale = f64::from_bits(((1023 - e) as u64) << 52);
        for j in 0..out.ncols() {
            out[(i, j)] *= scale;
        }
        let new_big = (0..out.ncols())
            .map(|j| out[(i, j)].abs())
            .fold(0.0, f64::max);
        assert!((1.0..2.0).contains(&new_big), "equilibration: {new_big}");
    }
    out
}

fn diag_values(d: faer::diag::DiagRef<'_, f64>) -> Vec<f64> {
    let c = d.column_vector();
    (0..c.nrows()).map(|i| c[i]).collect()
}

fn count_above(values: &[f64], threshold: f64) -> usize {
    values.iter().filter(|&&x| x > threshold).count()
}

/// `(XᵀX)^{-1/2}` for X of full column rank, from the eigen-decomposition of XᵀX.
fn inverse_sqrt_gram(x: MatRef<'_, f64>) -> Mat<f64> {
    let g = x.transpose() * x;
    let eig = g.self_adjoint_eigen(Side::Lower).expect("eigen of XᵀX");
    let (u, lam) = (eig.U(), diag_values(eig.S()));
    let r = lam.len();
    let scaled = Mat::from_fn(r, r, |i, j| u[(i, j)] / lam[j].sqrt());
    &scaled * u.transpose()
}

/// Columns side by side.
fn hcat(parts: &[MatRef<'_, f64>], rows: usize) -> Mat<f64> {
    let cols: usize = parts.iter().map(|p| p.ncols()).sum();
    let mut out = Mat::zeros(rows, cols);
    let mut at = 0;
    for p in parts {
        for j in 0..p.ncols() {
            for i in 0..rows {
                out[(i, at + j)] = p[(i, j)];
            }
        }
        at += p.ncols();
    }
    out
}

/// The spec's classification and the chapter's ellipsoid for one configuration.
pub fn oracle(p: &Problem) -> Ellipsoid {
    let (m, n) = (p.jt.nrows(), p.jt.ncols());
    assert!(m >= 1 && n >= 1 && p.jc.ncols() == n && p.w.len() == p.active.len());
    let mut margin = Margin::new();
    // 1. Feasible motions S: orthonormal basis of N(Ĵ_c).
    let jc = equilibrate(p.jc.as_ref());
    let any_row = (0..jc.nrows()).any(|i| (0..n).any(|j| jc[(i, j)] != 0.0));
    let s: Mat<f64> = if !any_row {
        Mat::identity(n, n)
    } else {
        let svd = jc.svd().expect("svd of Ĵ_c");
        let sv = diag_values(svd.S());
        margin.see("rank J_c", &sv, TOL_CONSTRAINT);
        let rc = count_above(&sv, TOL_CONSTRAINT);
        svd.V().subcols(rc, n - rc).to_owned()
    };
    let k = s.ncols();
    if k == 0 {
        return Ellipsoid {
            m,
            feasible_dim: 0,
            passive_motions: 0,
            unbounded: 0,
            finite: 0,
            case: 1,
            sigma: vec![0.0; m],
            axes: Mat::identity(m, m),
            margin,
        };
    }
    // 2. S_a' = diag(w) S_a; r_a from its singular values against tol · max w; K1, K2 from
    // the eigenvectors of S_a'ᵀ S_a' (ascending eigenvalues: K2 first).
    let na = p.active.len();
    let sa = Mat::from_fn(na, k, |i, j| p.w[i] * s[(p.active[i], j)]);
    let wmax = p.w.iter().copied().fold(0.0, f64::max);
    let sv_a = sa.singular_values().expect("σ(S_a')");
    margin.see("rank S_a'", &sv_a, TOL_ACTIVE * wmax);
    let ra = count_above(&sv_a, TOL_ACTIVE * wmax);
    let pm = k - ra;
    let gram = sa.transpose() * &sa;
    let eig = gram
        .self_adjoint_eigen(Side::Lower)
        .expect("eigen of S_a'ᵀS_a'");
    let k2 = eig.U().subcols(0, pm).to_owned();
    let k1 = eig.U().subcols(pm, ra).to_owned();
    // 3. Task scale τ = ‖J_T,sel‖₂; unbounded directions from R(J_T S K2).
    let tau = p.jt.singular_values().expect("σ(J_T)")[0];
    let js = &p.jt * &s;
    let (d, u2, q) = if pm == 0 {
        (0, Mat::zeros(m, 0), Mat::<f64>::identity(m, m))
    } else {
        let t2 = &js * &k2;
        let svd = t2.svd().expect("svd of T_2");
        let sv = diag_values(svd.S());
        margin.see("rank T_2", &sv, TOL_UNSTABLE * tau);
        let d = count_above(&sv, TOL_UNSTABLE * tau);
        let u = svd.U();
        (
            d,
            u.subcols(0, d).to_owned(),
            u.subcols(d, m - d).to_owned(),
        )
    };
    let case = if pm == 0 {
        1
    } else if d > 0 {
        3
    } else {
        2
    };
    // 4. Bounded cross-section in the orthonormal basis Q of R(U_2)^⊥.
    let mb = m - d;
    let (rb, fin_sigma, fin_axes, zero_axes) = if ra == 0 || mb == 0 {
        (0, Vec::new(), Mat::zeros(m, 0), q.clone())
    } else {
        let nmat = &js * &k1;
        let b = q.transpose() * &nmat;
        let sv_b = b.singular_values().expect("σ(QᵀN)");
        margin.see("rank Q^T N", &sv_b, TOL_SINGULAR * tau);
        let rb = count_above(&sv_b, TOL_SINGULAR * tau);
        let x = &sa * &k1;
        let mprime = &nmat * inverse_sqrt_gram(x.as_ref());
        let c = q.transpose() * &mprime;
        let svd = c.svd().expect("svd of Qᵀ M'");
        let sv = diag_values(svd.S());
        let uc = svd.U();
        (
            rb,
            sv[..rb].to_vec(),
            &q * uc.subcols(0, rb),
            &q * uc.subcols(rb, mb - rb),
        )
    };
    let mut sigma = vec![f64::INFINITY; d];
    sigma.extend_from_slice(&fin_sigma);
    sigma.resize(m, 0.0);
    let axes = hcat(&[u2.as_ref(), fin_axes.as_ref(), zero_axes.as_ref()], m);
    assert_eq!(axes.ncols(), m);
    Ellipsoid {
        m,
        feasible_dim: k,
        passive_motions: pm,
        unbounded: d,
        finite: rb,
        case,
        sigma,
        axes,
        margin,
    }
}
