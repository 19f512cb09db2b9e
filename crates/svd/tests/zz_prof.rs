mod common;
use common::*;
use faer::Mat;
use wsmap_svd::*;
#[test]
#[ignore]
fn prof() {
    let mut rng = Rng::new(5);
    let (m, n) = (6, 6);
    let mats: Vec<Mat<f64>> = (0..64).map(|_| rng.gaussian_mat(m, n)).collect();
    let what = std::env::var("ZZ").unwrap_or_default();
    let mut s = vec![0.0; 6];
    if what == "scalar" {
        let b = JacobiSvd;
        let mut ws = SvdWorkspace::new(b.scratch_req(m, n, Vectors::None, Vectors::None));
        for _ in 0..20000 {
            for a in &mats {
                b.singular_values(a.as_ref(), &mut s, ws.stack()).unwrap();
            }
        }
    } else {
        let isa = if what == "avx2" {
            BatchIsa::Avx2
        } else {
            BatchIsa::Avx512
        };
        let mut ws = BatchJacobi::with_isa(isa)
            .unwrap()
            .workspace(m, n, false)
            .unwrap();
        let l = ws.lanes();
        for _ in 0..20000 {
            for ch in mats.chunks(l) {
                for (i, a) in ch.iter().enumerate() {
                    ws.set_lane(i, a.as_ref()).unwrap();
                }
                ws.run(ch.len()).unwrap();
                ws.lane_singular_values(0, &mut s);
            }
        }
    }
}
