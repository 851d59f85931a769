//! PNG plots of a run: time series (gauges, front position), raster maps (flood depth,
//! arrival time) and particle snapshots in map view.
//!
//! Everything is drawn with plotters into an in-memory RGB buffer using an embedded
//! DejaVu Sans font, so no system library (fontconfig, freetype) is needed on the
//! machine that runs the simulation. The PNG is encoded here with the `png` crate into
//! `<path>.tmp` and renamed over `<path>`, so a run that fails half-way never leaves a
//! truncated image behind.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::backend::RGBPixel;
use plotters::chart::{ChartBuilder, ChartContext, SeriesLabelPosition};
use plotters::coord::Shift;
use plotters::coord::cartesian::Cartesian2d;
use plotters::coord::types::RangedCoordf64;
use plotters::drawing::{DrawingArea, IntoDrawingArea};
use plotters::element::{BitMapElement, Circle, Cross, EmptyElement, PathElement, Text};
use plotters::prelude::BitMapBackend;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{
    BLACK, Color, FontDesc, FontFamily, FontStyle, RGBColor, TextStyle, WHITE, register_font,
};

/// Why a plot could not be written; every variant names the file it was meant for.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The embedded font could not be registered (a broken build, not bad user data).
    #[error("{}: cannot load the embedded font: {message}", path.display())]
    Font { path: PathBuf, message: String },
    /// The data handed in is inconsistent (e.g. a raster whose length is not cols x rows).
    #[error("{}: invalid plot input: {message}", path.display())]
    Input { path: PathBuf, message: String },
    /// plotters failed while drawing into the in-memory buffer.
    #[error("{}: cannot draw the plot: {message}", path.display())]
    Draw { path: PathBuf, message: String },
    /// The PNG encoder failed.
    #[error("{}: cannot encode the PNG: {message}", path.display())]
    Encode { path: PathBuf, message: String },
    /// The file (or its temporary sibling) could not be created, written or renamed.
    #[error("{}: cannot write the file: {message}", path.display())]
    Write { path: PathBuf, message: String },
}

/// One named curve of a line plot.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    pub label: &'a str,
    pub points: &'a [(f64, f64)],
}

/// A north-up raster in map coordinates (row 0 is the northern row, as in GeoTIFF).
#[derive(Debug, Clone, Copy)]
pub struct RasterMap<'a> {
    /// Row-major values, `cols * rows` long; NaN means "no value".
    pub values: &'a [f64],
    pub cols: usize,
    pub rows: usize,
    /// West edge of the first column (m).
    pub x_min: f64,
    /// North edge of the first row (m).
    pub y_max: f64,
    /// Square cell size (m).
    pub cell: f64,
    /// Optional raster of the same shape (hillshade or elevation) drawn in grey where
    /// `values` is NaN, so the flood is seen in its terrain.
    pub background: Option<&'a [f64]>,
}

/// Line plot: several series against a common x axis, with title, axis labels and a legend.
/// Handles empty series (draws axes, says "no data" in the plot), NaN points (the line is
/// broken there) and one-point series (drawn as a marker).
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
) -> Result<(), PlotError> {
    line_plot_with_points(path, title, x_label, y_label, series, &[], "")
}

/// Like [`line_plot`] but also draws observed points as markers (e.g. measured values at
/// gauges): `observed` are (x, y, label) triples drawn as crosses with their label next to
/// them; `observed_label` names them in the legend.
pub fn line_plot_with_points(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
    observed: &[(f64, f64, String)],
    observed_label: &str,
) -> Result<(), PlotError> {
    ensure_font(path)?;
    let canvas = render_lines(title, x_label, y_label, series, observed, observed_label)
        .map_err(|e| e.at(path))?;
    write_png_atomic(path, &canvas)
}

/// A raster map placed in map coordinates with equal metres in x and y, a title and a
/// colour bar (viridis from `range.0` to `range.1`, or the finite min..max of the data when
/// `range` is None). Large rasters are reduced to the plot's pixel size by taking the max of
/// the cells each pixel covers, so a local peak is never averaged away.
pub fn raster_map(
    path: &Path,
    title: &str,
    colour_bar_label: &str,
    map: &RasterMap<'_>,
    range: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    ensure_font(path)?;
    let (canvas, _) = render_raster(title, colour_bar_label, map, range).map_err(|e| e.at(path))?;
    write_png_atomic(path, &canvas)
}

/// Scatter snapshot in map view: particles at (x, y) coloured by `value` (e.g. speed) over
/// an optional grey background raster (its `values` are drawn in grey; its `background`
/// field is not used), with a colour bar. The map extent is the background's extent when
/// there is one, otherwise the particles' bounding box.
pub fn scatter_map(
    path: &Path,
    title: &str,
    colour_bar_label: &str,
    background: Option<&RasterMap<'_>>,
    points: &[(f64, f64, f64)],
    range: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    ensure_font(path)?;
    let (canvas, _) = render_scatter(title, colour_bar_label, background, points, range)
        .map_err(|e| e.at(path))?;
    write_png_atomic(path, &canvas)
}

/// Hillshade (Horn's method, azimuth 315 deg, altitude 45 deg) of a north-up raster, in 0..1.
/// NaN cells stay NaN, and NaN neighbours are replaced by the centre value so the shade does
/// not bleed holes. An inconsistent shape or a non-positive cell size gives all NaN, which
/// the maps draw as "no background".
pub fn hillshade(values: &[f64], cols: usize, rows: usize, cell: f64) -> Vec<f64> {
    let n = values.len();
    if cols.checked_mul(rows) != Some(n) || !(cell.is_finite() && cell > 0.0) {
        return vec![f64::NAN; n];
    }
    let zenith = (90.0f64 - 45.0).to_radians();
    // Compass azimuth 315 (from north, clockwise) to the mathematical angle of the formula.
    let azimuth = (360.0f64 - 315.0 + 90.0).to_radians();
    let (cos_z, sin_z) = (zenith.cos(), zenith.sin());
    let mut out = vec![f64::NAN; n];
    for r in 0..rows {
        for c in 0..cols {
            let z = values[r * cols + c];
            if !z.is_finite() {
                continue;
            }
            // On the raster's edge the missing neighbour is the edge cell itself, so the
            // difference spans one cell instead of two; `x_span`/`y_span` keep the gradient
            // right there instead of halving it (which would draw a light frame).
            let (r_lo, r_hi) = (r.saturating_sub(1), (r + 1).min(rows - 1));
            let (c_lo, c_hi) = (c.saturating_sub(1), (c + 1).min(cols - 1));
            let x_span = ((c_hi - c_lo) as f64).max(1.0);
            let y_span = ((r_hi - r_lo) as f64).max(1.0);
            let at = |dr: isize, dc: isize| {
                let rr = if dr < 0 {
                    r_lo
                } else if dr > 0 {
                    r_hi
                } else {
                    r
                };
                let cc = if dc < 0 {
                    c_lo
                } else if dc > 0 {
                    c_hi
                } else {
                    c
                };
                let v = values[rr * cols + cc];
                if v.is_finite() { v } else { z }
            };
            let (a, b, cc, d, f, g, h, i) = (
                at(-1, -1),
                at(-1, 0),
                at(-1, 1),
                at(0, -1),
                at(0, 1),
                at(1, -1),
                at(1, 0),
                at(1, 1),
            );
            let dzdx = ((cc + 2.0 * f + i) - (a + 2.0 * d + g)) / (4.0 * x_span * cell);
            // Rows run north to south, so this is the southward gradient (ESRI convention).
            let dzdy = ((g + 2.0 * h + i) - (a + 2.0 * b + cc)) / (4.0 * y_span * cell);
            let slope = (dzdx * dzdx + dzdy * dzdy).sqrt().atan();
            let aspect = dzdy.atan2(-dzdx);
            let shade = cos_z * slope.cos() + sin_z * slope.sin() * (azimuth - aspect).cos();
            out[r * cols + c] = shade.clamp(0.0, 1.0);
        }
    }
    out
}

// ---------------------------------------------------------------------------------------
// Internals
// ---------------------------------------------------------------------------------------

/// Font family name the embedded DejaVu Sans is registered under.
const FONT: &str = "sans-serif";
const TITLE_SIZE: f64 = 26.0;
const DESC_SIZE: f64 = 19.0;
const TICK_SIZE: f64 = 15.0;

/// Line plot figure size (pixels).
const LINE_SIZE: (u32, u32) = (1000, 700);

/// Map figure layout (pixels): the plot area width follows from these, its height from the
/// map's aspect ratio.
const MAP_WIDTH: u32 = 1200;
const MAP_TITLE_H: u32 = 50;
const MAP_MARGIN: u32 = 15;
const MAP_X_LABEL_AREA: u32 = 60;
const MAP_Y_LABEL_AREA: u32 = 100;
const MAP_BAR_AREA: u32 = 190;
const MAP_MIN_PLOT_H: u32 = 240;
const MAP_MAX_PLOT_H: u32 = 1100;

/// Colours of the plain parts of a map.
const OUTSIDE_RGB: [u8; 3] = [255, 255, 255];
const NO_DATA_RGB: [u8; 3] = [228, 228, 228];
const NAN_POINT_RGB: [u8; 3] = [90, 90, 90];

/// Distinct line colours (matplotlib's tab10), cycled when there are more series.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Viridis sampled at 9 evenly spaced points (viridisLite); linear interpolation between
/// them is visually indistinguishable from the full table and keeps the perceptual order.
const VIRIDIS: [[u8; 3]; 9] = [
    [0x44, 0x01, 0x54],
    [0x47, 0x2d, 0x7b],
    [0x3b, 0x52, 0x8b],
    [0x2c, 0x72, 0x8e],
    [0x21, 0x91, 0x8c],
    [0x28, 0xae, 0x80],
    [0x5e, 0xc9, 0x62],
    [0xad, 0xdc, 0x30],
    [0xfd, 0xe7, 0x25],
];

/// Colour of `t` in 0..1 on the viridis scale (clamped; NaN gives the low end).
fn viridis(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let pos = t * (VIRIDIS.len() - 1) as f64;
    let i = (pos.floor() as usize).min(VIRIDIS.len() - 2);
    let f = pos - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |k: usize| (a[k] as f64 + (b[k] as f64 - a[k] as f64) * f).round() as u8;
    [mix(0), mix(1), mix(2)]
}

/// Registers DejaVu Sans once per process: plotters' ab_glyph backend looks fonts up by
/// family name in a global table, and registering on every plot would only churn it.
fn ensure_font(path: &Path) -> Result<(), PlotError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "DejaVu Sans regular is not a valid font".to_string())?;
            register_font(FONT, FontStyle::Bold, dejavu::sans::bold())
                .map_err(|_| "DejaVu Sans bold is not a valid font".to_string())
        })
        .clone()
        .map_err(|message| PlotError::Font {
            path: path.to_path_buf(),
            message,
        })
}

fn font(size: f64) -> FontDesc<'static> {
    FontDesc::new(FontFamily::Name(FONT), size, FontStyle::Normal)
}

fn title_font() -> FontDesc<'static> {
    FontDesc::new(FontFamily::Name(FONT), TITLE_SIZE, FontStyle::Bold)
}

/// A finished RGB image, `width * height * 3` bytes.
struct Canvas {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

/// Rendering failure before the output path is known to the error.
#[derive(Debug)]
enum RenderError {
    Input(String),
    Draw(String),
}

impl RenderError {
    fn at(self, path: &Path) -> PlotError {
        let path = path.to_path_buf();
        match self {
            RenderError::Input(message) => PlotError::Input { path, message },
            RenderError::Draw(message) => PlotError::Draw { path, message },
        }
    }
}

fn draw_err<E: std::fmt::Display>(e: E) -> RenderError {
    RenderError::Draw(e.to_string())
}

type Area<'a> = DrawingArea<BitMapBackend<'a, RGBPixel>, Shift>;

/// Draws with `f` into a white in-memory RGB buffer of the given size.
fn with_canvas<T>(
    (width, height): (u32, u32),
    f: impl FnOnce(&Area<'_>) -> Result<T, RenderError>,
) -> Result<(Canvas, T), RenderError> {
    let len = (width as usize) * (height as usize) * 3;
    let mut rgb = vec![255u8; len];
    let out = {
        let backend = BitMapBackend::<RGBPixel>::with_buffer_and_format(&mut rgb, (width, height))
            .map_err(draw_err)?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let out = f(&root)?;
        root.present().map_err(draw_err)?;
        out
    };
    Ok((Canvas { width, height, rgb }, out))
}

/// Encodes `canvas` into `<path>.tmp`, flushes it to disk and renames it over `path`; on any
/// failure the temporary file is removed so no partial PNG is left.
fn write_png_atomic(path: &Path, canvas: &Canvas) -> Result<(), PlotError> {
    let mut tmp_name = path.as_os_str().to_owned();
    tmp_name.push(".tmp");
    let tmp = PathBuf::from(tmp_name);
    let werr = |what: &str, e: &dyn std::fmt::Display| PlotError::Write {
        path: path.to_path_buf(),
        message: format!("{what} {}: {e}", tmp.display()),
    };
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| werr("cannot create", &e))?;
        let mut out = BufWriter::new(file);
        {
            let mut encoder = png::Encoder::new(&mut out, canvas.width, canvas.height);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let encode_err = |e: png::EncodingError| match e {
                png::EncodingError::IoError(e) => werr("cannot write", &e),
                other => PlotError::Encode {
                    path: path.to_path_buf(),
                    message: other.to_string(),
                },
            };
            let mut writer = encoder.write_header().map_err(encode_err)?;
            writer.write_image_data(&canvas.rgb).map_err(encode_err)?;
            writer.finish().map_err(encode_err)?;
        }
        out.flush().map_err(|e| werr("cannot write", &e))?;
        let file = out
            .into_inner()
            .map_err(|e| werr("cannot write", &e.error().to_string()))?;
        // Without this a crash right after the rename could leave an empty file in place.
        file.sync_all().map_err(|e| werr("cannot sync", &e))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| PlotError::Write {
            path: path.to_path_buf(),
            message: format!("cannot rename {} into place: {e}", tmp.display()),
        })
    })();
    if result.is_err() {
        // Best effort: the original error is what matters; the file may not even exist.
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Formats a tick value with just enough decimals for ticks spaced over `span`.
fn tick_label(v: f64, span: f64) -> String {
    let step = (span.abs() / 10.0).max(f64::MIN_POSITIVE);
    let decimals = if step >= 1.0 {
        0
    } else {
        ((-step.log10()).ceil() as usize + 1).min(8)
    };
    let mut s = format!("{v:.decimals$}");
    if s.contains('.') {
        while s.ends_with('0') {
            s.pop();
        }
        if s.ends_with('.') {
            s.pop();
        }
    }
    if s == "-0" { "0".to_string() } else { s }
}

/// A non-empty finite interval for an axis or a colour scale: swaps a reversed one and
/// widens a degenerate one so plotters and the colour scale always have a span.
fn sane_range(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if hi - lo > hi.abs().max(lo.abs()) * 1e-12 {
        return (lo, hi);
    }
    let pad = if lo.abs() > 0.0 { lo.abs() * 0.1 } else { 1.0 };
    (lo - pad, hi + pad)
}

/// Finite min and max of an iterator, None when nothing is finite.
fn finite_min_max(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// The colour scale: the caller's range if given, else the data's finite range.
fn colour_range(given: Option<(f64, f64)>, data: impl Iterator<Item = f64>) -> (f64, f64) {
    match given {
        Some((lo, hi)) => sane_range(lo, hi),
        None => match finite_min_max(data) {
            Some((lo, hi)) => sane_range(lo, hi),
            None => (0.0, 1.0),
        },
    }
}

/// Splits a series into runs of finite points, so NaN gaps break the line.
fn finite_runs(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut run = Vec::new();
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            run.push((x, y));
        } else if !run.is_empty() {
            runs.push(std::mem::take(&mut run));
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

fn render_lines(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
    observed: &[(f64, f64, String)],
    observed_label: &str,
) -> Result<Canvas, RenderError> {
    let observed: Vec<&(f64, f64, String)> = observed
        .iter()
        .filter(|(x, y, _)| x.is_finite() && y.is_finite())
        .collect();
    let runs: Vec<Vec<Vec<(f64, f64)>>> = series.iter().map(|s| finite_runs(s.points)).collect();
    let all_points = || {
        runs.iter()
            .flatten()
            .flatten()
            .copied()
            .chain(observed.iter().map(|(x, y, _)| (*x, *y)))
    };
    let has_data = all_points().next().is_some();
    let (x0, x1) = finite_min_max(all_points().map(|p| p.0))
        .map(|(a, b)| sane_range(a, b))
        .unwrap_or((0.0, 1.0));
    let (y0, y1) = finite_min_max(all_points().map(|p| p.1))
        .map(|(a, b)| sane_range(a, b))
        .map(|(a, b)| {
            let pad = (b - a) * 0.05;
            (a - pad, b + pad)
        })
        .unwrap_or((0.0, 1.0));
    let (x_span, y_span) = (x1 - x0, y1 - y0);

    let (canvas, ()) = with_canvas(LINE_SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, title_font())
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(draw_err)?;
        let fx = |v: &f64| tick_label(*v, x_span);
        let fy = |v: &f64| tick_label(*v, y_span);
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(font(TICK_SIZE))
            .axis_desc_style(font(DESC_SIZE))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .x_labels(10)
            .y_labels(8)
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()
            .map_err(draw_err)?;

        let mut labelled = false;
        for (k, (s, runs)) in series.iter().zip(&runs).enumerate() {
            let colour = PALETTE[k % PALETTE.len()];
            let line = colour.stroke_width(2);
            let anno = chart
                .draw_series(
                    runs.iter()
                        .filter(|r| r.len() >= 2)
                        .map(|r| PathElement::new(r.clone(), line)),
                )
                .map_err(draw_err)?;
            if !s.label.is_empty() {
                labelled = true;
                anno.label(s.label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(2))
                });
            }
            // A lone finite point has no line to show, so mark it.
            chart
                .draw_series(
                    runs.iter()
                        .filter(|r| r.len() == 1)
                        .map(|r| Circle::new(r[0], 4, colour.filled())),
                )
                .map_err(draw_err)?;
        }

        if !observed.is_empty() {
            let cross = BLACK.stroke_width(2);
            let anno = chart
                .draw_series(observed.iter().map(|(x, y, label)| {
                    EmptyElement::at((*x, *y))
                        + Cross::new((0, 0), 6, cross)
                        + Text::new(label.clone(), (9, -20), font(14.0))
                }))
                .map_err(draw_err)?;
            if !observed_label.is_empty() {
                labelled = true;
                anno.label(observed_label)
                    .legend(move |(x, y)| Cross::new((x + 12, y), 6, cross));
            }
        }

        if !has_data {
            let style = TextStyle::from(font(30.0)).pos(Pos::new(HPos::Center, VPos::Center));
            chart
                .plotting_area()
                .draw(&Text::new(
                    "no data",
                    ((x0 + x1) / 2.0, (y0 + y1) / 2.0),
                    style,
                ))
                .map_err(draw_err)?;
        }

        if labelled {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(font(16.0))
                .draw()
                .map_err(draw_err)?;
        }
        Ok(())
    })?;
    Ok(canvas)
}

/// Map extent in metres: west, east, south, north.
#[derive(Debug, Clone, Copy)]
struct Extent {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl Extent {
    fn of(map: &RasterMap<'_>) -> Extent {
        Extent {
            x0: map.x_min,
            x1: map.x_min + map.cols as f64 * map.cell,
            y0: map.y_max - map.rows as f64 * map.cell,
            y1: map.y_max,
        }
    }
}

/// Where the map's plot area ended up on the figure and which metres it shows, so the
/// composed image lines up with the axes (and tests can find a cell's pixel).
#[derive(Debug, Clone, Copy)]
struct MapLayout {
    /// Plot area in figure pixels: left, top, width, height.
    left: i32,
    top: i32,
    width: u32,
    height: u32,
    /// Map coordinates of the plot area's west and north edges, and metres per pixel
    /// (the same in x and y).
    west: f64,
    north: f64,
    scale: f64,
}

/// Figure size for a map of this extent: the plot area keeps the map's aspect ratio.
fn map_figure_size(ext: &Extent) -> (u32, u32) {
    let fixed_w = MAP_BAR_AREA + 2 * MAP_MARGIN + MAP_Y_LABEL_AREA;
    let max_pw = MAP_WIDTH - fixed_w;
    let aspect = (ext.y1 - ext.y0) / (ext.x1 - ext.x0);
    let aspect = if aspect.is_finite() && aspect > 0.0 {
        aspect
    } else {
        1.0
    };
    let ph = (max_pw as f64 * aspect).round();
    let ph = ph.clamp(MAP_MIN_PLOT_H as f64, MAP_MAX_PLOT_H as f64) as u32;
    // A tall map gets a narrower figure rather than white bands beside it.
    let pw = ((ph as f64 / aspect).round() as u32).clamp(200, max_pw);
    (
        pw + fixed_w,
        ph + MAP_TITLE_H + 2 * MAP_MARGIN + MAP_X_LABEL_AREA,
    )
}

/// Draws the frame of a map figure (title, axes, colour bar) and blits the plot-area image
/// that `compose` builds for the final layout.
fn render_map_frame(
    title: &str,
    bar_label: &str,
    ext: Extent,
    (lo, hi): (f64, f64),
    no_data: bool,
    compose: impl FnOnce(&MapLayout) -> Vec<u8>,
) -> Result<(Canvas, MapLayout), RenderError> {
    let size = map_figure_size(&ext);
    with_canvas(size, |root| {
        let (title_area, body) = root.split_vertically(MAP_TITLE_H);
        let (tw, th) = title_area.dim_in_pixel();
        let style = TextStyle::from(title_font()).pos(Pos::new(HPos::Center, VPos::Center));
        title_area
            .draw(&Text::new(title, (tw as i32 / 2, th as i32 / 2), style))
            .map_err(draw_err)?;
        let (map_area, bar_area) = body.split_horizontally(size.0 - MAP_BAR_AREA);

        // Probe the plot area's pixel size first (building a chart without a caption draws
        // nothing), then choose metres so one pixel is the same distance in x and y.
        let (px, py) = map_chart(&map_area, 0.0..1.0, 0.0..1.0)?
            .plotting_area()
            .get_pixel_range();
        let (pw, ph) = ((px.end - px.start).max(1), (py.end - py.start).max(1));
        let scale = ((ext.x1 - ext.x0) / pw as f64).max((ext.y1 - ext.y0) / ph as f64);
        let scale = if scale.is_finite() && scale > 0.0 {
            scale
        } else {
            1.0
        };
        let cx = (ext.x0 + ext.x1) / 2.0;
        let cy = (ext.y0 + ext.y1) / 2.0;
        let west = cx - scale * pw as f64 / 2.0;
        let east = west + scale * pw as f64;
        let north = cy + scale * ph as f64 / 2.0;
        let south = north - scale * ph as f64;
        let layout = MapLayout {
            left: px.start,
            top: py.start,
            width: pw as u32,
            height: ph as u32,
            west,
            north,
            scale,
        };

        let image = compose(&layout);
        let element = BitMapElement::with_owned_buffer(
            (layout.left, layout.top),
            (layout.width, layout.height),
            image,
        )
        .ok_or_else(|| RenderError::Draw("map image has the wrong size".into()))?;
        root.draw(&element).map_err(draw_err)?;

        let mut chart = map_chart(&map_area, west..east, south..north)?;
        let (xs, ys) = (east - west, north - south);
        let fx = |v: &f64| tick_label(*v, xs);
        let fy = |v: &f64| tick_label(*v, ys);
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style(font(TICK_SIZE))
            .axis_desc_style(font(DESC_SIZE))
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .x_labels(8)
            .y_labels(8)
            .draw()
            .map_err(draw_err)?;

        if no_data {
            // Say it in words: an empty map looks too much like a rendering failure.
            let style = TextStyle::from(font(30.0)).pos(Pos::new(HPos::Center, VPos::Center));
            chart
                .plotting_area()
                .draw(&Text::new("no data", (cx, cy), style))
                .map_err(draw_err)?;
        }
        draw_colour_bar(&bar_area, bar_label, (lo, hi))?;
        Ok(layout)
    })
}

type MapChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b, RGBPixel>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The map's chart on its part of the figure; built twice with the same layout, so both
/// builds share one plot area.
fn map_chart<'a, 'b>(
    area: &'a Area<'b>,
    x: Range<f64>,
    y: Range<f64>,
) -> Result<MapChart<'a, 'b>, RenderError> {
    ChartBuilder::on(area)
        .margin(MAP_MARGIN)
        .x_label_area_size(MAP_X_LABEL_AREA)
        .y_label_area_size(MAP_Y_LABEL_AREA)
        .build_cartesian_2d(x, y)
        .map_err(draw_err)
}

/// A vertical viridis bar from `lo` (bottom) to `hi` (top) with ticks and the label on its
/// right, vertically aligned with the map's plot area.
fn draw_colour_bar(area: &Area<'_>, label: &str, (lo, hi): (f64, f64)) -> Result<(), RenderError> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(MAP_MARGIN)
        .margin_bottom(MAP_MARGIN + MAP_X_LABEL_AREA)
        .margin_left(20)
        .margin_right(MAP_MARGIN)
        .right_y_label_area_size(90)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(draw_err)?;
    let (px, py) = chart.plotting_area().get_pixel_range();
    let (bw, bh) = (
        (px.end - px.start).max(1) as u32,
        (py.end - py.start).max(1) as u32,
    );
    let mut bar = Vec::with_capacity((bw * bh * 3) as usize);
    for j in 0..bh {
        let rgb = viridis(1.0 - (j as f64 + 0.5) / bh as f64);
        for _ in 0..bw {
            bar.extend_from_slice(&rgb);
        }
    }
    // The pixel range is in figure pixels, the area draws in its own pixels.
    let (bx, by) = area.get_base_pixel();
    let element = BitMapElement::with_owned_buffer((px.start - bx, py.start - by), (bw, bh), bar)
        .ok_or_else(|| RenderError::Draw("colour bar image has the wrong size".into()))?;
    area.draw(&element).map_err(draw_err)?;
    let span = hi - lo;
    let fy = |v: &f64| tick_label(*v, span);
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(label)
        .label_style(font(TICK_SIZE))
        .axis_desc_style(font(DESC_SIZE))
        .y_label_formatter(&fy)
        .y_labels(8)
        .draw()
        .map_err(draw_err)?;
    Ok(())
}

/// For each output pixel along one axis, the half-open range of cells it stands for: the
/// cells whose centres fall inside the pixel, or (when zoomed in) the one cell under the
/// pixel's centre; None outside the raster. `start` is the pixel 0 edge in cell units and
/// `step` the pixel size in cell units.
fn pixel_cells(pixels: u32, start: f64, step: f64, n: usize) -> Vec<Option<(usize, usize)>> {
    (0..pixels)
        .map(|p| {
            let f0 = start + p as f64 * step;
            let f1 = f0 + step;
            let c0 = (f0 - 0.5).ceil().max(0.0);
            let c1 = (f1 - 0.5).ceil().min(n as f64);
            if c0 < c1 {
                return Some((c0 as usize, c1 as usize));
            }
            let m = (f0 + f1) / 2.0;
            (m >= 0.0 && m < n as f64).then(|| (m as usize, m as usize + 1))
        })
        .collect()
}

/// Grey level for a background value normalised to 0..1: kept away from black and white so
/// both the colour scale and the "outside" white stay distinguishable.
fn grey(t: f64) -> [u8; 3] {
    let g = (70.0 + 175.0 * t.clamp(0.0, 1.0)).round() as u8;
    [g, g, g]
}

/// The cells to compose: optional coloured values over an optional grey background, both
/// `cols * rows` long (checked by [`check_raster`]).
#[derive(Clone, Copy)]
struct Grid<'a> {
    values: Option<&'a [f64]>,
    background: Option<&'a [f64]>,
    cols: usize,
    rows: usize,
    cell: f64,
}

/// Builds the plot-area image of a raster: per pixel the max of the covered data cells in
/// colour, else the mean of the covered background cells in grey, else the no-data grey.
fn compose_raster(
    grid: &Grid<'_>,
    ext: &Extent,
    layout: &MapLayout,
    colour: impl Fn(f64) -> [u8; 3],
) -> Vec<u8> {
    let Grid {
        values,
        background,
        cols,
        rows,
        cell,
    } = *grid;
    let step = layout.scale / cell;
    let xs = pixel_cells(layout.width, (layout.west - ext.x0) / cell, step, cols);
    let ys = pixel_cells(layout.height, (ext.y1 - layout.north) / cell, step, rows);
    let bg_range = background
        .and_then(|b| finite_min_max(b.iter().copied()))
        .map(|(a, b)| (a, (b - a).max(f64::MIN_POSITIVE)));
    let mut image = Vec::with_capacity(layout.width as usize * layout.height as usize * 3);
    for yr in &ys {
        for xr in &xs {
            let rgb = match (yr, xr) {
                (Some((r0, r1)), Some((c0, c1))) => {
                    let mut best = f64::NEG_INFINITY;
                    if let Some(values) = values {
                        for r in *r0..*r1 {
                            for &v in &values[r * cols + c0..r * cols + c1] {
                                // NaN never compares greater, so it is skipped.
                                if v > best {
                                    best = v;
                                }
                            }
                        }
                    }
                    if best > f64::NEG_INFINITY && best.is_finite() {
                        colour(best)
                    } else {
                        match (background, bg_range) {
                            (Some(bg), Some((lo, span))) => {
                                let (mut sum, mut n) = (0.0, 0usize);
                                for r in *r0..*r1 {
                                    for &v in &bg[r * cols + c0..r * cols + c1] {
                                        if v.is_finite() {
                                            sum += v;
                                            n += 1;
                                        }
                                    }
                                }
                                if n > 0 {
                                    grey((sum / n as f64 - lo) / span)
                                } else {
                                    NO_DATA_RGB
                                }
                            }
                            _ => NO_DATA_RGB,
                        }
                    }
                }
                _ => OUTSIDE_RGB,
            };
            image.extend_from_slice(&rgb);
        }
    }
    image
}

/// Checks a raster's shape so indexing cannot go out of bounds.
fn check_raster(map: &RasterMap<'_>, what: &str) -> Result<(), RenderError> {
    let input = |m: String| Err(RenderError::Input(m));
    if map.cols == 0 || map.rows == 0 {
        return input(format!("{what} has no cells ({} x {})", map.cols, map.rows));
    }
    if map.cols.checked_mul(map.rows) != Some(map.values.len()) {
        return input(format!(
            "{what} has {} values, expected {} x {}",
            map.values.len(),
            map.cols,
            map.rows
        ));
    }
    if let Some(bg) = map.background {
        if bg.len() != map.values.len() {
            return input(format!(
                "{what} background has {} values, expected {}",
                bg.len(),
                map.values.len()
            ));
        }
    }
    if !(map.cell.is_finite() && map.cell > 0.0) {
        return input(format!("{what} cell size {} is not positive", map.cell));
    }
    if !(map.x_min.is_finite() && map.y_max.is_finite()) {
        return input(format!("{what} origin is not finite"));
    }
    Ok(())
}

fn render_raster(
    title: &str,
    bar_label: &str,
    map: &RasterMap<'_>,
    range: Option<(f64, f64)>,
) -> Result<(Canvas, MapLayout), RenderError> {
    check_raster(map, "raster")?;
    let (lo, hi) = colour_range(range, map.values.iter().copied());
    let ext = Extent::of(map);
    let no_data = !map.values.iter().any(|v| v.is_finite());
    render_map_frame(title, bar_label, ext, (lo, hi), no_data, |layout| {
        let grid = Grid {
            values: Some(map.values),
            background: map.background,
            cols: map.cols,
            rows: map.rows,
            cell: map.cell,
        };
        compose_raster(&grid, &ext, layout, |v| viridis((v - lo) / (hi - lo)))
    })
}

fn render_scatter(
    title: &str,
    bar_label: &str,
    background: Option<&RasterMap<'_>>,
    points: &[(f64, f64, f64)],
    range: Option<(f64, f64)>,
) -> Result<(Canvas, MapLayout), RenderError> {
    if let Some(bg) = background {
        check_raster(bg, "background raster")?;
    }
    let placed: Vec<(f64, f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y, _)| x.is_finite() && y.is_finite())
        .collect();
    let (lo, hi) = colour_range(range, placed.iter().map(|p| p.2));
    let ext = match background {
        Some(bg) => Extent::of(bg),
        None => {
            let (x0, x1) = finite_min_max(placed.iter().map(|p| p.0)).unwrap_or((0.0, 1.0));
            let (y0, y1) = finite_min_max(placed.iter().map(|p| p.1)).unwrap_or((0.0, 1.0));
            let pad = ((x1 - x0).max(y1 - y0) * 0.05).max(1.0);
            Extent {
                x0: x0 - pad,
                x1: x1 + pad,
                y0: y0 - pad,
                y1: y1 + pad,
            }
        }
    };
    // Low values first so the fast (usually interesting) particles end up on top.
    let mut order: Vec<usize> = (0..placed.len()).collect();
    order.sort_by(|&a, &b| {
        let (va, vb) = (placed[a].2, placed[b].2);
        match (va.is_nan(), vb.is_nan()) {
            (true, true) => std::cmp::Ordering::Equal,
            (true, false) => std::cmp::Ordering::Less,
            (false, true) => std::cmp::Ordering::Greater,
            (false, false) => va.total_cmp(&vb),
        }
    });
    render_map_frame(
        title,
        bar_label,
        ext,
        (lo, hi),
        placed.is_empty(),
        |layout| {
            let mut image = match background {
                Some(bg) => {
                    let grid = Grid {
                        values: None,
                        background: Some(bg.values),
                        cols: bg.cols,
                        rows: bg.rows,
                        cell: bg.cell,
                    };
                    compose_raster(&grid, &ext, layout, |_| NO_DATA_RGB)
                }
                None => {
                    vec![255u8; layout.width as usize * layout.height as usize * 3]
                }
            };
            let radius: i64 = if placed.len() > 5000 { 2 } else { 3 };
            let (w, h) = (layout.width as i64, layout.height as i64);
            for &k in &order {
                let (x, y, v) = placed[k];
                let rgb = if v.is_nan() {
                    NAN_POINT_RGB
                } else {
                    viridis((v - lo) / (hi - lo))
                };
                let px = ((x - layout.west) / layout.scale).floor() as i64;
                let py = ((layout.north - y) / layout.scale).floor() as i64;
                // Off the map (and far enough that the offsets below could overflow).
                if px < -radius || py < -radius || px > w + radius || py > h + radius {
                    continue;
                }
                for dy in -radius..=radius {
                    for dx in -radius..=radius {
                        if dx * dx + dy * dy > radius * radius + radius / 2 {
                            continue;
                        }
                        let (qx, qy) = (px + dx, py + dy);
                        if qx >= 0 && qx < w && qy >= 0 && qy < h {
                            let i = ((qy * w + qx) * 3) as usize;
                            image[i..i + 3].copy_from_slice(&rgb);
                        }
                    }
                }
            }
            image
        },
    )
}

/// One labelled point of a [`log_log_scatter`]. `marked` points (e.g. the Pareto-best
/// settings of a sweep) are drawn filled and joined by a line in order of x.
#[derive(Debug, Clone, Copy)]
pub struct LabelledPoint<'a> {
    pub x: f64,
    pub y: f64,
    pub label: &'a str,
    pub marked: bool,
}

/// A scatter plot on logarithmic x and y axes with a label beside every point (e.g. error
/// against wall time of the settings of a sweep). Points that are not finite and positive
/// cannot be placed on log axes and are left out. `marked_label` and `other_label` name
/// the marked and unmarked points in the legend.
pub fn log_log_scatter(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[LabelledPoint<'_>],
    marked_label: &str,
    other_label: &str,
) -> Result<(), PlotError> {
    use plotters::coord::combinators::{BindKeyPoints, IntoLogRange};
    ensure_font(path)?;
    let shown: Vec<&LabelledPoint<'_>> = points
        .iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite() && p.x > 0.0 && p.y > 0.0)
        .collect();
    // A decade's margin would waste the plot; a factor 1.3 leaves room for the labels.
    let log_range = |v: &mut dyn Iterator<Item = f64>| match finite_min_max(v) {
        Some((lo, hi)) if hi > lo * 1.01 => (lo / 1.3, hi * 1.6),
        Some((lo, _)) => (lo / 2.0, lo * 2.0),
        None => (0.1, 10.0),
    };
    let (x0, x1) = log_range(&mut shown.iter().map(|p| p.x));
    let (y0, y1) = log_range(&mut shown.iter().map(|p| p.y));
    // Two significant digits, trailing zeros dropped: 0.025, 0.5, 3, 120.
    let label = |v: &f64| {
        let decimals = if *v >= 10.0 {
            0
        } else {
            ((-v.log10()).floor() + 2.0).clamp(0.0, 8.0) as usize
        };
        let mut s = format!("{v:.decimals$}");
        if s.contains('.') {
            s = s.trim_end_matches('0').trim_end_matches('.').to_string();
        }
        s
    };
    let (canvas, ()) = with_canvas(LINE_SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, title_font())
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(90)
            .build_cartesian_2d(
                (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
                (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
            )
            .map_err(draw_err)?;
        // Points within a few pixels of an earlier one share its label (the
        // labels joined by " = "). Labels go beside their points where they
        // overlap least what is placed before them (greedy, in the order
        // given).
        let pixel: Vec<(i32, i32)> = shown
            .iter()
            .map(|p| chart.backend_coord(&(p.x, p.y)))
            .collect();
        let mut texts: Vec<String> = shown.iter().map(|p| p.label.to_string()).collect();
        for i in 0..shown.len() {
            let near = (0..i).find(|&j| {
                !texts[j].is_empty()
                    && (pixel[i].0 - pixel[j].0).abs() <= 6
                    && (pixel[i].1 - pixel[j].1).abs() <= 6
            });
            if let Some(j) = near {
                let t = std::mem::take(&mut texts[i]);
                texts[j] = format!("{} = {t}", texts[j]);
            }
        }
        let char_w = 7.5;
        let offsets = |w: i32| {
            [
                (9, -18),
                (9, 4),
                (9, -34),
                (9, 20),
                (-9 - w, -18),
                (-9 - w, 4),
                (9, -50),
                (9, 36),
            ]
        };
        // The markers are obstacles too (a little larger than drawn).
        let mut placed: Vec<(i32, i32, i32, i32)> = pixel
            .iter()
            .map(|&(x, y)| (x - 7, y - 7, x + 7, y + 7))
            .collect();
        let mut label_at = Vec::with_capacity(shown.len());
        for (&(px, py), text) in pixel.iter().zip(&texts) {
            if text.is_empty() {
                label_at.push((0, 0));
                continue;
            }
            let w = (text.chars().count() as f64 * char_w) as i32;
            // Pixels of overlap with what is placed; the first candidate
            // with the least wins.
            let overlap = |(dx, dy): (i32, i32)| -> i32 {
                let (l, t) = (px + dx, py + dy);
                placed
                    .iter()
                    .map(|&(a, b, c, d)| {
                        (c.min(l + w) - a.max(l)).max(0) * (d.min(t + 15) - b.max(t)).max(0)
                    })
                    .sum()
            };
            let off = offsets(w)
                .into_iter()
                .min_by_key(|o| overlap(*o))
                .unwrap_or((9, -18));
            placed.push((px + off.0, py + off.1, px + off.0 + w, py + off.1 + 15));
            label_at.push(off);
        }
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(font(TICK_SIZE))
            .axis_desc_style(font(DESC_SIZE))
            .x_label_formatter(&label)
            .y_label_formatter(&label)
            .x_labels(10)
            .y_labels(8)
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()
            .map_err(draw_err)?;
        let (marked_colour, other_colour) = (PALETTE[3], PALETTE[0]);
        let mut front: Vec<(f64, f64)> = shown
            .iter()
            .filter(|p| p.marked)
            .map(|p| (p.x, p.y))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        if front.len() >= 2 {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    front,
                    marked_colour.mix(0.6).stroke_width(2),
                )))
                .map_err(draw_err)?;
        }
        let mut labelled = false;
        for (marked, legend) in [(false, other_label), (true, marked_label)] {
            let colour = if marked { marked_colour } else { other_colour };
            let anno = chart
                .draw_series(
                    shown
                        .iter()
                        .zip(label_at.iter().zip(&texts))
                        .filter(|(p, _)| p.marked == marked)
                        .map(|(p, (off, text))| {
                            let style = if marked {
                                colour.filled()
                            } else {
                                colour.stroke_width(2)
                            };
                            EmptyElement::at((p.x, p.y))
                                + Circle::new((0, 0), 6, style)
                                + Text::new(text.clone(), *off, font(14.0))
                        }),
                )
                .map_err(draw_err)?;
            if !legend.is_empty() && shown.iter().any(|p| p.marked == marked) {
                labelled = true;
                let style = if marked {
                    colour.filled()
                } else {
                    colour.stroke_width(2)
                };
                anno.label(legend)
                    .legend(move |(x, y)| Circle::new((x + 12, y), 6, style));
            }
        }
        if shown.is_empty() {
            let style = TextStyle::from(font(30.0)).pos(Pos::new(HPos::Center, VPos::Center));
            chart
                .plotting_area()
                .draw(&Text::new(
                    "no data",
                    ((x0 * x1).sqrt(), (y0 * y1).sqrt()),
                    style,
                ))
                .map_err(draw_err)?;
        }
        if labelled {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(font(16.0))
                .draw()
                .map_err(draw_err)?;
        }
        Ok(())
    })
    .map_err(|e| e.at(path))?;
    write_png_atomic(path, &canvas)
}

/// Tick values of a log axis over [lo, hi]: 1-2-5 per decade, more over less
/// than a decade, fewer over many.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let decades = (hi / lo).log10();
    let mults: &[f64] = if decades < 1.0 {
        &[1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    } else if decades < 2.5 {
        &[1.0, 2.0, 5.0]
    } else if decades < 5.0 {
        &[1.0, 3.0]
    } else {
        &[1.0]
    };
    let mut ticks = Vec::new();
    let mut e = lo.log10().floor() as i32;
    while 10f64.powi(e) <= hi && ticks.len() < 64 {
        for m in mults {
            let t = m * 10f64.powi(e);
            if (lo..=hi).contains(&t) {
                ticks.push(t);
            }
        }
        e += 1;
    }
    ticks
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

    /// A fresh directory for a test's files. With `PLOT_PREVIEW_DIR` set the files are also
    /// copied there, so a person can look at them.
    fn out_dir() -> tempfile::TempDir {
        tempfile::tempdir().expect("temporary directory")
    }

    fn keep_for_preview(file: &Path) {
        if let Some(dir) = std::env::var_os("PLOT_PREVIEW_DIR") {
            let dir = PathBuf::from(dir);
            std::fs::create_dir_all(&dir).expect("preview directory");
            let name = file.file_name().expect("file name");
            std::fs::copy(file, dir.join(name)).expect("copy preview");
        }
    }

    /// Checks the signature, decodes the PNG and returns (width, height, RGB bytes).
    fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
        let bytes = std::fs::read(path).expect("PNG written");
        assert_eq!(bytes[..8], PNG_SIGNATURE, "PNG signature");
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().expect("PNG header");
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).expect("PNG data");
        assert_eq!(info.color_type, png::ColorType::Rgb);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    /// The common checks: a decodable PNG of the given size (if any), not a single colour,
    /// and no temporary file next to it.
    fn check_png(path: &Path, size: Option<(u32, u32)>) -> (u32, u32, Vec<u8>) {
        let (w, h, rgb) = decode(path);
        if let Some(size) = size {
            assert_eq!((w, h), size);
        }
        assert!(
            rgb.chunks(3).any(|p| p != &rgb[..3]),
            "image is a single colour"
        );
        let dir = path.parent().expect("parent");
        for entry in std::fs::read_dir(dir).expect("list dir") {
            let name = entry.expect("entry").file_name();
            assert!(
                !name.to_string_lossy().ends_with(".tmp"),
                "temporary file {name:?} left behind"
            );
        }
        keep_for_preview(path);
        (w, h, rgb)
    }

    fn pixel(canvas: &Canvas, x: i32, y: i32) -> [u8; 3] {
        let i = (y as usize * canvas.width as usize + x as usize) * 3;
        [canvas.rgb[i], canvas.rgb[i + 1], canvas.rgb[i + 2]]
    }

    /// Figure pixel of the map point (x, y) for a layout.
    fn map_pixel(layout: &MapLayout, x: f64, y: f64) -> (i32, i32) {
        (
            layout.left + ((x - layout.west) / layout.scale).floor() as i32,
            layout.top + ((layout.north - y) / layout.scale).floor() as i32,
        )
    }

    #[test]
    fn line_plot_writes_a_png_with_gaps_and_single_points() {
        let dir = out_dir();
        let path = dir.path().join("line_plot.png");
        let wave: Vec<(f64, f64)> = (0..200)
            .map(|i| {
                let t = i as f64 * 0.1;
                let y = if (80..90).contains(&i) {
                    f64::NAN
                } else {
                    (t * 0.7).sin() * 2.0 + 3.0
                };
                (t, y)
            })
            .collect();
        let ramp: Vec<(f64, f64)> = (0..200)
            .map(|i| (i as f64 * 0.1, i as f64 * 0.02))
            .collect();
        let lone = [(10.0, 4.5)];
        let series = [
            Series {
                label: "gauge G1 (model)",
                points: &wave,
            },
            Series {
                label: "gauge G2 (model)",
                points: &ramp,
            },
            Series {
                label: "single point",
                points: &lone,
            },
        ];
        line_plot(
            &path,
            "Water depth at the gauges",
            "time (s)",
            "depth (m)",
            &series,
        )
        .expect("line plot");
        check_png(&path, Some(LINE_SIZE));
    }

    #[test]
    fn line_plot_without_data_still_draws() {
        let dir = out_dir();
        let path = dir.path().join("line_plot_empty.png");
        let nan = [(f64::NAN, 1.0), (2.0, f64::NAN)];
        let series = [
            Series {
                label: "empty",
                points: &[],
            },
            Series {
                label: "all NaN",
                points: &nan,
            },
        ];
        line_plot(&path, "Nothing yet", "time (s)", "depth (m)", &series).expect("line plot");
        check_png(&path, Some(LINE_SIZE));
        let path = dir.path().join("line_plot_no_series.png");
        line_plot(&path, "No series", "x", "y", &[]).expect("line plot");
        check_png(&path, Some(LINE_SIZE));
    }

    #[test]
    fn line_plot_with_points_writes_a_png() {
        let dir = out_dir();
        let path = dir.path().join("line_plot_with_points.png");
        let model: Vec<(f64, f64)> = (0..=50)
            .map(|i| {
                let x = i as f64 * 100.0;
                (x, 40.0 * (-x / 2500.0).exp() + 5.0)
            })
            .collect();
        let observed = vec![
            (500.0, 36.0, "P1".to_string()),
            (1800.0, 23.5, "P2".to_string()),
            (3200.0, 13.0, "P3".to_string()),
            (f64::NAN, 1.0, "bad".to_string()),
        ];
        let series = [Series {
            label: "maximum depth (model)",
            points: &model,
        }];
        line_plot_with_points(
            &path,
            "Maximum water depth along the valley",
            "distance from the dam (m)",
            "depth (m)",
            &series,
            &observed,
            "observed",
        )
        .expect("line plot with points");
        check_png(&path, Some(LINE_SIZE));
    }

    #[test]
    fn raster_map_puts_the_maximum_colour_on_the_maximum() {
        // 60 x 40 cells of 10 m; a block of high values in the north-east quarter.
        let (cols, rows, cell) = (60usize, 40usize, 10.0);
        let (x_min, y_max) = (500_000.0, 4_200_000.0);
        let mut values = vec![0.0; cols * rows];
        for r in 0..rows {
            for c in 0..cols {
                if r < 10 && c >= 45 {
                    values[r * cols + c] = 10.0;
                } else if c < 5 && r >= 30 {
                    values[r * cols + c] = f64::NAN;
                } else {
                    values[r * cols + c] = (c as f64) * 0.05;
                }
            }
        }
        let map = RasterMap {
            values: &values,
            cols,
            rows,
            x_min,
            y_max,
            cell,
            background: None,
        };
        let (canvas, layout) =
            render_raster("Known field", "depth (m)", &map, None).expect("render");
        // Equal metres per pixel in x and y and the map fills the plot area.
        let ext = Extent::of(&map);
        let fits_x = (layout.scale * layout.width as f64 - (ext.x1 - ext.x0)).abs();
        let fits_y = (layout.scale * layout.height as f64 - (ext.y1 - ext.y0)).abs();
        assert!(fits_x.min(fits_y) < layout.scale * 1.01, "{layout:?}");
        // Centre of the high block (cells r 0..10, c 45..60) and of the low west edge.
        let (px, py) = map_pixel(&layout, x_min + 52.5 * cell, y_max - 5.0 * cell);
        assert_eq!(pixel(&canvas, px, py), viridis(1.0));
        let (px, py) = map_pixel(&layout, x_min + 10.5 * cell, y_max - 20.5 * cell);
        let low = pixel(&canvas, px, py);
        assert_eq!(low, viridis(10.0 * 0.05 / 10.0));
        // The NaN corner is no-data grey.
        let (px, py) = map_pixel(&layout, x_min + 2.5 * cell, y_max - 35.0 * cell);
        assert_eq!(pixel(&canvas, px, py), NO_DATA_RGB);

        let dir = out_dir();
        let path = dir.path().join("raster_known_field.png");
        raster_map(&path, "Known field", "depth (m)", &map, None).expect("raster map");
        let (w, h, rgb) = check_png(&path, Some((canvas.width, canvas.height)));
        assert_eq!((w, h), (canvas.width, canvas.height));
        assert!(rgb == canvas.rgb, "the file holds the rendered image");
    }

    #[test]
    fn raster_map_of_a_large_raster_is_fast_and_keeps_a_single_cell_peak() {
        let (cols, rows, cell) = (1726usize, 922usize, 5.0);
        let terrain: Vec<f64> = (0..cols * rows)
            .map(|i| {
                let (r, c) = ((i / cols) as f64, (i % cols) as f64);
                200.0 - 0.05 * c + 15.0 * ((r / 90.0).sin() * (c / 140.0).cos())
            })
            .collect();
        let shade = hillshade(&terrain, cols, rows, cell);
        let mut depth: Vec<f64> = (0..cols * rows)
            .map(|i| {
                let (r, c) = ((i / cols) as f64, (i % cols) as f64);
                let d = 4.0 - ((r - 461.0) / 80.0).powi(2) - (c / 900.0);
                if d > 0.0 { d } else { f64::NAN }
            })
            .collect();
        // One cell far above the rest, away from the flood: max-downsampling must keep it.
        let peak = (200, 1500);
        depth[peak.0 * cols + peak.1] = 20.0;
        let map = RasterMap {
            values: &depth,
            cols,
            rows,
            x_min: 350_000.0,
            y_max: 5_100_000.0,
            cell,
            background: Some(&shade),
        };
        let dir = out_dir();
        let path = dir.path().join("raster_large.png");
        let start = Instant::now();
        raster_map(&path, "Maximum water depth", "depth (m)", &map, None).expect("raster map");
        let elapsed = start.elapsed();
        println!("1726x922 raster map rendered and written in {elapsed:?}");
        assert!(elapsed.as_secs_f64() < 2.0, "too slow: {elapsed:?}");
        let (w, h, rgb) = check_png(&path, None);
        assert_eq!(w, MAP_WIDTH);
        let (_, layout) = render_raster("t", "d", &map, None).expect("render");
        let (px, py) = map_pixel(
            &layout,
            map.x_min + (peak.1 as f64 + 0.5) * cell,
            map.y_max - (peak.0 as f64 + 0.5) * cell,
        );
        let i = (py as usize * w as usize + px as usize) * 3;
        assert_eq!(rgb[i..i + 3], viridis(1.0), "peak pixel");
        assert!(h > 300 && h < 800, "height {h} follows the aspect ratio");
    }

    #[test]
    fn raster_map_handles_all_nan_and_constant_data() {
        let dir = out_dir();
        for (name, v) in [("raster_nan.png", f64::NAN), ("raster_const.png", 2.0)] {
            let values = vec![v; 30 * 20];
            let map = RasterMap {
                values: &values,
                cols: 30,
                rows: 20,
                x_min: 0.0,
                y_max: 200.0,
                cell: 10.0,
                background: None,
            };
            let path = dir.path().join(name);
            raster_map(&path, name, "m", &map, None).expect("raster map");
            check_png(&path, None);
        }
        // An explicit reversed or empty range is repaired, not rejected.
        let values = vec![1.0; 4];
        let map = RasterMap {
            values: &values,
            cols: 2,
            rows: 2,
            x_min: 0.0,
            y_max: 2.0,
            cell: 1.0,
            background: None,
        };
        let path = dir.path().join("raster_range.png");
        raster_map(&path, "r", "m", &map, Some((3.0, 3.0))).expect("raster map");
        check_png(&path, None);
    }

    #[test]
    fn raster_map_rejects_an_inconsistent_shape() {
        let dir = out_dir();
        let path = dir.path().join("bad.png");
        let values = vec![0.0; 10];
        let map = RasterMap {
            values: &values,
            cols: 3,
            rows: 3,
            x_min: 0.0,
            y_max: 3.0,
            cell: 1.0,
            background: None,
        };
        let err = raster_map(&path, "t", "m", &map, None).expect_err("bad shape");
        assert!(matches!(err, PlotError::Input { .. }), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn scatter_map_writes_a_png_over_a_background() {
        let (cols, rows, cell) = (200usize, 120usize, 10.0);
        let terrain: Vec<f64> = (0..cols * rows)
            .map(|i| {
                let (r, c) = ((i / cols) as f64, (i % cols) as f64);
                100.0 + 20.0 * ((r / 15.0).sin() + (c / 25.0).cos())
            })
            .collect();
        let shade = hillshade(&terrain, cols, rows, cell);
        let background = RasterMap {
            values: &shade,
            cols,
            rows,
            x_min: 1000.0,
            y_max: 3000.0,
            cell,
            background: None,
        };
        let points: Vec<(f64, f64, f64)> = (0..20_000)
            .map(|i| {
                let a = i as f64 * 0.013;
                let rad = 50.0 + (i % 400) as f64;
                let (x, y) = (2000.0 + rad * a.cos(), 2400.0 + 0.5 * rad * a.sin());
                (x, y, rad / 40.0)
            })
            .chain([
                (f64::NAN, 1.0, 1.0),
                (1500.0, 2500.0, f64::NAN),
                (1e300, -1e300, 1.0),
            ])
            .collect();
        let dir = out_dir();
        let path = dir.path().join("scatter_map.png");
        scatter_map(
            &path,
            "Snapshot of the speed at t = 120 s",
            "speed (m/s)",
            Some(&background),
            &points,
            None,
        )
        .expect("scatter map");
        check_png(&path, None);

        let path = dir.path().join("scatter_map_plain.png");
        scatter_map(
            &path,
            "No background",
            "speed (m/s)",
            None,
            &points[..100],
            None,
        )
        .expect("scatter map");
        check_png(&path, None);
        let path = dir.path().join("scatter_map_empty.png");
        scatter_map(&path, "No particles", "speed (m/s)", None, &[], None).expect("scatter map");
        check_png(&path, None);
    }

    #[test]
    fn writing_into_a_missing_directory_is_an_error() {
        let dir = out_dir();
        let path = dir.path().join("no/such/dir/plot.png");
        let err = line_plot(&path, "t", "x", "y", &[]).expect_err("missing directory");
        assert!(matches!(err, PlotError::Write { .. }), "{err}");
        assert!(err.to_string().contains("plot.png"), "{err}");
        let values = [1.0];
        let map = RasterMap {
            values: &values,
            cols: 1,
            rows: 1,
            x_min: 0.0,
            y_max: 1.0,
            cell: 1.0,
            background: None,
        };
        assert!(raster_map(&path, "t", "m", &map, None).is_err());
        assert!(scatter_map(&path, "t", "m", None, &[(0.0, 0.0, 1.0)], None).is_err());
    }

    #[test]
    fn hillshade_lights_slopes_facing_north_west() {
        let (cols, rows) = (5usize, 5usize);
        let flat = vec![10.0; cols * rows];
        for v in hillshade(&flat, cols, rows, 1.0) {
            assert!((v - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
        }
        // Terrain rising towards the south-east faces north-west: lit. Its mirror is shaded.
        let rising_se: Vec<f64> = (0..cols * rows)
            .map(|i| ((i / cols) + (i % cols)) as f64)
            .collect();
        let rising_nw: Vec<f64> = rising_se.iter().map(|v| -v).collect();
        let lit = hillshade(&rising_se, cols, rows, 1.0)[12];
        let dark = hillshade(&rising_nw, cols, rows, 1.0)[12];
        assert!(lit > 0.9 && dark < 0.3, "lit {lit}, dark {dark}");
        // A plane has one shade everywhere, edges included.
        let plane = hillshade(&rising_se, cols, rows, 1.0);
        assert!(plane.iter().all(|v| (v - lit).abs() < 1e-12), "{plane:?}");
        let mut holes = flat.clone();
        holes[12] = f64::NAN;
        let shade = hillshade(&holes, cols, rows, 1.0);
        assert!(shade[12].is_nan());
        assert!(
            shade
                .iter()
                .filter(|v| !v.is_nan())
                .all(|v| (0.0..=1.0).contains(v))
        );
        assert!(hillshade(&flat, 4, 4, 1.0).iter().all(|v| v.is_nan()));
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(4_512_000.0, 50_000.0), "4512000");
        assert_eq!(tick_label(0.25, 1.0), "0.25");
        assert_eq!(tick_label(-0.0000001, 1.0), "0");
        assert_eq!(tick_label(12.5, 100.0), "12");
    }
}
