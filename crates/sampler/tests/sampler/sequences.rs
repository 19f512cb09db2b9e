//! Published values and distribution properties of the Sobol', Halton and random samplers.

use crate::common;

use common::{all_rows, unit_axes};
use wsmap_sampler::{Axis, Halton, Sampler, Sobol, UniformRandom, SOBOL_MAX_DIM};

fn sobol(dim: usize, count: u64, seed: Option<u64>) -> Sampler {
    Sampler::Sobol(Sobol::new(unit_axes(dim), count, seed).unwrap())
}

fn halton(dim: usize, count: u64, seed: Option<u64>) -> Sampler {
    Sampler::Halton(Halton::new(unit_axes(dim), count, seed).unwrap())
}

fn column(rows: &[f64], dim: usize, j: usize) -> Vec<f64> {
    rows.chunks(dim).map(|r| r[j]).collect()
}

#[test]
fn sobol_unscrambled_first_points_match_published_values() {
    // Joe & Kuo's generator (and e.g. SciPy's unscrambled Sobol) in Gray-code order.
    let rows = all_rows(&sobol(3, 8, None));
    let d1 = [0.0, 0.5, 0.75, 0.25, 0.375, 0.875, 0.625, 0.125];
    let d2 = [0.0, 0.5, 0.25, 0.75, 0.375, 0.875, 0.125, 0.625];
    let d3 = [0.0, 0.5, 0.25, 0.75, 0.625, 0.125, 0.875, 0.375];
    assert_eq!(column(&rows, 3, 0), d1);
    assert_eq!(column(&rows, 3, 1), d2);
    assert_eq!(column(&rows, 3, 2), d3);
}

/// Direction integers by the Bratley–Fox recurrence on the `m_k`, independent of the
/// library's 32-bit `V` recurrence: `m_k = ⊕_{l=1}^{s-1} 2^l a_l m_{k-l} ⊕ 2^s m_{k-s} ⊕ m_{k-s}`.
fn reference_sobol(s: usize, a: u32, m_init: &[u64], n: usize) -> Vec<f64> {
    const BITS: usize = 32;
    let mut m = m_init.to_vec();
    for k in s..BITS {
        let mut x = m[k - s] ^ (m[k - s] << s);
        for l in 1..s {
            if (a >> (s - 1 - l)) & 1 == 1 {
                x ^= m[k - l] << l;
            }
        }
        m.push(x);
    }
    // V_k = m_k / 2^k; point i = XOR of V_k over the bits of gray(i).
    let v: Vec<u64> = (0..BITS).map(|k| m[k] << (BITS - 1 - k)).collect();
    (0..n as u64)
        .map(|i| {
            let g = i ^ (i >> 1);
            let x = (0..BITS)
                .filter(|&k| g >> k & 1 == 1)
                .fold(0, |x, k| x ^ v[k]);
            x as f64 / (1u64 << BITS) as f64
        })
        .collect()
}

#[test]
fn sobol_matches_reference_recurrence_in_higher_dimensions() {
    // Rows (d, s, a, m) of new-joe-kuo-6.21201 with long polynomials.
    let cases: [(usize, usize, u32, &[u64]); 4] = [
        (8, 5, 2, &[1, 1, 5, 5, 17]),
        (13, 5, 14, &[1, 3, 5, 5, 31]),
        (19, 6, 25, &[1, 1, 5, 5, 19, 61]),
        (21, 7, 4, &[1, 3, 7, 13, 13, 15, 69]),
    ];
    let n = 4096;
    let rows = all_rows(&sobol(21, n as u64, None));
    for (d, s, a, m) in cases {
        assert_eq!(
            column(&rows, 21, d - 1),
            reference_sobol(s, a, m, n),
            "dimension {d}"
        );
    }
}

/// Whether each of the `2^m` dyadic intervals of `[0, 1)` holds exactly `len / 2^m` values.
fn stratified(values: &[f64], m: u32) -> bool {
    let cells = 1usize << m;
    let mut hits = vec![0usize; cells];
    for &x in values {
        assert!((0.0..1.0).contains(&x), "{x} outside [0, 1)");
        hits[(x * cells as f64) as usize] += 1;
    }
    hits.iter().all(|&h| h == values.len() / cells)
}

#[test]
fn sobol_first_2k_points_are_stratified_scrambled_or_not() {
    for seed in [None, Some(1), Some(0xdead_beef)] {
        let dim = SOBOL_MAX_DIM;
        let rows = all_rows(&sobol(dim, 1 << 12, seed));
        for k in [1u32, 4, 8, 12] {
            let n = 1usize << k;
            for j in 0..dim {
                let col = column(&rows[..n * dim], dim, j);
                for m in 0..=k {
                    assert!(
                        stratified(&col, m),
                        "seed {seed:?}, 2^{k} points, dim {j}, 2^{m} cells"
                    );
                }
            }
        }
    }
}

#[test]
fn sobol_first_two_dimensions_form_a_0_m_2_net() {
    // Every elementary box of area 2^-k holds exactly one of the first 2^k points.
    let k = 10u32;
    for seed in [None, Some(77)] {
        let rows = all_rows(&sobol(2, 1 << k, seed));
        for a in 0..=k {
            let (nx, ny) = (1usize << a, 1usize << (k - a));
            let mut hits = vec![0u8; nx * ny];
            for p in rows.chunks(2) {
                hits[(p[0] * nx as f64) as usize * ny + (p[1] * ny as f64) as usize] += 1;
            }
            assert!(
                hits.iter().all(|&h| h == 1),
                "seed {seed:?}: boxes 2^-{a} × 2^-{}",
                k - a
            );
        }
    }
}

#[test]
fn sobol_scrambling_changes_points_and_seed_none_starts_at_lower() {
    let axes = vec![Axis::new("a", -2.0, 2.0), Axis::new("b", 1.0, 3.0)];
    let plain = Sampler::Sobol(Sobol::new(axes.clone(), 4, None).unwrap());
    let mut row = [0.0; 2];
    plain.fill(0, &mut row);
    assert_eq!(row, [-2.0, 1.0]);
    plain.fill(1, &mut row);
    assert_eq!(row, [0.0, 2.0]);
    let scrambled = Sampler::Sobol(Sobol::new(axes, 4, Some(0)).unwrap());
    scrambled.fill(0, &mut row);
    assert_ne!(row, [-2.0, 1.0]);
}

#[test]
fn sobol_limits() {
    let err = Sobol::new(unit_axes(SOBOL_MAX_DIM + 1), 10, None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sampler.axes") && err.contains(&format!("at most {SOBOL_MAX_DIM}")),
        "{err}"
    );
    // Fixed columns do not use Sobol' dimensions.
    let mut axes = unit_axes(SOBOL_MAX_DIM + 3);
    for a in &mut axes[..3] {
        *a = Axis::fixed(a.name.clone(), 0.5);
    }
    assert!(Sobol::new(axes, 10, None).is_ok());
    let err = Sobol::new(unit_axes(2), (1 << 32) + 1, None)
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("sampler.count = 4294967297"), "{err}");
    let err = Sobol::new(unit_axes(2), 0, None).unwrap_err().to_string();
    assert!(err.starts_with("sampler.count = 0"), "{err}");
}

#[test]
fn halton_unscrambled_first_points_match_radical_inverses() {
    let rows = all_rows(&halton(3, 9, None));
    let close = |got: Vec<f64>, want: [f64; 9]| {
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-15, "{got:?} vs {want:?}");
        }
    };
    close(
        column(&rows, 3, 0),
        [0.0, 0.5, 0.25, 0.75, 0.125, 0.625, 0.375, 0.875, 0.0625],
    );
    let t = |n: f64| n / 9.0;
    close(
        column(&rows, 3, 1),
        [
            0.0,
            t(3.0),
            t(6.0),
            t(1.0),
            t(4.0),
            t(7.0),
            t(2.0),
            t(5.0),
            t(8.0),
        ],
    );
    let f = |n: f64| n / 5.0;
    close(
        column(&rows, 3, 2),
        [0.0, f(1.0), f(2.0), f(3.0), f(4.0), 0.04, 0.24, 0.44, 0.64],
    );
}

#[test]
fn halton_first_bk_points_are_stratified_scrambled_or_not() {
    let primes = [2u64, 3, 5, 7, 11, 13];
    for seed in [None, Some(3), Some(u64::MAX)] {
        let rows = all_rows(&halton(primes.len(), 14_641, seed));
        for (j, &b) in primes.iter().enumerate() {
            let col = column(&rows, primes.len(), j);
            for k in 1..=4u32 {
                let n = b.pow(k) as usize;
                if n > col.len() {
                    break;
                }
                let mut hits = vec![0u32; n];
                for &x in &col[..n] {
                    assert!((0.0..1.0).contains(&x));
                    // Unscrambled points lie on cell boundaries k/b^m, which are not doubles:
                    // nudge so that one rounded down still lands in its own cell.
                    hits[(x * n as f64 + 1e-9) as usize] += 1;
                }
                assert!(hits.iter().all(|&h| h == 1), "seed {seed:?} base {b}^{k}");
            }
        }
        // Jointly in bases 2 and 3: the first 2^3·3^2 points fill the 8 × 9 boxes once each.
        let mut hits = [0u8; 72];
        for p in rows.chunks(primes.len()).take(72) {
            hits[(p[0] * 8.0) as usize * 9 + (p[1] * 9.0 + 1e-9) as usize] += 1;
        }
        assert!(hits.iter().all(|&h| h == 1), "seed {seed:?}: 8 × 9 boxes");
    }
}

#[test]
fn halton_scrambling_depends_on_seed() {
    let plain = all_rows(&halton(4, 64, None));
    let a = all_rows(&halton(4, 64, Some(1)));
    let b = all_rows(&halton(4, 64, Some(2)));
    assert_eq!(a, all_rows(&halton(4, 64, Some(1))));
    assert!(plain.iter().zip(&a).filter(|(x, y)| x != y).count() > 200);
    assert!(a.iter().zip(&b).filter(|(x, y)| x != y).count() > 200);
}

#[test]
fn uniform_random_mean_variance_and_independence() {
    let n = 100_000u64;
    let axes = vec![Axis::new("a", 0.0, 1.0), Axis::new("b", -2.0, 6.0)];
    let rows = all_rows(&Sampler::Random(UniformRandom::new(axes, n, 2024).unwrap()));
    let a = column(&rows, 2, 0);
    let b: Vec<f64> = column(&rows, 2, 1)
        .iter()
        .map(|x| (x + 2.0) / 8.0)
        .collect();
    for (name, col) in [("a", &a), ("b", &b)] {
        assert!(col.iter().all(|x| (0.0..1.0).contains(x)), "{name}");
        let mean = col.iter().sum::<f64>() / n as f64;
        let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        assert!((mean - 0.5).abs() < 0.005, "{name}: mean {mean}");
        assert!((var - 1.0 / 12.0).abs() < 0.002, "{name}: variance {var}");
        // 20 bins of 5000 expected each; the chi-square statistic (19 dof) is far below 60.
        let mut bins = [0f64; 20];
        col.iter().for_each(|x| bins[(x * 20.0) as usize] += 1.0);
        let chi2: f64 = bins.iter().map(|h| (h - 5000.0).powi(2) / 5000.0).sum();
        assert!(chi2 < 60.0, "{name}: chi2 {chi2}");
    }
    let corr = |x: &[f64], y: &[f64]| {
        let m = x.len() as f64;
        let (mx, my) = (x.iter().sum::<f64>() / m, y.iter().sum::<f64>() / m);
        let cov: f64 = x.iter().zip(y).map(|(p, q)| (p - mx) * (q - my)).sum();
        let sx: f64 = x.iter().map(|p| (p - mx).powi(2)).sum();
        let sy: f64 = y.iter().map(|q| (q - my).powi(2)).sum();
        cov / (sx * sy).sqrt()
    };
    assert!(corr(&a, &b).abs() < 0.015, "columns correlated");
    assert!(
        corr(&a[1..], &a[..a.len() - 1]).abs() < 0.015,
        "consecutive rows correlated"
    );
}
