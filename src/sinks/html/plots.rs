//! The report's own plots as SVG text (plotters): time series scaled to the data, with the
//! limits drawn where they fall inside that scale and named in the caption where they do not,
//! and horizontal stacked bars of counts. Every figure is drawn at one size and scales with the
//! page.

use plotters::prelude::*;

use crate::error::{Error, Result};

/// The figures' size in SVG user units (they scale to the page's width).
pub const SIZE: (u32, u32) = (1200, 420);
/// One colour per series, in order (arm 1, 2, 3, then the rest).
pub const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(127, 127, 127),
];
const FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Register the embedded font once (plotters' ab_glyph backend has no system fonts; it lays
/// text out with this font's metrics, in PNG and SVG alike).
pub fn register_font() -> Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    ok.then_some(())
        .ok_or_else(|| Error::environment("the embedded plot font could not be loaded"))
}

/// A drawing failure as an error.
pub fn drawing_failed<E: std::fmt::Debug>(e: E) -> Error {
    Error::environment(format!("drawing failed: {e:?}"))
}

/// A chart of `f64` against `f64`.
type Chart<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draw the legend at `position` and finish the drawing.
fn legend_and_present<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    root: &DrawingArea<DB, plotters::coord::Shift>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", 14))
        .position(position)
        .draw()
        .map_err(drawing_failed)?;
    root.present().map_err(drawing_failed)
}

/// One line of a time series plot.
pub struct Series<'a> {
    /// Its legend entry.
    pub name: String,
    /// Its values, one per time.
    pub values: &'a [f64],
}

/// A horizontal line the plot marks if the data's scale reaches it (a rating, a tolerance).
pub struct Limit {
    /// What it is ("rating 1500 N").
    pub name: String,
    /// Its value, in the plot's unit.
    pub value: f64,
}

/// The range of the values, padded by 8 % (a flat series gets ±1 about its value): the scale of
/// a plot that its limits do not set.
pub fn data_range<'a>(series: impl IntoIterator<Item = &'a [f64]>) -> (f64, f64) {
    let (lo, hi) = series
        .into_iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(1.0) {
        return (lo - 1.0, hi + 1.0);
    }
    (lo - 0.08 * span, hi + 0.08 * span)
}

/// At most `max` points of a series that keep every local extreme: per bucket, its minimum and
/// maximum in time order (a peak must not vanish from a force plot).
pub fn decimate(t: &[f64], v: &[f64], max: usize) -> Vec<(f64, f64)> {
    let n = t.len().min(v.len());
    if n <= max || max < 4 {
        return t.iter().copied().zip(v.iter().copied()).take(n).collect();
    }
    let buckets = max / 2;
    let mut out = Vec::with_capacity(max);
    for b in 0..buckets {
        let (s, e) = (
            b * n / buckets,
            ((b + 1) * n / buckets).max(b * n / buckets + 1),
        );
        let range = s..e.min(n);
        let lo = range.clone().min_by(|&i, &j| v[i].total_cmp(&v[j]));
        let hi = range.max_by(|&i, &j| v[i].total_cmp(&v[j]));
        if let (Some(lo), Some(hi)) = (lo, hi) {
            let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
            out.push((t[a], v[a]));
            if b != a {
                out.push((t[b], v[b]));
            }
        }
    }
    out
}

/// A time series plot: `series` against `t_s`, scaled to the data, with each limit drawn as a
/// dashed line where it falls in that scale. Returns the SVG and the limits it left out (for
/// the caption).
pub fn time_series(
    title: &str,
    y_label: &str,
    t_s: &[f64],
    series: &[Series<'_>],
    limits: &[Limit],
) -> Result<(String, Vec<String>)> {
    register_font()?;
    let (y0, y1) = data_range(series.iter().map(|s| s.values));
    let (t0, t1) = (
        t_s.first().copied().unwrap_or(0.0),
        t_s.last()
            .copied()
            .unwrap_or(1.0)
            .max(t_s.first().copied().unwrap_or(0.0) + 1e-3),
    );
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(drawing_failed)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(72)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(drawing_failed)?;
        chart
            .configure_mesh()
            .x_desc("time, s")
            .y_desc(y_label)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(drawing_failed)?;
        for (k, s) in series.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            chart
                .draw_series(LineSeries::new(
                    decimate(t_s, s.values, 1600),
                    colour.stroke_width(2),
                ))
                .map_err(drawing_failed)?
                .label(s.name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(3))
                });
        }
        for limit in limits.iter().filter(|l| (y0..=y1).contains(&l.value)) {
            chart
                .draw_series(DashedLineSeries::new(
                    [(t0, limit.value), (t1, limit.value)],
                    8,
                    6,
                    BLACK.mix(0.6).stroke_width(1),
                ))
                .map_err(drawing_failed)?
                .label(limit.name.as_str())
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.6)));
        }
        legend_and_present(&mut chart, &root, SeriesLabelPosition::UpperRight)?;
    }
    let off_scale = limits
        .iter()
        .filter(|l| !(y0..=y1).contains(&l.value))
        .map(|l| l.name.clone())
        .collect();
    Ok((svg, off_scale))
}

/// Horizontal stacked bars, the first row on top: one bar per row, one segment per part (each
/// part's name and RGB colour in the legend), each segment as long as its count.
pub fn stacked_bars(
    title: &str,
    rows: &[(String, Vec<u64>)],
    parts: &[(&str, [u8; 3])],
) -> Result<String> {
    register_font()?;
    let most = rows
        .iter()
        .map(|(_, counts)| counts.iter().sum::<u64>())
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let height = (SIZE.1 as usize).max(90 + 34 * rows.len()) as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (SIZE.0, height)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing_failed)?;
        let names: Vec<String> = rows.iter().map(|(n, _)| n.clone()).collect();
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(200)
            .build_cartesian_2d(0.0..most * 1.25, -0.5..(rows.len() as f64 - 0.5))
            .map_err(drawing_failed)?;
        let top = rows.len().saturating_sub(1);
        let label = |y: &f64| {
            let k = y.round();
            if (y - k).abs() < 1e-6 && k >= 0.0 && k as usize <= top {
                names.get(top - k as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(rows.len() * 2 + 1)
            .y_label_formatter(&label)
            .x_desc("cases")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(drawing_failed)?;
        for (p, (part, [r, g, b])) in parts.iter().enumerate() {
            let colour = RGBColor(*r, *g, *b);
            let bars = rows.iter().enumerate().map(|(row, (_, counts))| {
                let start: u64 = counts.iter().take(p).sum();
                let end = start + counts.get(p).copied().unwrap_or(0);
                let y = (top - row) as f64;
                Rectangle::new(
                    [(start as f64, y - 0.35), (end as f64, y + 0.35)],
                    colour.filled(),
                )
            });
            chart
                .draw_series(bars)
                .map_err(drawing_failed)?
                .label(*part)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 14, y + 6)], colour.filled())
                });
        }
        legend_and_present(&mut chart, &root, SeriesLabelPosition::LowerRight)?;
    }
    Ok(svg)
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_every_bucket_extreme() {
        let t: Vec<f64> = (0..10_000).map(|k| k as f64 * 1e-3).collect();
        let mut v: Vec<f64> = t.iter().map(|t| (t * 3.0).sin()).collect();
        v[4321] = 50.0;
        v[8765] = -50.0;
        let kept = decimate(&t, &v, 400);
        assert!(kept.len() <= 400);
        assert!(kept.iter().any(|&(_, y)| y == 50.0));
        assert!(kept.iter().any(|&(_, y)| y == -50.0));
        assert!(kept.windows(2).all(|w| w[0].0 <= w[1].0), "in time order");
    }

    #[test]
    fn a_limit_outside_the_data_does_not_set_the_scale() {
        let t = [0.0, 1.0, 2.0];
        let v = [200.0, 280.0, 240.0];
        let (svg, off) = time_series(
            "f",
            "N",
            &t,
            &[Series {
                name: "a".into(),
                values: &v,
            }],
            &[
                Limit {
                    name: "rating 1500 N".into(),
                    value: 1500.0,
                },
                Limit {
                    name: "mark 250 N".into(),
                    value: 250.0,
                },
            ],
        )
        .expect("drawn");
        assert_eq!(off, vec!["rating 1500 N".to_string()]);
        assert!(svg.contains("mark 250 N") && !svg.contains("rating 1500 N"));
        assert!(data_range([&v[..]]).1 < 300.0);
    }
}
