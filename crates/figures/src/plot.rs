//! SVG figures with plotters (native only): lines with a shaded standard-error band,
//! grouped bars, paths and scatter plots, for the experiments' and the study analysis'
//! figures.
//!
//! Contract: each chart writes one self-contained SVG (text as SVG text, no fonts
//! needed); axis ranges come from the data, bands included. A failure names the file.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

/// A chart that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("drawing {}: {message}", path.display())]
pub struct PlotError {
    pub path: PathBuf,
    pub message: String,
}

type Result<T> = std::result::Result<T, PlotError>;

fn draw_error(path: &Path, e: &dyn std::fmt::Display) -> PlotError {
    PlotError {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// One line: (x, mean, standard error) points.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64, f64)>,
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<()> {
    let pts = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, m, se) in pts {
        if !(x.is_finite() && m.is_finite()) {
            continue;
        }
        let se = if se.is_finite() { se } else { 0.0 };
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(m - se);
        y1 = y1.max(m + se);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-3);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let err = |e: &dyn std::fmt::Display| draw_error(path, e);
    let root = canvas(path, (800, 500))?;
    let mut chart = xy_chart(
        &root,
        path,
        (title, 20, 60),
        x0..x1,
        y0..y1,
        (x_label, y_label),
    )?;
    for (i, s) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let clean: Vec<(f64, f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .map(|(x, m, se)| (x, m, if se.is_finite() { se } else { 0.0 }))
            .collect();
        let band: Vec<(f64, f64)> = clean
            .iter()
            .map(|&(x, m, se)| (x, m + se))
            .chain(clean.iter().rev().map(|&(x, m, se)| (x, m - se)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                band,
                colour.mix(0.2).filled(),
            )))
            .map_err(|e| err(&e))?;
        chart
            .draw_series(LineSeries::new(
                clean.iter().map(|&(x, m, _)| (x, m)),
                colour.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label(s.name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    finish(chart, &root, path)
}

/// A white SVG canvas of `size` pixels at `path`: the first step of every chart here.
fn canvas(
    path: &Path,
    size: (u32, u32),
) -> Result<DrawingArea<SVGBackend<'_>, plotters::coord::Shift>> {
    let root = SVGBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(path, &e))?;
    Ok(root)
}

/// A chart over `x` and `y` on `root`, captioned (`title`, its font size, the width of the
/// y labels' area) and with its axes described (`labels`).
fn xy_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    path: &Path,
    (title, font, y_area): (&str, u32, u32),
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    (x_label, y_label): (&str, &str),
) -> Result<
    ChartContext<
        'a,
        SVGBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
> {
    let err = |e: &dyn std::fmt::Display| draw_error(path, e);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", font))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(y_area)
        .build_cartesian_2d(x, y)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(|e| err(&e))?;
    Ok(chart)
}

/// Draws the legend and writes the file: the last step of every chart here.
fn finish<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    mut chart: ChartContext<'a, DB, CT>,
    root: &DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| draw_error(path, e);
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Grouped bars with standard-error whiskers: one group per label, one bar per series.
/// `series[i].1[g]` is (mean, standard error) of series i in group g.
pub fn grouped_bars(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[String],
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| draw_error(path, e);
    let top = series
        .iter()
        .flat_map(|(_, v)| v.iter().map(|(m, se)| m + se.max(0.0)))
        .fold(0.0f64, f64::max)
        .max(0.1)
        * 1.15;
    let root = canvas(path, (800, 500))?;
    let n = groups.len().max(1);
    let labels = groups.to_vec();
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n as f64, 0.0..top)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n * 2 + 1)
        .x_label_formatter(&|x| {
            let g = x.floor() as usize;
            if (x - g as f64 - 0.5).abs() < 1e-6 && g < labels.len() {
                labels[g].clone()
            } else {
                String::new()
            }
        })
        .y_desc(y_label)
        .draw()
        .map_err(|e| err(&e))?;
    let k = series.len().max(1) as f64;
    let width = 0.8 / k;
    for (i, (name, values)) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        for (g, &(m, se)) in values.iter().enumerate() {
            let x0 = g as f64 + 0.1 + width * i as f64;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, 0.0), (x0 + width * 0.9, m)],
                    colour.filled(),
                )))
                .map_err(|e| err(&e))?;
            let xm = x0 + width * 0.45;
            let se = if se.is_finite() { se } else { 0.0 };
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(xm, (m - se).max(0.0)), (xm, m + se)],
                    BLACK.stroke_width(2),
                )))
                .map_err(|e| err(&e))?;
        }
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
            .map_err(|e| err(&e))?
            .label(name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], colour.filled()));
    }
    finish(chart, &root, path)
}

/// A named group of paths in the plane.
pub type PathGroup = (String, Vec<Vec<(f64, f64)>>);

/// Paths in the plane (one colour per group), over a reference polyline such as terrain.
pub fn paths_chart(
    path: &Path,
    title: &str,
    background: &[(f64, f64)],
    groups: &[PathGroup],
) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| draw_error(path, e);
    let all = background
        .iter()
        .chain(groups.iter().flat_map(|(_, ps)| ps.iter().flatten()));
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        if x.is_finite() && y.is_finite() {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
    }
    if x0 >= x1 || y0 >= y1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let root = canvas(path, (800, 560))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(|e| err(&e))?;
    if !background.is_empty() {
        chart
            .draw_series(LineSeries::new(
                background.iter().copied(),
                RGBColor(90, 90, 90).stroke_width(2),
            ))
            .map_err(|e| err(&e))?;
    }
    for (i, (name, ps)) in groups.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        for p in ps {
            chart
                .draw_series(LineSeries::new(
                    p.iter().copied(),
                    colour.mix(0.6).stroke_width(1),
                ))
                .map_err(|e| err(&e))?;
        }
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
            .map_err(|e| err(&e))?
            .label(name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    finish(chart, &root, path)
}

/// One group of points: its name and (x, y) points.
pub type PointGroup = (String, Vec<(f64, f64)>);

/// A scatter plot on the unit square (rates against rates), one colour per group.
pub fn scatter(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    groups: &[PointGroup],
) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| draw_error(path, e);
    let root = canvas(path, (640, 600))?;
    let mut chart = xy_chart(
        &root,
        path,
        (title, 18, 50),
        -0.02f64..1.02,
        -0.02f64..1.02,
        (x_label, y_label),
    )?;
    for (i, (name, ps)) in groups.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(ps.iter().map(|&p| Circle::new(p, 5, colour.filled())))
            .map_err(|e| err(&e))?
            .label(name.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
    }
    finish(chart, &root, path)
}
