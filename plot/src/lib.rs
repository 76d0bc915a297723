//! exo-plot: a small PNG plotting helper on `plotters` (bitmap backend),
//! shared by `exo-run` (Optimal Planning figures) and `exo-opt` (artifact
//! figures).
//!
//! A figure is a stack of [`Panel`]s, each a list of [`Series`]. Text is
//! rendered with `ab_glyph` from the DejaVu Sans font embedded by the
//! `dejavu` crate, so no system font is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;
/// The color type of [`Series`] (re-exported from `plotters`).
pub use plotters::style::RGBColor;

/// Colors used by the figures.
pub mod colors {
    use plotters::style::RGBColor;
    /// Target quantities.
    pub const BLUE: RGBColor = RGBColor(31, 119, 180);
    /// Feasible sets.
    pub const GREEN: RGBColor = RGBColor(44, 160, 44);
    /// Optimal quantities.
    pub const BLACK: RGBColor = RGBColor(0, 0, 0);
    /// CoP.
    pub const ORANGE: RGBColor = RGBColor(255, 127, 14);
    /// CoM.
    pub const RED: RGBColor = RGBColor(214, 39, 40);
    /// Bounds.
    pub const GREY: RGBColor = RGBColor(110, 110, 110);
    /// DCM.
    pub const PURPLE: RGBColor = RGBColor(148, 103, 189);
    /// Extra series.
    pub const BROWN: RGBColor = RGBColor(140, 86, 75);
    /// Extra series.
    pub const PINK: RGBColor = RGBColor(227, 119, 194);
    /// Extra series.
    pub const OLIVE: RGBColor = RGBColor(188, 189, 34);
    /// Extra series.
    pub const CYAN: RGBColor = RGBColor(23, 190, 207);

    /// A qualitative palette (matplotlib's tab10 order) for many series.
    pub const PALETTE: [RGBColor; 10] = [BLUE, ORANGE, GREEN, RED, PURPLE, BROWN, PINK, GREY, OLIVE, CYAN];
}

/// One data series of a panel.
#[derive(Clone, Debug)]
pub enum Series {
    /// A polyline.
    Line {
        /// Legend label.
        label: String,
        /// Points.
        points: Vec<(f64, f64)>,
        /// Color.
        color: RGBColor,
        /// Dashed when true.
        dashed: bool,
    },
    /// Vertical segments `(x, y_lo, y_hi)` (feasible sets).
    VSegments {
        /// Legend label.
        label: String,
        /// Segments.
        segments: Vec<(f64, f64, f64)>,
        /// Color.
        color: RGBColor,
    },
    /// A horizontal line over the whole x range.
    HLine {
        /// Legend label (empty: none).
        label: String,
        /// Ordinate.
        y: f64,
        /// Color.
        color: RGBColor,
    },
    /// A vertical dashed line over the whole y range (e.g. a domain
    /// boundary); its abscissa is part of the data range.
    VLine {
        /// Legend label (empty: none).
        label: String,
        /// Abscissa.
        x: f64,
        /// Color.
        color: RGBColor,
    },
    /// A closed polygon: a translucent fill and its outline (e.g. a support
    /// polygon).
    Polygon {
        /// Legend label (empty: none).
        label: String,
        /// Vertices, in order; the last is joined to the first.
        vertices: Vec<(f64, f64)>,
        /// Color.
        color: RGBColor,
    },
    /// Small filled circles.
    Points {
        /// Legend label (empty: none).
        label: String,
        /// Points.
        points: Vec<(f64, f64)>,
        /// Color.
        color: RGBColor,
    },
    /// Filled rectangles `[x.0, x.1] × [y.0, y.1]`, each with its own color and an optional
    /// text at its centre (a heatmap's cells); no legend entry.
    Cells {
        /// The cells.
        cells: Vec<Cell>,
    },
    /// Draws nothing: enlarges the data range to contain the box
    /// `[x.0, x.1] × [y.0, y.1]` (e.g. for an equal-aspect chart).
    Extent {
        /// x range.
        x: (f64, f64),
        /// y range.
        y: (f64, f64),
    },
}

/// One cell of [`Series::Cells`].
#[derive(Clone, Debug)]
pub struct Cell {
    /// x range.
    pub x: (f64, f64),
    /// y range.
    pub y: (f64, f64),
    /// Fill color.
    pub color: RGBColor,
    /// Text drawn at the centre (empty: none).
    pub text: String,
}

/// The color of `value` ∈ [0, 1] on a red → yellow → green scale (a success rate).
pub fn rate_color(value: f64) -> RGBColor {
    let v = if value.is_finite() { value.clamp(0.0, 1.0) } else { 0.0 };
    let lerp = |a: u8, b: u8, f: f64| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (red, yellow, green) = ((215u8, 48u8, 39u8), (254u8, 224u8, 139u8), (26u8, 152u8, 80u8));
    let (a, b, f) = if v < 0.5 { (red, yellow, 2.0 * v) } else { (yellow, green, 2.0 * v - 1.0) };
    RGBColor(lerp(a.0, b.0, f), lerp(a.1, b.1, f), lerp(a.2, b.2, f))
}

/// One panel (chart) of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Caption.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// Fixed y range; computed from the data when `None`.
    pub y_range: Option<(f64, f64)>,
    /// Series.
    pub series: Vec<Series>,
}

fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Failure here would only lose text; plotting still reports errors.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

fn data_range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let mut see = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    };
    for s in &panel.series {
        match s {
            Series::Line { points, .. } => points.iter().for_each(|&(x, y)| see(x, y)),
            Series::VSegments { segments, .. } => segments.iter().for_each(|&(x, a, b)| {
                see(x, a);
                see(x, b);
            }),
            Series::Polygon { vertices: points, .. } | Series::Points { points, .. } => {
                points.iter().for_each(|&(x, y)| see(x, y))
            }
            Series::Extent { x, y } => {
                see(x.0, y.0);
                see(x.1, y.1);
            }
            Series::Cells { cells } => cells.iter().for_each(|c| {
                see(c.x.0, c.y.0);
                see(c.x.1, c.y.1);
            }),
            Series::HLine { .. } | Series::VLine { .. } => {}
        }
    }
    for s in &panel.series {
        if let Series::HLine { y, .. } = s
            && y.is_finite()
        {
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
        if let Series::VLine { x, .. } = s
            && x.is_finite()
        {
            x0 = x0.min(*x);
            x1 = x1.max(*x);
        }
    }
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = 0.05 * (y1 - y0).max(1e-9);
    ((x0, x1), (y0 - pad, y1 + pad))
}

/// An [`Series::Extent`] that widens the data box of `series` to the
/// width/height ratio `ratio`, with a 5 % margin (equal scales on both axes
/// for a plot of that ratio).
pub fn equal_aspect(series: &[Series], ratio: f64) -> Series {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        let pts: &[(f64, f64)] = match s {
            Series::Line { points, .. } | Series::Points { points, .. } => points,
            Series::Polygon { vertices, .. } => vertices,
            _ => &[],
        };
        for &(x, y) in pts.iter().filter(|(x, y)| x.is_finite() && y.is_finite()) {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
    }
    if !x0.is_finite() {
        return Series::Extent { x: (0.0, 1.0), y: (0.0, 1.0) };
    }
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let w = (x1 - x0).max((y1 - y0) * ratio).max(1e-3) * 1.05;
    let h = w / ratio;
    Series::Extent { x: (cx - 0.5 * w, cx + 0.5 * w), y: (cy - 0.5 * h, cy + 0.5 * h) }
}

/// Writes the panels stacked vertically into a PNG of `width × height`.
pub fn write_png(path: &Path, panels: &[Panel], width: u32, height: u32) -> Result<()> {
    write_png_grid(path, panels, 1, width, height)
}

/// [`write_png`] with the panels laid out in `columns` columns (row by row).
pub fn write_png_grid(path: &Path, panels: &[Panel], columns: usize, width: u32, height: u32) -> Result<()> {
    register_fonts();
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let columns = columns.clamp(1, panels.len().max(1));
    let areas = root.split_evenly((panels.len().max(1).div_ceil(columns), columns));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let ((x0, x1), (dy0, dy1)) = data_range(panel);
        let (y0, y1) = panel.y_range.unwrap_or((dy0, dy1));
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 13))
            .draw()?;
        for s in &panel.series {
            match s {
                Series::Line { label, points, color, dashed } => {
                    let c = *color;
                    let style = c.stroke_width(2);
                    let pts = points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite());
                    let anno = if *dashed {
                        chart.draw_series(DashedLineSeries::new(pts, 6, 4, style))?
                    } else {
                        chart.draw_series(LineSeries::new(pts, style))?
                    };
                    if !label.is_empty() {
                        anno.label(label.as_str())
                            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
                    }
                }
                Series::VSegments { label, segments, color } => {
                    let c = *color;
                    let anno = chart.draw_series(
                        segments.iter().filter(|s| s.1.is_finite() && s.2.is_finite()).map(|&(x, a, b)| {
                            PathElement::new(
                                vec![(x, a.clamp(y0, y1)), (x, b.clamp(y0, y1))],
                                c.mix(0.45).stroke_width(2),
                            )
                        }),
                    )?;
                    if !label.is_empty() {
                        anno.label(label.as_str())
                            .legend(move |(x, y)| Rectangle::new([(x, y - 4), (x + 18, y + 4)], c.mix(0.45).filled()));
                    }
                }
                Series::HLine { label, y, color } => {
                    let c = *color;
                    let anno = chart.draw_series(LineSeries::new([(x0, *y), (x1, *y)], c.stroke_width(1)))?;
                    if !label.is_empty() {
                        anno.label(label.as_str())
                            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(1)));
                    }
                }
                Series::VLine { label, x, color } => {
                    let c = *color;
                    let anno =
                        chart.draw_series(DashedLineSeries::new([(*x, y0), (*x, y1)], 4, 4, c.stroke_width(1)))?;
                    if !label.is_empty() {
                        anno.label(label.as_str())
                            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(1)));
                    }
                }
                Series::Polygon { label, vertices, color } => {
                    let c = *color;
                    let pts: Vec<(f64, f64)> =
                        vertices.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
                    let mut outline = pts.clone();
                    outline.extend(pts.first().copied());
                    chart.draw_series(std::iter::once(Polygon::new(pts, c.mix(0.15).filled())))?;
                    let anno = chart.draw_series(LineSeries::new(outline, c.stroke_width(1)))?;
                    if !label.is_empty() {
                        anno.label(label.as_str())
                            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], c.mix(0.3).filled()));
                    }
                }
                Series::Points { label, points, color } => {
                    let c = *color;
                    let pts = points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite());
                    let anno = chart.draw_series(pts.map(|p| Circle::new(p, 3, c.filled())))?;
                    if !label.is_empty() {
                        anno.label(label.as_str()).legend(move |(x, y)| Circle::new((x + 9, y), 3, c.filled()));
                    }
                }
                Series::Cells { cells } => {
                    let finite = |c: &&Cell| [c.x.0, c.x.1, c.y.0, c.y.1].iter().all(|v| v.is_finite());
                    chart.draw_series(
                        cells
                            .iter()
                            .filter(finite)
                            .map(|c| Rectangle::new([(c.x.0, c.y.0), (c.x.1, c.y.1)], c.color.filled())),
                    )?;
                    chart.draw_series(cells.iter().filter(finite).filter(|c| !c.text.is_empty()).map(|c| {
                        Text::new(
                            c.text.clone(),
                            (0.5 * (c.x.0 + c.x.1), 0.5 * (c.y.0 + c.y.1)),
                            ("sans-serif", 11).into_font().color(&BLACK).pos(plotters::style::text_anchor::Pos::new(
                                plotters::style::text_anchor::HPos::Center,
                                plotters::style::text_anchor::VPos::Center,
                            )),
                        )
                    }))?;
                }
                Series::Extent { .. } => {}
            }
        }
        let labelled = panel.series.iter().any(|s| match s {
            Series::Line { label, .. }
            | Series::VSegments { label, .. }
            | Series::HLine { label, .. }
            | Series::VLine { label, .. }
            | Series::Polygon { label, .. }
            | Series::Points { label, .. } => !label.is_empty(),
            Series::Cells { .. } | Series::Extent { .. } => false,
        });
        if !labelled {
            continue;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()?;
    }
    root.present().with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// [`write_png`], atomically: the figure is rendered into a temporary file in
/// the directory of `path` (named `.<file>.<pid>.<n>.tmp.png`), then renamed
/// onto `path`. On error `path` is untouched and the temporary file removed.
pub fn write_png_atomic(path: &Path, panels: &[Panel], width: u32, height: u32) -> Result<()> {
    write_png_atomic_grid(path, panels, 1, width, height)
}

/// [`write_png_grid`], atomically as [`write_png_atomic`].
pub fn write_png_atomic_grid(path: &Path, panels: &[Panel], columns: usize, width: u32, height: u32) -> Result<()> {
    let tmp = temp_path(path)?;
    let result = write_png_grid(&tmp, panels, columns, width, height).and_then(|()| {
        std::fs::rename(&tmp, path).with_context(|| format!("renaming the figure onto {}", path.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn temp_path(path: &Path) -> Result<PathBuf> {
    let name = path.file_name().with_context(|| format!("{}: the path names no file", path.display()))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut tmp = std::ffi::OsString::from(".");
    tmp.push(name);
    tmp.push(format!(".{}.{n}.tmp.png", std::process::id()));
    Ok(dir.join(tmp))
}
