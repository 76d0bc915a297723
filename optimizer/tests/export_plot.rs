//! `exo-opt export` and `exo-opt plot` on synthetic artifacts: the CSV
//! tables of `docs/export.md` and the PNG figures; and on the committed
//! gaits (`generated/*.bin`): the contact dynamics (2.10) rebuilt from the
//! exported columns alone.

use std::path::{Path, PathBuf};

use exo_model::artifact::testing::{SyntheticSpec, synthetic};
use exo_model::artifact::{Artifact, Transcription, content_hash};
use exo_model::{BaseKind, parse_urdf};
use exo_opt::export::{self, ExportError, KNOTS_CSV, RESAMPLED_CSV, export_csv};
use exo_opt::plot::{PlotError, plot_artifact, sole_lengths};

const URDF: &str = include_str!("../../problems/atalante/atalante_patient.urdf");

const FEET_TOML: &str = r#"name = "synthetic walk"
[feet.left]
frame = "left_sole"
length = 0.30
width = 0.15

[feet.right]
frame = "right_sole"
length = 0.28
width = 0.15
"#;

/// A fresh, empty directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("exo-export-plot-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// A synthetic artifact on the reference model (floating base + 12 joints),
/// embedding its URDF and `problem_toml`: the base walks forward at
/// 0.3 m/s, the joints follow small cubics.
fn atalante(transcription: Transcription, problem_toml: &str) -> Artifact {
    let model = parse_urdf(URDF, "atalante", BaseKind::Floating).unwrap();
    let n = model.nq();
    assert_eq!(n, 18);
    let q_coeffs = (0..n)
        .map(|i| {
            let x = i as f64;
            match i {
                0 => vec![0.0, 0.3],
                1 => vec![0.0, 0.02, -0.01],
                2 => vec![0.95],
                3..6 => vec![0.0, 0.01 * (x - 4.0)],
                _ => vec![0.1 * (x * 0.7).sin(), 0.2 * (x * 1.3).cos(), -0.1, 0.02 * (x - 11.0)],
            }
        })
        .collect();
    let spec = SyntheticSpec {
        transcription,
        q_coeffs,
        n_unactuated: 6,
        model_urdf: URDF.to_string(),
        problem_toml: problem_toml.to_string(),
        ..SyntheticSpec::default()
    };
    let mut a = synthetic(&spec);
    for j in &model.joints {
        a.joint_names[j.idx] = j.name.clone();
    }
    assert_eq!(a.header.model_hash, content_hash(URDF.as_bytes()));
    a.validate().unwrap();
    a
}

/// Parses a CSV written by the exporter (no quoted cells in these tables).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.ends_with('\n'), "{}: the last line ends with a newline", path.display());
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect::<Vec<_>>();
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(String::from).collect()).collect();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len(), "{}: row {i} has {} cells", path.display(), r.len());
    }
    (header, rows)
}

/// The columns documented in docs/export.md, spelled out independently of
/// the exporter.
fn documented_columns(a: &Artifact, knots: bool) -> Vec<String> {
    let mut c = vec!["t".to_string(), "domain".to_string()];
    if knots {
        c.push("is_midpoint".into());
    }
    for p in ["q", "v", "a"] {
        for n in &a.joint_names {
            c.push(format!("{p}_{n}"));
        }
    }
    for &i in &a.actuated {
        c.push(format!("tau_{}", a.joint_names[i]));
    }
    for f in &a.contact_frames {
        for w in ["fx", "fy", "fz", "nx", "ny", "nz"] {
            c.push(format!("{w}_{f}"));
        }
    }
    for p in ["com", "com_vel", "com_acc"] {
        for x in ["x", "y", "z"] {
            c.push(format!("{p}_{x}"));
        }
    }
    c.extend(["cop_x", "cop_y", "dcm_x", "dcm_y"].map(String::from));
    c
}

fn num(cell: &str) -> f64 {
    cell.parse().unwrap_or_else(|e| panic!("`{cell}` is not a number: {e}"))
}

/// The numeric cells after the leading columns of one row, checked against
/// the expected values bit for bit; `None` = an empty cell.
fn check_row(a: &Artifact, row: &[String], lead: usize, domain: usize, want: &RowValues, what: &str) {
    let mut expected: Vec<Option<f64>> = Vec::new();
    expected.extend(want.q.iter().chain(want.v).chain(want.a).chain(want.tau).map(|&x| Some(x)));
    let contacts = &a.domains[domain].contacts;
    for f in &a.contact_frames {
        match contacts.iter().position(|c| &c.frame == f) {
            Some(i) => expected.extend(want.wrenches[i].iter().map(|&x| Some(x))),
            None => expected.extend([None; 6]),
        }
    }
    expected.extend(want.com.iter().flatten().chain(want.cop).chain(want.dcm).map(|&x| Some(x)));
    assert_eq!(row.len() - lead, expected.len(), "{what}: cell count");
    for (j, (cell, x)) in row[lead..].iter().zip(&expected).enumerate() {
        match x {
            Some(x) => assert_eq!(num(cell).to_bits(), x.to_bits(), "{what}: column {} `{cell}` ≠ {x}", lead + j),
            None => assert!(cell.is_empty(), "{what}: column {} of an inactive contact is `{cell}`", lead + j),
        }
    }
}

struct RowValues<'a> {
    q: &'a [f64],
    v: &'a [f64],
    a: &'a [f64],
    tau: &'a [f64],
    wrenches: &'a [[f64; 6]],
    com: [[f64; 3]; 3],
    cop: &'a [f64; 2],
    dcm: &'a [f64; 2],
}

#[test]
fn knot_table_has_the_documented_columns_and_every_knot() {
    for transcription in [Transcription::HermiteSimpson, Transcription::Trapezoidal] {
        let a = atalante(transcription, FEET_TOML);
        let dir = TempDir::new(&format!("knots-{transcription:?}"));
        let out = dir.path().join("csv/nested");
        let written = export_csv(&a, &out).unwrap();
        assert_eq!(written, vec![out.join(KNOTS_CSV), out.join(RESAMPLED_CSV)]);
        assert_eq!(entries(&out), vec![KNOTS_CSV.to_string(), RESAMPLED_CSV.to_string()], "no temporary file left");
        let (header, rows) = read_csv(&written[0]);
        assert_eq!(header, documented_columns(&a, true));
        assert_eq!(header, export::knot_columns(&a));
        assert_eq!(&header[3..6], ["q_base_x", "q_base_y", "q_base_z"]);
        assert_eq!(&header[6..9], ["q_base_roll", "q_base_pitch", "q_base_yaw"]);
        assert!(header.contains(&"tau_left_knee".to_string()) && header.contains(&"fz_right_sole".to_string()));
        assert_eq!(rows.len(), a.knots.len());
        let midpoints = rows.iter().filter(|r| r[2] == "1").count();
        assert_eq!(midpoints, a.knots.iter().filter(|k| k.is_midpoint).count());
        if transcription == Transcription::HermiteSimpson {
            assert!(midpoints > 0);
        }
        for (i, (row, k)) in rows.iter().zip(&a.knots).enumerate() {
            assert_eq!(num(&row[0]).to_bits(), k.t.to_bits(), "knot {i} t");
            assert_eq!(row[1], a.domains[k.domain as usize].name);
            assert_eq!(row[2], if k.is_midpoint { "1" } else { "0" });
            let want = RowValues {
                q: &k.q,
                v: &k.v,
                a: &k.a,
                tau: &k.tau,
                wrenches: &k.wrenches,
                com: [k.com, k.com_vel, k.com_acc],
                cop: &k.cop,
                dcm: &k.dcm,
            };
            check_row(&a, row, 3, k.domain as usize, &want, &format!("knot {i}"));
        }
        // Single support (D1) leaves the right sole's wrench cells empty.
        let fz_right = header.iter().position(|c| c == "fz_right_sole").unwrap();
        let d1 = rows.iter().find(|r| r[1] == "D1").unwrap();
        assert!(d1[fz_right].is_empty());
        let d0 = rows.iter().find(|r| r[1] == "D0").unwrap();
        assert!(num(&d0[fz_right]) > 0.0);
    }
}

#[test]
fn resampled_table_is_the_interpolation_every_millisecond() {
    let a = atalante(Transcription::HermiteSimpson, FEET_TOML);
    let dir = TempDir::new("resampled");
    let written = export_csv(&a, dir.path()).unwrap();
    let (header, rows) = read_csv(&written[1]);
    assert_eq!(header, documented_columns(&a, false));
    assert_eq!(header, export::resampled_columns(&a));
    // T / 1 ms + 1 rows, from 0 to T inclusive.
    let end = a.duration();
    assert_eq!(end, 2.2);
    assert_eq!(rows.len(), 2201);
    for (i, row) in rows.iter().enumerate() {
        let t = num(&row[0]);
        assert!((t - i as f64 * 1e-3).abs() < 1e-12, "row {i}: t = {t}");
        let s = a.sample(t);
        assert_eq!(s.t.to_bits(), t.to_bits());
        assert_eq!(row[1], a.domains[s.domain].name, "row {i}");
        let want = RowValues {
            q: &s.q,
            v: &s.v,
            a: &s.a,
            tau: &s.tau,
            wrenches: &s.wrenches,
            com: [s.com, s.com_vel, s.com_acc],
            cop: &s.cop,
            dcm: &s.dcm,
        };
        check_row(&a, row, 2, s.domain, &want, &format!("row {i}"));
    }
    assert_eq!(num(&rows.last().unwrap()[0]), end);
}

#[test]
fn a_duration_off_the_millisecond_grid_ends_with_t_equal_t_end() {
    // Default synthetic artifact (no usable URDF: the export does not need one).
    let a = synthetic(&SyntheticSpec { durations: vec![0.2505, 0.3], ..SyntheticSpec::default() });
    let ts = export::resample_times(&a);
    assert_eq!(ts.len(), 552, "0, 1 ms, …, 550 ms, then T = 0.5505 s");
    assert_eq!(ts[550], 0.55);
    assert_eq!(*ts.last().unwrap(), a.duration());
    let dir = TempDir::new("offgrid");
    let written = export_csv(&a, dir.path()).unwrap();
    let (_, rows) = read_csv(&written[1]);
    assert_eq!(rows.len(), 552);
    let (_, rows) = read_csv(&written[0]);
    assert_eq!(rows.len(), a.knots.len());
}

#[test]
fn numbers_round_trip() {
    for x in [0.0, -0.0, 1.0, -2.5e-7, 1e-300, f64::MIN_POSITIVE / 8.0, f64::MAX, 0.1 + 0.2, 123456789.125, 3e16] {
        let s = export::number(x);
        assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{x} → {s}");
        assert!(s.len() <= 25, "{s}");
    }
}

#[test]
fn export_into_an_unwritable_directory_is_an_error_naming_it() {
    let dir = TempDir::new("export-unwritable");
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    // A directory below a regular file cannot be created, even by root.
    let bad = file.join("csv");
    let err = export_csv(&synthetic(&SyntheticSpec::default()), &bad).unwrap_err();
    assert!(matches!(err, ExportError::Io { .. }));
    assert!(err.to_string().contains(&bad.display().to_string()), "{err}");
}

// ------------------------------------------------------------------ plots

const FIGURES: [&str; 5] =
    ["com_cop_dcm_time.png", "com_cop_dcm_xy.png", "joints.png", "swing_foot.png", "torques.png"];

/// Decodes a PNG: (width, height, RGB(A) pixels as rows of channel bytes, channels).
fn decode(path: &Path) -> (u32, u32, Vec<u8>, usize) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}: PNG signature", path.display());
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    let channels = info.color_type.samples();
    assert!(channels >= 3, "{}: {:?}", path.display(), info.color_type);
    (info.width, info.height, buf, channels)
}

/// Pixels that are neither white nor grey/black (the chart frame, grid and
/// text): pixels of a colored data series.
fn colored_pixels(pixels: &[u8], channels: usize) -> usize {
    pixels
        .chunks(channels)
        .filter(|p| {
            let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
            (r - g).abs().max((g - b).abs()).max((r - b).abs()) > 60
        })
        .count()
}

#[test]
fn plots_are_valid_non_blank_pngs() {
    let a = atalante(Transcription::HermiteSimpson, FEET_TOML);
    let dir = TempDir::new("plots");
    let out = dir.path().join("figures");
    let written = plot_artifact(&a, &out).unwrap();
    let mut names: Vec<String> = written.iter().map(|p| p.file_name().unwrap().to_string_lossy().into()).collect();
    names.sort();
    assert_eq!(names, FIGURES);
    assert_eq!(entries(&out), FIGURES, "no temporary file left");
    for path in &written {
        let (w, h, pixels, channels) = decode(path);
        assert_eq!(w, 1200, "{}", path.display());
        assert!((450..=3200).contains(&h), "{}: height {h}", path.display());
        assert_eq!(pixels.len(), (w * h) as usize * channels);
        let background = pixels.chunks(channels).filter(|p| p[..3] == [255, 255, 255]).count();
        assert!(background > pixels.len() / channels / 2, "{}: mostly white background", path.display());
        let colored = colored_pixels(&pixels, channels);
        assert!(colored > 500, "{}: only {colored} colored pixels: blank figure?", path.display());
    }
    // Two legs: two panels, of equal height.
    let (_, h_joints, _, _) = decode(&out.join("joints.png"));
    assert_eq!(h_joints, 760);
    // One panel per single-support domain (D1) and swing foot (right_sole).
    let (_, h_swing, _, _) = decode(&out.join("swing_foot.png"));
    assert_eq!(h_swing, 450);
    // Plotting again overwrites the figures in place.
    assert_eq!(plot_artifact(&a, &out).unwrap(), written);
    assert_eq!(entries(&out), FIGURES);
}

#[test]
fn plots_without_sole_lengths_and_with_a_trapezoidal_artifact() {
    let a = atalante(Transcription::Trapezoidal, "name = \"no feet table\"\n");
    let dir = TempDir::new("plots-nofeet");
    let written = plot_artifact(&a, dir.path()).unwrap();
    assert_eq!(written.len(), 5);
    let (_, _, pixels, channels) = decode(&dir.path().join("swing_foot.png"));
    assert!(colored_pixels(&pixels, channels) > 500);
}

#[test]
fn sole_lengths_come_from_the_feet_tables() {
    let l = sole_lengths(FEET_TOML);
    assert_eq!(l.len(), 2);
    assert_eq!(l["left_sole"], 0.30);
    assert_eq!(l["right_sole"], 0.28);
    assert!(sole_lengths("name = 1\n").is_empty());
    assert!(sole_lengths("not [ toml").is_empty());
    assert!(sole_lengths("[feet.left]\nframe = \"left_sole\"\n").is_empty(), "no length");
    assert_eq!(sole_lengths("[feet.left]\nframe = \"l\"\nlength = 1\n")["l"], 1.0, "integer length");
    // The reference problem has such tables.
    let flatfoot = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../problems/flatfoot.toml"));
    if let Ok(text) = flatfoot {
        assert_eq!(sole_lengths(&text).get("left_sole"), Some(&0.30));
    }
}

#[test]
fn plot_errors_name_the_file_and_do_not_panic() {
    let a = atalante(Transcription::HermiteSimpson, FEET_TOML);
    let dir = TempDir::new("plots-unwritable");
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let bad = file.join("figures");
    let err = plot_artifact(&a, &bad).unwrap_err();
    assert!(matches!(err, PlotError::CreateDir { .. }), "{err}");
    assert!(err.to_string().contains(&bad.display().to_string()), "{err}");

    // The default synthetic artifact embeds a URDF of another size: the model
    // is refused before anything is written.
    let out = dir.path().join("model");
    let err = plot_artifact(&synthetic(&SyntheticSpec::default()), &out).unwrap_err();
    assert!(matches!(err, PlotError::Model { .. }), "{err}");
    assert!(err.to_string().contains("swing_foot.png"), "{err}");
    assert!(!out.exists());

    // A contact frame the model does not have.
    let mut b = a.clone();
    b.contact_frames[1] = "nose".into();
    for d in &mut b.domains {
        for c in &mut d.contacts {
            if c.frame == "right_sole" {
                c.frame = "nose".into();
            }
        }
    }
    b.validate().unwrap();
    let err = plot_artifact(&b, &out).unwrap_err();
    assert!(err.to_string().contains("no frame `nose`"), "{err}");
}

#[test]
fn a_rolling_swing_is_drawn_with_its_toe_off_and_heel_strike() {
    use exo_opt::plot::swing_span;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let rolling = Artifact::read(root.join("generated/footrolling.bin")).unwrap();
    let names: Vec<&str> = rolling.domains.iter().map(|d| d.name.as_str()).collect();
    assert_eq!(names, ["STARTD", "STARTS", "CD", "CS", "STOPCD", "STOPS", "STOPD"]);
    // CS: the right foot leaves its toe in CD and lands on its heel in STOPCD.
    assert_eq!(swing_span(&rolling, 3, "right_sole"), (2, 4));
    // STARTS: flat lift-off from STARTD, heel strike in CD.
    assert_eq!(swing_span(&rolling, 1, "left_sole"), (1, 2));
    // STOPS: toe-off in STOPCD, flat landing in STOPD.
    assert_eq!(swing_span(&rolling, 5, "left_sole"), (4, 5));
    let flat = Artifact::read(root.join("generated/flatfoot.bin")).unwrap();
    assert_eq!(swing_span(&flat, 2, "right_sole"), (2, 2));
}

// ------------------------------------------- (2.10) rebuilt from the CSV alone

/// The exported columns of one contact frame: its name, its frame in the
/// model, and the indices of `fx_` … `nz_`.
struct FrameColumns {
    name: String,
    frame: exo_model::FrameId,
    cols: [usize; 6],
}

/// What (2.10) needs of a CSV table: the model the artifact embeds, and for
/// every model coordinate the columns of q, v, a (and τ when actuated).
struct Columns {
    model: exo_model::Model,
    q: Vec<usize>,
    v: Vec<usize>,
    a: Vec<usize>,
    /// (index in v, column of τ) of the actuated coordinates.
    tau: Vec<(usize, usize)>,
    frames: Vec<FrameColumns>,
}

impl Columns {
    /// Resolves the columns by name only: `q_<joint>`, …, `tau_<joint>` for
    /// every model joint, `fx_<frame>` … for every frame with such columns.
    fn new(urdf: &str, header: &[String]) -> Columns {
        let model = parse_urdf(urdf, "embedded", BaseKind::Floating).unwrap();
        let col = |name: &str| header.iter().position(|c| c == name).unwrap_or_else(|| panic!("no column `{name}`"));
        let nv = model.nv();
        let (mut q, mut v, mut a) = (vec![0; nv], vec![0; nv], vec![0; nv]);
        let mut tau = Vec::new();
        for j in &model.joints {
            q[j.idx] = col(&format!("q_{}", j.name));
            v[j.idx] = col(&format!("v_{}", j.name));
            a[j.idx] = col(&format!("a_{}", j.name));
            if !j.is_base {
                tau.push((j.idx, col(&format!("tau_{}", j.name))));
            }
        }
        let frames = header
            .iter()
            .filter_map(|c| c.strip_prefix("fx_"))
            .map(|name| FrameColumns {
                name: name.to_string(),
                frame: model.frame_id(name).unwrap_or_else(|| panic!("no model frame `{name}`")),
                cols: ["fx", "fy", "fz", "nx", "ny", "nz"].map(|w| col(&format!("{w}_{name}"))),
            })
            .collect();
        Columns { model, q, v, a, tau, frames }
    }

    /// M(q) a + h(q, v) − Sᵀτ − Σ_f J_f(q)ᵀ w_f (thesis (2.10)) from the
    /// cells of `row` alone, J_f the 6 × nv LocalWorldAligned Jacobian of
    /// the frame named by the columns (rows linear, then angular: the order
    /// of `fx` … `nz`); frames with empty cells are not in contact.
    /// `moments` overrides the moment cells of a frame (by index in
    /// `frames`), to show what a moment about another point would give.
    fn residual(
        &self,
        data: &mut exo_model::Data<f64>,
        row: &[String],
        moments: &dyn Fn(usize) -> Option<[f64; 3]>,
    ) -> Vec<f64> {
        let m = &self.model;
        let cells = |cols: &[usize]| cols.iter().map(|&c| num(&row[c])).collect::<Vec<f64>>();
        let (q, v, a) = (cells(&self.q), cells(&self.v), cells(&self.a));
        let mass = exo_model::crba(m, data, &q).clone();
        let h = exo_model::nonlinear_effects(m, data, &q, &v).clone();
        let mut r: Vec<f64> =
            (0..m.nv()).map(|i| (0..m.nv()).map(|j| mass[(i, j)] * a[j]).sum::<f64>() + h[i]).collect();
        for &(iv, c) in &self.tau {
            r[iv] -= num(&row[c]);
        }
        exo_model::forward_kinematics(m, data, &q);
        for (k, f) in self.frames.iter().enumerate() {
            if row[f.cols[0]].is_empty() {
                assert!(f.cols.iter().all(|&c| row[c].is_empty()), "frame {}: partly empty wrench", f.name);
                continue;
            }
            let mut w: Vec<f64> = cells(&f.cols);
            if let Some(n) = moments(k) {
                w[3..].copy_from_slice(&n);
            }
            let jac = exo_model::frame_jacobian(m, data, f.frame, exo_model::ReferenceFrame::LocalWorldAligned);
            for (i, ri) in r.iter_mut().enumerate() {
                *ri -= (0..6).map(|s| jac[(s, i)] * w[s]).sum::<f64>();
            }
        }
        r
    }
}

/// The same residual from the artifact in memory, with the transcription's
/// and `exo-opt check`'s convention: each wrench as stored, applied by RNEA
/// at the contact point's frame (the sole origin, or the heel / toe edge
/// frame the problem adds), RNEA(q, v, a, f) − Sᵀτ.
struct InMemory {
    pb: exo_opt::problem::Problem,
    data: exo_model::Data<f64>,
}

impl InMemory {
    fn new(a: &Artifact) -> InMemory {
        let pb = exo_opt::problem::Problem::from_texts(
            a.problem_toml.clone(),
            a.model_urdf.clone(),
            Path::new("problem"),
            Path::new("model"),
        )
        .unwrap();
        let data = exo_model::Data::new(&pb.model);
        InMemory { pb, data }
    }

    /// At `x` = (q, v, a, τ) of a row of `domain`, whose stored wrenches
    /// are `wrenches`.
    fn residual(&mut self, a: &Artifact, domain: usize, x: [&[f64]; 4], wrenches: &[[f64; 6]]) -> Vec<f64> {
        use exo_model::ExternalWrench;
        use exo_model::spatial::{Force, Vec3};
        let [q, v, acc, tau] = x;
        let pb = &self.pb;
        let fext: Vec<ExternalWrench<f64>> = a.domains[domain]
            .contacts
            .iter()
            .zip(wrenches)
            .map(|(c, w)| {
                let foot = pb.feet.iter().find(|f| pb.model.frames[f.frame].name == c.frame).unwrap();
                let edge = exo_opt::problem::Edge::of_kind(c.kind).unwrap();
                ExternalWrench {
                    frame: foot.edge_frame(edge),
                    wrench: Force { lin: Vec3([w[0], w[1], w[2]]), ang: Vec3([w[3], w[4], w[5]]) },
                }
            })
            .collect();
        let mut r: Vec<f64> = exo_model::rnea(&pb.model, &mut self.data, q, v, acc, &fext).iter().copied().collect();
        for (i, &iv) in a.actuated.iter().enumerate() {
            r[iv] -= tau[i];
        }
        r
    }
}

/// max |x_i|, NaN if any x_i is.
fn inf_norm(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m: f64, e| if m.is_nan() || e.is_nan() { f64::NAN } else { m.max(e.abs()) })
}

fn committed(name: &str) -> Artifact {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../generated").join(name);
    Artifact::read(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Largest |(2.10) residual| at the knots of `gait`, rebuilt from its
/// `knots.csv` alone, per domain; checks along the way that it is the
/// residual of the artifact's own wrenches at their contact points (to
/// 1e-9 N, N·m), and that flat contacts' cells are the stored numbers.
fn knot_residuals_from_csv(gait: &str) -> Vec<(String, f64)> {
    let a = committed(gait);
    let dir = TempDir::new(&format!("dyn-{gait}"));
    let written = export_csv(&a, dir.path()).unwrap();
    let (header, rows) = read_csv(&written[0]);
    assert_eq!(rows.len(), a.knots.len());
    let cols = Columns::new(&a.model_urdf, &header);
    let mut data = exo_model::Data::new(&cols.model);
    let mut mem = InMemory::new(&a);
    let mut worst: Vec<(String, f64)> = a.domains.iter().map(|d| (d.name.clone(), f64::NAN)).collect();
    let mut max_gap = 0.0f64;
    for (i, (row, k)) in rows.iter().zip(&a.knots).enumerate() {
        let d = k.domain as usize;
        assert_eq!(row[1], a.domains[d].name);
        let r = cols.residual(&mut data, row, &|_| None);
        let r_mem = mem.residual(&a, d, [&k.q, &k.v, &k.a, &k.tau], &k.wrenches);
        let gap = inf_norm(&r.iter().zip(&r_mem).map(|(x, y)| x - y).collect::<Vec<_>>());
        max_gap = max_gap.max(gap);
        assert!(gap <= 1e-9, "{gait} knot {i} ({}): the CSV's (2.10) differs from the artifact's by {gap:e}", row[1]);
        for (c, w) in a.domains[d].contacts.iter().zip(&k.wrenches) {
            let f = cols.frames.iter().find(|f| f.name == c.frame).unwrap();
            let n = if c.kind == exo_model::artifact::ContactKind::Flat { 6 } else { 3 };
            for s in 0..n {
                assert_eq!(num(&row[f.cols[s]]).to_bits(), w[s].to_bits(), "{gait} knot {i} {} cell {s}", c.frame);
            }
        }
        let e = inf_norm(&r);
        if worst[d].1.is_nan() || e > worst[d].1 {
            worst[d].1 = e;
        }
    }
    eprintln!("{gait}: max |(2.10) residual| at the knots, from knots.csv: {worst:?}; from memory: ±{max_gap:e}");
    assert!(worst.iter().all(|(_, e)| e.is_finite()), "every domain has knot rows: {worst:?}");
    worst
}

/// Bound on the (2.10) residual at the knots of the committed artifacts
/// (N, N·m). At a knot (2.10) is an NLP row, met to the solver's tolerance,
/// not exactly: measured from knots.csv (max per domain), flatfoot STARTD
/// 6.9e-7, STARTS 5.7e-6, CS 2.4e-7, STOPS 1.5e-6, STOPD 6.0e-8;
/// footrolling STARTD 1.5e-8, STARTS 1.9e-6, CD 2.4e-8, CS 5.2e-6, STOPCD
/// 2.6e-7, STOPS 6.1e-6, STOPD 3.4e-8. So 1e-6 holds in the double
/// supports only; the bound is the largest, 6.1e-6, rounded up. The exact
/// part of the check is that this residual is the artifact's own, from its
/// wrenches at their contact points, to 1e-9 (`knot_residuals_from_csv`).
/// A moment left about the edge point is off by ~10² N·m in CD and STOPCD
/// (`rolling_moments_about_the_edge_would_not_satisfy_the_dynamics`).
const KNOT_DYNAMICS_BOUND: f64 = 1e-5;

/// The bound in the double supports, flat (STARTD, STOPD) or rolling (CD,
/// STOPCD), where the measured residual is below 3e-7.
const DOUBLE_SUPPORT_BOUND: f64 = 1e-6;

#[test]
fn knots_csv_satisfies_the_dynamics_with_the_named_frames_jacobians() {
    for gait in ["flatfoot.bin", "footrolling.bin"] {
        let a = committed(gait);
        for (d, (domain, e)) in knot_residuals_from_csv(gait).into_iter().enumerate() {
            let double = a.domains[d].contacts.len() == 2;
            let bound = if double { DOUBLE_SUPPORT_BOUND } else { KNOT_DYNAMICS_BOUND };
            assert!(e <= bound, "{gait} {domain}: (2.10) residual {e:e} from knots.csv, above {bound:e}");
        }
    }
}

#[test]
fn rolling_moments_about_the_edge_would_not_satisfy_the_dynamics() {
    use exo_model::artifact::ContactKind;
    let a = committed("footrolling.bin");
    let dir = TempDir::new("dyn-edge");
    let written = export_csv(&a, dir.path()).unwrap();
    let (header, rows) = read_csv(&written[0]);
    let cols = Columns::new(&a.model_urdf, &header);
    let mut data = exo_model::Data::new(&cols.model);
    let mut rolling_rows = 0;
    for name in ["CD", "STOPCD"] {
        let d = a.domains.iter().position(|d| d.name == name).unwrap();
        let contacts = &a.domains[d].contacts;
        let kinds: Vec<ContactKind> = contacts.iter().map(|c| c.kind).collect();
        assert!(kinds.contains(&ContactKind::HeelEdge) && kinds.contains(&ContactKind::ToeEdge), "{name}: {kinds:?}");
        // Largest moment transfer over the domain's knots (a foot being
        // unloaded has f = 0, hence none), smallest wrong residual.
        let (mut shift, mut wrong) = (0.0f64, f64::INFINITY);
        for (row, k) in rows.iter().zip(&a.knots).filter(|(_, k)| k.domain as usize == d) {
            rolling_rows += 1;
            // The stored moment, about the edge point, where the CSV has it
            // about the frame origin.
            let stored = |i: usize| {
                let c = contacts.iter().position(|c| c.frame == cols.frames[i].name)?;
                let w = k.wrenches[c];
                Some([w[3], w[4], w[5]])
            };
            for (i, f) in cols.frames.iter().enumerate() {
                let n = stored(i).unwrap();
                let diff = (0..3).map(|s| (num(&row[f.cols[3 + s]]) - n[s]).abs()).fold(0.0, f64::max);
                shift = shift.max(diff);
            }
            wrong = wrong.min(inf_norm(&cols.residual(&mut data, row, &stored)));
        }
        eprintln!(
            "{name}: largest |n_frame − n_edge| {shift:.1} N·m, smallest (2.10) residual with n_edge {wrong:.1} N·m"
        );
        assert!(shift > 50.0, "{name}: the exported moments are barely moved from the edge ({shift} N·m)");
        assert!(wrong > 50.0, "{name}: edge moments would satisfy (2.10) too (residual {wrong})");
    }
    assert!(rolling_rows > 10);
}

#[test]
fn resampled_csv_moments_are_about_the_named_frames_too() {
    // Between knots (2.10) holds only up to the interpolation error, but the
    // residual from resampled_1ms.csv must be the artifact's own at the
    // sample, from its wrenches at their contact points.
    for gait in ["flatfoot.bin", "footrolling.bin"] {
        let a = committed(gait);
        let dir = TempDir::new(&format!("dyn-resampled-{gait}"));
        let written = export_csv(&a, dir.path()).unwrap();
        let (header, rows) = read_csv(&written[1]);
        let cols = Columns::new(&a.model_urdf, &header);
        let mut data = exo_model::Data::new(&cols.model);
        let mut mem = InMemory::new(&a);
        let mut max_gap = 0.0f64;
        let mut seen = std::collections::BTreeSet::new();
        for (i, row) in rows.iter().enumerate() {
            let s = a.sample(num(&row[0]));
            seen.insert(s.domain);
            let r = cols.residual(&mut data, row, &|_| None);
            let r_mem = mem.residual(&a, s.domain, [&s.q, &s.v, &s.a, &s.tau], &s.wrenches);
            let gap = inf_norm(&r.iter().zip(&r_mem).map(|(x, y)| x - y).collect::<Vec<_>>());
            assert!(gap <= 1e-9, "{gait} row {i} ({}): (2.10) from the CSV differs by {gap:e}", row[1]);
            max_gap = max_gap.max(gap);
        }
        eprintln!("{gait}: resampled (2.10) residual from the CSV = the artifact's ± {max_gap:e}");
        assert_eq!(seen.len(), a.domains.len(), "{gait}: every domain sampled");
    }
}

#[test]
fn an_edge_contact_without_a_sole_length_is_an_error_naming_it() {
    use exo_model::artifact::ContactKind;
    let mut a = atalante(Transcription::HermiteSimpson, "name = \"no feet table\"\n");
    let d = a.domains.iter().position(|d| d.contacts.len() == 2).unwrap();
    a.domains[d].contacts[1].kind = ContactKind::HeelEdge;
    let frame = a.domains[d].contacts[1].frame.clone();
    a.validate().unwrap();
    let dir = TempDir::new("edge-no-length");
    let out = dir.path().join("csv");
    let err = export_csv(&a, &out).unwrap_err();
    assert!(matches!(err, ExportError::Moments { .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains(&out.join(KNOTS_CSV).display().to_string()), "{msg}");
    assert!(msg.contains(&format!("frame = \"{frame}\"")) && msg.contains("length"), "{msg}");
    assert!(!out.exists(), "nothing written");

    // With the sole lengths it exports, and the heel moment is moved to the
    // frame origin: n + (R (−L/2, 0, 0)) × f, while flat contacts and forces
    // stay the stored numbers (`check_row` would fail on the moved cells).
    let mut b = atalante(Transcription::HermiteSimpson, FEET_TOML);
    b.domains[d].contacts[1].kind = ContactKind::HeelEdge;
    let written = export_csv(&b, &out).unwrap();
    let (header, rows) = read_csv(&written[0]);
    let model = parse_urdf(URDF, "atalante", BaseKind::Floating).unwrap();
    let mut data = exo_model::Data::new(&model);
    let fid = model.frame_id(&frame).unwrap();
    let nx = header.iter().position(|c| c == &format!("nx_{frame}")).unwrap();
    let mut moved = 0;
    for (row, k) in rows.iter().zip(&b.knots).filter(|(_, k)| k.domain as usize == d) {
        exo_model::forward_kinematics(&model, &mut data, &k.q);
        let x = exo_model::frame_placement(&model, &data, fid);
        let half = 0.28 / 2.0; // right sole length of FEET_TOML
        let arm = [-half * x.rot.0[0][0], -half * x.rot.0[1][0], -half * x.rot.0[2][0]];
        let w = k.wrenches[1];
        let cross = [arm[1] * w[2] - arm[2] * w[1], arm[2] * w[0] - arm[0] * w[2], arm[0] * w[1] - arm[1] * w[0]];
        for s in 0..3 {
            let want = w[3 + s] + cross[s];
            let got = num(&row[nx + s]);
            assert!((got - want).abs() <= 1e-12 * (1.0 + want.abs()), "{frame} n[{s}]: {got} ≠ {want}");
            if (got - w[3 + s]).abs() > 1e-3 {
                moved += 1;
            }
        }
    }
    assert!(moved > 0);
}
