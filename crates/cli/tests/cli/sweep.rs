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
