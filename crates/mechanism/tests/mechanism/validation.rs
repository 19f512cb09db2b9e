//! Load-time validation: every value a mechanism file or its URDF gives is checked when it is
//! loaded, so the error names the file and the field, never a configuration row later on.

use wsmap_mechanism::load_mechanism_str;
use wsmap_test_support::robots_dir;

fn err(text: &str) -> String {
    match load_mechanism_str(text, "m.toml") {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

fn serial(table: &str) -> String {
    format!("name = \"t\"\n[serial]\n{table}\n")
}

#[test]
fn huge_and_non_finite_lengths_are_refused_with_their_field() {
    // A base at -1e308 used to surface as "SVD did not converge" on a configuration row.
    let e = err(&serial(
        "base = { xyz = [-1e308, 0, 0] }\njoints = [{ a = 1.0 }]",
    ));
    assert!(e.contains("m.toml: field `serial.base.xyz`"), "{e}");
    assert!(e.contains("|x| ≤ 1e6") && e.contains("-1e308"), "{e}");
    let e = err(&serial("joints = [{ a = 1.0 }, { d = 2e6 }]"));
    assert!(
        e.contains("`serial.joints[1].d`") && e.contains("2000000.0"),
        "{e}"
    );
    let e = err(&serial("joints = [{ alpha = nan }]"));
    assert!(
        e.contains("`serial.joints[0].alpha`") && e.contains("NaN"),
        "{e}"
    );
    // At the bound: accepted.
    load_mechanism_str(&serial("joints = [{ a = 1e6 }]"), "m.toml").unwrap();
}

#[test]
fn limits_and_rates_are_bounded() {
    let e = err(&serial("joints = [{ lower = -inf, upper = 1.0 }]"));
    assert!(e.contains("lower/upper") && e.contains("finite"), "{e}");
    let e = err(&serial("joints = [{ velocity = 1e-300 }]"));
    // Shortest form, not 300 digits.
    assert!(
        e.contains("(got 1e-300)") && e.contains("1e-9 and 1e9"),
        "{e}"
    );
    let e = err(&serial("joints = [{ effort = 1e10 }]"));
    assert!(e.contains("`serial.joints[0].effort`"), "{e}");
}

#[test]
fn names_are_bounded_and_long_values_clipped() {
    let long = "x".repeat(3_000_000);
    let e = err(&serial(&format!("joints = [{{ name = \"{long}\" }}]")));
    assert!(e.contains("at most 200 characters"), "{}", &e[..300]);
    assert!(e.len() < 1000, "{} bytes", e.len());
    // A 3 MB line in a TOML error is shown as a window around the error.
    let e = err(&format!(
        "name = \"t\"\n{long} = 1\n[serial]\njoints = [{{}}]\n"
    ));
    assert!(
        e.len() < 1000 && e.contains("unknown field"),
        "{}",
        &e[..e.len().min(2000)]
    );
    let e = err(&format!("name = \"t\"\nx = [{long}\n"));
    assert!(
        e.len() < 1000 && e.contains("line 2"),
        "{}",
        &e[..e.len().min(2000)]
    );
}

#[test]
fn parallel_closed_and_direct_values_are_bounded() {
    let e = err("name = \"p\"\n[parallel]\nplanar = true\nbase_points = [[0, 0], [1, 0], [0.5, 1e7]]\nplatform_points = [[0, 0.1], [-0.1, 0], [0.1, 0]]\n");
    assert!(e.contains("`parallel.base_points[2][1]`"), "{e}");
    let e = err("name = \"p\"\n[parallel]\nsemi_regular = { base_radius = 1e300, platform_radius = 0.2, base_spread_deg = 20, platform_spread_deg = 30 }\n");
    assert!(e.contains("base_radius") && e.contains("1e300"), "{e}");
    let e = err("name = \"p\"\n[parallel]\nsemi_regular = { base_radius = 0.4, platform_radius = 0.2, base_spread_deg = 20, platform_spread_deg = 30 }\nleg_force = 0.0\n");
    assert!(e.contains("`parallel.leg_force`"), "{e}");
    let e = err("name = \"c\"\n[closed]\ntask_point = [0, 0, inf]\n[[closed.chains]]\nattachment = \"rigid\"\njoints = [{ a = 1 }]\n");
    assert!(e.contains("`closed.task_point`"), "{e}");
    let e = err("name = \"c\"\n[closed]\n[[closed.chains]]\nattachment = \"rigid\"\nnormal = [1e300, 0, 0]\njoints = [{ a = 1 }]\n");
    assert!(e.contains("`closed.chains[0].normal`"), "{e}");
    // A typo must not ask for a matrix the size of memory.
    let e = err("name = \"d\"\n[direct]\ncoordinates = [\"a\"]\nactive = [true]\ntask_rows = 1\nconstraint_rows = 1000000000000\n");
    assert!(e.contains("`direct.constraint_rows`"), "{e}");
}

/// The shipped UR5 URDF with `from` replaced by `to`, loaded through a mechanism file.
fn urdf_err(from: &str, to: &str) -> String {
    // A scratch directory and URDF name per edit (distinct for the edits made here).
    let tag = from.len() * 31 + to.len();
    let dir = wsmap_test_support::ScratchDir::new(&format!("validation-{tag}"));
    let urdf = std::fs::read_to_string(robots_dir().join("ur5.urdf")).unwrap();
    assert!(urdf.contains(from), "{from}");
    let name = format!("u{tag:x}.urdf");
    std::fs::write(dir.join(&name), urdf.replacen(from, to, 1)).unwrap();
    let toml = format!("name = \"u\"\n[urdf]\nfile = \"{name}\"\ntip_link = \"tool0\"\n");
    match load_mechanism_str(&toml, dir.join("m.toml")) {
        Ok(_) => panic!("accepted {to}"),
        Err(e) => {
            let e = e.to_string();
            assert!(e.contains(&name), "{e}");
            e
        }
    }
}

#[test]
fn urdf_origins_limits_and_loops_are_checked_at_load() {
    let origin = "xyz=\"0 0 0.089459\"";
    let e = urdf_err(origin, "xyz=\"0 0 NaN\"");
    assert!(e.contains("<origin xyz>") && e.contains("NaN"), "{e}");
    let e = urdf_err(origin, "xyz=\"-1e308 0 0\"");
    assert!(e.contains("<origin xyz>"), "{e}");
    let e = urdf_err("lower=\"-6.283185307179586\"", "lower=\"-inf\"");
    assert!(e.contains("<limit lower>"), "{e}");
    let e = urdf_err("velocity=\"3.141592653589793\"", "velocity=\"nan\"");
    assert!(e.contains("<limit velocity>"), "{e}");
    // A joint whose child is an ancestor of its parent: the walk would never end.
    let e = urdf_err("<parent link=\"base_link\"/>", "<parent link=\"tool0\"/>");
    assert!(e.contains("loop"), "{e}");
}
