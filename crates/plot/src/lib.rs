//! PNG pictures: points on two axes, coloured by a value with a colour bar, some highlighted
//! ([`scatter`]); cells of a regular grid coloured by a value, some marked in class colours
//! with a legend ([`heatmap`]). Rendered with plotters into a temporary file renamed into place (an interrupted write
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

        let (top, bottom, left) = (60i32, 560i32, 20i32);
        colour_bar(&bar, top, bottom, left).map_err(|e| err(&e))?;
        let text = |t: String, y: i32| Text::new(t, (left - 8, y), (FAMILY, 13).into_font());
        bar.draw(&text(value_text(vmax), top - 22))
            .map_err(|e| err(&e))?;
        bar.draw(&text(value_text(vmin), bottom + 6))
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

/// A cell class drawn in its own colour instead of the value colour (and named in the legend).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Mark {
    /// Nothing there (a voxel projection's empty cells): the background, not in the legend.
    Empty,
    /// Singular (type I: the velocity ellipsoid is degenerate).
    Singular,
    /// Unstable (type II: passive motions with the actives locked), value finite.
    Unstable,
    /// Singular and unstable (type III).
    SingularUnstable,
    /// The value is +inf (unbounded: the ellipsoid has infinite semi-axes).
    Unbounded,
    /// Not evaluable: no value (NaN), singularity type 255.
    NotEvaluable,
}

impl Mark {
    /// Every mark, in legend order.
    pub const ALL: [Mark; 6] = [
        Mark::Empty,
        Mark::Singular,
        Mark::Unstable,
        Mark::SingularUnstable,
        Mark::Unbounded,
        Mark::NotEvaluable,
    ];

    /// The mark's colour (`[r, g, b]`); none is a colour of [`viridis`].
    pub const fn rgb(self) -> [u8; 3] {
        match self {
            Mark::Empty => [255, 255, 255],
            Mark::Singular => [228, 26, 28],
            Mark::Unstable => [255, 127, 0],
            Mark::SingularUnstable => [166, 86, 40],
            Mark::Unbounded => [255, 0, 255],
            Mark::NotEvaluable => [160, 160, 160],
        }
    }

    /// The legend's text.
    pub const fn label(self) -> &'static str {
        match self {
            Mark::Empty => "empty",
            Mark::Singular => "singular (I)",
            Mark::Unstable => "unstable (II)",
            Mark::SingularUnstable => "singular + unstable (III)",
            Mark::Unbounded => "unbounded (+inf)",
            Mark::NotEvaluable => "not evaluable",
        }
    }
}

/// One cell of a [`Raster`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell {
    /// Coloured by value on the colour bar (a non-finite value is drawn as not evaluable).
    Value(f64),
    /// Drawn in the mark's colour.
    Mark(Mark),
}

/// A heatmap: `columns × rows` cells covering `x_range × y_range`, row-major with row 0 at
/// the bottom (`y_range.0`) and column 0 at the left (`x_range.0`).
#[derive(Clone, Debug)]
pub struct Raster<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// Name of the coloured value (the colour bar's label).
    pub value_label: &'a str,
    /// The outer edges of the first and last cells along x and along y.
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    pub columns: usize,
    pub rows: usize,
    /// `rows × columns` cells.
    pub cells: &'a [Cell],
    /// One unit on x as long as one on y (maps in metres); otherwise the cells fill the area.
    pub equal_aspect: bool,
    /// More `tEXt` chunks for the PNG (keyword, text), e.g. where the picture came from.
    pub notes: &'a [(&'a str, String)],
}

/// Picture size of [`heatmap`] and the area its cells may take (x0, y0, x1, y1; end
/// exclusive): the cells fill it, or (with `equal_aspect`) the largest centred part of it with
/// the data's aspect ratio.
pub const HEATMAP_SIZE: (u32, u32) = (900, 640);
pub const HEATMAP_AREA: (i32, i32, i32, i32) = (90, 44, 700, 580);
/// `tEXt` keyword of the pixels the cells cover: `x0 y0 x1 y1` (end exclusive).
pub const TEXT_PLOT_AREA: &str = "wsmap:plot-area";
/// `tEXt` keyword of the data range those pixels cover: `xlo xhi ylo yhi` (outer cell edges).
pub const TEXT_EXTENT: &str = "wsmap:extent";

/// `tEXt` keywords of the axis and colour bar labels, as drawn.
pub const TEXT_X_LABEL: &str = "wsmap:x-label";
pub const TEXT_Y_LABEL: &str = "wsmap:y-label";
pub const TEXT_VALUE_LABEL: &str = "wsmap:value-label";

/// Short text of a value for axis and colour bar labels.
fn value_text(v: f64) -> String {
    if !v.is_finite() {
        "-".into()
    } else if v == v.round() && v.abs() < 1e9 {
        format!("{v:.0}")
    } else if v.abs() < 1e-3 || v.abs() >= 1e5 {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

/// An axis tick's text on an axis spanning `span`: as many decimals as ticks about an eighth
/// of it apart need, trailing zeros dropped, never `-0`.
fn tick_text(v: f64, span: f64) -> String {
    let step = span / 8.0;
    let decimals = if step.is_finite() && step > 0.0 {
        (-step.log10().floor()).clamp(0.0, 12.0) as usize
    } else {
        3
    };
    let mut t = format!("{v:.decimals$}");
    if t.contains('.') {
        t = t.trim_end_matches('0').trim_end_matches('.').to_owned();
    }
    if t.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        t = "0".to_owned();
    }
    t
}

/// The pixels (x0, y0, x1, y1; end exclusive) that `r`'s cells cover.
fn heatmap_area(r: &Raster<'_>) -> (i32, i32, i32, i32) {
    let (x0, y0, x1, y1) = HEATMAP_AREA;
    let xspan = r.x_range.1 - r.x_range.0;
    let yspan = r.y_range.1 - r.y_range.0;
    if !(r.equal_aspect && xspan > 0.0 && yspan > 0.0) {
        return HEATMAP_AREA;
    }
    let (aw, ah) = ((x1 - x0) as f64, (y1 - y0) as f64);
    let scale = (aw / xspan).min(ah / yspan);
    let w = ((xspan * scale).round() as i32).clamp(1, x1 - x0);
    let h = ((yspan * scale).round() as i32).clamp(1, y1 - y0);
    let left = x0 + (x1 - x0 - w) / 2;
    let top = y0 + (y1 - y0 - h) / 2;
    (left, top, left + w, top + h)
}

/// Draws `r` as a 900 × 640 PNG at `path`: the cells (each pixel takes the colour of the cell
/// under its centre) framed by axes with ticks, a colour bar of the values and a legend of
/// the marks present. The PNG's `tEXt` chunks [`TEXT_PLOT_AREA`] and [`TEXT_EXTENT`] record
/// the pixel ↔ data mapping, [`TEXT_X_LABEL`], [`TEXT_Y_LABEL`] and [`TEXT_VALUE_LABEL`] the
/// labels, besides `r.notes`.
pub fn heatmap(path: &Path, r: &Raster<'_>) -> Result<PathBuf, PlotError> {
    register_font();
    let (w_px, h_px) = HEATMAP_SIZE;
    let err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.to_owned(),
        message: e.to_string(),
    };
    if r.cells.len() != r.columns * r.rows {
        return Err(err(&format!(
            "{} cells for {} × {}",
            r.cells.len(),
            r.columns,
            r.rows
        )));
    }
    let finite = |x: f64| x.is_finite();
    let (xr, yr) = (r.x_range, r.y_range);
    if !(finite(xr.0) && finite(xr.1) && xr.0 < xr.1 && finite(yr.0) && finite(yr.1) && yr.0 < yr.1)
    {
        return Err(err(&format!("empty or non-finite extent {xr:?} × {yr:?}")));
    }
    let (vmin, vmax) = r
        .cells
        .iter()
        .filter_map(|c| match c {
            Cell::Value(v) if v.is_finite() => Some(*v),
            _ => None,
        })
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let norm = |v: f64| {
        if vmax > vmin {
            (v - vmin) / (vmax - vmin)
        } else {
            0.5
        }
    };
    let mark_of = |c: &Cell| match *c {
        Cell::Value(v) if v.is_finite() => None,
        Cell::Value(v) if v == f64::INFINITY => Some(Mark::Unbounded),
        Cell::Value(_) => Some(Mark::NotEvaluable),
        Cell::Mark(m) => Some(m),
    };
    let mut present = [false; Mark::ALL.len()];
    for c in r.cells {
        if let Some(m) = mark_of(c) {
            present[m as usize] = true;
        }
    }
    let (ax0, ay0, ax1, ay1) = heatmap_area(r);
    const XL: i32 = 50;
    const YL: i32 = 80;
    let mut buf = vec![0u8; (w_px * h_px * 3) as usize];
    let area;
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w_px, h_px)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        root.draw(&Text::new(
            r.title.to_owned(),
            (20, 12),
            (FAMILY, 18).into_font(),
        ))
        .map_err(|e| err(&e))?;
        let frame = root.clone().shrink(
            (ax0 - YL, ay0),
            ((ax1 - ax0 + YL) as u32, (ay1 - ay0 + XL) as u32),
        );
        let mut chart = ChartBuilder::on(&frame)
            .x_label_area_size(XL)
            .y_label_area_size(YL)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(|e| err(&e))?;
        let x_tick = |v: &f64| tick_text(*v, xr.1 - xr.0);
        let y_tick = |v: &f64| tick_text(*v, yr.1 - yr.0);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_label_formatter(&x_tick)
            .y_label_formatter(&y_tick)
            .x_desc(r.x_label)
            .y_desc(r.y_label)
            .x_labels(8)
            .y_labels(8)
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 15))
            .draw()
            .map_err(|e| err(&e))?;
        let (px, py) = chart.plotting_area().get_pixel_range();
        area = (px.start, py.start, px.end, py.end);

        let (top, bottom, left) = (70i32, 330i32, 740i32);
        colour_bar(&root, top, bottom, left).map_err(|e| err(&e))?;
        root.draw(&Rectangle::new([(left, top), (left + 24, bottom)], BLACK))
            .map_err(|e| err(&e))?;
        let text = |t: String, x: i32, y: i32| Text::new(t, (x, y), (FAMILY, 13).into_font());
        root.draw(&text(r.value_label.to_owned(), left - 10, top - 26))
            .map_err(|e| err(&e))?;
        let ticks = [
            (vmax, top),
            (0.5 * (vmin + vmax), (top + bottom) / 2),
            (vmin, bottom),
        ];
        for (v, y) in ticks {
            root.draw(&text(value_text(v), left + 30, y - 7))
                .map_err(|e| err(&e))?;
        }
        // Legend: one square per mark present.
        let mut y = 370;
        for m in Mark::ALL.into_iter().filter(|m| present[*m as usize]) {
            if m == Mark::Empty {
                continue;
            }
            let [cr, cg, cb] = m.rgb();
            root.draw(&Rectangle::new(
                [(left, y), (left + 14, y + 14)],
                RGBColor(cr, cg, cb).filled(),
            ))
            .map_err(|e| err(&e))?;
            root.draw(&Rectangle::new([(left, y), (left + 14, y + 14)], BLACK))
                .map_err(|e| err(&e))?;
            root.draw(&text(m.label().to_owned(), left + 20, y))
                .map_err(|e| err(&e))?;
            y += 22;
        }
        root.present().map_err(|e| err(&e))?;
    }
    // The cells, pixel by pixel: each takes the colour of the cell under its centre.
    let (x0, y0, x1, y1) = area;
    let (w, h) = ((x1 - x0).max(1) as f64, (y1 - y0).max(1) as f64);
    for py in y0.max(0)..y1.min(h_px as i32) {
        let v = (py - y0) as f64 + 0.5;
        let row_from_top = ((v / h) * r.rows as f64) as usize;
        let row = r.rows - 1 - row_from_top.min(r.rows - 1);
        for px in x0.max(0)..x1.min(w_px as i32) {
            let u = (px - x0) as f64 + 0.5;
            let col = (((u / w) * r.columns as f64) as usize).min(r.columns - 1);
            let cell = &r.cells[row * r.columns + col];
            let rgb = match (mark_of(cell), cell) {
                (Some(m), _) => m.rgb(),
                (None, Cell::Value(v)) => {
                    let c = viridis(norm(*v));
                    [c.0, c.1, c.2]
                }
                (None, Cell::Mark(m)) => m.rgb(),
            };
            let at = ((py as u32 * w_px + px as u32) * 3) as usize;
            buf[at..at + 3].copy_from_slice(&rgb);
        }
    }
    // A frame just outside the cells.
    let mut put = |x: i32, y: i32| {
        if (0..w_px as i32).contains(&x) && (0..h_px as i32).contains(&y) {
            let at = ((y as u32 * w_px + x as u32) * 3) as usize;
            buf[at..at + 3].copy_from_slice(&[0, 0, 0]);
        }
    };
    for x in x0 - 1..=x1 {
        put(x, y0 - 1);
        put(x, y1);
    }
    for y in y0 - 1..=y1 {
        put(x0 - 1, y);
        put(x1, y);
    }
    let mut texts = vec![
        (TEXT_PLOT_AREA.to_owned(), format!("{x0} {y0} {x1} {y1}")),
        (
            TEXT_EXTENT.to_owned(),
            format!("{:?} {:?} {:?} {:?}", xr.0, xr.1, yr.0, yr.1),
        ),
    ];
    for (k, v) in [
        (TEXT_X_LABEL, r.x_label),
        (TEXT_Y_LABEL, r.y_label),
        (TEXT_VALUE_LABEL, r.value_label),
    ] {
        texts.push((k.to_owned(), v.to_owned()));
    }
    texts.extend(r.notes.iter().map(|(k, v)| ((*k).to_owned(), v.clone())));
    write_png(path, &buf, (w_px, h_px), &texts)
}

/// Writes RGB pixels as a PNG with `tEXt` chunks, atomically (temporary file renamed).
fn write_png(
    path: &Path,
    rgb: &[u8],
    (w, h): (u32, u32),
    texts: &[(String, String)],
) -> Result<PathBuf, PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let (guard, file) = wsmap_mcap::AtomicOutput::create(path)?;
    let mut out = std::io::BufWriter::new(file);
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Best);
        for (k, v) in texts {
            // tEXt is Latin-1: anything else would not read back as written.
            let latin1 = |s: &str| s.chars().all(|c| (c as u32) < 256);
            if latin1(k) && latin1(v) {
                enc.add_text_chunk(k.clone(), v.clone())
                    .map_err(|e| err(&e))?;
            }
        }
        let mut writer = enc.write_header().map_err(|e| err(&e))?;
        writer.write_image_data(rgb).map_err(|e| err(&e))?;
        writer.finish().map_err(|e| err(&e))?;
    }
    let file = out.into_inner().map_err(|e| err(&e.into_error()))?;
    Ok(guard.persist(file)?)
}

/// A colour bar 24 pixels wide at `left`: 100 viridis bands from the smallest value (at
/// `bottom`) to the largest (at `top`).
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    top: i32,
    bottom: i32,
    left: i32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for k in 0..100 {
        let y0 = bottom - (k + 1) * (bottom - top) / 100;
        let y1 = bottom - k * (bottom - top) / 100;
        area.draw(&Rectangle::new(
            [(left, y0), (left + 24, y1)],
            viridis(k as f64 / 99.0).filled(),
        ))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_font_loads() {
        assert!(plotters::style::register_font("test", FontStyle::Normal, FONT).is_ok());
    }

    #[test]
    fn ticks_have_the_decimals_their_spacing_needs() {
        assert_eq!(tick_text(-0.0000001, 0.2), "0");
        assert_eq!(tick_text(0.05, 0.2), "0.05");
        assert_eq!(tick_text(-0.1, 0.2), "-0.1");
        assert_eq!(tick_text(3.0, 6.6), "3");
        assert_eq!(tick_text(-2.5, 6.6), "-2.5");
        assert_eq!(tick_text(1200.0, 2000.0), "1200");
        assert_eq!(tick_text(1.0, 0.0), "1");
    }

    #[test]
    fn viridis_runs_from_purple_to_yellow() {
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(0.5), RGBColor(33, 145, 140));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
    }

    fn decode(path: &Path) -> (png::OutputInfo, Vec<u8>, Vec<(String, String)>) {
        let dec = png::Decoder::new(std::fs::File::open(path).unwrap());
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        let texts = reader
            .info()
            .uncompressed_latin1_text
            .iter()
            .map(|t| (t.keyword.clone(), t.text.clone()))
            .collect();
        (info, buf, texts)
    }

    #[test]
    fn heatmap_cells_land_where_the_extent_says() {
        let dir = wsmap_test_support::ScratchDir::new("plot-heat");
        // 4 columns × 3 rows over x ∈ [0, 4], y ∈ [10, 13]; row 0 (bottom) singular at
        // column 1, the top row's last cell +inf, one NaN cell.
        let mut cells: Vec<Cell> = (0..12).map(|i| Cell::Value(i as f64)).collect();
        cells[1] = Cell::Mark(Mark::Singular);
        cells[11] = Cell::Value(f64::INFINITY);
        cells[6] = Cell::Value(f64::NAN);
        for equal_aspect in [false, true] {
            let r = Raster {
                title: "t",
                x_label: "x",
                y_label: "y",
                value_label: "v",
                x_range: (0.0, 4.0),
                y_range: (10.0, 13.0),
                columns: 4,
                rows: 3,
                cells: &cells,
                equal_aspect,
                notes: &[("Source", "test".to_owned())],
            };
            let path = dir.join(format!("h{equal_aspect}.png"));
            assert_eq!(heatmap(&path, &r).unwrap(), path);
            let (info, px, texts) = decode(&path);
            assert_eq!((info.width, info.height), HEATMAP_SIZE);
            let text = |k: &str| texts.iter().find(|t| t.0 == k).unwrap().1.clone();
            let a: Vec<i32> = text(TEXT_PLOT_AREA)
                .split(' ')
                .map(|v| v.parse().unwrap())
                .collect();
            assert_eq!(text(TEXT_EXTENT), "0.0 4.0 10.0 13.0");
            assert_eq!(text("Source"), "test");
            let (x0, y0, x1, y1) = HEATMAP_AREA;
            assert!(
                a[0] >= x0 && a[1] >= y0 && a[2] <= x1 && a[3] <= y1,
                "{a:?}"
            );
            if equal_aspect {
                // 4 × 3 units: square cells.
                let (cw, ch) = ((a[2] - a[0]) as f64 / 4.0, (a[3] - a[1]) as f64 / 3.0);
                assert!((cw - ch).abs() <= 1.0, "{cw} {ch}");
            } else {
                assert_eq!((a[0], a[1], a[2], a[3]), HEATMAP_AREA);
            }
            // The pixel at the centre of cell (row, col), from the extent alone.
            let at = |x: f64, y: f64| {
                let px = a[0] as f64 + x / 4.0 * (a[2] - a[0]) as f64;
                let py = a[1] as f64 + (13.0 - y) / 3.0 * (a[3] - a[1]) as f64;
                (px as usize, py as usize)
            };
            let rgb = |(x, y): (usize, usize)| {
                let i = (y * info.width as usize + x) * 3;
                [px[i], px[i + 1], px[i + 2]]
            };
            assert_eq!(rgb(at(1.5, 10.5)), Mark::Singular.rgb());
            assert_eq!(rgb(at(3.5, 12.5)), Mark::Unbounded.rgb());
            assert_eq!(rgb(at(2.5, 11.5)), Mark::NotEvaluable.rgb());
            let c = viridis(0.0);
            assert_eq!(rgb(at(0.5, 10.5)), [c.0, c.1, c.2]);
            let c = viridis(1.0);
            assert_eq!(rgb(at(2.5, 12.5)), [c.0, c.1, c.2]);
        }
    }

    #[test]
    fn a_png_is_written_whole_and_nothing_else_is_left() {
        let dir = wsmap_test_support::ScratchDir::new("plot");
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
