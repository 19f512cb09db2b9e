mod common;
use common::*;
use faer::Mat;
use std::time::Instant;
use wsmap_svd::*;
#[test]
#[ignore]
fn time() {
    let mut rng = Rng::new(5);
    for &(m, n) in &[(6usize, 6usize), (6, 7), (3, 3), (6, 12)] {
        let mats: Vec<Mat<f64>> = (0..64).map(|_| rng.gaussian_mat(m, n)).collect();
        let k = m.min(n);
        let mut s = vec![0.0; k];
        for b in [&FaerSvd as &dyn SvdBackend, &JacobiSvd] {
            let mut ws = SvdWorkspace::new(b.scratch_req(m, n, Vectors::None, Vectors::None));
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t = Instant::now();
                let mut cnt = 0;
                while t.elapsed().as_secs_f64() < 0.05 {
                    for a in &mats {
                        b.singular_values(a.as_ref(), &mut s, ws.stack()).unwrap();
                    }
                    cnt += mats.len();
                }
                best = best.min(t.elapsed().as_secs_f64() * 1e9 / cnt as f64);
            }
            println!("{m}x{n} {}: {best:.0} ns", b.name());
        }
        for isa in BatchIsa::ALL {
            for want_u in [false, true] {
                let Some(bj) = BatchJacobi::with_isa(isa) else {
                    continue;
                };
                let mut ws = bj.workspace(m, n, want_u).unwrap();
                let l = ws.lanes();
                let mut best = f64::INFINITY;
                let mut sw = 0;
                let mut runs = 0usize;
                for _ in 0..5 {
                    let t = Instant::now();
                    let mut cnt = 0;
                    while t.elapsed().as_secs_f64() < 0.05 {
                        for ch in mats.chunks(l) {
                            for (i, a) in ch.iter().enumerate() {
                                ws.set_lane(i, a.as_ref()).unwrap();
                            }
                            sw += ws.run(ch.len()).unwrap();
                            runs += 1;
                            ws.lane_singular_values(0, &mut s);
                        }
                        cnt += mats.len();
                    }
                    best = best.min(t.elapsed().as_secs_f64() * 1e9 / cnt as f64);
                }
                println!(
                    "{m}x{n} batch {} u={want_u}: {best:.0} ns (sweeps {:.2})",
                    isa.name(),
                    sw as f64 / runs as f64
                );
            }
        }
    }
}
