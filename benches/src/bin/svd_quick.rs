//! Quick best-of-slices timing of the batched Jacobi (and the scalar backend) on the engine's
//! task-Jacobian shapes, with sweep statistics: `cargo run --release -p wsmap-benches --bin
//! svd_quick [-- ROUNDS [REPS] [--all-isas] [--scalar] [--diagonal] [--ur5]]`. `--ur5` takes the
//! 6 × 6 inputs from UR5 task Jacobians at random configurations (the map job's matrices). Each round times every cell once for REPS batches (interleaved, so drift on a shared
//! machine hits all cells alike); the fastest slice per cell is reported.

use std::hint::black_box;
use std::time::Instant;

use wsmap_benches::{configuration_pool, robot};
use wsmap_svd::{backend_by_name, BatchJacobi, Isa, SvdWorkspace, Vectors};
use wsmap_svd_bench::harness::Rng;

const BATCHES: usize = 64;

struct Cell {
    label: String,
    best: f64,
    sweeps: f64,
    run: Box<dyn FnMut(usize) -> (usize, usize)>,
}

fn batch_cell(bj: BatchJacobi, m: usize, n: usize, want_u: bool) -> Cell {
    let mut ws = bj.workspace(m, n, want_u).unwrap();
    let lanes = ws.lanes();
    let mut rng = Rng::new(0x5EED ^ ((m as u64) << 8 | n as u64));
    let mut ur5 = ur5_jacobians(m, n, BATCHES * lanes).into_iter();
    let inputs: Vec<Vec<f64>> = (0..BATCHES)
        .map(|_| {
            let mut v = vec![0.0; m * n * lanes];
            for l in 0..lanes {
                let a = ur5.next().unwrap_or_else(|| rng.gaussian(m, n));
                // `--diagonal`: random diagonal matrices, which need no rotation: the cost of
                // everything but the rotating sweeps (scaling, QR, one checking sweep).
                let diagonal = std::env::args().any(|a| a == "--diagonal");
                for i in 0..m {
                    for j in 0..n {
                        let keep = !diagonal || i == j;
                        v[(i * n + j) * lanes + l] = if keep { a[(i, j)] } else { 0.0 };
                    }
                }
            }
            v
        })
        .collect();
    let label = format!(
        "{}-{} {m}x{n} {}",
        BatchJacobi::NAME,
        bj.isa().name(),
        if want_u { "s+U" } else { "s" }
    );
    Cell {
        label,
        best: f64::INFINITY,
        sweeps: 0.0,
        run: Box::new(move |reps| {
            let mut sweeps = 0;
            for r in 0..reps {
                ws.input_mut().copy_from_slice(&inputs[r % BATCHES]);
                sweeps += ws.run(lanes).unwrap();
                black_box(ws.singular_values());
                black_box(ws.u());
            }
            (reps * lanes, sweeps)
        }),
    }
}

/// With `--ur5` and a 6 × 6 shape, `count` UR5 task Jacobians; otherwise none.
fn ur5_jacobians(m: usize, n: usize, count: usize) -> Vec<faer::Mat<f64>> {
    if (m, n) != (6, 6) || !std::env::args().any(|a| a == "--ur5") {
        return Vec::new();
    }
    let arm = robot("ur5.toml");
    let mut data = arm.new_data();
    configuration_pool(&*arm, count)
        .chunks_exact(6)
        .map(|q| {
            arm.compute(q, &mut data).unwrap();
            data.jt.clone()
        })
        .collect()
}

fn scalar_cell(m: usize, n: usize, want_u: bool) -> Cell {
    let b = backend_by_name("jacobi").unwrap();
    let uk = if want_u { Vectors::Thin } else { Vectors::None };
    let mut ws = SvdWorkspace::for_backend(b, &[(m, n, uk, Vectors::None)]);
    let mut rng = Rng::new(0x5EED ^ ((m as u64) << 8 | n as u64));
    let mats: Vec<_> = (0..BATCHES).map(|_| rng.gaussian(m, n)).collect();
    let k = m.min(n);
    let mut s = vec![0.0; k];
    let mut u = faer::Mat::<f64>::zeros(m, k);
    Cell {
        label: format!("jacobi {m}x{n} {}", if want_u { "s+U" } else { "s" }),
        best: f64::INFINITY,
        sweeps: f64::NAN,
        run: Box::new(move |reps| {
            for r in 0..reps {
                let a = black_box(mats[r % BATCHES].as_ref());
                if want_u {
                    b.svd(a, &mut s, Some(u.as_mut()), None, ws.stack())
                        .unwrap();
                } else {
                    b.singular_values(a, &mut s, ws.stack()).unwrap();
                }
            }
            (reps, 0)
        }),
    }
}

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(100);
    let reps: usize = std::env::args()
        .nth(2)
        .and_then(|a| a.parse().ok())
        .unwrap_or(250);
    let scalar = std::env::args().any(|a| a == "--scalar");
    let mut cells = Vec::new();
    for (m, n) in [(6, 6), (6, 7)] {
        for want_u in [false, true] {
            for isa in Isa::ALL {
                let all = std::env::args().any(|a| a == "--all-isas");
                if let Some(bj) = BatchJacobi::with_isa(isa)
                    .filter(|_| all || isa == wsmap_svd::Arch::detect().isa())
                {
                    cells.push(batch_cell(bj, m, n, want_u));
                }
            }
            if scalar {
                cells.push(scalar_cell(m, n, want_u));
            }
        }
    }
    for c in &mut cells {
        (c.run)(200);
    }
    for _ in 0..rounds {
        for c in &mut cells {
            let t = Instant::now();
            let (mats, sweeps) = (c.run)(reps);
            let ns = t.elapsed().as_nanos() as f64 / mats as f64;
            c.best = c.best.min(ns);
            if !c.sweeps.is_nan() {
                c.sweeps = sweeps as f64 / reps as f64;
            }
        }
    }
    for c in &cells {
        println!(
            "{:<34} {:>8.1} ns/matrix  sweeps/batch {:.2}",
            c.label, c.best, c.sweeps
        );
    }
}
