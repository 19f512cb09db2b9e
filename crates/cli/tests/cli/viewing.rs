//! What a viewer shows: the near-singularity map against the raw records, ellipsoids scaled to
//! the workspace (and by a given factor), slices in their own frames or placed in the world,
//! unbounded cells marked rather than infinite.

use std::path::Path;

use foxglove::messages::{Grid, PointCloud, SceneUpdate};
use foxglove::Decode;
use wsmap_mcap::{ConfigurationLayout, OwnedBatch};

use crate::common::{job_from, messages, ok, robot_job, root, s, tmpdir, wsmap};

/// The message on `topic` (the last one).
fn message(path: &Path, topic: &str) -> Vec<u8> {
    messages(path)
        .into_iter()
        .filter(|(t, _)| t == topic)
        .map(|(_, d)| d)
        .next_back()
        .unwrap_or_else(|| panic!("{}: no message on {topic}", path.display()))
}

/// A point cloud's or grid's field `name` as f64, from its packed layout.
fn field(
    data: &[u8],
    stride: usize,
    fields: &[foxglove::messages::PackedElementField],
    name: &str,
) -> Vec<f64> {
    let f = fields
        .iter()
        .find(|f| f.name == name)
        .unwrap_or_else(|| panic!("no field {name}"));
    let o = f.offset as usize;
    data.chunks_exact(stride)
        .map(|e| match f.r#type {
            1 => e[o] as f64,                                                // UINT8
            5 => u32::from_le_bytes(e[o..o + 4].try_into().unwrap()) as f64, // UINT32
            7 => f32::from_le_bytes(e[o..o + 4].try_into().unwrap()) as f64, // FLOAT32
            8 => f64::from_le_bytes(e[o..o + 8].try_into().unwrap()),        // FLOAT64
            t => panic!("field type {t}"),
        })
        .collect()
}

fn summary(path: &Path, key: &str) -> f64 {
    let text = ok(&wsmap(&["inspect", s(path)]));
    text.lines()
        .find_map(|l| l.trim().strip_prefix(key)?.strip_prefix(' ').map(str::trim))
        .unwrap_or_else(|| panic!("no {key} in {text}"))
        .parse()
        .unwrap()
}

#[test]
fn near_singular_points_are_the_ill_conditioned_valid_configurations() {
    let dir = tmpdir("near-singular");
    let job = robot_job(
        dir.join("ur5.toml"),
        "ur5",
        "[sampler]\nkind = \"sobol\"\ncount = 20000\n[maps]\nvoxel_resolution = 0.1\nnear_singular = 0.002\n",
    );
    let out = dir.join("ur5.mcap");
    ok(&wsmap(&["run", s(&job), "-o", s(&out), "--raw", "--quiet"]));
    // From the raw records: valid, not singular, 1/κ < 0.002.
    let layout = ConfigurationLayout::new(6, 6, &wsmap_engine::MEASURES);
    let k = wsmap_engine::MEASURES
        .iter()
        .position(|m| *m == "inv_condition")
        .unwrap();
    let mut want = Vec::new();
    let mut b = OwnedBatch::new(layout.measures.len());
    for (t, d) in messages(&out) {
        if t != "/wsmap/configurations" {
            continue;
        }
        b.decode_into(&d, &layout).unwrap();
        for i in 0..b.len() {
            let f = b.flags[i] as u8;
            let (valid, singular) = (f & 1 != 0, f & 8 != 0);
            if valid && !singular && b.measures[k][i] < 0.002 {
                want.push(b.index[i] as f64);
            }
        }
    }
    assert!(want.len() > 100, "{} near-singular", want.len());
    let c = PointCloud::decode(&message(&out, "/wsmap/near_singularities")[..]).unwrap();
    let got = field(&c.data, c.point_stride as usize, &c.fields, "index");
    assert_eq!(got, want);
    assert_eq!(summary(&out, "near_singular"), want.len() as f64);
    // Per voxel: the fractions sum to the count.
    let v = PointCloud::decode(&message(&out, "/wsmap/map/voxels")[..]).unwrap();
    let stride = v.point_stride as usize;
    let count = field(&v.data, stride, &v.fields, "count");
    let frac = field(&v.data, stride, &v.fields, "fraction_near_singular");
    let total: f64 = count.iter().zip(&frac).map(|(c, f)| c * f).sum();
    assert!((total - want.len() as f64).abs() < 1e-3, "{total}");
}

/// Largest semi-axis of the drawn ellipsoids (SpherePrimitive sizes are diameters).
fn largest_semi_axis(path: &Path) -> f64 {
    let u = SceneUpdate::decode(&message(path, "/wsmap/ellipsoids")[..]).unwrap();
    u.entities[0]
        .spheres
        .iter()
        .flat_map(|s| {
            let v = s.size.as_ref().unwrap();
            [v.x, v.y, v.z]
        })
        .fold(0.0, f64::max)
        / 2.0
}

#[test]
fn ellipsoids_fit_the_workspace_by_default_and_take_a_given_scale() {
    let dir = tmpdir("ellipsoid-scale");
    let auto = job_from(&dir, "panda", &[("count = 500000", "count = 20000")]);
    let out = dir.join("auto.mcap");
    ok(&wsmap(&["run", s(&auto), "-o", s(&out), "--quiet"]));
    // The voxel cloud's bounding box, from its centres ± half a voxel.
    let v = PointCloud::decode(&message(&out, "/wsmap/map/voxels")[..]).unwrap();
    let res = summary(&out, "voxel_resolution");
    let axis = |n: &str| field(&v.data, v.point_stride as usize, &v.fields, n);
    let diag = ["x", "y", "z"]
        .map(|n| {
            let a = axis(n);
            let lo = a.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (hi - lo + res).powi(2)
        })
        .iter()
        .sum::<f64>()
        .sqrt();
    let largest = largest_semi_axis(&out);
    assert!(
        (largest / diag - 0.05).abs() < 1e-5,
        "largest semi-axis {largest} of a {diag} m workspace"
    );
    let scale = summary(&out, "ellipsoid_scale");
    let fixed = dir.join("fixed.toml");
    std::fs::write(
        &fixed,
        std::fs::read_to_string(&auto)
            .unwrap()
            .replace("[maps]", "[maps]\nellipsoid_scale = 2.0"),
    )
    .unwrap();
    let out2 = dir.join("fixed.mcap");
    ok(&wsmap(&["run", s(&fixed), "-o", s(&out2), "--quiet"]));
    let ratio = largest_semi_axis(&out2) / largest;
    assert!(
        (ratio - 2.0 / scale).abs() < 1e-6 * ratio,
        "{ratio} vs {}",
        2.0 / scale
    );
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&auto)
            .unwrap()
            .replace("[maps]", "[maps]\nellipsoid_scale = -1.0"),
    )
    .unwrap();
    let o = wsmap(&["run", s(&bad), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("maps.ellipsoid_scale") && e.contains("-1.0"),
        "{e}"
    );
}

#[test]
fn slices_sit_in_the_world_over_pose_columns_and_in_their_own_frame_otherwise() {
    let dir = tmpdir("slice-frames");
    let text = std::fs::read_to_string(root().join("data/jobs/hexapod.toml"))
        .unwrap()
        .replace(
            "\"../robots/",
            &format!("\"{}/", root().join("data/robots").display()),
        )
        .replace(
            "count = 21 },\n  { lower = -0.1, upper = 0.1, count = 21 }",
            "count = 3 },\n  { lower = -0.1, upper = 0.1, count = 3 }",
        )
        .replace("counts = [101, 181]", "counts = [21, 37]");
    let xy = "\n[[maps.slices]]\ncolumns = [\"x\", \"y\"]\ncounts = [11, 21]\nranges = [[-0.1, 0.1], [-0.2, 0.2]]\nfixed = { z = 0.65 }\n";
    let job = dir.join("hexapod.toml");
    std::fs::write(&job, text.replace("\n[output]", &format!("{xy}\n[output]"))).unwrap();
    let out = dir.join("hexapod.mcap");
    ok(&wsmap(&["run", s(&job), "-o", s(&out), "--quiet"]));
    // x × yaw: joint space, its own frame; unbounded cells are NaN and flagged.
    let g = Grid::decode(&message(&out, "/wsmap/map/slice/0")[..]).unwrap();
    assert_eq!(g.frame_id, "wsmap_slice_0");
    let stride = g.cell_stride as usize;
    let w = field(&g.data, stride, &g.fields, "yoshikawa");
    let unbounded = field(&g.data, stride, &g.fields, "unbounded");
    assert!(w.iter().all(|v| !v.is_infinite()), "no infinite cell");
    let marked = unbounded.iter().filter(|&&u| u == 1.0).count();
    assert!(marked > 0, "the hexapod's yaw = ±π/2 poses are unbounded");
    for (v, u) in w.iter().zip(&unbounded) {
        if *u == 1.0 {
            assert!(v.is_nan());
        }
    }
    // x × y: in the world, at z = 0.65, its corner half a cell outside the range.
    let g = Grid::decode(&message(&out, "/wsmap/map/slice/1")[..]).unwrap();
    assert_eq!(g.frame_id, "world");
    let p = g.pose.as_ref().unwrap().position.as_ref().unwrap();
    let cell = g.cell_size.as_ref().unwrap();
    assert!((cell.x - 0.02).abs() < 1e-12 && (cell.y - 0.02).abs() < 1e-12);
    assert!(
        (p.x + 0.11).abs() < 1e-12 && (p.y + 0.21).abs() < 1e-12,
        "{p:?}"
    );
    assert!((p.z - 0.65).abs() < 1e-12, "{p:?}");
    let q = g.pose.as_ref().unwrap().orientation.as_ref().unwrap();
    assert_eq!((q.x, q.y, q.z, q.w), (0.0, 0.0, 0.0, 1.0));
}

#[test]
fn the_foxglove_layout_names_topics_fields_and_frames_the_example_has() {
    let dir = tmpdir("layout");
    let text = std::fs::read_to_string(root().join("data/jobs/ur5.toml"))
        .unwrap()
        .replace(
            "\"../robots/",
            &format!("\"{}/", root().join("data/robots").display()),
        )
        .replace("count = 1000000", "count = 20000");
    let job = dir.join("ur5.toml");
    std::fs::write(&job, text).unwrap();
    let out = dir.join("ur5.mcap");
    ok(&wsmap(&["run", s(&job), "-o", s(&out), "--quiet"]));
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("data/foxglove/wsmap-layout.json")).unwrap(),
    )
    .unwrap();
    let panels = layout["configById"].as_object().unwrap();
    assert!(panels.len() >= 2);
    let mut checked = 0;
    for (id, panel) in panels {
        let frame = panel["followTf"].as_str().unwrap();
        for (topic, settings) in panel["topics"].as_object().unwrap() {
            let data = message(&out, topic);
            // The frame a message is in, and its fields, by type.
            let (msg_frame, fields): (String, Vec<String>) = if topic.contains("/slice/") {
                let g = Grid::decode(&data[..]).unwrap();
                (g.frame_id, g.fields.into_iter().map(|f| f.name).collect())
            } else if topic.ends_with("ellipsoids") {
                let u = SceneUpdate::decode(&data[..]).unwrap();
                (u.entities[0].frame_id.clone(), Vec::new())
            } else {
                let c = PointCloud::decode(&data[..]).unwrap();
                (c.frame_id, c.fields.into_iter().map(|f| f.name).collect())
            };
            assert_eq!(msg_frame, frame, "{id}: {topic} is in {msg_frame}");
            if let Some(f) = settings.get("colorField").and_then(|f| f.as_str()) {
                assert!(
                    fields.iter().any(|n| n == f),
                    "{id}: {topic} has no field {f}"
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 5, "{checked} topics checked");
}
