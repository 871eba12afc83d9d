//! The evaluation's PNG plots: a top view of the trajectories with the towers,
//! time series in stacked panels, and box plots per sub-trajectory length.
//! Drawn with plotters into an RGB buffer, encoded by `io::image`.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::io::image::write_rgb_png;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("no TrueType font for the plot labels: {0}")]
    NoFont(String),
    #[error("{file}: {reason}")]
    Draw { file: PathBuf, reason: String },
}

/// Where the label font is looked for, after `PYLONLOC_FONT`.
const FONTS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
];

/// Registers the label font once per process; plotters' pure-Rust text renderer
/// needs the bytes of one, and there is none built in.
fn font() -> Result<(), PlotError> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let from_env = std::env::var("PYLONLOC_FONT").ok();
        let paths = from_env
            .iter()
            .map(String::as_str)
            .chain(FONTS.iter().copied());
        for path in paths {
            if let Ok(bytes) = std::fs::read(path) {
                // plotters keeps the font for the life of the process.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                return plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                    .map_err(|_| format!("{path} is not a TrueType font"));
            }
        }
        Err(format!(
            "none of PYLONLOC_FONT, {} exists (install fonts-dejavu-core)",
            FONTS.join(", ")
        ))
    })
    .clone()
    .map_err(PlotError::NoFont)
}

/// One line (or set of markers) of a chart.
pub struct Series<'a> {
    pub label: &'a str,
    pub color: RGBColor,
    pub points: &'a [(f64, f64)],
}

pub const TRUTH: RGBColor = RGBColor(30, 30, 30);
pub const GPS: RGBColor = RGBColor(230, 120, 20);
pub const FUSED: RGBColor = RGBColor(30, 90, 200);
pub const FIX: RGBColor = RGBColor(40, 160, 60);
pub const TOWER: RGBColor = RGBColor(200, 30, 30);
pub const VIOLET: RGBColor = RGBColor(150, 60, 180);

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Draws into a `width` x `height` canvas and writes it to `path`.
fn canvas(
    path: &Path,
    (width, height): (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Result<(), String>,
) -> Result<(), PlotError> {
    font()?;
    let fail = |reason: String| PlotError::Draw {
        file: path.to_path_buf(),
        reason,
    };
    let mut rgb = vec![255u8; (width * height * 3) as usize];
    {
        let area = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        draw(&area).map_err(fail)?;
        area.present().map_err(|e| fail(e.to_string()))?;
    }
    write_rgb_png(path, width, height, &rgb).map_err(|e| fail(e.reason))
}

fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo > hi {
        (0.0, 1.0)
    } else if hi - lo < 1e-9 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    }
}

/// Top view (x east, y north, equal scale) of `lines` (the first one, the
/// reference, beneath the others), with `markers` drawn as dots and `towers` as
/// labelled crosses.
pub fn top_view(
    path: &Path,
    title: &str,
    lines: &[Series<'_>],
    markers: &[Series<'_>],
    towers: &[(u32, [f64; 2])],
) -> Result<(), PlotError> {
    let all = || {
        lines
            .iter()
            .chain(markers)
            .flat_map(|s| s.points.iter().copied())
            .chain(towers.iter().map(|t| (t.1[0], t.1[1])))
    };
    let (x0, x1) = span(all().map(|p| p.0));
    let (y0, y1) = span(all().map(|p| p.1));
    // Equal scale on a square canvas: both axes get the larger range.
    let half = 0.6 * (x1 - x0).max(y1 - y0);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    canvas(path, (1000, 1000), |area| {
        let e = |e: DrawingAreaErrorKind<_>| e.to_string();
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("x (east), m")
            .y_desc("y (north), m")
            .draw()
            .map_err(e)?;
        for (k, s) in lines.iter().enumerate() {
            let color = s.color;
            // The first line (the ground truth) is drawn wide and pale beneath the
            // others, so that an estimate on top of it still shows it.
            let style = if k == 0 {
                color.mix(0.35).stroke_width(7)
            } else {
                color.stroke_width(2)
            };
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), style))
                .map_err(e)?
                .label(s.label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
        }
        for s in markers {
            let color = s.color;
            chart
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 1, color.filled())))
                .map_err(e)?
                .label(s.label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
        }
        if !towers.is_empty() {
            chart
                .draw_series(towers.iter().map(|&(id, p)| {
                    EmptyElement::at((p[0], p[1]))
                        + Cross::new((0, 0), 8, TOWER.stroke_width(3))
                        + Text::new(format!("tower {id}"), (10, -18), ("sans-serif", 16))
                }))
                .map_err(e)?
                .label("tower (map)")
                .legend(|(x, y)| Cross::new((x + 10, y), 5, TOWER.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)
    })
}

/// One panel of a time-series figure.
pub struct Panel<'a> {
    pub y_label: &'a str,
    pub series: Vec<Series<'a>>,
}

/// Panels stacked vertically over a common time axis (s).
pub fn time_series(path: &Path, title: &str, panels: &[Panel<'_>]) -> Result<(), PlotError> {
    let (t0, t1) = span(
        panels
            .iter()
            .flat_map(|p| p.series.iter())
            .flat_map(|s| s.points.iter().map(|p| p.0)),
    );
    let height = 80 + 300 * panels.len().max(1) as u32;
    canvas(path, (1400, height), |area| {
        let e = |e: DrawingAreaErrorKind<_>| e.to_string();
        let area = area.titled(title, ("sans-serif", 24)).map_err(e)?;
        for (panel, sub) in panels.iter().zip(area.split_evenly((panels.len(), 1))) {
            let (y0, y1) = span(
                panel
                    .series
                    .iter()
                    .flat_map(|s| s.points.iter().map(|p| p.1)),
            );
            let pad = 0.05 * (y1 - y0);
            let mut chart = ChartBuilder::on(&sub)
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(65)
                .build_cartesian_2d(t0..t1, y0 - pad..y1 + pad)
                .map_err(e)?;
            chart
                .configure_mesh()
                .x_desc("time, s")
                .y_desc(panel.y_label)
                .draw()
                .map_err(e)?;
            for s in &panel.series {
                let color = s.color;
                chart
                    .draw_series(LineSeries::new(s.points.iter().copied(), color))
                    .map_err(e)?
                    .label(s.label)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(e)?;
        }
        Ok(())
    })
}

/// One group of box plots: a label, a colour and one sample set per category.
pub struct Boxes<'a> {
    pub label: &'a str,
    pub color: RGBColor,
    pub samples: Vec<&'a [f64]>,
}

/// Box plots (quartiles, whiskers at 1.5 IQR) side by side for each of
/// `categories`, one box per group.
pub fn box_plots(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    categories: &[String],
    groups: &[Boxes<'_>],
) -> Result<(), PlotError> {
    let (_, hi) = span(
        groups
            .iter()
            .flat_map(|g| g.samples.iter().flat_map(|s| s.iter().copied())),
    );
    canvas(path, (1200, 700), |area| {
        let e = |e: DrawingAreaErrorKind<_>| e.to_string();
        let n = categories.len().max(1) as u32;
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d((0..n - 1).into_segmented(), 0f32..(hi * 1.05) as f32)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) => {
                    categories.get(*i as usize).cloned().unwrap_or_default()
                }
                _ => String::new(),
            })
            .draw()
            .map_err(e)?;
        let width = 30u32;
        let shift =
            |k: usize| (k as f64 - (groups.len() as f64 - 1.0) / 2.0) * (width as f64 + 8.0);
        for (k, g) in groups.iter().enumerate() {
            let color = g.color;
            chart
                .draw_series(
                    g.samples
                        .iter()
                        .enumerate()
                        .filter(|(_, s)| !s.is_empty())
                        .map(|(i, s)| {
                            Boxplot::new_vertical(
                                SegmentValue::CenterOf(i as u32),
                                &Quartiles::new(s),
                            )
                            .width(width)
                            .offset(shift(k))
                            .style(color.stroke_width(2))
                        }),
                )
                .map_err(e)?
                .label(g.label)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.filled())
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(e)
    })
}

/// Lines with a marker at each point on logarithmic axes (both positive): how a
/// cost grows with size, where a straight line of slope 1 is linear growth.
pub fn log_log(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
) -> Result<(), PlotError> {
    let positive = |f: fn(&(f64, f64)) -> f64| {
        span(
            series
                .iter()
                .flat_map(|s| s.points.iter().map(f))
                .filter(|v| *v > 0.0),
        )
    };
    let (x0, x1) = positive(|p| p.0);
    let (y0, y1) = positive(|p| p.1);
    let (x0, y0) = (x0.max(1e-12), y0.max(1e-12));
    canvas(path, (1200, 750), |area| {
        let e = |e: DrawingAreaErrorKind<_>| e.to_string();
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(75)
            .build_cartesian_2d(
                (x0 / 1.3..x1 * 1.3).log_scale(),
                (y0 / 1.5..y1 * 1.5).log_scale(),
            )
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()
            .map_err(e)?;
        for s in series {
            let color = s.color;
            let points = || s.points.iter().copied().filter(|p| p.0 > 0.0 && p.1 > 0.0);
            chart
                .draw_series(LineSeries::new(points(), color.stroke_width(2)))
                .map_err(e)?
                .label(s.label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
            chart
                .draw_series(points().map(|p| Circle::new(p, 4, color.filled())))
                .map_err(e)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(e)
    })
}
