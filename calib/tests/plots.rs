//! The residual plots (issue 13, "Reports and plots"): `write_outputs` writes the residual
//! field, the histograms and the per-point map as SVG and PNG; every PNG decodes (image-rs's
//! `png` decoder) at its documented size, every SVG parses as XML (Python's ElementTree) at the
//! size it declares, and the arrows the field's SVG draws are the cell
//! means — checked against the cell means numpy computes from the residuals in `report.json`
//! (an independent binning), which must also equal `calib::plot::bin_residuals`. Needs python3
//! with numpy (requirements-test.txt); the test fails without it.

#![allow(clippy::unwrap_used)]

mod common;

use std::process::Command;

use calib::plot::{
    ARROW_RGB, ARROW_SHAFT_WIDTH_PX, FIELD_COLS, FIELD_PNG, FIELD_ROWS, FIELD_SVG, HISTOGRAMS_PNG,
    HISTOGRAMS_SIZE_PX, HISTOGRAMS_SVG, POINTS_PNG, POINTS_SIZE_PX, POINTS_SVG, bin_residuals,
    field_size_px,
};
use calib::{CalibOptions, calibrate};
use common::{Scene, generate};

/// numpy's binning of report.json's residuals: per cell (row-major) count, mean u, mean v and
/// RMS residual length, with the pixel-centre convention of the report (centre of the
/// top-left pixel at 0, 0).
const NUMPY_BINS: &str = r#"
import json, sys
import numpy as np
rep = json.load(open(sys.argv[1]))
cols, rows = int(sys.argv[2]), int(sys.argv[3])
w, h = rep["camera"]["image_width_px"], rep["camera"]["image_height_px"]
uv = np.array([r["uv_px"] for r in rep["residuals"]], dtype=float) + 0.5
e = np.array([r["residual_px"] for r in rep["residuals"]], dtype=float)
inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
uv, e = uv[inside], e[inside]
col = np.minimum(np.floor(uv[:, 0] * cols / w).astype(int), cols - 1)
row = np.minimum(np.floor(uv[:, 1] * rows / h).astype(int), rows - 1)
k = row * cols + col
n = np.bincount(k, minlength=cols * rows)
su = np.bincount(k, weights=e[:, 0], minlength=cols * rows)
sv = np.bincount(k, weights=e[:, 1], minlength=cols * rows)
ss = np.bincount(k, weights=(e ** 2).sum(axis=1), minlength=cols * rows)
m = np.maximum(n, 1)
print(json.dumps([[int(n[i]), su[i] / m[i], sv[i] / m[i], float(np.sqrt(ss[i] / m[i]))]
                  for i in range(cols * rows)]))
"#;

/// `(points, stroke-width)` of every `<polyline>` stroked in `rgb`.
fn polylines(svg: &str, rgb: (u8, u8, u8)) -> Vec<(Vec<(f64, f64)>, u32)> {
    let stroke = format!(r##"stroke="#{:02X}{:02X}{:02X}""##, rgb.0, rgb.1, rgb.2);
    let attr = |tag: &str, name: &str| -> Option<String> {
        let k = format!(" {name}=\"");
        let i = tag.find(&k)? + k.len();
        Some(tag[i..i + tag[i..].find('"')?].to_string())
    };
    svg.split("<polyline")
        .skip(1)
        .map(|t| &t[..t.find("/>").unwrap()])
        .filter(|t| t.contains(&stroke))
        .map(|t| {
            let pts = attr(t, "points")
                .unwrap()
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect();
            (pts, attr(t, "stroke-width").unwrap().parse().unwrap())
        })
        .collect()
}

fn svg_size(svg: &str) -> (u32, u32) {
    let head = &svg[..svg.find('>').unwrap()];
    let num = |k: &str| -> u32 {
        let i = head.find(&format!(" {k}=\"")).unwrap() + k.len() + 3;
        head[i..i + head[i..].find('"').unwrap()].parse().unwrap()
    };
    (num("width"), num("height"))
}

#[test]
fn residual_plots_written_decoded_and_showing_the_binned_means() {
    let data = generate(&Scene { seed: 21, exposures_per_strip: 10, ..Scene::default() });
    let cal = calibrate(&data.inputs, &CalibOptions::default()).unwrap();
    let (w, h) = (cal.camera.image_width_px, cal.camera.image_height_px);
    let dir = tempfile::tempdir().unwrap();
    let files = calib::job::write_outputs(&cal, dir.path()).unwrap();
    let names: Vec<String> =
        files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    for (svg, png, size) in [
        (FIELD_SVG, FIELD_PNG, field_size_px(w, h)),
        (HISTOGRAMS_SVG, HISTOGRAMS_PNG, HISTOGRAMS_SIZE_PX),
        (POINTS_SVG, POINTS_PNG, POINTS_SIZE_PX),
    ] {
        assert!(names.iter().any(|n| n == svg) && names.iter().any(|n| n == png), "{names:?}");
        let text = std::fs::read_to_string(dir.path().join(svg)).unwrap();
        assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"), "{svg}");
        assert_eq!(svg_size(&text), size, "{svg}");
        // Axis titles carry the units.
        assert!(text.contains("(px)"), "{svg} has no pixel units");
        let bytes = std::fs::read(dir.path().join(png)).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), size, "{png}");
        assert_eq!(info.color_type, png::ColorType::Rgb, "{png}");
        // Not a blank canvas: the white background, the colours of the data and dark text.
        let px = &buf[..info.buffer_size()];
        let dark = px.chunks(3).filter(|p| p.iter().all(|&c| c < 80)).count();
        let white = px.chunks(3).filter(|p| p.iter().all(|&c| c == 255)).count();
        assert!(dark > 1000 && white > px.len() / 3 / 4, "{png}: {dark} dark, {white} white");
    }
    // Every SVG is well-formed XML for Python's ElementTree, at the size it declares.
    let out = Command::new("python3")
        .arg("-c")
        .arg(
            "import sys, xml.etree.ElementTree as ET\n\
             for f in sys.argv[1:]:\n    r = ET.parse(f).getroot()\n    \
             print(r.tag.split('}')[-1], r.get('width'), r.get('height'))",
        )
        .args([FIELD_SVG, HISTOGRAMS_SVG, POINTS_SVG].map(|f| dir.path().join(f)))
        .output()
        .expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (fw, fh) = field_size_px(w, h);
    let want = format!(
        "svg {fw} {fh}\nsvg {} {}\nsvg {} {}\n",
        HISTOGRAMS_SIZE_PX.0, HISTOGRAMS_SIZE_PX.1, POINTS_SIZE_PX.0, POINTS_SIZE_PX.1
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout), want);
    assert_eq!(field_size_px(1920, 1080), (1490, 865));
    assert_eq!((w, h), (1920, 1080));

    // Independent binning: numpy on report.json's residuals.
    let out = Command::new("python3")
        .arg("-c")
        .arg(NUMPY_BINS)
        .arg(dir.path().join("report.json"))
        .arg(FIELD_COLS.to_string())
        .arg(FIELD_ROWS.to_string())
        .output()
        .expect("python3");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let numpy: Vec<[f64; 4]> = serde_json::from_slice(&out.stdout).unwrap();
    let cells = bin_residuals(&cal.residuals, w, h, FIELD_COLS, FIELD_ROWS);
    assert_eq!(numpy.len(), cells.len());
    for (c, n) in cells.iter().zip(&numpy) {
        assert_eq!(c.count as f64, n[0], "cell {},{}", c.col, c.row);
        for (a, b) in [(c.mean_px[0], n[1]), (c.mean_px[1], n[2]), (c.rms_px, n[3])] {
            assert!((a - b).abs() < 1e-9, "cell {},{}: {a} vs numpy {b}", c.col, c.row);
        }
    }
    let filled: Vec<&[f64; 4]> = numpy.iter().filter(|n| n[0] > 0.0).collect();
    // The synthetic block covers part of the image only.
    assert!(filled.len() >= 10, "{} cells filled", filled.len());
    assert!(filled.iter().map(|n| n[0]).sum::<f64>() as usize == cal.residuals.len());

    // The arrows the SVG draws: one shaft per filled cell, starting at the cell centres (a
    // regular grid), plus the scale bar below the plot.
    let svg = std::fs::read_to_string(dir.path().join(FIELD_SVG)).unwrap();
    let mut shafts: Vec<[f64; 4]> = polylines(&svg, ARROW_RGB)
        .into_iter()
        .filter(|(p, sw)| *sw == ARROW_SHAFT_WIDTH_PX && p.len() == 2)
        .map(|(p, _)| [p[0].0, p[0].1, p[1].0 - p[0].0, p[1].1 - p[0].1])
        .collect();
    assert_eq!(shafts.len(), filled.len() + 1, "one shaft per filled cell and the scale bar");
    let bar_i = (0..shafts.len()).max_by(|&a, &b| shafts[a][1].total_cmp(&shafts[b][1])).unwrap();
    let bar = shafts.remove(bar_i);
    // The scale bar's label: "arrow scale: L px residual (...)".
    let label = svg.split("arrow scale: ").nth(1).expect("scale bar label");
    let bar_len_px: f64 = label.split(" px residual").next().unwrap().parse().unwrap();
    assert_eq!(bar[3], 0.0);
    let screen_per_px = bar[2] / bar_len_px;
    assert!(screen_per_px > 10.0, "arrows exaggerated {screen_per_px}×");
    // Cell centres: rows top to bottom, columns left to right.
    shafts.sort_by(|a, b| a[1].total_cmp(&b[1]).then(a[0].total_cmp(&b[0])));
    let (xs, ys): (Vec<f64>, Vec<f64>) = shafts.iter().map(|s| (s[0], s[1])).unzip();
    let (x0, x1) =
        (xs.iter().copied().fold(f64::MAX, f64::min), xs.iter().copied().fold(f64::MIN, f64::max));
    let (y0, y1) =
        (ys.iter().copied().fold(f64::MAX, f64::min), ys.iter().copied().fold(f64::MIN, f64::max));
    let occupied: Vec<(usize, usize)> =
        cells.iter().filter(|c| c.count > 0).map(|c| (c.col, c.row)).collect();
    let (c0, c1) =
        (occupied.iter().map(|c| c.0).min().unwrap(), occupied.iter().map(|c| c.0).max().unwrap());
    let (r0, r1) =
        (occupied.iter().map(|c| c.1).min().unwrap(), occupied.iter().map(|c| c.1).max().unwrap());
    let (dx, dy) = ((x1 - x0) / (c1 - c0) as f64, (y1 - y0) / (r1 - r0) as f64);
    // Cells are 1920/16 = 120 by 1080/9 = 120 image px: square on the plot too (75 px).
    assert!((dx - 75.0).abs() < 0.5 && (dy - 75.0).abs() < 0.5, "cells {dx} × {dy} px on the plot");
    for (k, n) in numpy.iter().enumerate().filter(|(_, n)| n[0] > 0.0) {
        let (col, row) = (k % FIELD_COLS, k / FIELD_COLS);
        let (cx, cy) = (x0 + (col - c0) as f64 * dx, y0 + (row - r0) as f64 * dy);
        let s = shafts
            .iter()
            .find(|s| (s[0] - cx).abs() <= 1.0 && (s[1] - cy).abs() <= 1.0)
            .unwrap_or_else(|| panic!("no arrow at cell {col},{row} ({cx}, {cy})"));
        // Both ends are rounded to whole screen pixels: ±1 px on the plot.
        let tol = 1.0 / screen_per_px + 1e-9;
        let (mu, mv) = (s[2] / screen_per_px, s[3] / screen_per_px);
        assert!(
            (mu - n[1]).abs() <= tol && (mv - n[2]).abs() <= tol,
            "cell {col},{row}: plot shows ({mu:.4}, {mv:.4}) px, numpy ({:.4}, {:.4}) px ± {tol:.4}",
            n[1],
            n[2]
        );
    }
    eprintln!(
        "{} cells filled, arrows {screen_per_px:.1} plot px per residual px, plots in {}",
        filled.len(),
        dir.path().display()
    );
}
