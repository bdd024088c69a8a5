//! The sweep's plots, PNG and SVG, drawn from the case table with plotters: peak actuator effort
//! against each swept parameter, the per-step envelope, and the share of cases exceeding a
//! rating. Swing torques (N·m) and extend forces (N) are separate panels; arms are colours,
//! fidelities are marker shapes or line styles.

use std::path::Path;

use crate::error::{Error, Result, ResultExt};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::accuracy::{BINS, COMPONENTS, component};
use super::table::{ACTUATORS, FIDELITIES, STEPS, Table, is_swing, quantile};

pub(super) const SIZE: (u32, u32) = (1400, 560);
const ARM_COLOURS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
];
use crate::sinks::html::plots::register_font;

pub(super) type Panel<'a, DB> = DrawingArea<DB, Shift>;

/// One panel: a title, axis labels, ranges, and its series drawn by `series`.
pub(super) struct PanelSpec<'a> {
    pub(super) title: String,
    pub(super) x_label: &'a str,
    pub(super) y_label: &'a str,
    pub(super) x: (f64, f64),
    pub(super) y: (f64, f64),
    pub(super) x_names: Option<&'a [&'a str]>,
    pub(super) headroom: bool,
}

pub(super) use crate::sinks::html::plots::drawing_failed as err;

pub(super) type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

pub(super) fn panel<'a, DB: DrawingBackend + 'a>(
    area: &'a Panel<'a, DB>,
    spec: &PanelSpec<'_>,
) -> Result<Chart<'a, DB>> {
    let pad = |(a, b): (f64, f64)| {
        let span = if b > a { b - a } else { a.abs().max(1.0) };
        (a - 0.04 * span, b + 0.04 * span)
    };
    let (x0, x1) = if spec.x_names.is_some() {
        spec.x
    } else {
        pad(spec.x)
    };
    // Head room above the data for the legend.
    let (y0, y1) = pad(spec.y);
    let y1 = if spec.headroom {
        y0 + (y1 - y0) * 1.35
    } else {
        y1
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&spec.title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(x0..x1, y0.min(0.0)..y1)
        .map_err(err)?;
    let names = spec.x_names;
    let formatter = move |v: &f64| match names {
        Some(n) => {
            let k = v.round();
            if (v - k).abs() < 1e-6 && k >= 0.0 {
                n.get(k as usize).copied().unwrap_or("").to_string()
            } else {
                String::new()
            }
        }
        None => format!("{v:.3}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string(),
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(spec.x_label)
        .y_desc(spec.y_label)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .x_label_formatter(&formatter);
    if let Some(n) = names {
        mesh.x_labels(n.len() * 2 + 1);
    }
    mesh.draw().map_err(err)?;
    Ok(chart)
}

fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(position)
        .draw()
        .map_err(err)
}

fn bounds(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        })
}

fn unit_of(swing: bool) -> (&'static str, &'static str) {
    if swing {
        ("swing torque", "peak |torque|, N m")
    } else {
        ("extend force", "peak |force|, N")
    }
}

fn arm_of(k: usize) -> usize {
    k / 2
}

/// Peak effort per actuator against one swept parameter.
fn peak_vs<DB: DrawingBackend>(root: Panel<'_, DB>, table: &Table, field: &str) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let x = table.numbers(field);
    for (area, swing) in root.split_evenly((1, 2)).iter().zip([true, false]) {
        let (what, y_label) = unit_of(swing);
        let actuators: Vec<usize> = (0..ACTUATORS.len())
            .filter(|&k| is_swing(k) == swing)
            .collect();
        let mut ys = Vec::new();
        for &k in &actuators {
            for (prefix, _) in FIDELITIES {
                ys.extend(table.values(&format!("{prefix}_peak_{}", ACTUATORS[k])));
            }
            ys.extend(table.values(&format!("rating_{}", ACTUATORS[k])));
        }
        let spec = PanelSpec {
            title: format!("peak {what} against {field}"),
            x_label: field,
            y_label,
            x: bounds(x.iter().flatten().copied()),
            y: bounds(ys.iter().copied()),
            x_names: None,
            headroom: true,
        };
        let mut chart = panel(area, &spec)?;
        for &k in &actuators {
            let colour = ARM_COLOURS[arm_of(k)];
            for (prefix, name) in FIDELITIES {
                let points: Vec<(f64, f64)> = x
                    .iter()
                    .zip(table.numbers(&format!("{prefix}_peak_{}", ACTUATORS[k])))
                    .filter_map(|(x, y)| Some(((*x)?, y?)))
                    .collect();
                if points.is_empty() {
                    continue;
                }
                let label = format!("arm {} {}", arm_of(k) + 1, name.replace('_', "-"));
                if prefix == "qs" {
                    chart
                        .draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))
                        .map_err(err)?
                        .label(label)
                        .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
                } else {
                    chart
                        .draw_series(
                            points
                                .iter()
                                .map(|&p| TriangleMarker::new(p, 7, colour.stroke_width(2))),
                        )
                        .map_err(err)?
                        .label(label)
                        .legend(move |(x, y)| {
                            TriangleMarker::new((x + 10, y), 7, colour.stroke_width(2))
                        });
                }
            }
        }
        draw_rating(&mut chart, table, &actuators, spec.x, false)?;
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    root.present().map_err(err)
}

/// The median rating of `actuators` (NaN when the table has none).
fn median_rating(table: &Table, actuators: &[usize]) -> f64 {
    let mut ratings: Vec<f64> = actuators
        .iter()
        .flat_map(|&k| table.values(&format!("rating_{}", ACTUATORS[k])))
        .collect();
    ratings.sort_by(f64::total_cmp);
    quantile(&ratings, 0.5)
}

/// The rating as a dashed line: horizontal across `x` (`vertical` false) or vertical from 0 to
/// 100 % at the rating.
fn draw_rating<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    table: &Table,
    actuators: &[usize],
    (x0, x1): (f64, f64),
    vertical: bool,
) -> Result<()> {
    let rating = median_rating(table, actuators);
    if rating.is_finite() {
        let (line, label) = if vertical {
            ([(rating, 0.0), (rating, 100.0)], "present rating")
        } else {
            ([(x0, rating), (x1, rating)], "rating")
        };
        chart
            .draw_series(DashedLineSeries::new(line, 10, 6, BLACK.stroke_width(2)))
            .map_err(err)?
            .label(format!("{label} {rating:.0}"))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    }
    Ok(())
}

/// Per step, the largest and the median peak over the cases.
fn envelope<DB: DrawingBackend>(root: Panel<'_, DB>, table: &Table) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    for (area, swing) in root.split_evenly((1, 2)).iter().zip([true, false]) {
        let (what, y_label) = unit_of(swing);
        let actuators: Vec<usize> = (0..ACTUATORS.len())
            .filter(|&k| is_swing(k) == swing)
            .collect();
        let series = |prefix: &str, k: usize, q: f64| -> Vec<(f64, f64)> {
            STEPS
                .iter()
                .enumerate()
                .filter_map(|(s, step)| {
                    let mut v: Vec<f64> = table
                        .values(&format!("{prefix}_{step}_{}", ACTUATORS[k]))
                        .collect();
                    v.sort_by(f64::total_cmp);
                    (!v.is_empty()).then(|| (s as f64, quantile(&v, q)))
                })
                .collect()
        };
        let mut ys = Vec::new();
        for &k in &actuators {
            for (prefix, _) in FIDELITIES {
                ys.extend(series(prefix, k, 1.0).iter().map(|p| p.1));
            }
            ys.extend(table.values(&format!("rating_{}", ACTUATORS[k])));
        }
        let spec = PanelSpec {
            title: format!("{what} per step: max over cases (solid), median (dashed)"),
            x_label: "step",
            y_label,
            x: (-0.3, STEPS.len() as f64 - 0.7),
            y: bounds(ys.iter().copied()),
            x_names: Some(&STEPS),
            headroom: true,
        };
        let mut chart = panel(area, &spec)?;
        for &k in &actuators {
            let colour = ARM_COLOURS[arm_of(k)];
            for (prefix, name) in FIDELITIES {
                let max = series(prefix, k, 1.0);
                if max.is_empty() {
                    continue;
                }
                let width = if prefix == "qs" { 3 } else { 1 };
                chart
                    .draw_series(LineSeries::new(max.clone(), colour.stroke_width(width)))
                    .map_err(err)?
                    .label(format!(
                        "arm {} {} max",
                        arm_of(k) + 1,
                        name.replace('_', "-")
                    ))
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(width))
                    });
                chart
                    .draw_series(max.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                    .map_err(err)?;
                chart
                    .draw_series(DashedLineSeries::new(
                        series(prefix, k, 0.5),
                        8,
                        5,
                        colour.stroke_width(width),
                    ))
                    .map_err(err)?;
            }
        }
        draw_rating(&mut chart, table, &actuators, spec.x, false)?;
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    root.present().map_err(err)
}

/// Share of cases whose peak exceeds a candidate rating, against that rating.
fn exceedance<DB: DrawingBackend>(root: Panel<'_, DB>, table: &Table) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    for (area, swing) in root.split_evenly((1, 2)).iter().zip([true, false]) {
        let (what, _) = unit_of(swing);
        let actuators: Vec<usize> = (0..ACTUATORS.len())
            .filter(|&k| is_swing(k) == swing)
            .collect();
        let mut top: f64 = 0.0;
        for &k in &actuators {
            for (prefix, _) in FIDELITIES {
                top = top.max(bounds(table.values(&format!("{prefix}_peak_{}", ACTUATORS[k]))).1);
            }
            top = top.max(bounds(table.values(&format!("rating_{}", ACTUATORS[k]))).1);
        }
        let top = if top.is_finite() && top > 0.0 {
            1.1 * top
        } else {
            1.0
        };
        let x_label = if swing { "rating, N m" } else { "rating, N" };
        let spec = PanelSpec {
            title: format!("cases exceeding a candidate rating: {what}"),
            x_label,
            y_label: "cases over the rating, %",
            x: (0.0, top),
            y: (0.0, 100.0),
            x_names: None,
            headroom: false,
        };
        let mut chart = panel(area, &spec)?;
        for &k in &actuators {
            let colour = ARM_COLOURS[arm_of(k)];
            for (prefix, name) in FIDELITIES {
                let peaks: Vec<f64> = table
                    .values(&format!("{prefix}_peak_{}", ACTUATORS[k]))
                    .collect();
                if peaks.is_empty() {
                    continue;
                }
                let n = peaks.len() as f64;
                let curve: Vec<(f64, f64)> = (0..=200)
                    .map(|i| {
                        let r = top * f64::from(i) / 200.0;
                        (
                            r,
                            100.0 * peaks.iter().filter(|&&p| p > r).count() as f64 / n,
                        )
                    })
                    .collect();
                let width = if prefix == "qs" { 3 } else { 1 };
                chart
                    .draw_series(LineSeries::new(curve, colour.stroke_width(width)))
                    .map_err(err)?
                    .label(format!("arm {} {}", arm_of(k) + 1, name.replace('_', "-")))
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(width))
                    });
            }
        }
        draw_rating(&mut chart, table, &actuators, spec.x, true)?;
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    root.present().map_err(err)
}

/// Draw one figure to `stem.png` and `stem.svg`, each written atomically; returns the SVG.
pub(super) fn both(
    dir: &Path,
    stem: &str,
    draw_png: impl Fn(Panel<'_, BitMapBackend<'_>>) -> Result<()>,
    draw_svg: impl Fn(Panel<'_, SVGBackend<'_>>) -> Result<()>,
) -> Result<String> {
    let mut svg = String::new();
    draw_svg(SVGBackend::with_string(&mut svg, SIZE).into_drawing_area())?;
    let mut rgb = vec![255u8; (SIZE.0 * SIZE.1 * 3) as usize];
    draw_png(BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area())?;
    let image = image::RgbImage::from_raw(SIZE.0, SIZE.1, rgb)
        .ok_or_else(|| Error::environment("plot buffer has the wrong size"))?;
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .environment("cannot encode the PNG")?;
    for (ext, bytes) in [("png", png.as_slice()), ("svg", svg.as_bytes())] {
        let path = dir.join(format!("{stem}.{ext}"));
        imaging::io::write_atomic(&path, bytes)
            .environment(format!("cannot write {}", path.display()))?;
    }
    Ok(svg)
}

/// One plot `write_all` wrote: its file stem, what it shows, and its SVG.
pub struct Plot {
    /// `DIR/<stem>.png` and `.svg`.
    pub stem: String,
    /// What it shows (the HTML report's caption).
    pub caption: String,
    /// The SVG document.
    pub svg: String,
}

/// A file-name-safe form of a field path.
fn stem_of(field: &str) -> String {
    field
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect::<String>()
        .trim_matches('_')
        .to_string()
}

/// Every plot of a table into `dir`; returns each one written.
pub fn write_all(dir: &Path, table: &Table) -> Result<Vec<Plot>> {
    register_font()?;
    let mut written = Vec::new();
    let mut plot = |stem: String, caption: String, svg: String| {
        written.push(Plot { stem, caption, svg });
    };
    for field in table.fields() {
        if table.numbers(field).iter().all(Option::is_none) {
            continue; // a list of files or names: no numeric axis to plot against
        }
        let stem = format!("peak_vs_{}", stem_of(field));
        let svg = both(
            dir,
            &stem,
            |a| peak_vs(a, table, field),
            |a| peak_vs(a, table, field),
        )?;
        plot(
            stem,
            format!(
                "Each case's peak swing torque and extend force against {field}, ratings dashed."
            ),
            svg,
        );
    }
    let svg = both(
        dir,
        "step_envelope",
        |a| envelope(a, table),
        |a| envelope(a, table),
    )?;
    plot(
        "step_envelope".into(),
        "Per step of the plan, the largest and the median peak effort over the cases, ratings dashed.".into(),
        svg,
    );
    let svg = both(
        dir,
        "exceedance",
        |a| exceedance(a, table),
        |a| exceedance(a, table),
    )?;
    plot(
        "exceedance".into(),
        "The share of cases whose peak is over a candidate rating, per actuator.".into(),
        svg,
    );
    if super::accuracy::has_final_errors(table) {
        let svg = both(
            dir,
            "final_error_histograms",
            |a| histograms(a, table),
            |a| histograms(a, table),
        )?;
        plot(
            "final_error_histograms".into(),
            "The final alignment error's distributions over the cases.".into(),
            svg,
        );
    }
    Ok(written)
}

/// One histogram per component, with the median and 95th percentile marked.
pub fn histograms<DB: DrawingBackend>(root: Panel<'_, DB>, table: &Table) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    for (area, (column, _, label, magnitude)) in root.split_evenly((1, 4)).iter().zip(COMPONENTS) {
        let v = component(table, column, magnitude);
        let lo = if magnitude {
            0.0
        } else {
            v.first().copied().unwrap_or(0.0).min(0.0)
        };
        // The axis ends at three times the 95th percentile: a gross failure would squeeze
        // the rest into one bin; cases beyond go to the last bin and are counted in the title.
        let largest = v.last().copied().unwrap_or(1.0);
        let hi = largest.min(3.0 * quantile(&v, 0.95)).max(lo + 1e-6) * 1.05;
        let beyond = v.iter().filter(|x| **x > hi).count();
        let width = (hi - lo) / BINS as f64;
        let mut counts = [0usize; BINS];
        for x in &v {
            let k = (((x - lo) / width).max(0.0) as usize).min(BINS - 1);
            counts[k] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.15;
        let title = if beyond > 0 {
            format!("{} cases ({beyond} beyond, up to {largest:.1})", v.len())
        } else {
            format!("{} cases", v.len())
        };
        let spec = PanelSpec {
            title,
            x_label: label,
            y_label: "cases",
            x: (lo, hi),
            y: (0.0, top),
            x_names: None,
            headroom: false,
        };
        let mut chart = panel(area, &spec)?;
        chart
            .draw_series(counts.iter().enumerate().map(|(k, &n)| {
                let x0 = lo + k as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width, n as f64)], BLUE.mix(0.5).filled())
            }))
            .map_err(err)?;
        for (q, colour) in [(0.5, BLACK), (0.95, RED)] {
            let x = quantile(&v, q);
            chart
                .draw_series(DashedLineSeries::new(
                    [(x, 0.0), (x, top)],
                    6,
                    4,
                    colour.stroke_width(2),
                ))
                .map_err(err)?
                .label(if q < 0.9 {
                    format!("median {x:.2}")
                } else {
                    format!("p95 {x:.2}")
                })
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}
