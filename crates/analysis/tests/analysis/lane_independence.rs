//! The batched Jacobi on real task Jacobians: every lane's singular values are the scalar
//! backend's bits whatever its neighbours. (Before lanes stopped on their own, a converged lane
//! swept again beside slower ones came out an ulp apart for a few UR5 configurations in 10⁶.)

use faer::Mat;
use wsmap_mechanism::load_mechanism;
use wsmap_svd::{svd_owned, BatchJacobi, Isa, JacobiSvd, Vectors};
use wsmap_test_support::{robot, Rng};

#[test]
fn ur5_lanes_match_the_scalar_backend_beside_any_neighbours() {
    let model = load_mechanism(robot("ur5.toml")).unwrap().model;
    let n = model.config_columns().len();
    let mut data = model.new_data();
    let mut rng = Rng::new(5);
    let mut jt = || {
        let q: Vec<f64> = (0..n).map(|_| rng.range(-3.2, 3.2)).collect();
        model.compute(&q, &mut data).unwrap();
        Mat::from_fn(6, n, |i, j| data.jt[(i, j)])
    };
    let mut differing = 0;
    let batches = 4000;
    for bj in Isa::ALL.into_iter().filter_map(BatchJacobi::with_isa) {
        let mut ws = bj.workspace(6, n, false).unwrap();
        let mut s = [0.0; 6];
        for _ in 0..batches {
            let mats: Vec<Mat<f64>> = (0..ws.lanes()).map(|_| jt()).collect();
            for (l, a) in mats.iter().enumerate() {
                ws.set_lane(l, a.as_ref()).unwrap();
            }
            ws.run(ws.lanes()).unwrap();
            for (l, a) in mats.iter().enumerate() {
                ws.lane_singular_values(l, &mut s);
                let alone = svd_owned(&JacobiSvd, a.as_ref(), Vectors::None).unwrap();
                differing += s
                    .iter()
                    .zip(&alone.s)
                    .any(|(x, y)| x.to_bits() != y.to_bits()) as usize;
            }
        }
    }
    assert_eq!(differing, 0);
}
