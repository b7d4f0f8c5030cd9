//! Plots of the adjustment's image residuals, each as SVG and PNG (drawn with `plotters`):
//!
//! * **residual field** ([`FIELD_SVG`], [`FIELD_PNG`]): the image divided into
//!   [`FIELD_COLS`] × [`FIELD_ROWS`] cells ([`bin_residuals`]); per cell an arrow of the mean
//!   residual vector (model − observed, exaggerated; the scale bar under the plot gives its
//!   length in residual px) over a fill coloured by the cell's RMS residual length (px, colour
//!   bar on the right). Axes are image pixels, u right, v down, spanning the image size.
//! * **histograms** ([`HISTOGRAMS_SVG`], [`HISTOGRAMS_PNG`]): the u and the v residuals (px),
//!   counts per bin over ±4 σ, with the normal density of the sample mean and σ (the fitted σ,
//!   printed) scaled to the counts.
//! * **per-point map** ([`POINTS_SVG`], [`POINTS_PNG`]): the adjusted control and tie points
//!   ([`Calibration::points`]; points held fixed are not in the result) in local east/north
//!   metres about their centroid, each coloured by the RMS residual length (px) of its
//!   accepted image observations (colour bar with units); circles are control points, triangles
//!   tie points, grey rings points without accepted observations.
//!
//! Pixel coordinates are georef's: the centre of the top-left pixel is (0, 0), so an image of
//! W × H pixels spans −0.5 … W − 0.5 in u and −0.5 … H − 0.5 in v.
//!
//! The PNG's text is set in DejaVu Sans, embedded (the `dejavu` crate), so a plot looks the
//! same on every machine; the SVG names the generic `sans-serif` family.

use std::collections::HashMap;
use std::sync::Once;

use georef::Ellipsoid;
use georef::local::rotation_ecef_to_enu;
use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::calibrate::{Calibration, ImageResidual};
use crate::error::CalibError;
use crate::model::PointRole;

/// Columns of the binned residual field.
pub const FIELD_COLS: usize = 16;
/// Rows of the binned residual field.
pub const FIELD_ROWS: usize = 9;
/// File name of the residual field, SVG.
pub const FIELD_SVG: &str = "residual_field.svg";
/// File name of the residual field, PNG.
pub const FIELD_PNG: &str = "residual_field.png";
/// File name of the u/v residual histograms, SVG.
pub const HISTOGRAMS_SVG: &str = "residual_histograms.svg";
/// File name of the u/v residual histograms, PNG.
pub const HISTOGRAMS_PNG: &str = "residual_histograms.png";
/// File name of the per-point map, SVG.
pub const POINTS_SVG: &str = "residual_points.svg";
/// File name of the per-point map, PNG.
pub const POINTS_PNG: &str = "residual_points.png";
/// Every plot file a calibration report holds.
pub const FILES: [&str; 6] =
    [FIELD_SVG, FIELD_PNG, HISTOGRAMS_SVG, HISTOGRAMS_PNG, POINTS_SVG, POINTS_PNG];
/// Size of the histogram plots (px).
pub const HISTOGRAMS_SIZE_PX: (u32, u32) = (1400, 600);
/// Size of the per-point map (px).
pub const POINTS_SIZE_PX: (u32, u32) = (1100, 900);
/// Colour of the residual field's arrows (their SVG `stroke`, `#1a1a1a`).
pub const ARROW_RGB: (u8, u8, u8) = (26, 26, 26);
/// Stroke width of the residual field's arrow shafts (px).
pub const ARROW_SHAFT_WIDTH_PX: u32 = 2;
/// Bins of each histogram.
pub const HISTOGRAM_BINS: usize = 48;

// Residual field layout: a plot area FIELD_PLOT_WIDTH_PX wide and as high as the image's
// aspect ratio makes it, plus the margins, labels and colour bar around it.
const FIELD_PLOT_WIDTH_PX: u32 = 1200;
const MARGIN_PX: u32 = 20;
const CAPTION_PX: u32 = 50;
const X_LABELS_PX: u32 = 60;
const Y_LABELS_PX: u32 = 80;
const COLOUR_BAR_PX: u32 = 170;
const SCALE_BAR_PX: u32 = 40;
const CELL_ALPHA: f64 = 0.55;

/// One cell of the binned residual field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ResidualCell {
    /// Column, 0 at the left edge of the image.
    pub col: usize,
    /// Row, 0 at the top edge.
    pub row: usize,
    /// Residuals in the cell.
    pub count: usize,
    /// Mean residual vector (u, v) in the cell (px); 0 in an empty cell.
    pub mean_px: [f64; 2],
    /// RMS residual length √(mean(u² + v²)) in the cell (px); 0 in an empty cell.
    pub rms_px: f64,
}

/// Bins the residuals over an image of `width_px` × `height_px` into `cols` × `rows` equal
/// cells and returns every cell, row by row (index `row * cols + col`).
///
/// A residual observed at pixel (u, v) (georef's pixel coordinates: the centre of the top-left
/// pixel is (0, 0)) falls into column ⌊(u + ½)·cols / W⌋ and row ⌊(v + ½)·rows / H⌋; residuals
/// observed outside the image or with a non-finite coordinate or value fall into no cell.
/// `cols` or `rows` of 0 give no cells.
pub fn bin_residuals(
    residuals: &[ImageResidual],
    width_px: u32,
    height_px: u32,
    cols: usize,
    rows: usize,
) -> Vec<ResidualCell> {
    if cols == 0 || rows == 0 {
        return Vec::new();
    }
    let mut sum = vec![[0.0f64; 3]; cols * rows];
    let mut count = vec![0usize; cols * rows];
    let (w, h) = (f64::from(width_px), f64::from(height_px));
    for r in residuals {
        let finite = r.uv_px.iter().chain(&r.residual_px).all(|x| x.is_finite());
        let (u, v) = (r.uv_px[0] + 0.5, r.uv_px[1] + 0.5);
        if !finite || !(0.0..w).contains(&u) || !(0.0..h).contains(&v) {
            continue;
        }
        // u < w, so u·cols/w < cols; min() only guards the rounding of the product.
        let col = ((u * cols as f64 / w) as usize).min(cols - 1);
        let row = ((v * rows as f64 / h) as usize).min(rows - 1);
        let k = row * cols + col;
        let [eu, ev] = r.residual_px;
        sum[k][0] += eu;
        sum[k][1] += ev;
        sum[k][2] += eu * eu + ev * ev;
        count[k] += 1;
    }
    (0..cols * rows)
        .map(|k| {
            let n = count[k];
            let (mean_px, rms_px) = match n {
                0 => ([0.0; 2], 0.0),
                _ => {
                    let m = n as f64;
                    ([sum[k][0] / m, sum[k][1] / m], (sum[k][2] / m).sqrt())
                }
            };
            ResidualCell { col: k % cols, row: k / cols, count: n, mean_px, rms_px }
        })
        .collect()
}

/// Size (px) of the residual field plot for an image of `width_px` × `height_px`: the plot
/// area is 1200 px wide and keeps the image's aspect ratio.
pub fn field_size_px(width_px: u32, height_px: u32) -> (u32, u32) {
    let plot_h = field_plot_height_px(width_px, height_px);
    (
        MARGIN_PX * 2 + Y_LABELS_PX + FIELD_PLOT_WIDTH_PX + COLOUR_BAR_PX,
        MARGIN_PX * 2 + CAPTION_PX + plot_h + X_LABELS_PX + SCALE_BAR_PX,
    )
}

fn field_plot_height_px(width_px: u32, height_px: u32) -> u32 {
    let aspect = f64::from(height_px.max(1)) / f64::from(width_px.max(1));
    // Between a letterbox strip and a square: a tall image is drawn square.
    (f64::from(FIELD_PLOT_WIDTH_PX) * aspect.clamp(0.2, 1.0)).round() as u32
}

/// Length of the arrow scale bar: the largest 1, 2 or 5 × 10ⁿ not above `x` (x > 0).
fn nice_floor(x: f64) -> f64 {
    let p = 10f64.powf(x.log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|m| m * p).find(|&v| v <= x).unwrap_or(p)
}

/// One plot rendered both ways.
#[derive(Debug, Clone)]
pub struct RenderedPlot {
    /// SVG file name.
    pub svg_name: &'static str,
    /// SVG text.
    pub svg: String,
    /// PNG file name.
    pub png_name: &'static str,
    /// PNG bytes (8-bit RGB).
    pub png: Vec<u8>,
}

/// All three plots of `c` (field, histograms, per-point map), SVG and PNG.
pub fn residual_plots(c: &Calibration) -> Result<Vec<RenderedPlot>, CalibError> {
    let (w, h) = (c.camera.image_width_px, c.camera.image_height_px);
    let field = FieldPlot::new(c, w, h);
    let hist = HistogramPlot::new(c);
    let points = PointPlot::new(c);
    Ok(vec![
        render(FIELD_SVG, FIELD_PNG, field_size_px(w, h), |a| field.draw(a), |a| field.draw(a))?,
        render(
            HISTOGRAMS_SVG,
            HISTOGRAMS_PNG,
            HISTOGRAMS_SIZE_PX,
            |a| hist.draw(a),
            |a| hist.draw(a),
        )?,
        render(POINTS_SVG, POINTS_PNG, POINTS_SIZE_PX, |a| points.draw(a), |a| points.draw(a))?,
    ])
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn register_font() {
    static FONT: Once = Once::new();
    FONT.call_once(|| {
        for family in ["sans-serif", "serif", "monospace"] {
            // The embedded font parses; if it ever did not, drawing text reports the error.
            let _ =
                plotters::style::register_font(family, FontStyle::Normal, dejavu::sans::regular());
        }
    });
}

fn render(
    svg_name: &'static str,
    png_name: &'static str,
    size: (u32, u32),
    draw_svg: impl FnOnce(&DrawingArea<SVGBackend, Shift>) -> DrawResult,
    draw_png: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> DrawResult,
) -> Result<RenderedPlot, CalibError> {
    register_font();
    let fail = |e: Box<dyn std::error::Error>| CalibError::Output(format!("{svg_name}: {e}"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw_svg(&root).map_err(fail)?;
        root.present().map_err(|e| fail(e.into()))?;
    }
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw_png(&root).map_err(fail)?;
        root.present().map_err(|e| fail(e.into()))?;
    }
    let mut png = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let perr = |e: png::EncodingError| CalibError::Output(format!("{png_name}: {e}"));
        let mut wr = enc.write_header().map_err(perr)?;
        wr.write_image_data(&rgb).map_err(perr)?;
        wr.finish().map_err(perr)?;
    }
    Ok(RenderedPlot { svg_name, svg, png_name, png })
}

fn viridis(x: f64, max: f64) -> RGBColor {
    ViridisRGB::get_color_normalized(x.min(max), 0.0, max.max(f64::MIN_POSITIVE))
}

/// A vertical colour bar for 0 … `max` (colours at opacity `alpha`) with its axis title,
/// `bottom_px` above the bottom of `area` (the plot area's bottom).
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    max: f64,
    alpha: f64,
    bottom_px: u32,
    title: &str,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let top = max.max(f64::MIN_POSITIVE);
    let mut bar = ChartBuilder::on(area)
        .margin_top(MARGIN_PX + CAPTION_PX)
        .margin_bottom(bottom_px)
        .margin_left(10)
        .margin_right(10)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..1.0, 0.0..top)?;
    bar.configure_mesh()
        .disable_x_mesh()
        .disable_y_mesh()
        .disable_x_axis()
        .y_desc(title)
        .y_labels(6)
        .y_label_formatter(&|y| format!("{y:.2}"))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    let n = 100;
    bar.draw_series((0..n).map(|k| {
        let (a, b) = (top * k as f64 / n as f64, top * (k + 1) as f64 / n as f64);
        Rectangle::new([(0.0, a), (1.0, b)], viridis(0.5 * (a + b), top).mix(alpha).filled())
    }))?;
    Ok(())
}

struct FieldPlot {
    width_px: u32,
    height_px: u32,
    cells: Vec<ResidualCell>,
    n: usize,
    rms_px: [f64; 2],
}

impl FieldPlot {
    fn new(c: &Calibration, width_px: u32, height_px: u32) -> Self {
        Self {
            width_px,
            height_px,
            cells: bin_residuals(&c.residuals, width_px, height_px, FIELD_COLS, FIELD_ROWS),
            n: c.residuals.len(),
            rms_px: c.image_rms_px,
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let (canvas_w, _) = root.dim_in_pixel();
        let (main, side) = root.split_horizontally(canvas_w - COLOUR_BAR_PX - MARGIN_PX);
        let (w, h) = (f64::from(self.width_px), f64::from(self.height_px));
        let max_rms = self.cells.iter().map(|c| c.rms_px).fold(0.0, f64::max);
        let max_mean =
            self.cells.iter().map(|c| c.mean_px[0].hypot(c.mean_px[1])).fold(0.0, f64::max);
        // The caption is drawn into the top margin so that the plot area is exactly
        // FIELD_PLOT_WIDTH_PX × field_plot_height_px: square cells for square image cells.
        root.draw(&Text::new(
            format!(
                "Image residuals binned {FIELD_COLS}×{FIELD_ROWS}: mean vector and RMS per cell \
                 ({} residuals, RMS u {:.3} px, v {:.3} px)",
                self.n, self.rms_px[0], self.rms_px[1]
            ),
            ((MARGIN_PX + Y_LABELS_PX) as i32, (MARGIN_PX + 10) as i32),
            ("sans-serif", 20),
        ))?;
        let mut chart = ChartBuilder::on(&main)
            .margin(MARGIN_PX)
            .margin_top(MARGIN_PX + CAPTION_PX)
            .margin_bottom(MARGIN_PX + SCALE_BAR_PX)
            .margin_right(0)
            .x_label_area_size(X_LABELS_PX)
            .y_label_area_size(Y_LABELS_PX)
            .build_cartesian_2d(-0.5..w - 0.5, h - 0.5..-0.5)?;
        chart
            .configure_mesh()
            .x_desc(format!("u (px), image {} px wide", self.width_px))
            .y_desc(format!("v (px), image {} px high", self.height_px))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .disable_x_mesh()
            .disable_y_mesh()
            .draw()?;
        let (cw, rh) = (w / FIELD_COLS as f64, h / FIELD_ROWS as f64);
        let corner = |col: f64, row: f64| (col * cw - 0.5, row * rh - 0.5);
        chart.draw_series(self.cells.iter().filter(|c| c.count > 0).map(|c| {
            let (a, b) = (
                corner(c.col as f64, c.row as f64),
                corner(c.col as f64 + 1.0, c.row as f64 + 1.0),
            );
            Rectangle::new([a, b], viridis(c.rms_px, max_rms).mix(CELL_ALPHA).filled())
        }))?;
        // Cell borders.
        chart.draw_series((0..=FIELD_COLS).map(|k| {
            PathElement::new(
                vec![corner(k as f64, 0.0), corner(k as f64, FIELD_ROWS as f64)],
                BLACK.mix(0.15),
            )
        }))?;
        chart.draw_series((0..=FIELD_ROWS).map(|k| {
            PathElement::new(
                vec![corner(0.0, k as f64), corner(FIELD_COLS as f64, k as f64)],
                BLACK.mix(0.15),
            )
        }))?;
        // Arrows in screen pixels (the same scale along u and v): the largest mean spans 90 %
        // of the smaller cell side.
        let p0 = chart.backend_coord(&corner(0.0, 0.0));
        let p1 = chart.backend_coord(&corner(1.0, 1.0));
        let cell_screen = f64::from((p1.0 - p0.0).min(p1.1 - p0.1).max(1));
        let screen_per_px = if max_mean > 0.0 { 0.9 * cell_screen / max_mean } else { 1.0 };
        let style = ShapeStyle::from(RGBColor(ARROW_RGB.0, ARROW_RGB.1, ARROW_RGB.2))
            .stroke_width(ARROW_SHAFT_WIDTH_PX);
        let head =
            ShapeStyle::from(RGBColor(ARROW_RGB.0, ARROW_RGB.1, ARROW_RGB.2)).stroke_width(1);
        for c in self.cells.iter().filter(|c| c.count > 0) {
            let o = chart.backend_coord(&corner(c.col as f64 + 0.5, c.row as f64 + 0.5));
            arrow(
                root,
                o,
                [c.mean_px[0] * screen_per_px, c.mean_px[1] * screen_per_px],
                style,
                head,
            )?;
        }
        // Scale bar under the plot, left-aligned with the plot area.
        let (_, canvas_h) = root.dim_in_pixel();
        let y = canvas_h as i32 - MARGIN_PX as i32 - SCALE_BAR_PX as i32 / 2;
        let x = p0.0;
        if max_mean > 0.0 {
            let len_px = nice_floor(max_mean);
            let len = len_px * screen_per_px;
            arrow(root, (x, y), [len, 0.0], style, head)?;
            root.draw(&Text::new(
                format!(
                    "arrow scale: {len_px} px residual (1 px residual = {screen_per_px:.1} px on the plot)"
                ),
                (x + len.round() as i32 + 12, y - 9),
                ("sans-serif", 17),
            ))?;
        } else {
            root.draw(&Text::new("no residuals", (x, y - 9), ("sans-serif", 17)))?;
        }
        colour_bar(
            &side,
            max_rms,
            CELL_ALPHA,
            MARGIN_PX + SCALE_BAR_PX + X_LABELS_PX,
            "cell RMS residual length (px)",
        )
    }
}

/// An arrow from `o` (screen px) along `d` (screen px): a shaft and a two-barbed head.
fn arrow<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    o: (i32, i32),
    d: [f64; 2],
    shaft: ShapeStyle,
    head: ShapeStyle,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let len = d[0].hypot(d[1]);
    let tip = (o.0 + d[0].round() as i32, o.1 + d[1].round() as i32);
    area.draw(&PathElement::new(vec![o, tip], shaft))?;
    if len >= 4.0 {
        let (ux, uy) = (d[0] / len, d[1] / len);
        let s = (0.3 * len).min(8.0);
        let barb = |sign: f64| {
            (
                tip.0 - (s * (ux - sign * 0.5 * uy)).round() as i32,
                tip.1 - (s * (uy + sign * 0.5 * ux)).round() as i32,
            )
        };
        area.draw(&PathElement::new(vec![barb(1.0), tip, barb(-1.0)], head))?;
    }
    Ok(())
}

struct HistogramPlot {
    u: Vec<f64>,
    v: Vec<f64>,
}

/// `x` to 3 decimals with its sign, and "0.000" for what rounds to zero (never "-0.000").
fn signed3(x: f64) -> String {
    match format!("{x:+.3}") {
        z if z.trim_start_matches(['+', '-']) == "0.000" => "0.000".into(),
        s => s,
    }
}

/// Mean and σ (sample standard deviation) of `x`; (0, 0) for fewer than two values.
fn mean_sigma(x: &[f64]) -> (f64, f64) {
    if x.len() < 2 {
        return (x.first().copied().unwrap_or(0.0), 0.0);
    }
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (m, (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt())
}

/// Counts of `x` in `bins` equal bins over `lo … hi` (values outside are not counted).
pub fn histogram(x: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<usize> {
    let mut out = vec![0usize; bins];
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) || bins == 0 {
        return out;
    }
    for &v in x.iter().filter(|v| (lo..hi).contains(*v)) {
        out[(((v - lo) / (hi - lo) * bins as f64) as usize).min(bins - 1)] += 1;
    }
    out
}

impl HistogramPlot {
    fn new(c: &Calibration) -> Self {
        let comp = |k: usize| {
            c.residuals.iter().map(|r| r.residual_px[k]).filter(|x| x.is_finite()).collect()
        };
        Self { u: comp(0), v: comp(1) }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let (left, right) = root.split_horizontally(HISTOGRAMS_SIZE_PX.0 / 2);
        for (area, x, name) in [(&left, &self.u, "u"), (&right, &self.v, "v")] {
            let (m, s) = mean_sigma(x);
            let half = if s > 0.0 { 4.0 * s } else { 1.0 };
            let (lo, hi) = (m - half, m + half);
            let counts = histogram(x, lo, hi, HISTOGRAM_BINS);
            let bw = (hi - lo) / HISTOGRAM_BINS as f64;
            let outside = x.len() - counts.iter().sum::<usize>();
            let pdf = |t: f64| {
                x.len() as f64 * bw * (-0.5 * ((t - m) / s).powi(2)).exp()
                    / (s * (2.0 * std::f64::consts::PI).sqrt())
            };
            let peak = counts.iter().copied().max().unwrap_or(0) as f64;
            let top = 1.1 * peak.max(if s > 0.0 { pdf(m) } else { 0.0 }).max(1.0);
            let mut chart = ChartBuilder::on(area)
                .margin(MARGIN_PX)
                .caption(
                    format!(
                        "{name} residuals: n {}, mean {} px, fitted σ {s:.3} px{}",
                        x.len(),
                        signed3(m),
                        match outside {
                            0 => String::new(),
                            k => format!(", {k} beyond ±4σ"),
                        }
                    ),
                    ("sans-serif", 19),
                )
                .x_label_area_size(X_LABELS_PX)
                .y_label_area_size(Y_LABELS_PX)
                .build_cartesian_2d(lo..hi, 0.0..top)?;
            chart
                .configure_mesh()
                .x_desc(format!("{name} residual, model − observed (px)"))
                .y_desc("count per bin")
                .y_label_formatter(&|y| format!("{y:.0}"))
                .label_style(("sans-serif", 15))
                .axis_desc_style(("sans-serif", 17))
                .light_line_style(TRANSPARENT)
                .draw()?;
            chart.draw_series(counts.iter().enumerate().filter(|(_, n)| **n > 0).map(
                |(k, &n)| {
                    let a = lo + k as f64 * bw;
                    Rectangle::new([(a, 0.0), (a + bw, n as f64)], RGBColor(70, 130, 180).filled())
                },
            ))?;
            if s > 0.0 {
                chart
                    .draw_series(LineSeries::new(
                        (0..=400).map(|k| {
                            let t = lo + (hi - lo) * f64::from(k) / 400.0;
                            (t, pdf(t))
                        }),
                        RED.stroke_width(2),
                    ))?
                    .label(format!("normal, mean {} px, σ {s:.3} px", signed3(m)))
                    .legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2))
                    });
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperRight)
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 15))
                    .draw()?;
            }
        }
        Ok(())
    }
}

struct MapPoint {
    east_m: f64,
    north_m: f64,
    role: PointRole,
    /// RMS residual length of the point's accepted observations (px) and their count.
    rms_px: Option<(f64, usize)>,
}

struct PointPlot {
    points: Vec<MapPoint>,
}

impl PointPlot {
    fn new(c: &Calibration) -> Self {
        let mut per_point: HashMap<&str, (f64, usize)> = HashMap::new();
        for r in &c.residuals {
            let e = per_point.entry(r.point_id.as_str()).or_default();
            e.0 += r.residual_px[0].powi(2) + r.residual_px[1].powi(2);
            e.1 += 1;
        }
        let xyz: Vec<Vector3<f64>> = c.points.iter().map(|p| Vector3::from(p.ecef_m)).collect();
        let points = match xyz.is_empty() {
            true => Vec::new(),
            false => {
                let centre = xyz.iter().sum::<Vector3<f64>>() / xyz.len() as f64;
                let (lat, lon, _) = georef::ecef::ecef_to_geodetic(&Ellipsoid::WGS84, &centre);
                let r = rotation_ecef_to_enu(lat, lon);
                c.points
                    .iter()
                    .zip(&xyz)
                    .map(|(p, x)| {
                        let enu = r * (x - centre);
                        MapPoint {
                            east_m: enu[0],
                            north_m: enu[1],
                            role: p.role,
                            rms_px: per_point
                                .get(p.id.as_str())
                                .map(|&(ss, n)| ((ss / n as f64).sqrt(), n)),
                        }
                    })
                    .collect()
            }
        };
        Self { points }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let (main, side) = root.split_horizontally(POINTS_SIZE_PX.0 - COLOUR_BAR_PX - MARGIN_PX);
        let max_rms = self.points.iter().filter_map(|p| p.rms_px).map(|r| r.0).fold(0.0, f64::max);
        let (mut e0, mut e1, mut n0, mut n1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &self.points {
            (e0, e1, n0, n1) =
                (e0.min(p.east_m), e1.max(p.east_m), n0.min(p.north_m), n1.max(p.north_m));
        }
        if self.points.is_empty() {
            (e0, e1, n0, n1) = (-1.0, 1.0, -1.0, 1.0);
        }
        let unseen = self.points.iter().filter(|p| p.rms_px.is_none()).count();
        let caption = format!(
            "Adjusted points ({}; ● control, ▲ tie), colour = image residual RMS; ○ {unseen} \
             without accepted observations",
            self.points.len()
        );
        let build = |e: (f64, f64), n: (f64, f64)| {
            ChartBuilder::on(&main)
                .margin(MARGIN_PX)
                .margin_right(0)
                .caption(&caption, ("sans-serif", 20))
                .x_label_area_size(X_LABELS_PX)
                .y_label_area_size(Y_LABELS_PX)
                .build_cartesian_2d(e.0..e.1, n.0..n.1)
        };
        // Equal metres per screen pixel east and north: measure the plot area, then widen the
        // shorter range about its centre (5 % padding).
        let (pw, ph) = build((0.0, 1.0), (0.0, 1.0))?.plotting_area().dim_in_pixel();
        let m_per_screen =
            ((e1 - e0) / f64::from(pw.max(1))).max((n1 - n0) / f64::from(ph.max(1))).max(1e-3)
                * 1.1;
        let (ce, cn) = (0.5 * (e0 + e1), 0.5 * (n0 + n1));
        let (he, hn) = (0.5 * m_per_screen * f64::from(pw), 0.5 * m_per_screen * f64::from(ph));
        let mut chart = build((ce - he, ce + he), (cn - hn, cn + hn))?;
        chart
            .configure_mesh()
            .x_desc("east (m) from the points' centroid")
            .y_desc("north (m)")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .light_line_style(BLACK.mix(0.05))
            .draw()?;
        for p in &self.points {
            let at = (p.east_m, p.north_m);
            match (p.rms_px, p.role) {
                (None, _) => chart.draw_series([Circle::new(
                    at,
                    7,
                    RGBColor(150, 150, 150).stroke_width(2),
                )])?,
                (Some((r, _)), PointRole::Tie) => {
                    chart.draw_series([TriangleMarker::new(at, 9, viridis(r, max_rms).filled())])?
                }
                (Some((r, _)), _) => {
                    chart.draw_series([Circle::new(at, 7, viridis(r, max_rms).filled())])?
                }
            };
        }
        if self.points.is_empty() {
            main.draw(&Text::new(
                "no adjusted points (control points held fixed are not in the result)",
                (120, 400),
                ("sans-serif", 18),
            ))?;
        }
        colour_bar(&side, max_rms, 1.0, MARGIN_PX + X_LABELS_PX, "point RMS residual length (px)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn res(u: f64, v: f64, eu: f64, ev: f64) -> ImageResidual {
        ImageResidual {
            exposure: 0,
            point_id: "p".into(),
            uv_px: [u, v],
            residual_px: [eu, ev],
            test_value: 0.0,
            redundancy: 1.0,
        }
    }

    #[test]
    fn binning_by_hand() {
        // A 100 × 50 image in 4 × 2 cells of 25 × 25 px; pixel centres at integers, so
        // column k spans u ∈ [25k − 0.5, 25k + 24.5).
        let r = [
            res(0.0, 0.0, 1.0, 2.0),    // cell (0, 0)
            res(24.4, 24.4, 3.0, -2.0), // cell (0, 0)
            res(24.5, 0.0, 0.5, 0.5),   // cell (1, 0): the border belongs to the right
            res(99.4, 49.4, -1.0, 0.0), // cell (3, 1), the last pixel
            res(99.5, 10.0, 9.0, 9.0),  // outside the image
            res(-0.6, 10.0, 9.0, 9.0),  // outside the image
            res(f64::NAN, 10.0, 9.0, 9.0),
            res(10.0, 10.0, f64::INFINITY, 0.0),
        ];
        let c = bin_residuals(&r, 100, 50, 4, 2);
        assert_eq!(c.len(), 8);
        assert_eq!(c.iter().map(|c| c.count).collect::<Vec<_>>(), [2, 1, 0, 0, 0, 0, 0, 1]);
        assert_eq!((c[0].col, c[0].row, c[7].col, c[7].row), (0, 0, 3, 1));
        assert_eq!(c[0].mean_px, [2.0, 0.0]);
        // √((1 + 4 + 9 + 4)/2) = 3
        assert!((c[0].rms_px - 3.0).abs() < 1e-15);
        assert_eq!(c[1].mean_px, [0.5, 0.5]);
        assert_eq!((c[2].mean_px, c[2].rms_px), ([0.0, 0.0], 0.0));
        assert_eq!((c[7].mean_px, c[7].rms_px), ([-1.0, 0.0], 1.0));
        assert!(bin_residuals(&r, 100, 50, 0, 2).is_empty());
    }

    #[test]
    fn histogram_and_scale_bar_by_hand() {
        assert_eq!(
            histogram(&[-1.0, -0.5, 0.0, 0.49, 0.5, 0.99, 1.0, 2.0], -1.0, 1.0, 4),
            [1, 1, 2, 2]
        );
        assert_eq!(histogram(&[0.0], 1.0, 1.0, 4), [0, 0, 0, 0]);
        assert_eq!(
            (signed3(-0.0004), signed3(-0.0006), signed3(0.0), signed3(1.2)),
            ("0.000".into(), "-0.001".into(), "0.000".into(), "+1.200".into())
        );
        for (x, want) in
            [(0.37, 0.2), (0.5, 0.5), (0.099, 0.05), (7.0, 5.0), (1.0, 1.0), (19.9, 10.0)]
        {
            assert!((nice_floor(x) - want).abs() < 1e-12 * want, "{x}");
        }
        // 20 + 80 + 1200 + 170 + 20 wide; 20 + 50 + 1200·9/16 + 60 + 40 + 20 high.
        assert_eq!(field_size_px(1920, 1080), (1490, 865));
    }
}
