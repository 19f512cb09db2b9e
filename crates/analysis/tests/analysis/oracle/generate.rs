//! Random `[direct]` mechanisms whose truth is exact by construction: J_T and J_c are integer
//! matrices (products of small random integer factors, duplicated and zero rows, unit rows that
//! lock active coordinates, J_T rows in the row space of J_c), J_c's rows are then scaled by
//! factors over ten decades. Every classification quantity is a rank of an integer matrix,
//! computed exactly (Gaussian elimination modulo large primes), so the oracle's floating-point
//! decisions are checked against exact arithmetic.

use faer::Mat;

use super::dense::Problem;
use crate::common::Rng;

pub type IMat = Vec<Vec<i64>>;

/// How a mechanism is built (each plan stresses one part of the classification).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Plan {
    /// No constraints, every coordinate active (the serial fast path).
    Serial,
    /// No constraints, some coordinates passive.
    FreePassive,
    /// Random full-row-rank J_c.
    Generic,
    /// J_c = A·B (rank-deficient), duplicated rows.
    Deficient,
    /// Unit rows e_j (mixed by a random factor) lock some active coordinates.
    LockedSome,
    /// ... every active coordinate.
    LockedAll,
    /// J_T = C·J_c: the task does not move on feasible motions.
    LockedTask,
    /// J_T = 2·J_c literally.
    TwiceJc,
    /// J_c of full column rank: no feasible motion.
    NoMotion,
    /// Zero rows in J_c (sometimes all of them).
    ZeroRows,
}

pub const PLANS: [Plan; 10] = [
    Plan::Serial,
    Plan::FreePassive,
    Plan::Generic,
    Plan::Deficient,
    Plan::LockedSome,
    Plan::LockedAll,
    Plan::LockedTask,
    Plan::TwiceJc,
    Plan::NoMotion,
    Plan::ZeroRows,
];

#[derive(Clone, Debug)]
pub struct Mech {
    pub plan: Plan,
    pub n: usize,
    pub active: Vec<bool>,
    /// Task rows given (the first `t` of vx..wz).
    pub t: usize,
    /// J_T (t × n) and J_c (c × n), integers.
    pub jt: IMat,
    pub jc: IMat,
    /// Row factors of J_c (J_c as given = diag(scale) · jc).
    pub scale: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
    pub weight_velocity: bool,
    pub weight_effort: bool,
    /// Selected task rows (indices into vx..wz; rows ≥ t are zero rows of J_T).
    pub rows: Vec<usize>,
    /// `--length`: multiplies the rotation rows.
    pub length: Option<f64>,
}

pub fn int(rng: &mut Rng, lo: i64, hi: i64) -> i64 {
    let span = (hi - lo + 1) as f64;
    (lo + (span * rng.uniform()) as i64).min(hi)
}

fn rand_imat(rng: &mut Rng, r: usize, c: usize, lo: i64, hi: i64) -> IMat {
    (0..r)
        .map(|_| (0..c).map(|_| int(rng, lo, hi)).collect())
        .collect()
}

/// a (r × p) · b (p × c); `cols` = c (b may have no rows).
fn imul(a: &IMat, b: &IMat, cols: usize) -> IMat {
    a.iter()
        .map(|row| {
            (0..cols)
                .map(|j| row.iter().zip(b).map(|(x, brow)| x * brow[j]).sum())
                .collect()
        })
        .collect()
}

fn iadd(a: &mut IMat, b: &IMat) {
    for (ra, rb) in a.iter_mut().zip(b) {
        for (x, y) in ra.iter_mut().zip(rb) {
            *x += y;
        }
    }
}

fn unit_row(n: usize, j: usize) -> Vec<i64> {
    let mut r = vec![0; n];
    r[j] = 1;
    r
}

fn shuffle<T>(rng: &mut Rng, v: &mut [T]) {
    for i in (1..v.len()).rev() {
        let j = int(rng, 0, i as i64) as usize;
        v.swap(i, j);
    }
}

fn choose(rng: &mut Rng, p: f64) -> bool {
    rng.uniform() < p
}

// ---------------------------------------------------------------------------------------------
// Exact rank.

const PRIMES: [u64; 3] = [(1 << 61) - 1, 1_000_000_007, 998_244_353];

fn mulmod(a: u64, b: u64, p: u64) -> u64 {
    ((a as u128 * b as u128) % p as u128) as u64
}

fn powmod(mut a: u64, mut e: u64, p: u64) -> u64 {
    let mut r = 1;
    while e > 0 {
        if e & 1 == 1 {
            r = mulmod(r, a, p);
        }
        a = mulmod(a, a, p);
        e >>= 1;
    }
    r
}

fn rank_mod(a: &IMat, p: u64) -> usize {
    let mut rows: Vec<Vec<u64>> = a
        .iter()
        .map(|r| r.iter().map(|&x| x.rem_euclid(p as i64) as u64).collect())
        .collect();
    let cols = rows.first().map_or(0, |r| r.len());
    let mut rank = 0;
    for col in 0..cols {
        let Some(piv) = (rank..rows.len()).find(|&i| rows[i][col] != 0) else {
            continue;
        };
        rows.swap(rank, piv);
        let pivot = rows[rank].clone();
        let inv = powmod(pivot[col], p - 2, p);
        for (i, row) in rows.iter_mut().enumerate() {
            if i != rank && row[col] != 0 {
                let f = mulmod(row[col], inv, p);
                for (x, &pv) in row[col..].iter_mut().zip(&pivot[col..]) {
                    *x = (*x + p - mulmod(f, pv, p)) % p;
                }
            }
        }
        rank += 1;
    }
    rank
}

/// Rank over ℚ (rank mod p ≤ rank over ℚ, equal unless p divides every maximal nonzero minor:
/// the maximum over three primes).
pub fn rank_exact(a: &IMat) -> usize {
    PRIMES.iter().map(|&p| rank_mod(a, p)).max().unwrap_or(0)
}

fn columns(a: &IMat, cols: &[usize]) -> IMat {
    a.iter()
        .map(|r| cols.iter().map(|&j| r[j]).collect())
        .collect()
}

fn stack(a: &IMat, b: &IMat) -> IMat {
    a.iter().chain(b).cloned().collect()
}

/// The classification as ranks of integer matrices.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Exact {
    pub rank_c: usize,
    /// dim N(J_c).
    pub k: usize,
    /// dim {q̇ ∈ N(J_c): q̇_a = 0} = n_p − rank J_c[:, p].
    pub passive_motions: usize,
    /// rank of J_T,sel on that space.
    pub unbounded: usize,
    /// rank J_T,sel S − unbounded.
    pub finite: usize,
    pub case: u8,
    /// Active coordinates with e_j in the row space of J_c (S_a row j = 0).
    pub locked_actives: usize,
    pub jt_sel_nonzero: bool,
    pub duplicated_rows: bool,
    pub zero_rows: usize,
}

impl Exact {
    pub fn rank(&self) -> usize {
        self.unbounded + self.finite
    }
}

impl Mech {
    pub fn c(&self) -> usize {
        self.jc.len()
    }

    pub fn active_idx(&self) -> Vec<usize> {
        (0..self.n).filter(|&i| self.active[i]).collect()
    }

    pub fn passive_idx(&self) -> Vec<usize> {
        (0..self.n).filter(|&i| !self.active[i]).collect()
    }

    /// The selected task rows of the integer J_T (without weights: they do not change ranks).
    pub fn jt_sel_int(&self) -> IMat {
        self.rows
            .iter()
            .map(|&r| {
                if r < self.t {
                    self.jt[r].clone()
                } else {
                    vec![0; self.n]
                }
            })
            .collect()
    }

    /// Task weight of each selected row.
    pub fn row_weights(&self) -> Vec<f64> {
        self.rows
            .iter()
            .map(|&r| match self.length {
                Some(l) if r >= 3 => l,
                _ => 1.0,
            })
            .collect()
    }

    /// J_c as given (rows scaled).
    pub fn jc_f64(&self) -> Mat<f64> {
        Mat::from_fn(self.c(), self.n, |i, j| {
            self.jc[i][j] as f64 * self.scale[i]
        })
    }

    pub fn jt_sel_f64(&self) -> Mat<f64> {
        let (sel, w) = (self.jt_sel_int(), self.row_weights());
        Mat::from_fn(sel.len(), self.n, |i, j| w[i] * sel[i][j] as f64)
    }

    /// The oracle's input for row weights `w` of S_a.
    pub fn problem(&self, w: Vec<f64>) -> Problem {
        Problem {
            jt: self.jt_sel_f64(),
            jc: self.jc_f64(),
            active: self.active_idx(),
            w,
        }
    }

    /// Velocity-pass weights (1/q̇max or 1).
    pub fn velocity_w(&self) -> Vec<f64> {
        self.active_idx()
            .iter()
            .map(|&i| {
                if self.weight_velocity {
                    1.0 / self.velocity[i]
                } else {
                    1.0
                }
            })
            .collect()
    }

    /// Force-pass weights (τmax or 1).
    pub fn force_w(&self) -> Vec<f64> {
        self.active_idx()
            .iter()
            .map(|&i| {
                if self.weight_effort {
                    self.effort[i]
                } else {
                    1.0
                }
            })
            .collect()
    }

    /// The `[direct]` mechanism file.
    pub fn toml(&self) -> String {
        let list = |v: &[String]| v.join(", ");
        let names: Vec<String> = (0..self.n).map(|i| format!("\"q{i}\"")).collect();
        let act: Vec<String> = self.active.iter().map(|a| a.to_string()).collect();
        let vel: Vec<String> = self.velocity.iter().map(|x| format!("{x:?}")).collect();
        let eff: Vec<String> = self.effort.iter().map(|x| format!("{x:?}")).collect();
        format!(
            "name = \"oracle {:?}\"\n[direct]\ncoordinates = [{}]\nactive = [{}]\n\
             task_rows = {}\nconstraint_rows = {}\nvelocity = [{}]\neffort = [{}]\n",
            self.plan,
            list(&names),
            list(&act),
            self.t,
            self.c(),
            list(&vel),
            list(&eff)
        )
    }

    /// The configuration row: J_T entries, then J_c entries (row-major).
    pub fn config(&self) -> Vec<f64> {
        let jc = self.jc_f64();
        let mut q: Vec<f64> = self.jt.iter().flatten().map(|&x| x as f64).collect();
        for i in 0..self.c() {
            for j in 0..self.n {
                q.push(jc[(i, j)]);
            }
        }
        q
    }

    /// `--task` text for `TaskSelection::parse`.
    pub fn task_spec(&self) -> String {
        let v: Vec<String> = self.rows.iter().map(|r| r.to_string()).collect();
        v.join(",")
    }

    pub fn exact(&self) -> Exact {
        let (n, c) = (self.n, self.c());
        let sel = self.jt_sel_int();
        let pas = self.passive_idx();
        let rank_c = if c == 0 { 0 } else { rank_exact(&self.jc) };
        let k = n - rank_c;
        let jc_p = columns(&self.jc, &pas);
        let rank_cp = if c == 0 || pas.is_empty() {
            0
        } else {
            rank_exact(&jc_p)
        };
        let pm = pas.len() - rank_cp;
        let unbounded = if pas.is_empty() {
            0
        } else {
            rank_exact(&stack(&jc_p, &columns(&sel, &pas))) - rank_cp
        };
        let total = rank_exact(&stack(&self.jc, &sel)) - rank_c;
        let case = if pm == 0 {
            1
        } else if unbounded > 0 {
            3
        } else {
            2
        };
        let locked_actives = self
            .active_idx()
            .iter()
            .filter(|&&j| c > 0 && rank_exact(&stack(&self.jc, &vec![unit_row(n, j)])) == rank_c)
            .count();
        let nonzero = |r: &Vec<i64>| r.iter().any(|&x| x != 0);
        let mut duplicated_rows = false;
        for i in 0..c {
            for j in i + 1..c {
                if nonzero(&self.jc[i])
                    && nonzero(&self.jc[j])
                    && rank_exact(&vec![self.jc[i].clone(), self.jc[j].clone()]) == 1
                {
                    duplicated_rows = true;
                }
            }
        }
        Exact {
            rank_c,
            k,
            passive_motions: pm,
            unbounded,
            finite: total - unbounded,
            case,
            locked_actives,
            jt_sel_nonzero: sel.iter().any(nonzero),
            duplicated_rows,
            zero_rows: self.jc.iter().filter(|r| !nonzero(r)).count(),
        }
    }

    /// Category labels (each must be hit by the randomized test).
    pub fn tags(&self, ex: &Exact) -> Vec<&'static str> {
        let mut t = Vec::new();
        let (c, na) = (self.c(), self.active_idx().len());
        if c == 0 && na == self.n {
            t.push("serial fast path (c = 0, all active)");
        }
        if c == 0 && na < self.n {
            t.push("no constraints, passive coordinates");
        }
        if c > 0 && ex.zero_rows < c && ex.rank_c < c {
            t.push("J_c rank-deficient");
        }
        if ex.duplicated_rows {
            t.push("J_c duplicated rows");
        }
        if ex.zero_rows > 0 {
            t.push("J_c zero rows");
        }
        if c > 0 && ex.zero_rows == c {
            t.push("J_c all rows zero");
        }
        if ex.locked_actives > 0 && ex.locked_actives < na {
            t.push("locked actives (some)");
        }
        if ex.locked_actives == na && ex.k > 0 {
            t.push("locked actives (all, S_a = 0)");
        }
        if ex.jt_sel_nonzero && ex.rank() == 0 && ex.k > 0 {
            t.push("locked task (J_T,sel ≠ 0, J_T,sel S = 0)");
        }
        if self.plan == Plan::TwiceJc {
            t.push("J_T = 2 J_c");
        }
        if ex.k == 0 {
            t.push("no feasible motion (k = 0)");
        }
        let (lo, hi) = self
            .scale
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &s| (l.min(s), h.max(s)));
        if c > 0 && (lo < 1e-3 || hi > 1e3) {
            t.push("J_c rows scaled (factors 1e-5..1e5)");
        }
        if c > 1 && hi / lo > 1e6 {
            t.push("J_c row scales spread > 1e6");
        }
        t.push(match (self.weight_velocity, self.weight_effort) {
            (false, false) => "weighting none",
            (true, false) => "weighting velocity",
            (false, true) => "weighting effort",
            (true, true) => "weighting velocity + effort",
        });
        if self.rows.iter().filter(|&&r| r < self.t).count() < self.t {
            t.push("task: subset of the rows");
        }
        if self.rows.iter().any(|&r| r >= self.t) {
            t.push("task: a zero row selected");
        }
        if self.length.is_some() && self.rows.iter().any(|&r| r >= 3 && r < self.t) {
            t.push("task: characteristic length");
        }
        t
    }
}

/// A random mechanism of plan `plan`.
pub fn generate(rng: &mut Rng, plan: Plan) -> Mech {
    let mut n = int(rng, 1, 8) as usize;
    let needs_passive = matches!(plan, Plan::FreePassive | Plan::LockedAll);
    if needs_passive || plan == Plan::LockedSome {
        n = n.max(2);
    }
    if plan == Plan::LockedSome {
        n = n.max(3);
    }
    // Active mask.
    let mut active: Vec<bool> = match plan {
        Plan::Serial => vec![true; n],
        _ => (0..n).map(|_| choose(rng, 0.55)).collect(),
    };
    if !active.iter().any(|&a| a) {
        active[int(rng, 0, n as i64 - 1) as usize] = true;
    }
    if needs_passive && active.iter().all(|&a| a) {
        active[int(rng, 0, n as i64 - 1) as usize] = false;
        if !active.iter().any(|&a| a) {
            active[0] = true;
        }
    }
    if plan == Plan::LockedSome && active.iter().filter(|&&a| a).count() < 2 {
        active[0] = true;
        active[1] = true;
        if active.iter().all(|&a| a) {
            active[2] = false;
        }
    }
    let act: Vec<usize> = (0..n).filter(|&i| active[i]).collect();
    let pas: Vec<usize> = (0..n).filter(|&i| !active[i]).collect();
    let na = act.len();

    // J_c.
    let generic = |rng: &mut Rng, c: usize| rand_imat(rng, c, n, -3, 3);
    let mut jc: IMat = match plan {
        Plan::Serial | Plan::FreePassive => Vec::new(),
        Plan::Generic | Plan::LockedTask => {
            let c = int(rng, 1, (n as i64 - 1).max(1)) as usize;
            generic(rng, c)
        }
        Plan::TwiceJc => {
            let c = int(rng, 1, (n as i64 - 1).clamp(1, 6)) as usize;
            generic(rng, c)
        }
        Plan::Deficient => {
            let r = int(rng, 1, (n as i64 - 1).clamp(1, 4)) as usize;
            let c = r + int(rng, 1, 3) as usize;
            let a = rand_imat(rng, c, r, -2, 2);
            let b = rand_imat(rng, r, n, -3, 3);
            imul(&a, &b, n)
        }
        Plan::LockedSome | Plan::LockedAll => {
            let mut locked: Vec<usize> = act.clone();
            shuffle(rng, &mut locked);
            if plan == Plan::LockedSome {
                locked.truncate(int(rng, 1, na as i64 - 1) as usize);
            }
            // Extra random rows, leaving feasible motion (k ≥ 1).
            let room = n - locked.len();
            let extra = int(rng, 0, (room as i64 - 1).clamp(0, 2)) as usize;
            let mut base: IMat = locked.iter().map(|&j| unit_row(n, j)).collect();
            base.extend(generic(rng, extra));
            if choose(rng, 0.5) {
                // Hide the unit rows: J_c = A · base, A random (c × c0) with c ≥ c0.
                let c0 = base.len();
                let c = c0 + int(rng, 0, 1) as usize;
                let a = rand_imat(rng, c, c0, -2, 2);
                imul(&a, &base, n)
            } else {
                shuffle(rng, &mut base);
                base
            }
        }
        Plan::NoMotion => {
            let c = n + int(rng, 0, 1) as usize;
            generic(rng, c)
        }
        Plan::ZeroRows => {
            let c = int(rng, 1, n as i64) as usize;
            let mut m = if choose(rng, 0.3) {
                vec![vec![0; n]; c]
            } else {
                generic(rng, c)
            };
            let zeros = int(rng, 1, 2) as usize;
            for _ in 0..zeros {
                let at = int(rng, 0, m.len() as i64) as usize;
                m.insert(at, vec![0; n]);
            }
            m
        }
    };
    // Duplicated rows (also proportional ones), in a few more plans.
    let dup_p = match plan {
        Plan::Deficient => 0.7,
        Plan::Generic | Plan::LockedSome | Plan::LockedAll | Plan::LockedTask => 0.2,
        _ => 0.0,
    };
    if !jc.is_empty() && choose(rng, dup_p) {
        let i = int(rng, 0, jc.len() as i64 - 1) as usize;
        let f = [1, -1, 2, -3][int(rng, 0, 3) as usize];
        let row: Vec<i64> = jc[i].iter().map(|x| f * x).collect();
        let at = int(rng, 0, jc.len() as i64) as usize;
        jc.insert(at, row);
    }
    let c = jc.len();

    // J_T = C·J_c + D·E_a + G·H (t × n).
    let t = if plan == Plan::TwiceJc {
        c
    } else {
        int(rng, 1, 6) as usize
    };
    let jt: IMat = match plan {
        Plan::TwiceJc => jc
            .iter()
            .map(|r| r.iter().map(|x| 2 * x).collect())
            .collect(),
        Plan::LockedTask => {
            let cm = rand_imat(rng, t, c, -2, 2);
            imul(&cm, &jc, n)
        }
        _ => {
            let mut jt = vec![vec![0; n]; t];
            if c > 0 && choose(rng, 0.5) {
                iadd(&mut jt, &imul(&rand_imat(rng, t, c, -2, 2), &jc, n));
            }
            // Active part D (sometimes of low rank, sometimes absent).
            let u = rng.uniform();
            let d: IMat = if u < 0.1 {
                vec![vec![0; na]; t]
            } else if u < 0.35 {
                let r = int(rng, 1, t.min(na).max(1) as i64) as usize;
                imul(
                    &rand_imat(rng, t, r, -2, 2),
                    &rand_imat(rng, r, na, -2, 2),
                    na,
                )
            } else {
                rand_imat(rng, t, na, -3, 3)
            };
            for (row, drow) in jt.iter_mut().zip(&d) {
                for (x, &j) in drow.iter().zip(&act) {
                    row[j] += x;
                }
            }
            // Passive motion that moves the task (case 3 where N(S_a) ≠ {0}).
            let h = if choose(rng, 0.45) {
                0
            } else {
                int(rng, 1, 3) as usize
            };
            if h > 0 {
                let g = rand_imat(rng, t, h, -2, 2);
                let hm = rand_imat(rng, h, n, -2, 2);
                iadd(&mut jt, &imul(&g, &hm, n));
            } else if c == 0 && choose(rng, 0.5) {
                // Unconstrained passive coordinates that do not move the task: case 2.
                for row in jt.iter_mut() {
                    for &j in &pas {
                        row[j] = 0;
                    }
                }
            }
            if choose(rng, 0.1) {
                let r = int(rng, 0, t as i64 - 1) as usize;
                jt[r] = vec![0; n];
            }
            jt
        }
    };

    // Row scales of J_c over ten decades (half of the mechanisms), else 1.
    let scaled = c > 0 && choose(rng, 0.5);
    let scale: Vec<f64> = (0..c)
        .map(|_| {
            if scaled {
                10f64.powf(rng.range(-5.0, 5.0))
            } else {
                1.0
            }
        })
        .collect();
    let velocity: Vec<f64> = (0..n).map(|_| 2f64.powf(rng.range(-1.5, 1.5))).collect();
    let effort: Vec<f64> = (0..n).map(|_| 10f64.powf(rng.range(0.0, 2.0))).collect();
    let wsel = int(rng, 0, 3);
    // Task selection: a subset of the given rows, in random order; sometimes a zero row.
    let mut rows: Vec<usize> = (0..t).filter(|_| choose(rng, 0.75)).collect();
    if rows.is_empty() {
        rows.push(int(rng, 0, t as i64 - 1) as usize);
    }
    if t < 6 && choose(rng, 0.1) {
        rows.push(int(rng, t as i64, 5) as usize);
    }
    shuffle(rng, &mut rows);
    let length = choose(rng, 0.35).then(|| 10f64.powf(rng.range(-1.0, 1.0)));
    Mech {
        plan,
        n,
        active,
        t,
        jt,
        jc,
        scale,
        velocity,
        effort,
        weight_velocity: wsel & 1 == 1,
        weight_effort: wsel & 2 == 2,
        rows,
        length,
    }
}
