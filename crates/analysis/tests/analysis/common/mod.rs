//! Shared test helpers: loading robots from `data/robots`, evaluating, random configurations
//! (the RNG and the paths are wsmap-test-support's).
#![allow(dead_code)]

use wsmap_analysis::{Analyzer, Evaluation, Settings, TaskSelection};
use wsmap_mechanism::{load_mechanism, Data, Loaded, Mechanism};
use wsmap_svd::FaerSvd;

pub use wsmap_test_support::{robot, Rng};

pub fn load(file: &str) -> Loaded {
    load_mechanism(robot(file)).unwrap_or_else(|e| panic!("{file}: {e}"))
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
