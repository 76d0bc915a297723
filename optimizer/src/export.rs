//! `exo-opt export`: the trajectory of an artifact as CSV tables.
//!
//! Two tables, documented column by column in `docs/export.md`:
//!
//! - `knots.csv`: every knot of the collocation (Hermite–Simpson midpoints
//!   included), as stored in the artifact;
//! - `resampled_1ms.csv`: the collocation's own interpolation
//!   ([`Artifact::sample_into`]) every millisecond from 0 to T inclusive, the
//!   rate of the runtime (thesis §2.2: the trajectory 𝒬 of (2.15)).
//!
//! Both carry q, v = q̇, a = q̈ (q = (x, y, z, roll, pitch, yaw, joints…),
//! thesis (2.1)–(2.2)), the actuated torques τ (2.6), the contact wrenches
//! (empty cells when a contact is not active in the row's domain), the CoM
//! c (2.7) and its derivatives, the CoP p (2.9) and the DCM ξ (2.8).
//!
//! **Contact moments.** Every exported wrench `(f, n)` of a contact frame
//! (`fx_<frame>` … `nz_<frame>`) is the force and the moment **about the
//! origin of that frame**, world axes, in every domain: with it, (2.10)
//! reads `M(q) a + h(q, v) = Sᵀτ + Σ_i J_i(q)ᵀ (f_i, n_i)` with `J_i` the
//! 6 × nv LocalWorldAligned Jacobian of the named frame (rows linear, then
//! angular). The artifact itself stores the moment of a heel or toe contact
//! (foot-rolling gait, thesis §2.2.3) about the centre of the edge
//! ([`ContactKind::point`]); the export transfers it,
//! `n_frame = n_point + (p_point − p_frame) × f`, with `p_point − p_frame =
//! R_frame · point(length)` from the forward kinematics (2.5) of the row's
//! q (the knot's, or the interpolated sample's) on the URDF embedded in the
//! artifact, and the sole length of the embedded problem's `[feet.<name>]`
//! table. Flat contacts act at the frame origin already: their cells are
//! the stored numbers, bit for bit, and an artifact without edge contacts
//! needs no model.
//!
//! Numbers are written with the shortest decimal representation that parses
//! back to the same `f64` (exponent notation outside [1e-5, 1e16)). Files are
//! written atomically (a temporary file in the same directory, renamed).

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use exo_model::artifact::{Artifact, ContactKind, Sample};
use exo_model::spatial::Vec3;
use exo_model::{Data, forward_kinematics, frame_placement};
use thiserror::Error;

use crate::plot::SoleKinematics;

/// Name of the knot table.
pub const KNOTS_CSV: &str = "knots.csv";
/// Name of the table resampled at [`RESAMPLE_PERIOD`].
pub const RESAMPLED_CSV: &str = "resampled_1ms.csv";
/// Period of the resampled table (s): the runtime's 1 kHz.
pub const RESAMPLE_PERIOD: f64 = 1e-3;

/// Why an export failed; every variant names the file or directory.
#[derive(Debug, Error)]
pub enum ExportError {
    #[error("{path}: cannot {op}: {source}")]
    Io { path: String, op: &'static str, source: std::io::Error },
    /// The moments of an edge contact cannot be taken about the contact
    /// frame origin: the embedded model or sole length is unusable. Nothing
    /// is written.
    #[error("{path}: cannot take the contact moments about the contact frame origins: {message}")]
    Moments { path: String, message: String },
}

/// Writes [`KNOTS_CSV`] and [`RESAMPLED_CSV`] into `dir` (created if
/// missing) and returns their paths. An artifact with heel or toe contacts
/// needs its embedded model and sole lengths (module docs); they are
/// checked before anything is written ([`ExportError::Moments`]).
pub fn export_csv(artifact: &Artifact, dir: &Path) -> Result<Vec<PathBuf>, ExportError> {
    let mut transfer = MomentTransfer::new(artifact)
        .map_err(|message| ExportError::Moments { path: dir.join(KNOTS_CSV).display().to_string(), message })?;
    fs::create_dir_all(dir).map_err(|source| ExportError::Io {
        path: dir.display().to_string(),
        op: "create the output directory",
        source,
    })?;
    let knots = dir.join(KNOTS_CSV);
    write_atomic(&knots, |w| write_knots(artifact, &mut transfer, w))?;
    let resampled = dir.join(RESAMPLED_CSV);
    write_atomic(&resampled, |w| write_resampled(artifact, &mut transfer, w))?;
    Ok(vec![knots, resampled])
}

/// The header of [`KNOTS_CSV`]: `t, domain, is_midpoint`, then
/// [`trajectory_columns`].
pub fn knot_columns(artifact: &Artifact) -> Vec<String> {
    let mut c: Vec<String> = ["t", "domain", "is_midpoint"].map(String::from).into();
    c.extend(trajectory_columns(artifact));
    c
}

/// The header of [`RESAMPLED_CSV`]: `t, domain`, then [`trajectory_columns`].
pub fn resampled_columns(artifact: &Artifact) -> Vec<String> {
    let mut c: Vec<String> = ["t", "domain"].map(String::from).into();
    c.extend(trajectory_columns(artifact));
    c
}

/// The columns common to both tables: `q_<name>`, `v_<name>`, `a_<name>`
/// for every coordinate (`Artifact::joint_names`; `base_x` … `base_yaw` first
/// for a floating base), `tau_<name>` for the actuated ones, per contact
/// frame `fx_<frame>`, `fy_`, `fz_`, `nx_`, `ny_`, `nz_`, then `com_x` …,
/// `com_vel_*`, `com_acc_*`, `cop_x`, `cop_y`, `dcm_x`, `dcm_y`.
pub fn trajectory_columns(artifact: &Artifact) -> Vec<String> {
    let names = &artifact.joint_names;
    let mut c = Vec::new();
    for prefix in ["q", "v", "a"] {
        c.extend(names.iter().map(|n| format!("{prefix}_{n}")));
    }
    c.extend(artifact.actuated.iter().map(|&i| format!("tau_{}", names[i])));
    for f in &artifact.contact_frames {
        c.extend(["fx", "fy", "fz", "nx", "ny", "nz"].map(|w| format!("{w}_{f}")));
    }
    for prefix in ["com", "com_vel", "com_acc"] {
        c.extend(["x", "y", "z"].map(|a| format!("{prefix}_{a}")));
    }
    c.extend(["cop_x", "cop_y", "dcm_x", "dcm_y"].map(String::from));
    c
}

/// The times of [`RESAMPLED_CSV`]: `i · 1 ms` for every `i` with
/// `i · 1 ms ≤ T` (up to 1e-9 s), then T itself when it is not on that grid.
pub fn resample_times(artifact: &Artifact) -> Vec<f64> {
    let end = artifact.duration();
    let n = ((end / RESAMPLE_PERIOD) + 1e-6).floor() as usize;
    let mut ts: Vec<f64> = (0..=n).map(|i| (i as f64 / 1000.0).min(end)).collect();
    if end - ts[n] > 1e-9 {
        ts.push(end);
    }
    ts
}

/// An edge contact: its frame in the model, and the contact point in that
/// frame ([`ContactKind::point`]).
type EdgePoint = (usize, [f64; 3]);

/// What the moment transfer of the module docs needs: for every domain
/// and contact, `None` for a flat contact (moment already about the frame
/// origin), else its [`EdgePoint`].
struct MomentTransfer {
    /// `None` when no domain has an edge contact: no model is needed.
    kin: Option<(SoleKinematics, Data<f64>)>,
    shifts: Vec<Vec<Option<EdgePoint>>>,
    buf: Vec<[f64; 6]>,
}

impl MomentTransfer {
    fn new(artifact: &Artifact) -> Result<MomentTransfer, String> {
        let flat = |d: &exo_model::artifact::Domain| d.contacts.iter().all(|c| c.kind == ContactKind::Flat);
        if artifact.domains.iter().all(flat) {
            let shifts = artifact.domains.iter().map(|d| vec![None; d.contacts.len()]).collect();
            return Ok(MomentTransfer { kin: None, shifts, buf: Vec::new() });
        }
        let kin = SoleKinematics::new(artifact).map_err(|e| format!("the artifact's embedded model URDF: {e}"))?;
        let mut shifts = Vec::with_capacity(artifact.domains.len());
        for d in &artifact.domains {
            let mut of_domain = Vec::with_capacity(d.contacts.len());
            for c in &d.contacts {
                if c.kind == ContactKind::Flat {
                    of_domain.push(None);
                    continue;
                }
                let i = artifact.contact_frames.iter().position(|f| f == &c.frame).ok_or_else(|| {
                    format!(
                        "domain `{}`: contact frame `{}` is not one of the artifact's contact frames",
                        d.name, c.frame
                    )
                })?;
                let length = kin.lengths[i].ok_or_else(|| {
                    format!(
                        "domain `{}`: the {:?} contact of `{}` acts at a sole edge, and the artifact's embedded \
                         problem has no `[feet.<name>]` table with `frame = \"{}\"` and a positive `length`",
                        d.name, c.kind, c.frame, c.frame
                    )
                })?;
                of_domain.push(Some((kin.frames[i], c.kind.point(length))));
            }
            shifts.push(of_domain);
        }
        let data = Data::new(&kin.model);
        Ok(MomentTransfer { kin: Some((kin, data)), shifts, buf: Vec::new() })
    }

    /// The wrenches of a row of `domain` at configuration `q`, each moment
    /// about its contact frame's origin: `n + (p_point − p_frame) × f`,
    /// `p_point = X_frame(q) · point` (thesis (2.5)); `wrenches` itself when
    /// every contact of the domain is flat.
    fn about_frames<'s>(&'s mut self, domain: usize, q: &[f64], wrenches: &'s [[f64; 6]]) -> &'s [[f64; 6]] {
        let shifts = &self.shifts[domain];
        let Some((kin, data)) = self.kin.as_mut().filter(|_| shifts.iter().any(Option::is_some)) else {
            return wrenches;
        };
        forward_kinematics(&kin.model, data, q);
        self.buf.clear();
        for (w, shift) in wrenches.iter().zip(shifts) {
            let mut w = *w;
            if let Some((frame, point)) = shift {
                let x = frame_placement(&kin.model, data, *frame);
                let arm = x.act_point(&Vec3(*point)) - x.trans;
                let m = arm.cross(&Vec3([w[0], w[1], w[2]]));
                for r in 0..3 {
                    w[3 + r] += m.0[r];
                }
            }
            self.buf.push(w);
        }
        &self.buf
    }
}

/// Formats a number so that it parses back bit-exactly.
pub fn number(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || (1e-5..1e16).contains(&a) { format!("{x}") } else { format!("{x:e}") }
}

/// Quotes a text cell when it holds a comma, a quote or a line break
/// (RFC 4180).
fn text(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

/// A view of one row: a knot or a sample.
struct Row<'a> {
    domain: usize,
    q: &'a [f64],
    v: &'a [f64],
    a: &'a [f64],
    tau: &'a [f64],
    wrenches: &'a [[f64; 6]],
    com: [&'a [f64; 3]; 3],
    cop: &'a [f64; 2],
    dcm: &'a [f64; 2],
}

/// Appends the [`trajectory_columns`] cells of `row` to `line`.
fn push_trajectory(artifact: &Artifact, row: &Row, line: &mut Vec<String>) {
    for x in row.q.iter().chain(row.v).chain(row.a).chain(row.tau) {
        line.push(number(*x));
    }
    let contacts = &artifact.domains[row.domain].contacts;
    for f in &artifact.contact_frames {
        match contacts.iter().position(|c| &c.frame == f) {
            Some(i) => line.extend(row.wrenches[i].iter().map(|&x| number(x))),
            None => line.extend(std::iter::repeat_n(String::new(), 6)),
        }
    }
    for x in row.com.iter().flat_map(|c| c.iter()).chain(row.cop).chain(row.dcm) {
        line.push(number(*x));
    }
}

fn write_line(w: &mut dyn Write, cells: &[String]) -> std::io::Result<()> {
    w.write_all(cells.join(",").as_bytes())?;
    w.write_all(b"\n")
}

fn write_knots(artifact: &Artifact, transfer: &mut MomentTransfer, w: &mut dyn Write) -> std::io::Result<()> {
    let header: Vec<String> = knot_columns(artifact).iter().map(|c| text(c)).collect();
    write_line(w, &header)?;
    let mut line = Vec::with_capacity(header.len());
    for k in &artifact.knots {
        line.clear();
        let domain = k.domain as usize;
        line.push(number(k.t));
        line.push(text(&artifact.domains[domain].name));
        line.push(if k.is_midpoint { "1" } else { "0" }.to_string());
        let row = Row {
            domain,
            q: &k.q,
            v: &k.v,
            a: &k.a,
            tau: &k.tau,
            wrenches: transfer.about_frames(domain, &k.q, &k.wrenches),
            com: [&k.com, &k.com_vel, &k.com_acc],
            cop: &k.cop,
            dcm: &k.dcm,
        };
        push_trajectory(artifact, &row, &mut line);
        write_line(w, &line)?;
    }
    Ok(())
}

fn write_resampled(artifact: &Artifact, transfer: &mut MomentTransfer, w: &mut dyn Write) -> std::io::Result<()> {
    let header: Vec<String> = resampled_columns(artifact).iter().map(|c| text(c)).collect();
    write_line(w, &header)?;
    let mut line = Vec::with_capacity(header.len());
    let mut s = Sample::for_artifact(artifact);
    for t in resample_times(artifact) {
        artifact.sample_into(t, &mut s);
        line.clear();
        line.push(number(s.t));
        line.push(text(&artifact.domains[s.domain].name));
        let row = Row {
            domain: s.domain,
            q: &s.q,
            v: &s.v,
            a: &s.a,
            tau: &s.tau,
            wrenches: transfer.about_frames(s.domain, &s.q, &s.wrenches),
            com: [&s.com, &s.com_vel, &s.com_acc],
            cop: &s.cop,
            dcm: &s.dcm,
        };
        push_trajectory(artifact, &row, &mut line);
        write_line(w, &line)?;
    }
    Ok(())
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes through `fill` into a temporary file next to `path`, fsyncs it and
/// renames it onto `path`; the temporary file is removed on any error.
fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<(), ExportError> {
    let err = |op, source| ExportError::Io { path: path.display().to_string(), op, source };
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()));
    let file = fs::File::create(&tmp).map_err(|e| err("create a temporary file in the output directory", e))?;
    let result = (|| {
        let mut w = BufWriter::new(file);
        fill(&mut w).map_err(|e| err("write", e))?;
        let file = w.into_inner().map_err(|e| err("write", e.into_error()))?;
        file.sync_all().map_err(|e| err("fsync", e))?;
        drop(file);
        fs::rename(&tmp, path).map_err(|e| err("rename the temporary file onto the target", e))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}
