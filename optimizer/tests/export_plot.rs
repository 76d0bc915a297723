//! `exo-opt export` and `exo-opt plot` on synthetic artifacts: the CSV
//! tables of `docs/export.md` and the PNG figures.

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
