//! PNG pictures: points on two axes, coloured by a value with a colour bar, some highlighted.
//! Rendered with plotters into a temporary file renamed into place (an interrupted write
//! leaves the old picture or none); the font (DejaVu Sans) is built into the binary, so it
//! renders on a machine without system fonts.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

/// DejaVu Sans (Bitstream Vera licence: `fonts/DejaVu-LICENSE`).
static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{}: cannot draw: {message}", path.display())]
    Draw { path: PathBuf, message: String },
    #[error(transparent)]
    Output(#[from] wsmap_mcap::Error),
}

/// One point: position, colour value (`None` or NaN: drawn hollow grey, "no value"), and
/// whether it is highlighted (a black ring).
#[derive(Clone, Copy, Debug)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub value: Option<f64>,
    pub highlight: bool,
}

/// A scatter picture.
#[derive(Clone, Debug)]
pub struct Scatter<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// Name of the coloured value (the colour bar's label).
    pub value_label: &'a str,
    /// What a highlighted point means (a legend line), if any are.
    pub highlight_label: &'a str,
    pub points: &'a [Point],
}

/// Viridis (matplotlib's perceptually uniform map), sampled at 5 stops and interpolated.
pub fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) } * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType file (a test loads them).
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

/// Finite range of `xs`, widened a little (and to a unit interval around a single value).
fn range(xs: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in xs.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if lo > hi {
        return None;
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.5 * lo.abs().max(1.0)
    };
    Some((lo - pad, hi + pad))
}

/// Draws `s` as a 900 × 640 PNG at `path`.
pub fn scatter(path: &Path, s: &Scatter<'_>) -> Result<PathBuf, PlotError> {
    register_font();
    const W: u32 = 900;
    const H: u32 = 640;
    let err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let (plot, bar) = root.split_horizontally(780);
        let xr = range(s.points.iter().map(|p| p.x)).unwrap_or((0.0, 1.0));
        let yr = range(s.points.iter().map(|p| p.y)).unwrap_or((0.0, 1.0));
        let values: Vec<f64> = s
            .points
            .iter()
            .filter_map(|p| p.value)
            .filter(|v| v.is_finite())
            .collect();
        let (vmin, vmax) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let norm = |v: f64| {
            if vmax > vmin {
                (v - vmin) / (vmax - vmin)
            } else {
                0.5
            }
        };
        let mut chart = ChartBuilder::on(&plot)
            .caption(s.title, (FAMILY, 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(72)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(s.x_label)
            .y_desc(s.y_label)
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 15))
            .draw()
            .map_err(|e| err(&e))?;
        let finite = |p: &&Point| p.x.is_finite() && p.y.is_finite();
        let grey = RGBColor(170, 170, 170);
        chart
            .draw_series(s.points.iter().filter(finite).map(|p| {
                match p.value.filter(|v| v.is_finite()) {
                    Some(v) => Circle::new((p.x, p.y), 5, viridis(norm(v)).filled()),
                    None => Circle::new((p.x, p.y), 5, grey.stroke_width(1)),
                }
            }))
            .map_err(|e| err(&e))?;
        let ring = chart
            .draw_series(
                s.points
                    .iter()
                    .filter(finite)
                    .filter(|p| p.highlight)
                    .map(|p| Circle::new((p.x, p.y), 8, BLACK.stroke_width(2))),
            )
            .map_err(|e| err(&e))?;
        if s.points.iter().any(|p| p.highlight) && !s.highlight_label.is_empty() {
            ring.label(s.highlight_label)
                .legend(|(x, y)| Circle::new((x, y), 6, BLACK.stroke_width(2)));
            chart
                .configure_series_labels()
                .label_font((FAMILY, 13))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(&e))?;
        }

        // Colour bar: 100 bands from the smallest value (bottom) to the largest (top).
        let (top, bottom, left) = (60i32, 560i32, 20i32);
        for k in 0..100 {
            let y0 = bottom - (k + 1) * (bottom - top) / 100;
            let y1 = bottom - k * (bottom - top) / 100;
            bar.draw(&Rectangle::new(
                [(left, y0), (left + 24, y1)],
                viridis(k as f64 / 99.0).filled(),
            ))
            .map_err(|e| err(&e))?;
        }
        let label = |v: f64| {
            if !v.is_finite() {
                "-".into()
            } else if v == v.round() && v.abs() < 1e9 {
                format!("{v:.0}")
            } else if v.abs() < 1e-3 || v.abs() >= 1e5 {
                format!("{v:.3e}")
            } else {
                format!("{v:.4}")
            }
        };
        let text = |t: String, y: i32| Text::new(t, (left - 8, y), (FAMILY, 13).into_font());
        bar.draw(&text(label(vmax), top - 22))
            .map_err(|e| err(&e))?;
        bar.draw(&text(label(vmin), bottom + 6))
            .map_err(|e| err(&e))?;
        bar.draw(&text(s.value_label.to_owned(), bottom + 24))
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    let img = image::RgbImage::from_raw(W, H, buf).expect("the buffer is W × H × 3");
    let (guard, file) = wsmap_mcap::AtomicOutput::create(path)?;
    let mut out = std::io::BufWriter::new(file);
    img.write_to(&mut out, image::ImageOutputFormat::Png)
        .map_err(|e| err(&e))?;
    let file = out.into_inner().map_err(|e| err(&e.into_error()))?;
    Ok(guard.persist(file)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_font_loads() {
        assert!(plotters::style::register_font("test", FontStyle::Normal, FONT).is_ok());
    }

    #[test]
    fn viridis_runs_from_purple_to_yellow() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(0.5), RGBColor(33, 145, 140));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
    }

    #[test]
    fn a_png_is_written_whole_and_nothing_else_is_left() {
        let dir = std::env::temp_dir().join(format!("wsmap-plot-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let pts: Vec<Point> = (0..50)
            .map(|i| Point {
                x: i as f64 * 0.1,
                y: (i as f64 * 0.3).sin(),
                value: (i % 7 != 0).then_some(i as f64),
                highlight: i % 10 == 0,
            })
            .collect();
        let path = dir.join("p.png");
        let s = Scatter {
            title: "test",
            x_label: "x",
            y_label: "y",
            value_label: "i",
            highlight_label: "every tenth",
            points: &pts,
        };
        assert_eq!(scatter(&path, &s).unwrap(), path);
        let png = std::fs::read(&path).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        // IHDR: width and height, big-endian, at bytes 16..24.
        assert_eq!(&png[16..24], &[0, 0, 3, 132, 0, 0, 2, 128]);
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        // No points at all still draws axes.
        let s = Scatter { points: &[], ..s };
        scatter(&dir.join("empty.png"), &s).unwrap();
    }
}
