//! `--plots`: the reference against the measured CoM, CoP and DCM of a run
//! (docs/run-log.md).
//!
//! | file | content |
//! |---|---|
//! | `com_time.png` | CoM c: x and y over time, reference dashed, measured solid |
//! | `cop_time.png` | CoP p: the same |
//! | `dcm_time.png` | DCM ξ: the same |
//! | `com_cop_dcm_xy.png` | the three in the horizontal plane, equal scales |

use std::path::{Path, PathBuf};

use exo_plot::{Panel, RGBColor, Series, colors, write_png_atomic};

use super::{BalanceSeries, PlanarBalance};

/// Figure width (px).
const WIDTH: u32 = 1200;
/// Points drawn per series at most (the series is decimated evenly).
const MAX_POINTS: usize = 4000;

/// Errors of [`write_balance_plots`], naming the file.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{path}: cannot create the output directory: {source}")]
    CreateDir { path: String, source: std::io::Error },
    #[error("{path}: cannot draw the figure: {message}")]
    Draw { path: String, message: String },
    #[error("{path}: no sample to plot")]
    Empty { path: String },
}

/// The file names written by [`write_balance_plots`], in order.
pub const FILES: [&str; 4] = ["com_time.png", "cop_time.png", "dcm_time.png", "com_cop_dcm_xy.png"];

#[derive(Clone, Copy)]
enum Quantity {
    Com,
    Cop,
    Dcm,
}

impl Quantity {
    fn get(self, b: &PlanarBalance) -> [f64; 2] {
        match self {
            Quantity::Com => b.com,
            Quantity::Cop => b.cop,
            Quantity::Dcm => b.dcm,
        }
    }

    fn label(self) -> &'static str {
        match self {
            Quantity::Com => "CoM c",
            Quantity::Cop => "CoP p",
            Quantity::Dcm => "DCM ξ",
        }
    }

    fn color(self) -> RGBColor {
        match self {
            Quantity::Com => colors::RED,
            Quantity::Cop => colors::ORANGE,
            Quantity::Dcm => colors::PURPLE,
        }
    }
}

/// Writes the four figures of the module docs into `dir` (created if
/// missing), each atomically, and returns their paths.
pub fn write_balance_plots(series: &BalanceSeries, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    if series.is_empty() {
        return Err(PlotError::Empty { path: dir.display().to_string() });
    }
    std::fs::create_dir_all(dir).map_err(|source| PlotError::CreateDir { path: dir.display().to_string(), source })?;
    let idx = decimated(series.len());
    let figures: [(&str, Vec<Panel>, u32); 4] = [
        (FILES[0], time_panels(series, &idx, Quantity::Com), 800),
        (FILES[1], time_panels(series, &idx, Quantity::Cop), 800),
        (FILES[2], time_panels(series, &idx, Quantity::Dcm), 800),
        (FILES[3], vec![xy_panel(series, &idx)], 850),
    ];
    let mut written = Vec::new();
    for (name, panels, height) in figures {
        let path = dir.join(name);
        write_png_atomic(&path, &panels, WIDTH, height)
            .map_err(|e| PlotError::Draw { path: path.display().to_string(), message: format!("{e:#}") })?;
        written.push(path);
    }
    Ok(written)
}

/// One single-support step of the rehabilitation controller, for the view of thesis Fig. 3.19.
#[derive(Clone, Debug, Default)]
pub struct StepSeries {
    pub step: usize,
    /// Time [s], the reference CoP p_y^TR, the reference CoM c_y^TR and the measured CoM c_y.
    pub time: Vec<f64>,
    pub reference_cop_y: Vec<f64>,
    pub reference_com_y: Vec<f64>,
    pub measured_com_y: Vec<f64>,
    /// The support polygon's y extent during the step, and the CoP box's (the polygon shrunk by
    /// the problem's `cop_margin`: the one the gait was planned in and Optimal Planning keeps).
    pub polygon_y: (f64, f64),
    pub cop_box_y: (f64, f64),
}

/// The file written by [`write_step_plot`].
pub const STEP_FILE: &str = "tr_step_y.png";

/// Thesis Fig. 3.19: the time-rescaled CoP reference p_y^TR against the support polygon, with
/// the reference and the measured CoM along y, over one step; into `dir/tr_step_y.png`.
pub fn write_step_plot(step: &StepSeries, dir: &Path) -> Result<PathBuf, PlotError> {
    if step.time.is_empty() {
        return Err(PlotError::Empty { path: dir.join(STEP_FILE).display().to_string() });
    }
    std::fs::create_dir_all(dir).map_err(|source| PlotError::CreateDir { path: dir.display().to_string(), source })?;
    let idx = decimated(step.time.len());
    let pick = |v: &[f64]| -> Vec<(f64, f64)> { idx.iter().map(|&i| (step.time[i], v[i])).collect() };
    let panel = Panel {
        title: format!(
            "step {}: CoP reference p_y against the support polygon, CoM reference and measured (y)",
            step.step
        ),
        x_label: "t (s)".into(),
        y_label: "y (m)".into(),
        y_range: None,
        series: vec![
            Series::HLine { label: "support polygon".into(), y: step.polygon_y.0, color: colors::BLACK },
            Series::HLine { label: String::new(), y: step.polygon_y.1, color: colors::BLACK },
            Series::HLine { label: "CoP box (planning polygon)".into(), y: step.cop_box_y.0, color: colors::GREY },
            Series::HLine { label: String::new(), y: step.cop_box_y.1, color: colors::GREY },
            line("reference CoP p_y (p^TR, or p^OP)".into(), pick(&step.reference_cop_y), colors::ORANGE, true),
            line("reference CoM c_y (c^TR, or c^opt)".into(), pick(&step.reference_com_y), colors::BLUE, true),
            line("measured CoM c_y".into(), pick(&step.measured_com_y), colors::RED, false),
        ],
    };
    let path = dir.join(STEP_FILE);
    write_png_atomic(&path, &[panel], WIDTH, 600)
        .map_err(|e| PlotError::Draw { path: path.display().to_string(), message: format!("{e:#}") })?;
    Ok(path)
}

/// At most [`MAX_POINTS`] indices spread evenly over `0..n`, the last included.
fn decimated(n: usize) -> Vec<usize> {
    if n <= MAX_POINTS {
        return (0..n).collect();
    }
    let mut idx: Vec<usize> = (0..MAX_POINTS).map(|k| k * (n - 1) / (MAX_POINTS - 1)).collect();
    idx.dedup();
    idx
}

fn line(label: String, points: Vec<(f64, f64)>, color: RGBColor, dashed: bool) -> Series {
    Series::Line { label, points, color, dashed }
}

/// x and y of `q` over time, reference dashed (blue) and measured solid.
fn time_panels(s: &BalanceSeries, idx: &[usize], q: Quantity) -> Vec<Panel> {
    ["x", "y"]
        .iter()
        .enumerate()
        .map(|(axis, name)| {
            let pick = |v: &[PlanarBalance]| -> Vec<(f64, f64)> {
                idx.iter().map(|&i| (s.time[i], q.get(&v[i])[axis])).collect()
            };
            Panel {
                title: format!("{} {name}: reference vs measured", q.label()),
                x_label: "t (s)".into(),
                y_label: format!("{name} (m)"),
                y_range: None,
                series: vec![
                    line(format!("reference {}", q.label()), pick(&s.reference), colors::BLUE, true),
                    line(format!("measured {}", q.label()), pick(&s.measured), q.color(), false),
                ],
            }
        })
        .collect()
}

/// The three quantities in the horizontal plane, reference dashed.
fn xy_panel(s: &BalanceSeries, idx: &[usize]) -> Panel {
    let mut series = Vec::new();
    for q in [Quantity::Com, Quantity::Cop, Quantity::Dcm] {
        for (which, v, dashed) in [("reference", &s.reference, true), ("measured", &s.measured, false)] {
            let points = idx
                .iter()
                .map(|&i| {
                    let p = q.get(&v[i]);
                    (p[0], p[1])
                })
                .collect();
            let color = if dashed { darker(q.color()) } else { q.color() };
            series.push(line(format!("{which} {}", q.label()), points, color, dashed));
        }
    }
    // Equal scales: the chart area is about 1120 × 740 px.
    series.push(exo_plot::equal_aspect(&series, 1120.0 / 740.0));
    Panel {
        title: "CoM, CoP and DCM in the horizontal plane: reference (dashed) vs measured".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        y_range: None,
        series,
    }
}

fn darker(c: RGBColor) -> RGBColor {
    RGBColor(c.0 / 2, c.1 / 2, c.2 / 2)
}

#[cfg(test)]
mod tests {
    use super::decimated;

    #[test]
    fn decimation_keeps_ends() {
        assert_eq!(decimated(3), vec![0, 1, 2]);
        let idx = decimated(100_000);
        assert!(idx.len() <= super::MAX_POINTS);
        assert_eq!((idx[0], *idx.last().unwrap()), (0, 99_999));
    }
}
