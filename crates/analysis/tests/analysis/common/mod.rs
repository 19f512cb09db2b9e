//! Shared test helpers: a tiny deterministic RNG and loading robots from `data/robots`.
#![allow(dead_code)]

use std::path::PathBuf;

use wsmap_analysis::{Analyzer, Evaluation, Settings, TaskSelection};
use wsmap_mechanism::{load_mechanism, Data, Loaded, Mechanism};
use wsmap_svd::FaerSvd;

pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        // xorshift64*
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    pub fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

pub fn robot_path(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/robots")
        .join(file)
}

pub fn load(file: &str) -> Loaded {
    load_mechanism(robot_path(file)).unwrap_or_else(|e| panic!("{file}: {e}"))
}

/// Evaluate `q` on `model` for task `task` with default settings.
pub fn eval(model: &dyn Mechanism, task: &str, q: &[f64]) -> Evaluation {
    let an = Analyzer::new(model, Settings::new(TaskSelection::parse(task).unwrap())).unwrap();
    let mut data = model.new_data();
    model.compute(q, &mut data).unwrap();
    let mut ws = an.workspace(&FaerSvd);
    an.evaluate(&data, &mut ws, &FaerSvd).unwrap()
}

pub fn eval_general(model: &dyn Mechanism, task: &str, q: &[f64]) -> Evaluation {
    let an = Analyzer::new(model, Settings::new(TaskSelection::parse(task).unwrap())).unwrap();
    let mut data = model.new_data();
    model.compute(q, &mut data).unwrap();
    let mut ws = an.workspace(&FaerSvd);
    an.evaluate_general(&data, &mut ws, &FaerSvd).unwrap()
}

pub fn computed(model: &dyn Mechanism, q: &[f64]) -> Data {
    let mut data = model.new_data();
    model.compute(q, &mut data).unwrap();
    data
}

/// A random configuration within the model's limits (±π where none).
pub fn random_q(model: &dyn Mechanism, rng: &mut Rng) -> Vec<f64> {
    model
        .config_columns()
        .iter()
        .map(|c| match (c.lower, c.upper) {
            (Some(l), Some(u)) => rng.range(l, u),
            _ => rng.range(-3.1, 3.1),
        })
        .collect()
}

pub fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(f64::MIN_POSITIVE)
}
