//! PNG figures (plotters, with an embedded DejaVu Sans so no system font is needed).

use std::path::Path;
use std::sync::Once;

use anyhow::{Context as _, anyhow};
use plotters::prelude::*;
use plotters::style::FontStyle;

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The embedded file is a valid TrueType font; a failure would only leave text out.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One curve: a name and (x, y, ±err) points.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Points, sorted by x.
    pub points: Vec<(f64, f64, f64)>,
}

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

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.06 * (hi - lo);
    (lo - pad, hi + pad)
}

/// An axis tick as a reader writes it: no trailing zeros ("200", "0.5", "0.025", "-1.5"), and
/// whole thousands from 10 000 up in k ("50 k", "400 k": training steps).
fn tick(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let r = v.round();
    if r.abs() >= 10_000.0 && (v - r).abs() < 1e-9 * v.abs() && r % 1000.0 == 0.0 {
        return format!("{} k", r / 1000.0);
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// The corner of the plot where the legend hides the fewest points: the one whose box (the
/// outer 35 % of the width, 45 % of the height) holds the fewest (lower left on ties).
fn legend_corner(series: &[Series], xs: (f64, f64), ys: (f64, f64)) -> SeriesLabelPosition {
    let mut counts = [0usize; 4];
    for p in series.iter().flat_map(|s| s.points.iter()) {
        let u = (p.0 - xs.0) / (xs.1 - xs.0);
        let v = (p.1 - ys.0) / (ys.1 - ys.0);
        let (left, right, low, high) = (u <= 0.35, u >= 0.65, v <= 0.45, v >= 0.55);
        for (k, inside) in [left && low, right && low, left && high, right && high]
            .into_iter()
            .enumerate()
        {
            counts[k] += usize::from(inside);
        }
    }
    let best = (0..4).min_by_key(|&k| (counts[k], k)).unwrap_or(0);
    [
        SeriesLabelPosition::LowerLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::UpperRight,
    ][best]
        .clone()
}

fn tmp_path(path: &Path) -> std::path::PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp{}.png", std::process::id()))
}

fn finish(tmp: &Path, path: &Path) -> anyhow::Result<()> {
    std::fs::rename(tmp, path).with_context(|| format!("{}: cannot write", path.display()))
}

/// Draws `series` as lines with markers (and vertical error bars where err > 0), with `lines`
/// false as markers only (a scatter, e.g. a Pareto front), into the PNG `path`.
pub fn xy_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    lines: bool,
) -> anyhow::Result<()> {
    register_font();
    let tmp = tmp_path(path);
    {
        let root = BitMapBackend::new(&tmp, (900, 600)).into_drawing_area();
        let err = |e: &dyn std::fmt::Display| anyhow!("{}: drawing: {e}", path.display());
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let ys = series
            .iter()
            .flat_map(|s| s.points.iter().flat_map(|p| [p.1 - p.2, p.1 + p.2]));
        let (x0, x1) = range(xs);
        let (y0, y1) = range(ys);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 24))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(("sans-serif", 15))
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .draw()
            .map_err(|e| err(&e))?;
        for (k, s) in series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0, p.1)).collect();
            if lines {
                chart
                    .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                    .map_err(|e| err(&e))?;
            }
            chart
                .draw_series(
                    s.points
                        .iter()
                        .filter(|p| p.2 > 0.0)
                        .map(|p| ErrorBar::new_vertical(p.0, p.1 - p.2, p.1, p.1 + p.2, color, 8)),
                )
                .map_err(|e| err(&e))?;
            // Markers for sparse series only; a long trace reads better as a plain line.
            let marker = if lines && pts.len() > 60 { 0 } else { 4 };
            let drawn = chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, marker, color.filled())))
                .map_err(|e| err(&e))?
                .label(s.name.as_str());
            // A line series' key is a short line; a scatter's, its marker.
            if lines {
                drawn.legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            } else {
                drawn.legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(legend_corner(series, (x0, x1), (y0, y1)))
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    finish(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_read_as_written_by_hand() {
        for (v, t) in [
            (0.0, "0"),
            (-0.0, "0"),
            (200.0, "200"),
            (-150.0, "-150"),
            (0.5, "0.5"),
            (0.025, "0.025"),
            (50_000.0, "50 k"),
            (400_000.0, "400 k"),
            (2_000_000.0, "2000 k"),
            (12_345.0, "12345"),
            (0.000_01, "0"),
        ] {
            assert_eq!(tick(v), t, "{v}");
        }
    }

    #[test]
    fn the_legend_goes_where_the_curves_are_not() {
        let rising = Series {
            name: "a".into(),
            points: (0..=10)
                .map(|i| (f64::from(i), f64::from(i), 0.0))
                .collect(),
        };
        // A rising diagonal leaves the lower right and the upper left empty: lower right
        // comes first among the two.
        assert!(matches!(
            legend_corner(&[rising], (0.0, 10.0), (0.0, 10.0)),
            SeriesLabelPosition::LowerRight
        ));
        let falling = Series {
            name: "b".into(),
            points: (0..=10)
                .map(|i| (f64::from(i), f64::from(10 - i), 0.0))
                .collect(),
        };
        assert!(matches!(
            legend_corner(&[falling], (0.0, 10.0), (0.0, 10.0)),
            SeriesLabelPosition::LowerLeft
        ));
    }

    #[test]
    fn writes_a_png() {
        let dir = std::env::temp_dir().join(format!("radar-fig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let p = dir.join("f.png");
        let s = vec![
            Series {
                name: "ppo".into(),
                points: vec![(0.0, 1.0, 0.1), (0.1, 0.5, 0.2)],
            },
            Series {
                name: "flat".into(),
                points: vec![(0.0, 2.0, 0.0)],
            },
        ];
        xy_chart(&p, "t", "x", "y", &s, true).expect("drawn");
        let bytes = std::fs::read(&p).expect("png");
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 5_000, "has content: {}", bytes.len());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
