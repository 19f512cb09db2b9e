//! `wsmap plot` end to end: pictures decoded with the `png` crate and checked against where the
//! data must be (computed from the job and the robot's dimensions, through the picture's
//! documented axis mapping), the default set of files, bad input.

use std::path::{Path, PathBuf};

use crate::common;
use common::{robot_job, root, tmpdir, wsmap};
use wsmap_plot::{
    Mark, HEATMAP_AREA, HEATMAP_SIZE, TEXT_EXTENT, TEXT_PLOT_AREA, TEXT_VALUE_LABEL, TEXT_X_LABEL,
    TEXT_Y_LABEL,
};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A decoded picture.
struct Png {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
    texts: Vec<(String, String)>,
}

impl Png {
    fn read(path: &Path) -> Png {
        let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut reader = png::Decoder::new(file).read_info().unwrap();
        let mut rgb = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut rgb).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        rgb.truncate(info.buffer_size());
        let texts = reader
            .info()
            .uncompressed_latin1_text
            .iter()
            .map(|t| (t.keyword.clone(), t.text.clone()))
            .collect();
        Png {
            width: info.width as usize,
            height: info.height as usize,
            rgb,
            texts,
        }
    }

    fn at(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    fn text(&self, key: &str) -> &str {
        &self
            .texts
            .iter()
            .find(|t| t.0 == key)
            .unwrap_or_else(|| panic!("no tEXt {key:?}: {:?}", self.texts))
            .1
    }

    fn numbers<T: std::str::FromStr>(&self, key: &str) -> [T; 4]
    where
        T::Err: std::fmt::Debug,
    {
        let v: Vec<T> = self
            .text(key)
            .split(' ')
            .map(|x| x.parse().unwrap())
            .collect();
        v.try_into()
            .unwrap_or_else(|_| panic!("{key}: four numbers"))
    }

    /// The cells' pixels (x0, y0, x1, y1; end exclusive), checked to lie in the documented
    /// area of the documented picture size.
    fn area(&self) -> [usize; 4] {
        assert_eq!((self.width as u32, self.height as u32), HEATMAP_SIZE);
        let a: [i32; 4] = self.numbers(TEXT_PLOT_AREA);
        let (x0, y0, x1, y1) = HEATMAP_AREA;
        assert!(
            a[0] >= x0 && a[1] >= y0 && a[2] <= x1 && a[3] <= y1 && a[0] < a[2] && a[1] < a[3],
            "{a:?} outside {:?}",
            HEATMAP_AREA
        );
        a.map(|v| v as usize)
    }

    /// The data coordinates of pixel (x, y)'s centre: linear from the area onto the extent.
    fn data_at(&self, x: usize, y: usize) -> (f64, f64) {
        let a = self.area();
        let [xlo, xhi, ylo, yhi]: [f64; 4] = self.numbers(TEXT_EXTENT);
        let u = (x as f64 + 0.5 - a[0] as f64) / (a[2] - a[0]) as f64;
        let v = (y as f64 + 0.5 - a[1] as f64) / (a[3] - a[1]) as f64;
        (xlo + u * (xhi - xlo), yhi - v * (yhi - ylo))
    }
}

const WHITE: [u8; 3] = [255, 255, 255];

/// The slice's singular colour as docs/cli.md gives it, and the class colours besides.
const SINGULAR: [u8; 3] = [228, 26, 28];

#[test]
fn the_documented_colours_are_the_ones_drawn_and_all_distinct() {
    assert_eq!(Mark::Singular.rgb(), SINGULAR);
    assert_eq!(Mark::Unstable.rgb(), [255, 127, 0]);
    assert_eq!(Mark::SingularUnstable.rgb(), [166, 86, 40]);
    assert_eq!(Mark::Unbounded.rgb(), [255, 0, 255]);
    assert_eq!(Mark::NotEvaluable.rgb(), [160, 160, 160]);
    assert_eq!(Mark::Empty.rgb(), WHITE);
    for a in Mark::ALL {
        for b in Mark::ALL {
            assert!(a == b || a.rgb() != b.rgb(), "{a:?} {b:?}");
        }
        for k in 0..=100 {
            let c = wsmap_plot::viridis(k as f64 / 100.0);
            assert_ne!([c.0, c.1, c.2], a.rgb(), "{a:?} is a viridis colour");
        }
    }
}

#[test]
fn planar_2r_slice_shows_its_singular_rows_where_theta2_is_0_and_pi() {
    let dir = tmpdir("plot-2r");
    // θ₂ from −π to 1.2π in steps of π/20 (45 rows): singular at rows 0 (−π), 20 (0) and
    // 40 (π); the range is not symmetric, so a picture upside down would put them elsewhere.
    let (n1, n2) = (21usize, 45usize);
    let (lo2, hi2) = (-std::f64::consts::PI, 1.2 * std::f64::consts::PI);
    let job = robot_job(
        dir.join("2r.toml"),
        "planar_2r",
        &format!(
            "[sampler]\nkind = \"grid\"\ncount = 3\n[maps]\nvoxel_resolution = 0\n\
             [[maps.slices]]\ncolumns = [\"theta1\", \"theta2\"]\ncounts = [{n1}, {n2}]\n\
             ranges = [[-3.141592653589793, 3.141592653589793], [{lo2:?}, {hi2:?}]]\n"
        ),
    );
    let mcap = dir.join("2r.mcap");
    let o = wsmap(&["run", s(&job), "-o", s(&mcap), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("slice.png");
    let o = wsmap(&[
        "plot",
        s(&mcap),
        "--topic",
        "/wsmap/map/slice/0",
        "-o",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), s(&out));
    let png = Png::read(&out);

    // The axes are the job's columns, revolute joints in rad.
    assert_eq!(png.text(TEXT_X_LABEL), "theta1 (rad)");
    assert_eq!(png.text(TEXT_Y_LABEL), "theta2 (rad)");
    assert_eq!(png.text(TEXT_VALUE_LABEL), "yoshikawa");
    // A slice fills the documented area; its extent is the cells' outer edges.
    let a = png.area();
    assert_eq!(
        (a[0] as i32, a[1] as i32, a[2] as i32, a[3] as i32),
        HEATMAP_AREA
    );
    let (d1, d2) = (
        2.0 * std::f64::consts::PI / (n1 - 1) as f64,
        (hi2 - lo2) / (n2 - 1) as f64,
    );
    let want = [
        -std::f64::consts::PI - d1 / 2.0,
        std::f64::consts::PI + d1 / 2.0,
        lo2 - d2 / 2.0,
        hi2 + d2 / 2.0,
    ];
    let got: [f64; 4] = png.numbers(TEXT_EXTENT);
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() < 1e-9, "extent {got:?}, want {want:?}");
    }
    // The pixel row through the middle of cell row k: θ₂ = lo2 + k d2, mapped linearly from
    // the extent (top = hi2 + d2/2) onto the area's rows.
    let row_of = |k: usize| {
        let theta = lo2 + k as f64 * d2;
        let v = (want[3] - theta) / (want[3] - want[2]);
        (a[1] as f64 + v * (a[3] - a[1]) as f64) as usize
    };
    let singular_rows = [0usize, 20, 40];
    let mut found = Vec::new();
    for k in 0..n2 {
        let y = row_of(k);
        let row: Vec<[u8; 3]> = (a[0]..a[2]).map(|x| png.at(x, y)).collect();
        let singular = row.iter().filter(|&&c| c == SINGULAR).count();
        if singular_rows.contains(&k) {
            assert_eq!(
                singular,
                row.len(),
                "row {k} (pixel row {y}) should be singular"
            );
            found.push(k);
        } else {
            assert_eq!(singular, 0, "row {k} (pixel row {y}) is not singular");
            // Coloured by value: no white gaps, no other class.
            assert!(
                row.iter().all(|c| Mark::ALL.iter().all(|m| m.rgb() != *c)),
                "row {k} (pixel row {y}) holds a class colour"
            );
        }
    }
    assert_eq!(found, singular_rows);
    // The legend names the singular colour: a swatch outside the cells.
    let swatch = (a[2]..png.width).any(|x| (0..png.height).any(|y| png.at(x, y) == SINGULAR));
    assert!(swatch, "no legend swatch in the singular colour");
}

/// The UR5's reach from its DH table: Σ |a| + |d| over the joints, an upper bound of the tool
/// point's distance from the base origin.
fn ur5_reach() -> f64 {
    let text = std::fs::read_to_string(root().join("data/robots/ur5.toml")).unwrap();
    let reach: f64 = text
        .lines()
        .filter_map(|l| {
            let (k, v) = l.split_once('=')?;
            matches!(k.trim(), "a" | "d").then(|| v.trim().parse::<f64>().unwrap().abs())
        })
        .sum();
    assert!((reach - 1.192809).abs() < 1e-9, "{reach}");
    reach
}

/// A small UR5 map (20 000 Sobol configurations, 5 cm voxels, one 21 × 21 slice) in `dir`.
fn ur5_map(dir: &Path) -> PathBuf {
    let job = robot_job(
        dir.join("ur5.toml"),
        "ur5",
        "[sampler]\nkind = \"sobol\"\ncount = 20000\nseed = 1\n\
             [maps]\nvoxel_resolution = 0.05\nellipsoids = 10\n\
             [[maps.slices]]\ncolumns = [\"shoulder_lift\", \"elbow\"]\ncounts = [21, 21]\n\
             ranges = [[-3.141592653589793, 3.141592653589793], [-3.141592653589793, 3.141592653589793]]\n",
    );
    let mcap = dir.join("ur5.mcap");
    let o = wsmap(&["run", s(&job), "-o", s(&mcap), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    mcap
}

#[test]
fn ur5_voxel_projections_lie_inside_the_reach_circle() {
    let dir = tmpdir("plot-ur5-reach");
    let mcap = ur5_map(&dir);
    let reach = ur5_reach();
    let res = 0.05;
    for plane in ["xy", "xz", "yz"] {
        let out = dir.join(format!("{plane}.png"));
        let o = wsmap(&[
            "plot",
            s(&mcap),
            "--topic",
            "/wsmap/map/voxels",
            "--plane",
            plane,
            "-o",
            s(&out),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let png = Png::read(&out);
        let a = png.area();
        let e: [f64; 4] = png.numbers(TEXT_EXTENT);
        // Whole voxels, and square ones: metres per pixel alike on both axes.
        for v in e {
            assert!(
                ((v / res) - (v / res).round()).abs() < 1e-6,
                "{plane}: extent {e:?}"
            );
        }
        let (sx, sy) = (
            (e[1] - e[0]) / (a[2] - a[0]) as f64,
            (e[3] - e[2]) / (a[3] - a[1]) as f64,
        );
        assert!(
            (sx / sy - 1.0).abs() < 0.02,
            "{plane}: {sx} vs {sy} m per pixel"
        );
        // Every drawn pixel lies in a voxel's square whose voxel holds a reachable point.
        let bound = reach + res * std::f64::consts::SQRT_2 + sx.max(sy);
        let (mut filled, mut empty) = (0usize, 0usize);
        for y in a[1]..a[3] {
            for x in a[0]..a[2] {
                if png.at(x, y) == WHITE {
                    empty += 1;
                    continue;
                }
                filled += 1;
                let (u, v) = png.data_at(x, y);
                assert!(
                    u.hypot(v) <= bound,
                    "{plane}: pixel ({x}, {y}) at ({u:.3}, {v:.3}) m is beyond the reach {reach}"
                );
            }
        }
        // A disc in its bounding box: most pixels drawn, the corners empty.
        let total = (a[2] - a[0]) * (a[3] - a[1]);
        assert!(
            filled > total / 2,
            "{plane}: only {filled} of {total} pixels drawn"
        );
        assert!(empty > 0, "{plane}: no empty pixel at all");
        assert_eq!(png.text("wsmap:field"), "best_yoshikawa");
    }
}

#[test]
fn plot_by_default_writes_every_slice_and_three_projections_beside_the_file() {
    let dir = tmpdir("plot-ur5-default");
    let mcap = ur5_map(&dir);
    let o = wsmap(&["plot", s(&mcap)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let names = [
        "ur5-slice0-yoshikawa.png",
        "ur5-voxels-xy-best_yoshikawa-max.png",
        "ur5-voxels-xz-best_yoshikawa-max.png",
        "ur5-voxels-yz-best_yoshikawa-max.png",
    ];
    let want: Vec<String> = names.iter().map(|n| s(&dir.join(n)).to_owned()).collect();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(stdout.lines().collect::<Vec<_>>(), want);
    let mut in_dir: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png") || n.contains("tmp"))
        .collect();
    in_dir.sort();
    assert_eq!(in_dir, names);
    for w in &want {
        let png = Png::read(Path::new(w));
        png.area();
        let drawn = (0..png.height).any(|y| (0..png.width).any(|x| png.at(x, y) != WHITE));
        assert!(drawn, "{w} is blank");
    }
    // The slice's axes are named after the job's columns, in the mechanism's units; the
    // projections' in metres.
    let slice = Png::read(Path::new(&want[0]));
    assert_eq!(slice.text("wsmap:topic"), "/wsmap/map/slice/0");
    assert_eq!(slice.text(TEXT_X_LABEL), "shoulder_lift (rad)");
    assert_eq!(slice.text(TEXT_Y_LABEL), "elbow (rad)");
    for (w, axes) in want[1..].iter().zip([("x", "y"), ("x", "z"), ("y", "z")]) {
        let png = Png::read(Path::new(w));
        assert_eq!(png.text(TEXT_X_LABEL), format!("{} (m)", axes.0), "{w}");
        assert_eq!(png.text(TEXT_Y_LABEL), format!("{} (m)", axes.1), "{w}");
        assert_eq!(png.text(TEXT_VALUE_LABEL), "max best_yoshikawa", "{w}");
    }

    // --out-dir (created), --field, --reduce: names follow.
    let other = dir.join("pictures");
    let o = wsmap(&[
        "plot",
        s(&mcap),
        "--out-dir",
        s(&other),
        "--field",
        "fraction_singular",
        "--reduce",
        "mean",
        "--plane",
        "xz",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let want = s(&other.join("ur5-voxels-xz-fraction_singular-mean.png")).to_owned();
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), want);
    assert_eq!(Png::read(Path::new(&want)).text("wsmap:reduce"), "mean");
}

#[test]
fn bad_input_is_one_line_naming_the_file_and_the_value() {
    let dir = tmpdir("plot-bad");
    let mcap = ur5_map(&dir);
    let text = dir.join("not.mcap");
    std::fs::write(&text, "hello, not an MCAP file\n").unwrap();
    let missing = dir.join("missing.mcap");
    let out = dir.join("one.png");
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec!["plot", s(&missing)], vec![s(&missing), "No such file"]),
        (vec!["plot", s(&text)], vec![s(&text), "not an MCAP file"]),
        (
            vec!["plot", s(&mcap), "--topic", "/wsmap/nowhere"],
            vec![
                s(&mcap),
                "\"/wsmap/nowhere\"",
                "/wsmap/map/slice/0, /wsmap/map/voxels",
            ],
        ),
        (
            vec!["plot", s(&mcap), "--topic", "/wsmap/singularities"],
            vec![
                s(&mcap),
                "\"/wsmap/singularities\"",
                "not a slice or voxel map",
                "/wsmap/map/voxels",
            ],
        ),
        (
            vec![
                "plot",
                s(&mcap),
                "--topic",
                "/wsmap/map/slice/0",
                "--field",
                "colour",
            ],
            vec![
                s(&mcap),
                "\"colour\"",
                "yoshikawa, inv_condition, singularity_type",
            ],
        ),
        (
            vec!["plot", s(&mcap), "--field", "colour"],
            vec![s(&mcap), "\"colour\"", "best_yoshikawa", "singularity_type"],
        ),
        (
            vec!["plot", s(&mcap), "-o", s(&out)],
            vec![s(&out), "4 would be drawn", "--out-dir"],
        ),
        (vec!["plot", s(&mcap), "--reduce", "median"], vec!["median"]),
    ];
    for (args, needles) in cases {
        let o = wsmap(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        if args.len() < 4 || args[2] != "--reduce" {
            assert_eq!(err.lines().count(), 1, "{args:?}: one line: {err}");
            assert!(err.starts_with("wsmap: error: "), "{args:?}: {err}");
        }
        for n in needles {
            assert!(err.contains(n), "{args:?}: should mention {n:?}: {err}");
        }
        assert!(o.stdout.is_empty(), "{args:?}");
    }
    let pngs: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png") || n.contains("tmp"))
        .collect();
    assert!(pngs.is_empty(), "nothing may be written: {pngs:?}");
}

fn python_has_reader() -> bool {
    std::process::Command::new("python3")
        .args(["-c", "import mcap, google.protobuf, numpy"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn python_read_grid_takes_the_first_slice_or_an_index_and_names_a_missing_one() {
    if !python_has_reader() {
        eprintln!("skipped: python3 lacks mcap, protobuf or numpy (scripts/requirements.txt)");
        return;
    }
    let dir = tmpdir("plot-python");
    let mcap = ur5_map(&dir);
    let script = format!(
        "import sys; sys.path.insert(0, {:?}); import read_wsmap as r\n\
         a = r.read_grid(sys.argv[1]); b = r.read_grid(sys.argv[1], 0)\n\
         c = r.read_grid(sys.argv[1], '/wsmap/map/slice/0')\n\
         assert a['yoshikawa'].shape == (21, 21), a['yoshikawa'].shape\n\
         assert all((a[k] == b[k]).all() and (a[k] == c[k]).all() for k in a)\n\
         assert sorted(a) == ['inv_condition', 'singularity_type', 'unbounded', 'yoshikawa']\n\
         for t in (1, '/wsmap/map/voxels'):\n\
         \x20   try:\n\
         \x20       r.read_grid(sys.argv[1], t)\n\
         \x20       raise SystemExit('no error for %r' % (t,))\n\
         \x20   except LookupError as e:\n\
         \x20       assert '/wsmap/map/slice/0' in str(e) and sys.argv[1] in str(e), e\n\
         print('ok')\n",
        s(&root().join("scripts"))
    );
    let o = std::process::Command::new("python3")
        .args(["-c", &script, s(&mcap)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "ok");
}
