//! The `[sampler]` job table: TOML parsing, defaults, validation messages, size limits.

use crate::common;

use serde::Deserialize;
use wsmap_sampler::{Axis, Limit, Sampler, SamplerError, SamplerKind, SamplerSpec};

#[derive(Deserialize)]
struct Job {
    sampler: SamplerSpec,
}

fn parse(toml_text: &str) -> Result<SamplerSpec, String> {
    toml::from_str::<Job>(toml_text)
        .map(|j| j.sampler)
        .map_err(|e| e.to_string())
}

/// A 6-joint arm; q4 is continuous (no limits).
fn arm() -> Vec<Axis> {
    vec![
        Axis::new("q1", -3.0, 3.0),
        Axis::new("q2", -2.0, 2.0),
        Axis::new("q3", -1.0, 1.0),
        Axis::new("q4", f64::NEG_INFINITY, f64::INFINITY),
        Axis::new("q5", -2.0, 2.0),
        Axis::new("q6", 0.0, 1.0),
    ]
}

fn build(toml_text: &str) -> Result<Sampler, SamplerError> {
    parse(toml_text).unwrap().build(&arm(), Limit::default())
}

fn build_err(toml_text: &str) -> String {
    match build(toml_text) {
        Ok(s) => panic!("built {} for\n{toml_text}", s.describe()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn grid_slice_with_fixed_joints() {
    let s = build(
        r#"
        [sampler]
        kind = "grid"
        count = 3
        fixed = { q3 = 0.5, q4 = 0, q5 = -1.5, q6 = 1 }
        "#,
    )
    .unwrap();
    assert_eq!((s.dim(), s.len()), (6, 9));
    let rows = common::all_rows(&s);
    let expected: Vec<f64> = [-3.0, 0.0, 3.0]
        .iter()
        .flat_map(|&a| [-2.0, 0.0, 2.0].map(|b| [a, b, 0.5, 0.0, -1.5, 1.0]))
        .flatten()
        .collect();
    assert_eq!(rows, expected);
}

#[test]
fn grid_per_axis_settings() {
    let s = build(
        r#"
        [sampler]
        kind = "grid"
        axes = [
          { name = "q1", lower = -1, upper = 1, step = 0.5 },
          { count = 2 },
          { value = 0.25 },
          { lower = 0, upper = 6.5, count = 4 },
          { count = 1 },
          { step = 0.1 },
        ]
        "#,
    )
    .unwrap();
    let Sampler::Grid(g) = &s else { panic!() };
    let counts: Vec<u64> = g.axes().iter().map(|a| a.count).collect();
    assert_eq!(counts, [5, 2, 1, 4, 1, 11]);
    assert_eq!(s.len(), 440);
    let mut row = [0.0; 6];
    s.fill(0, &mut row);
    assert_eq!(row, [-1.0, -2.0, 0.25, 0.0, 0.0, 0.0]);
    s.fill(439, &mut row);
    assert_eq!(row, [1.0, 2.0, 0.25, 6.5, 0.0, 1.0]);
}

#[test]
fn point_set_kinds_from_toml() {
    for kind in ["random", "sobol", "halton"] {
        let s = build(&format!(
            r#"
            [sampler]
            kind = "{kind}"
            count = 1000
            seed = 11
            axes = [{{}}, {{}}, {{}}, {{ lower = -3.5, upper = 3.5 }}, {{}}, {{ value = 0.5 }}]
            "#
        ))
        .unwrap();
        assert_eq!((s.dim(), s.len()), (6, 1000), "{kind}");
        let rows = common::all_rows(&s);
        let limits = [
            (-3.0, 3.0),
            (-2.0, 2.0),
            (-1.0, 1.0),
            (-3.5, 3.5),
            (-2.0, 2.0),
        ];
        for row in rows.chunks(6) {
            for (x, (lo, hi)) in row.iter().zip(limits) {
                assert!((lo..=hi).contains(x), "{kind}: {x} outside [{lo}, {hi}]");
            }
            assert_eq!(row[5], 0.5);
        }
    }
    // Sobol without a seed is the plain sequence: its first point is the lower corner.
    let s = build(
        r#"
        [sampler]
        kind = "sobol"
        count = 8
        fixed = { q4 = 0.0 }
        "#,
    )
    .unwrap();
    let mut row = [9.0; 6];
    s.fill(0, &mut row);
    assert_eq!(row, [-3.0, -2.0, -1.0, 0.0, -2.0, 0.0]);
    // Random without a seed uses seed 0.
    let a = build("[sampler]\nkind = \"random\"\ncount = 4\nfixed = { q4 = 0.0 }").unwrap();
    let b =
        build("[sampler]\nkind = \"random\"\ncount = 4\nseed = 0\nfixed = { q4 = 0.0 }").unwrap();
    assert_eq!(common::all_rows(&a), common::all_rows(&b));
}

#[test]
fn unknown_fields_are_rejected() {
    let err = parse("[sampler]\nkind = \"grid\"\ncount = 3\ncolour = \"red\"").unwrap_err();
    assert!(err.contains("unknown field `colour`"), "{err}");
    let err = parse("[sampler]\nkind = \"grid\"\naxes = [{ cont = 3 }]").unwrap_err();
    assert!(err.contains("unknown field `cont`"), "{err}");
    let err = parse("[sampler]\nkind = \"latin\"\ncount = 3").unwrap_err();
    assert!(err.contains("latin"), "{err}");
    let err = parse("[sampler]\ncount = 3").unwrap_err();
    assert!(err.contains("missing field `kind`"), "{err}");
    let err = parse("[sampler]\nkind = \"grid\"\ncount = -3").unwrap_err();
    assert!(err.contains("count"), "{err}");
}

#[test]
fn spec_round_trips_through_toml() {
    let text = r#"
        kind = "halton"
        count = 500
        seed = 3
        axes = [{ name = "q1", lower = -1.0 }, {}, {}, { lower = 0.0, upper = 1.0 }, {}, {}]
        fixed = { q2 = 0.5 }
        max_configurations = 1000
    "#;
    let spec: SamplerSpec = toml::from_str(text).unwrap();
    assert_eq!(spec.kind, SamplerKind::Halton);
    let again: SamplerSpec = toml::from_str(&toml::to_string(&spec).unwrap()).unwrap();
    assert_eq!(spec, again);
}

#[test]
fn fields_not_used_by_the_kind_are_rejected() {
    let cases = [
        (
            "kind = \"grid\"\ncount = 3\nseed = 4",
            "sampler.seed = 4: not used by kind = \"grid\"",
        ),
        (
            "kind = \"sobol\"\ncount = 8\nstep = 0.1",
            "sampler.step = 0.1: not used by kind = \"sobol\"",
        ),
        (
            "kind = \"random\"\ncount = 8\naxes = [{}, {count = 3}, {}, {}, {}, {}]",
            "sampler.axes[1].count = 3: not used by kind = \"random\"",
        ),
        (
            "kind = \"list\"\nfile = \"x.csv\"\ncount = 3",
            "sampler.count = 3: not used by kind = \"list\"",
        ),
        (
            "kind = \"halton\"\ncount = 8\nfile = \"x.csv\"",
            "sampler.file = \"x.csv\": not used",
        ),
        ("kind = \"sobol\"", "sampler.count is missing"),
        ("kind = \"list\"", "sampler.file is missing"),
        (
            "kind = \"grid\"\ncount = 3\nstep = 0.5",
            "sampler.step = 0.5: give either",
        ),
    ];
    for (body, want) in cases {
        let msg = build_err(&format!("[sampler]\n{body}"));
        assert!(msg.starts_with(want), "{body}\n→ {msg}");
    }
}

#[test]
fn invalid_values_name_the_field_and_value() {
    let fixed_q4 = "fixed = { q4 = 0.0 }";
    let cases = [
        (
            "kind = \"grid\"\naxes = [{count=2}, {count=2}, {count=2}, {value=0}, {count=2}, {count=2, step=0.1}]"
                .to_string(),
            "sampler.axes[5].step = 0.1: give either sampler.axes[5].count or sampler.axes[5].step",
        ),
        (
            "kind = \"grid\"\ncount = 2\naxes = [{}, {step = -0.1}, {}, {value = 0}, {}, {}]".into(),
            "sampler.axes[1].step = -0.1: must be a positive number",
        ),
        (
            "kind = \"grid\"\ncount = 2\naxes = [{}, {}, {count = 0}, {value = 0}, {}, {}]".into(),
            "sampler.axes[2].count = 0:",
        ),
        (format!("kind = \"grid\"\ncount = 0\n{fixed_q4}"), "sampler.count = 0:"),
        (format!("kind = \"grid\"\nstep = 0.0\n{fixed_q4}"), "sampler.step = 0.0:"),
        (format!("kind = \"sobol\"\ncount = 0\n{fixed_q4}"), "sampler.count = 0:"),
        (
            "kind = \"sobol\"\ncount = 8\naxes = [{lower = nan}, {}, {}, {value = 0}, {}, {}]".into(),
            "sampler.axes[0].lower = NaN: must be a finite number",
        ),
        // Numbers in shortest form, and bounded.
        (
            "kind = \"grid\"\ncount = 2\naxes = [{}, {step = -1e-300}, {}, {value = 0}, {}, {}]".into(),
            "sampler.axes[1].step = -1e-300: must be a positive number",
        ),
        (
            "kind = \"sobol\"\ncount = 8\naxes = [{upper = 1e7}, {}, {}, {value = 0}, {}, {}]".into(),
            "sampler.axes[0].upper = 10000000.0: must be a finite number within ±1e6",
        ),
        (
            "kind = \"sobol\"\ncount = 8\naxes = [{}, {}, {}, {value = -1e300}, {}, {}]".into(),
            "sampler.axes[3].value = -1e300: must be a finite number within ±1e6",
        ),
        (
            "kind = \"sobol\"\ncount = 8\naxes = [{}, {lower = 2.0}, {}, {value = 0}, {}, {}]".into(),
            "sampler.axes[1] = { lower = 2.0, upper = 2.0 }: column `q2` needs lower < upper (upper from the joint limits)",
        ),
        (
            "kind = \"random\"\ncount = 8".into(),
            "sampler.axes[3].lower = -inf: column `q4` has no finite lower joint limit; set sampler.axes[3].lower",
        ),
        (
            "kind = \"random\"\ncount = 8\naxes = [{}, {}, {}]".into(),
            "sampler.axes = [3 entries]: the mechanism has 6 configuration columns (q1, q2, q3, q4, q5, q6)",
        ),
        (
            "kind = \"random\"\ncount = 8\nfixed = { q7 = 1.0 }".into(),
            "sampler.fixed.q7 = 1.0: no configuration column is named `q7`",
        ),
        (
            "kind = \"random\"\ncount = 8\naxes = [{}, {}, {}, {value = 0.0}, {}, {}]\nfixed = { q4 = 1.0 }"
                .into(),
            "sampler.fixed.q4 = 1.0: column `q4` is also fixed by sampler.axes[3].value",
        ),
        (
            "kind = \"grid\"\ncount = 2\naxes = [{}, {}, {}, {value = 0.0, lower = -1.0}, {}, {}]".into(),
            "sampler.axes[3].lower = -1.0: column `q4` is fixed at 0.0",
        ),
        (
            "kind = \"grid\"\ncount = 2\naxes = [{}, {name = \"q3\"}, {}, {value = 0}, {}, {}]".into(),
            "sampler.axes[1].name = \"q3\": configuration column 1 is `q2`",
        ),
        (
            format!("kind = \"grid\"\n{fixed_q4}\naxes = [{{}}, {{}}, {{}}, {{}}, {{}}, {{count = 3}}]"),
            "sampler.axes[0].count is missing",
        ),
        (format!("kind = \"grid\"\ncount = 2\nmax_configurations = 0\n{fixed_q4}"), "sampler.max_configurations = 0"),
    ];
    for (body, want) in cases {
        let msg = build_err(&format!("[sampler]\n{body}"));
        assert!(msg.starts_with(want), "{body}\n→ {msg}\n  expected {want}");
    }
}

#[test]
fn quasi_random_dimension_limits_count_free_columns() {
    let wide: Vec<Axis> = (0..40)
        .map(|j| Axis::new(format!("j{j}"), 0.0, 1.0))
        .collect();
    let spec = parse("[sampler]\nkind = \"sobol\"\ncount = 16").unwrap();
    let msg = spec.build(&wide, Limit::default()).unwrap_err().to_string();
    assert!(
        msg.contains("40 free columns") && msg.contains("at most 32"),
        "{msg}"
    );
    let mut spec = spec;
    spec.fixed = (0..8).map(|j| (format!("j{j}"), 0.5)).collect();
    assert_eq!(spec.build(&wide, Limit::default()).unwrap().dim(), 40);
}

#[test]
fn grid_size_overflow_is_reported() {
    let msg = build_err("[sampler]\nkind = \"grid\"\ncount = 2000000\nfixed = { q4 = 0.0 }");
    assert!(
        msg.contains("2000000 × 2000000 × 2000000 × 1 × 2000000 × 2000000"),
        "{msg}"
    );
    assert!(msg.contains("overflow"), "{msg}");
    let msg = build_err("[sampler]\nkind = \"grid\"\ncount = 2\naxes = [{step = 1e-300}, {}, {}, {value = 0}, {}, {}]");
    assert!(
        msg.starts_with("sampler.axes[0].step") && msg.contains("overflow"),
        "{msg}"
    );
}

#[test]
fn large_sets_are_refused_with_their_size_until_confirmed() {
    // 101^5 = 10 510 100 501 configurations.
    let text = "[sampler]\nkind = \"grid\"\ncount = 101\nfixed = { q4 = 0.0 }";
    let spec = parse(text).unwrap();
    let err = spec.build(&arm(), Limit::default()).unwrap_err();
    let SamplerError::TooLarge { size, max, .. } = &err else {
        panic!("{err:?}")
    };
    assert_eq!((*size, *max), (10_510_100_501, Limit::DEFAULT_MAX));
    let msg = err.to_string();
    assert!(
        msg.contains("the grid 101 × 101 × 101 × 1 × 101 × 101 has 10510100501 configurations"),
        "{msg}"
    );
    assert!(
        msg.contains("max_configurations = 10510100501") && msg.contains("--yes-large"),
        "{msg}"
    );

    let confirmed = Limit {
        confirmed: true,
        ..Limit::default()
    };
    assert_eq!(spec.build(&arm(), confirmed).unwrap().len(), 10_510_100_501);
    let raised = parse(&format!("{text}\nmax_configurations = 10510100501")).unwrap();
    assert_eq!(
        raised.build(&arm(), Limit::default()).unwrap().len(),
        10_510_100_501
    );
    // The job's own limit may also be lower than the engine's.
    let lowered = parse("[sampler]\nkind = \"sobol\"\ncount = 4096\nfixed = { q4 = 0.0 }\nmax_configurations = 1000").unwrap();
    let msg = lowered
        .build(&arm(), Limit::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("kind = \"sobol\" with count = 4096 has 4096 configurations, more than the limit of 1000"), "{msg}");
}

#[test]
fn list_from_file_checks_header_against_columns() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("sampler-spec-list");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("good.csv"),
        "q1,q2,q3,q4,q5,q6\n# comment\n\n1,2,3,4,5,6\n0,0,0,0,0,0.5\n",
    )
    .unwrap();
    std::fs::write(dir.join("swapped.csv"), "q1,q3,q2,q4,q5,q6\n1,2,3,4,5,6\n").unwrap();

    let mut spec = parse("[sampler]\nkind = \"list\"\nfile = \"good.csv\"").unwrap();
    spec.resolve_paths(&dir);
    let s = spec.build(&arm(), Limit::default()).unwrap();
    assert_eq!(
        common::all_rows(&s),
        [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5]
    );
    let lowered = Limit {
        max: 1,
        confirmed: false,
    };
    assert!(matches!(
        spec.build(&arm(), lowered),
        Err(SamplerError::TooLarge { size: 2, .. })
    ));

    let mut spec = parse("[sampler]\nkind = \"list\"\nfile = \"swapped.csv\"").unwrap();
    spec.resolve_paths(&dir);
    let msg = spec
        .build(&arm(), Limit::default())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("swapped.csv: line 1, column 2:") && msg.contains("column 2 is `q2`"),
        "{msg}"
    );

    let mut spec = parse("[sampler]\nkind = \"list\"\nfile = \"missing.csv\"").unwrap();
    spec.resolve_paths(&dir);
    let err = spec.build(&arm(), Limit::default()).unwrap_err();
    assert!(
        matches!(err, SamplerError::Io { .. }) && err.to_string().contains("missing.csv"),
        "{err}"
    );
}
