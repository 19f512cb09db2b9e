//! `wsmap sweep` end to end on the example sweep: the CSV table, the same table in the MCAP
//! file (read back with the mcap crate and compared value for value), the printed front.

use std::path::Path;

use crate::common::{tmpdir, wsmap};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn the_example_sweep_writes_the_same_table_as_csv_and_mcap() {
    let dir = tmpdir("sweep");
    let stem = dir.join("links");
    let o = wsmap(&[
        "sweep",
        "data/sweeps/ur5_links.toml",
        "-o",
        s(&stem),
        "--quiet",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("Pareto front of the last stage"), "{out}");

    let csv = std::fs::read_to_string(dir.join("links.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // 11 designs at 20,000 configurations, then ceil(11 · 0.34) = 4 at 100,000.
    assert_eq!(rows.len(), 15);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let stage2: Vec<_> = rows.iter().filter(|r| r[col("stage")] == "1").collect();
    assert_eq!(stage2.len(), 4);
    assert!(stage2
        .iter()
        .all(|r| r[col("configurations")] == "100000.0"));
    for r in &rows {
        let (a2, a3): (f64, f64) = (r[col("a2")].parse().unwrap(), r[col("a3")].parse().unwrap());
        assert!((a2 + a3 + 0.81725).abs() < 1e-12, "derived a3");
    }

    let buf = std::fs::read(dir.join("links.mcap")).unwrap();
    let mut map_topics = std::collections::BTreeSet::new();
    let msgs: Vec<serde_json::Value> = mcap::MessageStream::new(&buf)
        .unwrap()
        .filter_map(|m| {
            let m = m.unwrap();
            if m.channel.topic != "/wsmap/sweep/designs" {
                map_topics.insert(m.channel.topic.clone());
                return None;
            }
            assert_eq!(m.channel.message_encoding, "json");
            Some(serde_json::from_slice(&m.data).unwrap())
        })
        .collect();
    // keep_maps = 2: the best two designs' maps, the first of them the front's best by GCI.
    let best = out
        .lines()
        .skip_while(|l| l.split_whitespace().next() != Some("design"))
        .nth(1)
        .and_then(|l| l.split_whitespace().next())
        .unwrap()
        .to_string();
    let designs: std::collections::BTreeSet<&str> = map_topics
        .iter()
        .map(|t| {
            t.strip_prefix("/wsmap/sweep/design/")
                .unwrap()
                .split('/')
                .next()
                .unwrap()
        })
        .collect();
    assert_eq!(designs.len(), 2, "{map_topics:?}");
    assert!(designs.contains(best.as_str()), "{best} {map_topics:?}");
    for d in &designs {
        for t in ["map/voxels", "singularities", "ellipsoids", "map/slice/0"] {
            assert!(
                map_topics.contains(&format!("/wsmap/sweep/design/{d}/{t}")),
                "{t}: {map_topics:?}"
            );
        }
    }
    assert_eq!(msgs.len(), rows.len());
    for (m, r) in msgs.iter().zip(&rows) {
        assert_eq!(m["design"].to_string(), r[col("design")]);
        for name in [
            "gci",
            "workspace_volume",
            "mean_yoshikawa",
            "fraction_singular",
        ] {
            let csv_v: f64 = r[col(name)].parse().unwrap();
            assert_eq!(
                m["indices"][name].as_f64().unwrap().to_bits(),
                csv_v.to_bits(),
                "{name}"
            );
        }
    }
    for png in ["links-designs.png", "links-pareto.png"] {
        let bytes = std::fs::read(dir.join(png)).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{png}");
        assert!(out.contains(png), "{out}");
    }
    let ins = wsmap(&["inspect", s(&dir.join("links.mcap"))]);
    assert!(
        ins.status.success(),
        "{}",
        String::from_utf8_lossy(&ins.stderr)
    );
    let text = String::from_utf8_lossy(&ins.stdout);
    assert!(
        text.contains("pareto_front") && text.contains("complete       true"),
        "{text}"
    );
}

/// A CSV table: its header and rows.
struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    fn read(path: &Path) -> Table {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
        let mut lines = text.lines();
        let header = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        Table { header, rows }
    }

    /// The column named `name`; the last one of that name (the table's `invalid` column,
    /// not the index `invalid`, the count of configurations that could not be evaluated).
    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .rposition(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }

    fn num(&self, row: &[String], name: &str) -> f64 {
        row[self.col(name)].parse().unwrap()
    }
}

/// The design indices of the non-dominated rows (objectives all maximised: pass a minimised
/// one negated), by the definition.
fn non_dominated(t: &Table, objectives: &[(&str, f64)]) -> Vec<String> {
    let obj = |r: &[String]| -> Vec<f64> {
        objectives
            .iter()
            .map(|(n, sign)| sign * t.num(r, n))
            .collect()
    };
    let dom = |a: &[f64], b: &[f64]| {
        a.iter().zip(b).all(|(x, y)| x >= y) && a.iter().zip(b).any(|(x, y)| x > y)
    };
    t.rows
        .iter()
        .filter(|a| !t.rows.iter().any(|b| dom(&obj(b), &obj(a))))
        .map(|a| a[t.col("design")].clone())
        .collect()
}

fn pixels_of(png_path: &Path, colour: [u8; 3]) -> Vec<(f64, f64)> {
    let file = std::fs::File::open(png_path).unwrap();
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut rgb = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut rgb).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let text = |key: &str| -> Vec<f64> {
        reader
            .info()
            .uncompressed_latin1_text
            .iter()
            .find(|t| t.keyword == key)
            .unwrap_or_else(|| panic!("no {key}"))
            .text
            .split(' ')
            .map(|x| x.parse().unwrap())
            .collect()
    };
    let a = text(wsmap_plot::TEXT_PLOT_AREA);
    let e = text(wsmap_plot::TEXT_EXTENT);
    let (x0, y0, x1, y1) = (a[0] as usize, a[1] as usize, a[2] as usize, a[3] as usize);
    let w = info.width as usize;
    let mut out = Vec::new();
    for y in y0..y1 {
        for x in x0..x1 {
            let i = (y * w + x) * 3;
            if rgb[i..i + 3] == colour {
                let u = (x as f64 + 0.5 - x0 as f64) / (x1 - x0) as f64;
                let v = (y as f64 + 0.5 - y0 as f64) / (y1 - y0) as f64;
                out.push((e[0] + u * (e[1] - e[0]), e[3] - v * (e[3] - e[2])));
            }
        }
    }
    out
}

#[test]
fn planar_2r_at_a_fixed_reach_is_best_at_equal_links_and_its_heatmap_cell_is_the_brightest() {
    let dir = tmpdir("sweep-2r");
    let stem = dir.join("p");
    let o = wsmap(&[
        "sweep",
        "data/sweeps/planar_2r_length.toml",
        "-o",
        s(&stem),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = Table::read(&dir.join("p.csv"));
    assert_eq!(t.rows.len(), 13, "l1 = 0.3, 0.4, …, 1.5");
    let best = t
        .rows
        .iter()
        .max_by(|a, b| {
            t.num(a, "mean_yoshikawa")
                .total_cmp(&t.num(b, "mean_yoshikawa"))
        })
        .unwrap();
    // Yoshikawa: w = l1 l2 |sin θ2|, l1 + l2 = 1.8 → best at l1 = l2, to the 0.1 m grid.
    let (l1, l2) = (t.num(best, "l1"), t.num(best, "l2"));
    assert!(
        (l1 - 0.9).abs() <= 0.05 && (l2 - 0.9).abs() <= 0.05,
        "{l1} {l2}"
    );
    for r in &t.rows {
        assert!((t.num(r, "l1") + t.num(r, "l2") - 1.8).abs() < 1e-12);
    }
    // The heatmap: the brightest colour (the largest value) only in the cell at (0.9, 0.9),
    // one cell a grid step wide.
    let png = dir.join("p-heatmap.png");
    assert!(String::from_utf8_lossy(&o.stdout).contains("p-heatmap.png"));
    let top = wsmap_plot::viridis(1.0);
    let px = pixels_of(&png, [top.0, top.1, top.2]);
    assert!(px.len() > 100, "{} pixels", px.len());
    for (x, y) in px {
        assert!(
            (x - 0.9).abs() <= 0.05 + 1e-3 && (y - 0.9).abs() <= 0.05 + 1e-3,
            "({x}, {y})"
        );
    }
}

#[test]
fn hexapod_and_three_finger_examples_print_their_pareto_fronts() {
    let dir = tmpdir("sweep-examples");
    for (file, objectives) in [
        (
            "hexapod_radii",
            vec![
                ("gci", 1.0),
                ("mean_penalty", 1.0),
                ("workspace_volume", 1.0),
            ],
        ),
        (
            "three_finger_lengths",
            vec![
                ("mean_yoshikawa", 1.0),
                ("gci", 1.0),
                ("fraction_unstable", -1.0),
            ],
        ),
    ] {
        let stem = dir.join(file);
        let o = wsmap(&[
            "sweep",
            &format!("data/sweeps/{file}.toml"),
            "-o",
            s(&stem),
            "--quiet",
        ]);
        assert!(
            o.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let t = Table::read(&dir.join(format!("{file}.csv")));
        assert!(
            t.rows.iter().all(|r| r[t.col("invalid_reason")].is_empty()),
            "{file}"
        );
        // The printed front is the table's non-dominated designs (the definition) among the
        // feasible ones.
        let feasible = Table {
            header: t.header.clone(),
            rows: t
                .rows
                .iter()
                .filter(|r| r[t.col("feasible")] == "true")
                .cloned()
                .collect(),
        };
        let mut truth = non_dominated(&feasible, &objectives);
        truth.sort();
        let mut front: Vec<String> = t
            .rows
            .iter()
            .filter(|r| r[t.col("pareto_rank")] == "0")
            .map(|r| r[t.col("design")].clone())
            .collect();
        front.sort();
        assert_eq!(front, truth, "{file}");
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            out.contains(&format!(
                "Pareto front of the last stage ({} designs)",
                front.len()
            )),
            "{out}"
        );
        if file == "three_finger_lengths" {
            for r in &t.rows {
                for f in ["2", "3"] {
                    assert_eq!(t.num(r, "proximal"), t.num(r, &format!("proximal_{f}")));
                    assert_eq!(t.num(r, "distal"), t.num(r, &format!("distal_{f}")));
                }
            }
        } else {
            for r in &t.rows {
                assert!((t.num(r, "platform_radius") - 0.5 * t.num(r, "ratio")).abs() < 1e-12);
            }
        }
    }
}

/// A planar 2R sweep slow enough to be stopped part way (300,000 configurations a design).
fn slow_sweep(dir: &Path, comment: &str) -> std::path::PathBuf {
    let file = dir.join("slow.toml");
    let mech = crate::common::root().join("data/robots/planar_2r.toml");
    std::fs::write(
        &file,
        format!(
            "# {comment}\nmaximize = [\"mean_yoshikawa\", \"gci\"]\nkeep_maps = 1\n\
             [[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.3, 1.5]\ncount = 6\n\
             [[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nvalues = [0.4, 0.8, 1.2, 1.6]\n\
             [designs]\nkind = \"grid\"\n\
             [job]\nmechanism = {mech:?}\nsampler = {{ kind = \"sobol\", count = 300000, seed = 3 }}\nmaps = {{ voxel_resolution = 0.1 }}\n"
        ),
    )
    .unwrap();
    file
}

#[test]
fn a_sweep_stopped_by_sigterm_and_resumed_writes_the_uninterrupted_table_byte_for_byte() {
    use std::io::BufRead;
    let dir = tmpdir("sweep-resume");
    let file = slow_sweep(&dir, "resume");
    let (full, part) = (dir.join("full"), dir.join("part"));
    let o = wsmap(&["sweep", s(&file), "-o", s(&full), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // Stopped after its first design (its progress line), then resumed.
    let mut child = crate::common::spawn(&["sweep", s(&file), "-o", s(&part)]);
    let mut err = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    err.read_line(&mut line).unwrap();
    assert!(line.contains("design 1/24"), "{line}");
    crate::common::send(&child, libc::SIGTERM);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(143), "SIGTERM: 128 + 15");
    let done = Table::read(&dir.join("part.csv")).rows.len();
    assert!((1..24).contains(&done), "{done} designs written");

    resume(&dir, &file, &part, done, &[]);
    let (a, b) = (
        crate::common::messages(&dir.join("part.mcap")),
        crate::common::messages(&dir.join("full.mcap")),
    );
    assert!(
        a.iter().any(|(t, _)| t.ends_with("/map/voxels")),
        "keep_maps = 1"
    );
    assert!(a == b, "MCAP messages differ");

    // A changed sweep file does not resume into the old table: exit 2, naming the files.
    let file = slow_sweep(&dir, "changed");
    let o = wsmap(&["sweep", s(&file), "-o", s(&part), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("slow.toml") && err.contains("part.mcap") && err.contains("another sweep"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    // --fresh starts over.
    let o = wsmap(&["sweep", s(&file), "-o", s(&part), "--quiet", "--fresh"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Killed outright (SIGKILL: no chance to write anything) after a checkpoint: the resumed
/// sweep takes the checkpoint's designs and writes the uninterrupted table, byte for byte.
#[test]
fn a_sweep_killed_outright_resumes_from_its_last_checkpoint() {
    use std::time::{Duration, Instant};
    let dir = tmpdir("sweep-kill");
    let file = slow_sweep(&dir, "checkpoints");
    let (full, part) = (dir.join("full"), dir.join("part"));
    let o = wsmap(&[
        "sweep",
        s(&file),
        "-o",
        s(&full),
        "--quiet",
        "--checkpoint",
        "0",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut child = crate::common::spawn(&[
        "sweep",
        s(&file),
        "-o",
        s(&part),
        "--quiet",
        "--checkpoint",
        "0.01",
    ]);
    let csv = dir.join("part.csv");
    let deadline = Instant::now() + Duration::from_secs(60);
    // A whole checkpoint: the CSV, then the MCAP.
    while !(csv.exists() && dir.join("part.mcap").exists()) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the sweep ended before a checkpoint"
        );
        assert!(Instant::now() < deadline, "no checkpoint after 60 s");
        std::thread::sleep(Duration::from_millis(2));
    }
    crate::common::send(&child, libc::SIGKILL);
    child.wait().unwrap();
    // The designs the last whole checkpoint holds: its MCAP's rows (a later CSV may have
    // been renamed into place before the kill, with more).
    let saved = crate::common::messages(&dir.join("part.mcap"))
        .iter()
        .filter(|(t, _)| t == "/wsmap/sweep/designs")
        .count();
    assert!(
        (1..24).contains(&saved),
        "{saved} designs in the checkpoint"
    );
    assert!(Table::read(&csv).rows.len() >= saved);
    // As if killed between the CSV's rename and the MCAP's: one CSV row more than the MCAP
    // counts (the next design's, from the full table). Resume takes the rows the MCAP counts.
    let full_csv = std::fs::read_to_string(dir.join("full.csv")).unwrap();
    let longer: Vec<&str> = full_csv.lines().take(saved + 2).collect();
    std::fs::write(&csv, longer.join("\n") + "\n").unwrap();

    resume(&dir, &file, &part, saved, &[]);
    assert!(
        crate::common::messages(&dir.join("part.mcap"))
            == crate::common::messages(&dir.join("full.mcap")),
        "MCAP messages differ"
    );
    let o = wsmap(&["sweep", s(&file), "-o", s(&part), "--checkpoint=-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--checkpoint -1"));
}

#[test]
fn merged_sweep_shards_are_the_unsharded_sweep_byte_for_byte_and_bad_sets_are_refused() {
    let dir = tmpdir("sweep-merge");
    let sweep = "data/sweeps/planar_2r_length.toml";
    let whole = dir.join("whole");
    let o = wsmap(&["sweep", sweep, "-o", s(&whole), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut shards = Vec::new();
    for k in 0..3 {
        let stem = dir.join(format!("m.shard-{k}-of-3"));
        let o = wsmap(&[
            "sweep",
            sweep,
            "--shard",
            &format!("{k}/3"),
            "-o",
            s(&stem),
            "--quiet",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        shards.push(dir.join(format!("m.shard-{k}-of-3.mcap")));
    }
    // Any order; the default output drops the shard from the name.
    let o = wsmap(&["merge", s(&shards[2]), s(&shards[0]), s(&shards[1])]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(dir.join("m.csv")).unwrap(),
        std::fs::read_to_string(dir.join("whole.csv")).unwrap()
    );
    assert!(
        crate::common::messages(&dir.join("m.mcap"))
            == crate::common::messages(&dir.join("whole.mcap")),
        "MCAP messages differ"
    );
    for png in ["m-designs.png", "m-pareto.png", "m-heatmap.png"] {
        assert_eq!(
            std::fs::read(dir.join(png)).unwrap(),
            std::fs::read(dir.join(png.replace("m-", "whole-"))).unwrap(),
            "{png}"
        );
    }

    let refused = |args: &[&str], needles: &[&str]| {
        let mut all = vec!["merge"];
        all.extend_from_slice(args);
        let o = wsmap(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        for n in needles {
            assert!(err.contains(n), "{n}: {err}");
        }
    };
    let out = dir.join("x.mcap");
    let (a, b, c) = (s(&shards[0]), s(&shards[1]), s(&shards[2]));
    refused(
        &[a, b, "-o", s(&out)],
        &["missing shards 2/3", "m.shard-0-of-3.mcap", "--partial"],
    );
    refused(
        &[a, b, a, c, "-o", s(&out)],
        &["given twice", "m.shard-0-of-3.mcap"],
    );
    // A shard of another sweep (the same file, changed).
    let other = dir.join("other.toml");
    let text = std::fs::read_to_string(crate::common::root().join(sweep))
        .unwrap()
        .replace(
            "../robots/",
            &format!("{}/data/robots/", crate::common::root().display()),
        );
    std::fs::write(&other, text.replace("step = 0.1", "step = 0.2")).unwrap();
    let o2 = dir.join("o.shard-1-of-3");
    let o = wsmap(&[
        "sweep",
        s(&other),
        "--shard",
        "1/3",
        "-o",
        s(&o2),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o2 = dir.join("o.shard-1-of-3.mcap");
    refused(
        &[a, s(&o2), c, "-o", s(&out)],
        &[
            "different sweeps",
            "m.shard-0-of-3.mcap",
            "o.shard-1-of-3.mcap",
        ],
    );
    // An unsharded sweep's output is not a shard.
    refused(
        &[s(&dir.join("whole.mcap")), b, "-o", s(&out)],
        &["whole.mcap", "not a shard of a sweep", "--shard K/N"],
    );
    // --partial merges what there is, marked incomplete.
    let o = wsmap(&["merge", a, c, "-o", s(&out), "--partial"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("missing shards     1"));
    let ins = wsmap(&["inspect", s(&out)]);
    assert!(String::from_utf8_lossy(&ins.stdout).contains("complete       false"));
}

#[test]
fn sweep_bench_prints_the_sweep_rate_beside_the_map_jobs_and_the_model_cost() {
    let o = wsmap(&[
        "sweep",
        "data/sweeps/planar_2r_length.toml",
        "--bench",
        "--bench-designs",
        "3",
        "--bench-configurations",
        "2000",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("3 designs × 2000 configurations"), "{out}");
    for line in [
        "designs × configurations/s",
        "configurations/s",
        "ms to build one design",
    ] {
        assert!(out.contains(line), "{line}: {out}");
    }
}

#[test]
fn a_sweep_of_short_designs_writes_the_same_table_on_1_2_and_3_threads_byte_for_byte() {
    // Both stages are short (fewer than threads × chunk_size × 4 configurations a design):
    // on 2 and 3 threads several designs are evaluated at once, each on one thread.
    let dir = tmpdir("sweep-threads");
    let file = dir.join("short.toml");
    let mech = crate::common::root().join("data/robots/planar_2r.toml");
    std::fs::write(
        &file,
        format!(
            "maximize = [\"mean_yoshikawa\", \"gci\"]\nkeep_maps = 2\n\
             stages = [{{ configurations = 3000, keep = 0.5 }}, {{ configurations = 9000 }}]\n\
             [[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.3, 1.5]\ncount = 7\n\
             [[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nvalues = [0.4, 0.9, 1.6]\n\
             [designs]\nkind = \"grid\"\n\
             [job]\nmechanism = {mech:?}\nchunk_size = 1000\nsampler = {{ kind = \"sobol\", count = 20000, seed = 5 }}\nmaps = {{ voxel_resolution = 0.1 }}\n"
        ),
    )
    .unwrap();
    let mut tables = Vec::new();
    for threads in ["1", "2", "3"] {
        let out = dir.join(format!("t{threads}"));
        let o = wsmap(&[
            "sweep",
            s(&file),
            "-o",
            s(&out),
            "--quiet",
            "--threads",
            threads,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        tables.push((
            threads,
            std::fs::read(dir.join(format!("t{threads}.csv"))).unwrap(),
            crate::common::messages(&dir.join(format!("t{threads}.mcap"))),
        ));
    }
    assert_eq!(Table::read(&dir.join("t1.csv")).rows.len(), 21 + 11);
    for (threads, csv, mcap) in &tables[1..] {
        assert!(csv == &tables[0].1, "{threads} threads: the CSV differs");
        assert!(
            mcap == &tables[0].2,
            "{threads} threads: MCAP messages differ"
        );
    }
}

#[test]
fn bench_sweep_prints_each_thread_counts_sweep_and_map_rates_and_the_model_cost() {
    let o = wsmap(&[
        "bench",
        "sweep",
        "data/sweeps/planar_2r_length.toml",
        "--designs",
        "3",
        "--configurations",
        "2000",
        "--threads",
        "1,2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("3 designs × 2000 configurations, 1 and 2 threads"),
        "{out}"
    );
    for line in ["1 thread:", "2 threads:", "× the map job's rate"] {
        assert!(out.contains(line), "{line}: {out}");
    }
    assert_eq!(
        out.matches("designs × configurations/s").count(),
        2,
        "{out}"
    );
    assert_eq!(out.matches("ms to build one design").count(), 2, "{out}");
}

#[test]
fn a_sweep_of_short_designs_side_by_side_stopped_by_sigterm_and_resumed_is_the_same_table() {
    use std::io::BufRead;
    // 200 designs of 60,000 configurations (short: evaluated side by side on 2 threads).
    let dir = tmpdir("sweep-resume-short");
    let file = dir.join("short.toml");
    let mech = crate::common::root().join("data/robots/planar_2r.toml");
    std::fs::write(
        &file,
        format!(
            "maximize = [\"mean_yoshikawa\", \"gci\"]\n\
             [[parameters]]\nname = \"l1\"\npath = \"serial.joints[0].a\"\nrange = [0.3, 1.5]\ncount = 20\n\
             [[parameters]]\nname = \"l2\"\npath = \"serial.joints[1].a\"\nrange = [0.4, 1.6]\ncount = 10\n\
             [designs]\nkind = \"grid\"\n\
             [job]\nmechanism = {mech:?}\nsampler = {{ kind = \"sobol\", count = 60000, seed = 3 }}\nmaps = {{ voxel_resolution = 0.1 }}\n"
        ),
    )
    .unwrap();
    let (full, part) = (dir.join("full"), dir.join("part"));
    let o = wsmap(&[
        "sweep",
        s(&file),
        "-o",
        s(&full),
        "--quiet",
        "--threads",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut child = crate::common::spawn(&["sweep", s(&file), "-o", s(&part), "--threads", "2"]);
    let mut err = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    err.read_line(&mut line).unwrap();
    assert!(line.contains("design 1/200"), "{line}");
    crate::common::send(&child, libc::SIGTERM);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(143), "SIGTERM: 128 + 15");
    let done = Table::read(&dir.join("part.csv")).rows.len();
    assert!((1..200).contains(&done), "{done} designs written");
    resume(&dir, &file, &part, done, &["--threads", "2"]);
}

/// Resumes the sweep `file` into `part` (in `dir`, beside the uninterrupted `full`): it says it
/// takes `done` designs from before, and its table is the uninterrupted one byte for byte.
fn resume(dir: &Path, file: &Path, part: &Path, done: usize, extra: &[&str]) {
    let mut args = vec!["sweep", s(file), "-o", s(part)];
    args.extend_from_slice(extra);
    let o = wsmap(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!("{done} design evaluations done before")),
        "{err}"
    );
    assert_eq!(
        std::fs::read(dir.join("part.csv")).unwrap(),
        std::fs::read(dir.join("full.csv")).unwrap()
    );
}
