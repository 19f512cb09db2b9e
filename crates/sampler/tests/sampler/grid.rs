//! Full grid: Cartesian product in row-major order, endpoints, counts, overflow.

use crate::common;

use wsmap_sampler::{count_for_step, Axis, Grid, GridAxis, Sampler, SamplerError};

#[test]
fn enumerates_cartesian_product_last_axis_fastest() {
    let axes = vec![
        GridAxis::new(Axis::new("a", -1.0, 1.0), 3),
        GridAxis::new(Axis::new("b", 0.0, 10.0), 2),
        GridAxis::new(Axis::new("c", 2.0, 3.0), 5),
    ];
    let grid = Sampler::Grid(Grid::new(axes).unwrap());
    assert_eq!(grid.dim(), 3);
    assert_eq!(grid.len(), 30);
    let a = [-1.0, 0.0, 1.0];
    let b = [0.0, 10.0];
    let c = [2.0, 2.25, 2.5, 2.75, 3.0];
    let mut expected = Vec::new();
    for &x in &a {
        for &y in &b {
            for &z in &c {
                expected.extend([x, y, z]);
            }
        }
    }
    assert_eq!(common::all_rows(&grid), expected);
}

#[test]
fn endpoints_are_exact_and_values_monotone() {
    // Bounds whose interpolation would not round to the upper bound exactly.
    let axis = GridAxis::new(Axis::new("q", -0.3, 0.7000000000000001), 1001);
    assert_eq!(axis.value(0), -0.3);
    assert_eq!(axis.value(1000), 0.7000000000000001);
    for k in 1..1001 {
        assert!(axis.value(k) > axis.value(k - 1));
    }
}

#[test]
fn count_one_is_midpoint_and_fixed_axis_is_its_value() {
    let grid = Sampler::Grid(
        Grid::new(vec![
            GridAxis::new(Axis::new("a", -1.0, 3.0), 1),
            GridAxis::new(Axis::fixed("b", 0.125), 1),
        ])
        .unwrap(),
    );
    assert_eq!(grid.len(), 1);
    assert_eq!(common::all_rows(&grid), vec![1.0, 0.125]);
}

#[test]
fn step_counts() {
    // Evenly dividing ranges (up to rounding) give range/step + 1 points.
    assert_eq!(count_for_step(0.0, 1.0, 0.1), Some(11));
    assert_eq!(count_for_step(-1.0, 1.0, 0.5), Some(5));
    assert_eq!(count_for_step(0.0, 0.3, 0.1), Some(4));
    assert_eq!(count_for_step(-2.5, 2.5, 0.01), Some(501));
    // Otherwise the count is rounded up, so the spacing stays below the step.
    assert_eq!(count_for_step(0.0, 1.0, 0.3), Some(5));
    assert_eq!(count_for_step(0.0, 1.0, 5.0), Some(2));
    assert_eq!(count_for_step(2.0, 2.0, 0.1), Some(1));
    assert_eq!(count_for_step(0.0, 1.0, 0.0), None);
    assert_eq!(count_for_step(0.0, 1.0, -0.1), None);
    assert_eq!(count_for_step(0.0, 1.0, f64::NAN), None);
    assert_eq!(count_for_step(0.0, 1e300, 1e-300), None);
}

#[test]
fn product_overflow_is_detected() {
    let axes = (0..4)
        .map(|j| GridAxis::new(Axis::new(format!("q{j}"), 0.0, 1.0), 1_000_000))
        .collect();
    let err = Grid::new(axes).unwrap_err();
    assert!(matches!(err, SamplerError::Overflow { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("1000000 × 1000000 × 1000000 × 1000000"),
        "{msg}"
    );
    assert!(msg.contains("overflow"), "{msg}");

    // Exactly u64::MAX = 3 × 5 × 17 × 257 × 641 × 65537 × 6700417 still fits.
    let factors = [3u64, 5, 17, 257, 641, 65537, 6700417];
    let axes = factors
        .iter()
        .map(|&c| GridAxis::new(Axis::new("q", 0.0, 1.0), c))
        .collect();
    let grid = Sampler::Grid(Grid::new(axes).unwrap());
    assert_eq!(grid.len(), u64::MAX);
    let mut row = [0.0; 7];
    grid.fill(u64::MAX - 1, &mut row);
    assert_eq!(row, [1.0; 7]);
    let axes = factors
        .iter()
        .chain(&[2])
        .map(|&c| GridAxis::new(Axis::new("q", 0.0, 1.0), c))
        .collect();
    assert!(matches!(
        Grid::new(axes),
        Err(SamplerError::Overflow { .. })
    ));
}

#[test]
fn invalid_axes_are_refused_with_the_field() {
    let err = |axes: Vec<GridAxis>| Grid::new(axes).unwrap_err().to_string();
    let ok = GridAxis::new(Axis::new("a", 0.0, 1.0), 2);
    let msg = err(vec![ok.clone(), GridAxis::new(Axis::new("b", 0.0, 1.0), 0)]);
    assert!(msg.starts_with("sampler.axes[1].count = 0"), "{msg}");
    let msg = err(vec![
        ok.clone(),
        GridAxis::new(Axis::new("b", f64::NAN, 1.0), 2),
    ]);
    assert!(msg.starts_with("sampler.axes[1].lower = NaN"), "{msg}");
    let msg = err(vec![GridAxis::new(Axis::new("a", 2.0, 1.0), 2)]);
    assert!(
        msg.contains("sampler.axes[0]") && msg.contains("lower < upper"),
        "{msg}"
    );
    let msg = err(vec![GridAxis::new(Axis::fixed("a", 2.0), 3)]);
    assert!(
        msg.starts_with("sampler.axes[0].count = 3") && msg.contains("fixed"),
        "{msg}"
    );
    assert!(err(vec![]).contains("at least one axis"));
}
