//! `exo-opt plot`: PNG figures of an artifact (through `exo-plot`).
//!
//! | file | what | thesis |
//! |---|---|---|
//! | `com_cop_dcm_xy.png` | CoM c (2.7), CoP p (2.9), DCM ξ (2.8) in the horizontal plane, with the support polygon of each domain | Figures 2.4, 2.7 |
//! | `com_cop_dcm_time.png` | their x and y over time, domain boundaries marked, support polygon bounds | Figures 2.4, 2.7 |
//! | `swing_foot.png` | the swing-foot sole in the XZ plane at several instants of each single-support domain, lumped with the neighbouring domains where that foot rolls on an edge (foot-rolling: CD-CS-CD) | Figure 2.6 |
//! | `joints.png` | actuated joint angles over time, one panel per leg | (2.1) |
//! | `torques.png` | actuated joint torques τ (2.6) over time, one panel per leg | (2.6) |
//!
//! Curves are drawn from the collocation's own interpolation
//! ([`Artifact::sample_into`]), at 1 ms (coarser for trajectories longer
//! than 4 s, so that a curve has at most 4000 points).
//!
//! The sole poses of `swing_foot.png` come from forward kinematics (thesis
//! (2.5)) of the URDF embedded in the artifact, loaded with a floating base;
//! the sole length from a `[feet.<name>] frame = "…", length = …` table of the
//! embedded problem TOML, or, without one, a 0.3 m segment along the frame's
//! x axis (said in the legend).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use exo_model::artifact::{Artifact, ContactKind, Sample};
use exo_model::{BaseKind, Data, Model, forward_kinematics, frame_placement, parse_urdf};
use exo_plot::{Panel, RGBColor, Series, colors, write_png_atomic};
use thiserror::Error;

/// Figure width (px).
const WIDTH: u32 = 1200;
/// Sole length drawn when the problem gives none (m).
pub const DEFAULT_SOLE_LENGTH: f64 = 0.3;
/// Sole poses drawn per single-support domain.
const SOLE_INSTANTS: usize = 7;
/// Single-support panels drawn in `swing_foot.png` at most.
const MAX_SWING_PANELS: usize = 8;

/// Why the figures could not be drawn; every variant names the file or
/// directory.
#[derive(Debug, Error)]
pub enum PlotError {
    #[error("{path}: cannot create the output directory: {source}")]
    CreateDir { path: String, source: std::io::Error },
    #[error("{path}: cannot draw the figure: {message}")]
    Draw { path: String, message: String },
    #[error("{path}: cannot use the model URDF embedded in the artifact: {message}")]
    Model { path: String, message: String },
}

/// Writes the five figures of the module docs into `dir` (created if
/// missing), each atomically, and returns their paths. The embedded model is
/// checked first: on [`PlotError::Model`] nothing is written.
pub fn plot_artifact(artifact: &Artifact, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let swing_path = dir.join("swing_foot.png");
    let kin = SoleKinematics::new(artifact)
        .map_err(|message| PlotError::Model { path: swing_path.display().to_string(), message })?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::CreateDir { path: dir.display().to_string(), source })?;
    let samples = samples(artifact);
    let figures: Vec<(&str, Vec<Panel>, u32)> = vec![
        ("com_cop_dcm_xy.png", vec![xy_panel(artifact, &samples)], 850),
        ("com_cop_dcm_time.png", time_panels(artifact, &samples), 900),
        ("swing_foot.png", swing_panels(artifact, &kin), 0),
        ("joints.png", per_leg_panels(artifact, &samples, Quantity::Angle), 0),
        ("torques.png", per_leg_panels(artifact, &samples, Quantity::Torque), 0),
    ];
    let mut written = Vec::new();
    for (name, panels, height) in figures {
        let path = dir.join(name);
        let height = if height == 0 { (380 * panels.len() as u32).clamp(450, 3200) } else { height };
        write_png_atomic(&path, &panels, WIDTH, height)
            .map_err(|e| PlotError::Draw { path: path.display().to_string(), message: format!("{e:#}") })?;
        written.push(path);
    }
    Ok(written)
}

/// Samples at 1 ms (at most 4000 intervals), T included.
fn samples(artifact: &Artifact) -> Vec<Sample> {
    let end = artifact.duration();
    let n = ((end / 1e-3).ceil() as usize).clamp(1, 4000);
    let mut s = Sample::for_artifact(artifact);
    (0..=n)
        .map(|i| {
            artifact.sample_into(end * i as f64 / n as f64, &mut s);
            s.clone()
        })
        .collect()
}

fn line(label: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Series {
    Series::Line { label: label.into(), points, color, dashed: false }
}

/// Domain boundaries (not 0, not T) as dashed vertical lines.
fn boundaries(artifact: &Artifact) -> Vec<Series> {
    artifact
        .domains
        .iter()
        .skip(1)
        .enumerate()
        .map(|(i, d)| Series::VLine {
            label: if i == 0 { "domain boundary".into() } else { String::new() },
            x: d.t_start,
            color: colors::GREY,
        })
        .collect()
}

/// The domain names in order, for titles (abridged past 10 domains).
/// The thesis figure of the CoM, CoP and DCM of this kind of gait: 2.7 for
/// a foot-rolling gait (edge contacts), 2.4 for a flat-foot one.
fn com_figure(artifact: &Artifact) -> &'static str {
    let rolling = artifact.domains.iter().flat_map(|d| &d.contacts).any(|c| c.kind != ContactKind::Flat);
    if rolling { "Fig. 2.7" } else { "Fig. 2.4" }
}

fn domain_list(artifact: &Artifact) -> String {
    let names: Vec<&str> = artifact.domains.iter().map(|d| d.name.as_str()).collect();
    if names.len() <= 10 {
        names.join(" → ")
    } else {
        format!("{} → … → {} ({} domains)", names[..3].join(" → "), names[names.len() - 1], names.len())
    }
}

/// CoM, CoP and DCM in the horizontal plane with the support polygons of the
/// domains (thesis Figure 2.4), at equal scales on both axes.
fn xy_panel(artifact: &Artifact, samples: &[Sample]) -> Panel {
    let mut series = Vec::new();
    let label_each = artifact.domains.len() <= 8;
    for (j, d) in artifact.domains.iter().enumerate() {
        let color = colors::PALETTE[(j + 2) % colors::PALETTE.len()];
        let label = if label_each {
            format!("support polygon {}", d.name)
        } else if j == 0 {
            "support polygons".into()
        } else {
            String::new()
        };
        let vertices: Vec<(f64, f64)> = d.support_polygon.iter().map(|p| (p[0], p[1])).collect();
        series.push(match vertices.len() {
            0 => continue,
            1 => Series::Points { label, points: vertices, color },
            2 => line(label, vertices, color),
            _ => Series::Polygon { label, vertices, color },
        });
    }
    series.push(line("CoM c (2.7)", samples.iter().map(|s| (s.com[0], s.com[1])).collect(), colors::RED));
    series.push(line("CoP p (2.9)", samples.iter().map(|s| (s.cop[0], s.cop[1])).collect(), colors::ORANGE));
    series.push(Series::Line {
        label: "DCM ξ (2.8)".into(),
        points: samples.iter().map(|s| (s.dcm[0], s.dcm[1])).collect(),
        color: colors::PURPLE,
        dashed: true,
    });
    // Equal scales: the chart area is about 1120 × 700 px.
    series.push(exo_plot::equal_aspect(&series, 1120.0 / 700.0));
    Panel {
        title: format!(
            "CoM, CoP and DCM in the horizontal plane (thesis {}): {}",
            com_figure(artifact),
            artifact.header.problem_name
        ),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        y_range: None,
        series,
    }
}

/// x and y of the CoM, CoP and DCM over time, with domain boundaries and the
/// support polygon's bounds along the axis (thesis Figure 2.4).
fn time_panels(artifact: &Artifact, samples: &[Sample]) -> Vec<Panel> {
    (0..2)
        .map(|axis| {
            let name = ["x", "y"][axis];
            let mut series = Vec::new();
            let mut first = true;
            for d in &artifact.domains {
                let Some(lo) = d.support_polygon.iter().map(|p| p[axis]).reduce(f64::min) else { continue };
                let hi = d.support_polygon.iter().map(|p| p[axis]).fold(lo, f64::max);
                let t = (d.t_start, d.t_start + d.duration);
                for y in [lo, hi] {
                    let label = if first { "support polygon bounds".to_string() } else { String::new() };
                    first = false;
                    series.push(Series::Line {
                        label,
                        points: vec![(t.0, y), (t.1, y)],
                        color: colors::GREY,
                        dashed: true,
                    });
                }
            }
            series.extend(boundaries(artifact));
            series.push(line(
                format!("CoM c{name} (2.7)"),
                samples.iter().map(|s| (s.t, s.com[axis])).collect(),
                colors::RED,
            ));
            series.push(line(
                format!("CoP p{name} (2.9)"),
                samples.iter().map(|s| (s.t, s.cop[axis])).collect(),
                colors::ORANGE,
            ));
            series.push(Series::Line {
                label: format!("DCM ξ{name} (2.8)"),
                points: samples.iter().map(|s| (s.t, s.dcm[axis])).collect(),
                color: colors::PURPLE,
                dashed: true,
            });
            Panel {
                title: format!(
                    "CoM, CoP and DCM along {name} (thesis {}); domains {}",
                    com_figure(artifact),
                    domain_list(artifact)
                ),
                x_label: "time (s)".into(),
                y_label: format!("{name} (m)"),
                y_range: None,
                series,
            }
        })
        .collect()
}

#[derive(Clone, Copy, PartialEq)]
enum Quantity {
    Angle,
    Torque,
}

/// The leg of a joint: the part of its name before the first `_` when it is
/// `left` or `right`, else `other`.
fn leg(name: &str) -> &str {
    match name.split('_').next() {
        Some(side @ ("left" | "right")) => side,
        _ => "other",
    }
}

/// Actuated joint angles or torques over time, one panel per leg (in order
/// of first appearance), domain boundaries marked.
fn per_leg_panels(artifact: &Artifact, samples: &[Sample], what: Quantity) -> Vec<Panel> {
    let mut groups: Vec<(&str, Vec<(usize, usize)>)> = Vec::new(); // (leg, [(tau index, v index)])
    for (i, &v) in artifact.actuated.iter().enumerate() {
        let side = leg(&artifact.joint_names[v]);
        match groups.iter_mut().find(|(s, _)| *s == side) {
            Some((_, members)) => members.push((i, v)),
            None => groups.push((side, vec![(i, v)])),
        }
    }
    if groups.is_empty() {
        return vec![Panel {
            title: "no actuated joint".into(),
            x_label: "time (s)".into(),
            y_label: String::new(),
            y_range: None,
            series: boundaries(artifact),
        }];
    }
    groups
        .into_iter()
        .map(|(side, members)| {
            let mut series = boundaries(artifact);
            for (c, &(i, v)) in members.iter().enumerate() {
                let color = colors::PALETTE[c % colors::PALETTE.len()];
                let points =
                    samples.iter().map(|s| (s.t, if what == Quantity::Angle { s.q[v] } else { s.tau[i] })).collect();
                series.push(line(artifact.joint_names[v].clone(), points, color));
            }
            let (title, y_label) = match what {
                Quantity::Angle => (format!("Joint angles q, {side} leg (thesis (2.1))"), "angle (rad)"),
                Quantity::Torque => (format!("Joint torques τ, {side} leg (thesis (2.6))"), "torque (N·m)"),
            };
            Panel { title, x_label: "time (s)".into(), y_label: y_label.into(), y_range: None, series }
        })
        .collect()
}

/// The sole lengths of a problem description: `[feet.<name>] frame = "…",
/// length = …` tables, by frame. Empty when the text does not parse or has
/// no such table.
pub fn sole_lengths(problem_toml: &str) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    let Ok(doc) = problem_toml.parse::<toml::Table>() else { return out };
    let Some(feet) = doc.get("feet").and_then(|f| f.as_table()) else { return out };
    for foot in feet.values().filter_map(|f| f.as_table()) {
        let frame = foot.get("frame").and_then(|f| f.as_str());
        let length = foot.get("length").and_then(|l| l.as_float().or_else(|| l.as_integer().map(|i| i as f64)));
        if let (Some(frame), Some(length)) = (frame, length)
            && length.is_finite()
            && length > 0.0
        {
            out.insert(frame.to_string(), length);
        }
    }
    out
}

/// The embedded model and what the swing-foot figure (and the export's
/// moment transfer, [`crate::export`]) needs of it.
pub(crate) struct SoleKinematics {
    pub(crate) model: Model,
    /// Frame id of each of `Artifact::contact_frames`.
    pub(crate) frames: Vec<usize>,
    /// Sole length of each contact frame, `None` when the problem gives none.
    pub(crate) lengths: Vec<Option<f64>>,
}

impl SoleKinematics {
    /// The embedded URDF with a floating base, checked against the
    /// artifact: same nq, nv and coordinate names, every contact frame a
    /// model frame; sole lengths from the embedded problem ([`sole_lengths`]).
    pub(crate) fn new(artifact: &Artifact) -> Result<SoleKinematics, String> {
        let mut model =
            parse_urdf(&artifact.model_urdf, "<artifact model URDF>", BaseKind::Floating).map_err(|e| e.to_string())?;
        artifact.feet(&mut model)?;
        let (nq, nv) = (artifact.header.nq, artifact.header.nv);
        if model.nq() != nq || model.nv() != nv {
            return Err(format!(
                "the model has nq = {}, nv = {}, the artifact nq = {nq}, nv = {nv}",
                model.nq(),
                model.nv()
            ));
        }
        if let Some(j) = model.joints.iter().find(|j| artifact.joint_names[j.idx] != j.name) {
            return Err(format!(
                "coordinate {} is `{}` in the model, `{}` in the artifact",
                j.idx, j.name, artifact.joint_names[j.idx]
            ));
        }
        let frames = artifact
            .contact_frames
            .iter()
            .map(|f| model.frame_id(f).ok_or_else(|| format!("the model has no frame `{f}`")))
            .collect::<Result<_, _>>()?;
        let known = sole_lengths(&artifact.problem_toml);
        let lengths = artifact.contact_frames.iter().map(|f| known.get(f).copied()).collect();
        Ok(SoleKinematics { model, frames, lengths })
    }

    /// The sole of contact frame `c` at configuration q in the XZ plane: its
    /// two ends (origin ± length/2 along the frame's x axis) and its origin.
    fn sole(&self, data: &mut Data<f64>, q: &[f64], c: usize) -> [(f64, f64); 3] {
        forward_kinematics(&self.model, data, q);
        let x = frame_placement(&self.model, data, self.frames[c]);
        let half = 0.5 * self.lengths[c].unwrap_or(DEFAULT_SOLE_LENGTH);
        let (p, r) = (x.trans.0, x.rot.0);
        let axis = [r[0][0], r[1][0], r[2][0]];
        [(p[0] - half * axis[0], p[2] - half * axis[2]), (p[0] + half * axis[0], p[2] + half * axis[2]), (p[0], p[2])]
    }
}

/// The swing-foot sole in the XZ plane at [`SOLE_INSTANTS`] instants of each
/// single-support domain, with the path of the sole frame origin and the
/// ground (thesis Figure 2.6).
/// The domains drawn for the swing of `frame` in single-support domain `j`:
/// `j` lumped with its neighbours in which that foot rolls on an edge
/// (toe-off before, heel strike after: the CD-CS-CD of thesis Fig. 2.6
/// right), as `(first, last)` domain indices.
pub fn swing_span(artifact: &Artifact, j: usize, frame: &str) -> (usize, usize) {
    let rolls = |k: usize| {
        artifact.domains[k]
            .contacts
            .iter()
            .any(|ct| ct.frame == frame && matches!(ct.kind, ContactKind::HeelEdge | ContactKind::ToeEdge))
    };
    let first = if j > 0 && rolls(j - 1) { j - 1 } else { j };
    let last = if j + 1 < artifact.domains.len() && rolls(j + 1) { j + 1 } else { j };
    (first, last)
}

fn swing_panels(artifact: &Artifact, kin: &SoleKinematics) -> Vec<Panel> {
    let mut data = Data::new(&kin.model);
    let mut s = Sample::for_artifact(artifact);
    let mut panels = Vec::new();
    let single: Vec<usize> = (0..artifact.domains.len()).filter(|&j| artifact.domains[j].contacts.len() == 1).collect();
    for &j in single.iter().take(MAX_SWING_PANELS) {
        let d = &artifact.domains[j];
        let swing = (0..artifact.contact_frames.len())
            .filter(|&c| d.contacts.iter().all(|k| k.frame != artifact.contact_frames[c]));
        for c in swing {
            let frame = &artifact.contact_frames[c];
            let (first, last) = swing_span(artifact, j, frame);
            let (t0, t1) = (artifact.domains[first].t_start, {
                let e = &artifact.domains[last];
                e.t_start + e.duration
            });
            let names = artifact.domains[first..=last].iter().map(|e| e.name.as_str()).collect::<Vec<_>>().join("-");
            let mut series = vec![Series::HLine { label: "ground z = 0".into(), y: 0.0, color: colors::BLACK }];
            let path = (0..=200)
                .map(|i| {
                    artifact.sample_into(t0 + (t1 - t0) * i as f64 / 200.0, &mut s);
                    kin.sole(&mut data, &s.q, c)[2]
                })
                .collect();
            series.push(Series::Line {
                label: format!("{frame} origin path"),
                points: path,
                color: colors::GREY,
                dashed: true,
            });
            let what = match kin.lengths[c] {
                Some(l) => format!("sole ({l} m)"),
                None => format!("{frame} x axis, {DEFAULT_SOLE_LENGTH} m (no sole length in the problem)"),
            };
            for i in 0..SOLE_INSTANTS {
                let t = t0 + (t1 - t0) * i as f64 / (SOLE_INSTANTS - 1) as f64;
                artifact.sample_into(t, &mut s);
                let [a, b, _] = kin.sole(&mut data, &s.q, c);
                let color = colors::PALETTE[i % colors::PALETTE.len()];
                series.push(line(format!("{what} at t = {t:.3} s"), vec![a, b], color));
            }
            panels.push(Panel {
                title: format!("Swing foot {frame} in {names} ({t0:.3}–{t1:.3} s), XZ plane (thesis Fig. 2.6)"),
                x_label: "x (m)".into(),
                y_label: "z (m)".into(),
                y_range: None,
                series,
            });
        }
    }
    if panels.is_empty() {
        panels.push(Panel {
            title: "Swing foot (thesis Fig. 2.6): the trajectory has no single-support domain".into(),
            x_label: "x (m)".into(),
            y_label: "z (m)".into(),
            y_range: None,
            series: vec![Series::HLine { label: "ground z = 0".into(), y: 0.0, color: colors::BLACK }],
        });
    } else if single.len() > MAX_SWING_PANELS {
        let last = panels.last_mut().expect("not empty");
        last.title.push_str(&format!(" — first {MAX_SWING_PANELS} of {} single supports shown", single.len()));
    }
    panels
}
