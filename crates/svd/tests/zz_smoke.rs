mod common;
use common::*;
use wsmap_svd::*;
#[test]
fn smoke() {
    let mut rng = Rng::new(5);
    for &(m, n) in &[
        (1, 1),
        (2, 2),
        (3, 3),
        (6, 6),
        (6, 7),
        (7, 6),
        (3, 12),
        (12, 3),
        (6, 12),
        (1, 5),
        (5, 1),
        (36, 42),
    ] {
        let k = m.min(n);
        let truth = random_spectrum(&mut rng, k);
        let a = with_spectrum(&mut rng, m, n, &truth);
        for vk in [Vectors::None, Vectors::Thin, Vectors::Full] {
            let r = svd_owned(&JacobiSvd, a.as_ref(), vk).unwrap();
            for i in 0..k {
                assert!(
                    (r.s[i] - truth[i]).abs() < 1e-13 * truth[0],
                    "{m}x{n} {i} {} {}",
                    r.s[i],
                    truth[i]
                );
            }
            if let (Some(u), Some(v)) = (&r.u, &r.v) {
                let rec = compose(u.as_ref(), &r.s, v.as_ref());
                let e = frob(sub(a.as_ref(), rec.as_ref()).as_ref());
                assert!(e < 1e-13 * frob(a.as_ref()), "{m}x{n} {vk:?} rec {e}");
                assert!(orthonormality_error(u.as_ref()) < 1e-13, "{m}x{n} {vk:?} U");
                assert!(orthonormality_error(v.as_ref()) < 1e-13, "{m}x{n} {vk:?} V");
            }
        }
    }
}
#[test]
fn batch_eq_scalar() {
    let mut rng = Rng::new(7);
    for m in 1..=6 {
        for n in 1..=12 {
            for isa in BatchIsa::ALL {
                let Some(bj) = BatchJacobi::with_isa(isa) else {
                    continue;
                };
                for want_u in [false, true] {
                    let mut ws = bj.workspace(m, n, want_u).unwrap();
                    let l = ws.lanes();
                    for count in [1, l - 1, l] {
                        let mats: Vec<_> = (0..count).map(|_| rng.gaussian_mat(m, n)).collect();
                        for (i, a) in mats.iter().enumerate() {
                            ws.set_lane(i, a.as_ref()).unwrap();
                        }
                        ws.run(count).unwrap();
                        for (i, a) in mats.iter().enumerate() {
                            let r = svd_owned(&JacobiSvd, a.as_ref(), Vectors::Full).unwrap();
                            let mut s = vec![0.0; m.min(n)];
                            ws.lane_singular_values(i, &mut s);
                            assert_eq!(s, r.s, "{m}x{n} {isa:?} lane {i}");
                            if want_u {
                                let mut u = faer::Mat::zeros(m, m);
                                ws.lane_u(i, u.as_mut()).unwrap();
                                assert_eq!(u, r.u.clone().unwrap(), "{m}x{n} {isa:?} U lane {i}");
                            }
                        }
                    }
                }
            }
        }
    }
}
