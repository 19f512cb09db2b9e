//! Quick best-of-slices timing of serial-arm kinematics per configuration: `Mechanism::compute`
//! next to the lockstep `compute_batch` of 8 (detected ISA and each one forced), for UR5 and
//! Panda: `cargo run --profile profiling -p wsmap-benches --bin kin_quick [-- ROUNDS]`. Each
//! round times every cell once over the same 1024 configurations (interleaved, so drift on a
//! shared machine hits all cells alike); the fastest slice per cell is reported.

use std::hint::black_box;
use std::time::Instant;

use wsmap_benches::{configuration_pool, robot};
use wsmap_mechanism::{Mechanism, Model, BATCH_LANES};
use wsmap_svd::{Arch, Isa};

const POOL: usize = 1024;

fn pool(m: &dyn Mechanism) -> Vec<f64> {
    configuration_pool(m, POOL)
}

struct Cell {
    label: String,
    best: f64,
    run: Box<dyn FnMut()>,
}

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    let mut cells = Vec::new();
    for (name, file) in [("ur5", "ur5.toml"), ("panda", "panda.toml")] {
        let Model::Serial(arm) = robot(file) else {
            panic!("{file} is not a serial arm")
        };
        let n = arm.config_columns().len();
        let qs = pool(&arm);
        {
            let (arm, qs) = (arm.clone(), qs.clone());
            let mut data = arm.new_data();
            cells.push(Cell {
                label: format!("{name} compute"),
                best: f64::INFINITY,
                run: Box::new(move || {
                    for q in qs.chunks_exact(n) {
                        arm.compute(black_box(q), &mut data).unwrap();
                        black_box(&data.jt);
                    }
                }),
            });
        }
        let forced = Isa::available().into_iter().filter_map(Arch::new).map(Some);
        for isa in std::iter::once(None).chain(forced) {
            let (arm, qs) = (arm.clone(), qs.clone());
            let mut out = arm.batch_kinematics().unwrap().new_batch_data();
            cells.push(Cell {
                label: match isa {
                    None => format!("{name} compute_batch8"),
                    Some(i) => format!("{name} compute_batch8 {}", i.isa()),
                },
                best: f64::INFINITY,
                run: Box::new(move || {
                    let bk = arm.batch_kinematics().unwrap();
                    for b in qs.chunks_exact(n * BATCH_LANES) {
                        let mut refs: [&[f64]; BATCH_LANES] = [&[]; BATCH_LANES];
                        for (r, q) in refs.iter_mut().zip(b.chunks_exact(n)) {
                            *r = q;
                        }
                        match isa {
                            None => bk.compute_batch(Arch::detect(), black_box(&refs), &mut out),
                            Some(i) => arm.compute_batch_with(i, black_box(&refs), &mut out),
                        }
                        black_box(&out.jt);
                    }
                }),
            });
        }
    }
    for c in &mut cells {
        (c.run)();
    }
    for _ in 0..rounds {
        for c in &mut cells {
            let t = Instant::now();
            (c.run)();
            let ns = t.elapsed().as_nanos() as f64 / POOL as f64;
            c.best = c.best.min(ns);
        }
    }
    for c in &cells {
        println!("{:<32} {:>7.1} ns/configuration", c.label, c.best);
    }
}
