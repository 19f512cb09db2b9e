//! Helpers shared by the sampler tests.
#![allow(dead_code)]

use wsmap_sampler::{Axis, ExplicitList, Grid, GridAxis, Halton, Sampler, Sobol, UniformRandom};

/// `n` axes over `[0, 1]`, so values equal the unit-cube coordinates exactly.
pub fn unit_axes(n: usize) -> Vec<Axis> {
    (0..n)
        .map(|j| Axis::new(format!("q{}", j + 1), 0.0, 1.0))
        .collect()
}

/// Axes with distinct, asymmetric ranges and one fixed column.
pub fn mixed_axes() -> Vec<Axis> {
    vec![
        Axis::new("q1", -3.0, 2.0),
        Axis::new("q2", 0.5, 0.75),
        Axis::fixed("q3", 1.25),
        Axis::new("q4", -1e-3, 1e3),
    ]
}

/// One sampler of each kind (scrambled and not), all over `mixed_axes()`.
pub fn all_kinds() -> Vec<(&'static str, Sampler)> {
    let axes = mixed_axes();
    let mut csv = String::from("q1,q2,q3,q4\n");
    for i in 0..57 {
        csv.push_str(&format!("{},{},1.25,{}\n", i, i as f64 * 0.5, -(i as f64)));
    }
    let grid_axes = vec![
        GridAxis::new(axes[0].clone(), 7),
        GridAxis::new(axes[1].clone(), 3),
        GridAxis::new(axes[2].clone(), 1),
        GridAxis::new(axes[3].clone(), 5),
    ];
    vec![
        ("grid", Sampler::Grid(Grid::new(grid_axes).unwrap())),
        (
            "random",
            Sampler::Random(UniformRandom::new(axes.clone(), 1000, 42).unwrap()),
        ),
        (
            "sobol",
            Sampler::Sobol(Sobol::new(axes.clone(), 1000, None).unwrap()),
        ),
        (
            "sobol-scrambled",
            Sampler::Sobol(Sobol::new(axes.clone(), 1000, Some(9)).unwrap()),
        ),
        (
            "halton",
            Sampler::Halton(Halton::new(axes.clone(), 1000, None).unwrap()),
        ),
        (
            "halton-scrambled",
            Sampler::Halton(Halton::new(axes, 1000, Some(9)).unwrap()),
        ),
        (
            "list",
            Sampler::List(ExplicitList::from_csv_str(&csv, "t.csv", 4).unwrap()),
        ),
    ]
}

/// All rows of `s` via `fill`, row-major.
pub fn all_rows(s: &Sampler) -> Vec<f64> {
    let dim = s.dim();
    let mut out = vec![0.0; s.len() as usize * dim];
    for (i, row) in out.chunks_exact_mut(dim).enumerate() {
        s.fill(i as u64, row);
    }
    out
}

/// Bit patterns, so that comparisons are exact (and -0.0 differs from 0.0).
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}
