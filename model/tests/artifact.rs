//! The trajectory artifact: round trip, interpolation, rejection of bad
//! files, atomic writes.

use std::path::{Path, PathBuf};

use exo_model::artifact::testing::{SyntheticSpec, poly, synthetic};
use exo_model::artifact::{
    Artifact, ArtifactError, FORMAT_MAJOR, FORMAT_MINOR, FORMAT_OLDEST_MINOR, Transcription, content_hash, format, hex,
};

/// A fresh, empty directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("exo-artifact-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
    fn path(&self) -> &Path {
        &self.0
    }
    fn entries(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn hs() -> Artifact {
    synthetic(&SyntheticSpec::default())
}

fn with_coeffs(transcription: Transcription, q_coeffs: Vec<Vec<f64>>) -> (SyntheticSpec, Artifact) {
    let spec = SyntheticSpec { transcription, q_coeffs, ..SyntheticSpec::default() };
    let a = synthetic(&spec);
    (spec, a)
}

/// A small artifact for the byte-by-byte loops.
fn small() -> Artifact {
    synthetic(&SyntheticSpec {
        q_coeffs: vec![vec![0.0, 1.0], vec![1.0, 0.0, 0.5], vec![0.2, -0.1, 0.0, 0.3]],
        n_unactuated: 1,
        durations: vec![0.4, 0.6],
        segments_per_domain: 1,
        ..SyntheticSpec::default()
    })
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn assert_vec_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(close(*g, *w, tol), "{what}[{i}]: got {g}, want {w} (diff {:e})", g - w);
    }
}

/// Sample times: a dense grid plus every knot time.
fn times(a: &Artifact) -> Vec<f64> {
    let t_end = a.duration();
    let mut ts: Vec<f64> = (0..=997).map(|i| t_end * i as f64 / 997.0).collect();
    ts.extend(a.knots.iter().map(|k| k.t));
    ts
}

#[test]
fn round_trip_is_bit_exact() {
    let dir = TempDir::new("roundtrip");
    for transcription in [Transcription::HermiteSimpson, Transcription::Trapezoidal] {
        let spec = SyntheticSpec { transcription, ..SyntheticSpec::default() };
        let mut original = synthetic(&spec);
        // Values whose bits matter: negative zero, subnormal, extremes.
        original.knots[1].q[0] = -0.0;
        original.knots[1].v[0] = f64::MIN_POSITIVE / 4.0;
        original.knots[2].a[1] = f64::MAX;
        original.header.objective = std::f64::consts::PI;
        let path = dir.path().join("traj.exotraj");
        original.write(&path).unwrap();
        let read = Artifact::read(&path).unwrap();
        assert_eq!(read, original);
        assert_eq!(read.knots[1].q[0].to_bits(), (-0.0f64).to_bits());
        for (r, o) in read.knots.iter().zip(&original.knots) {
            for (x, y) in
                r.q.iter().chain(&r.v).chain(&r.a).chain(&r.tau).zip(o.q.iter().chain(&o.v).chain(&o.a).chain(&o.tau))
            {
                assert_eq!(x.to_bits(), y.to_bits());
            }
        }
        // Re-encoding reproduces the file byte for byte.
        assert_eq!(read.to_bytes().unwrap(), std::fs::read(&path).unwrap());
        assert_eq!(dir.entries(), vec!["traj.exotraj".to_string()], "no temporary file left");
    }
}

#[test]
fn layout_matches_the_documented_envelope() {
    let bytes = small().to_bytes().unwrap();
    assert_eq!(&bytes[..8], b"EXOTRAJ\0");
    assert_eq!(u16::from_le_bytes([bytes[8], bytes[9]]), FORMAT_MAJOR);
    assert_eq!(u16::from_le_bytes([bytes[10], bytes[11]]), FORMAT_MINOR);
    let payload_len = u64::from_le_bytes(bytes[12..20].try_into().unwrap()) as usize;
    assert_eq!(bytes.len(), 20 + payload_len + 32);
    assert_eq!(&bytes[bytes.len() - 32..], &content_hash(&bytes[..bytes.len() - 32]));
    // The payload starts with the tool version string.
    let n = u32::from_le_bytes(bytes[20..24].try_into().unwrap()) as usize;
    assert_eq!(std::str::from_utf8(&bytes[24..24 + n]).unwrap(), small().header.tool_version);
}

#[test]
fn hermite_simpson_reproduces_a_cubic_q_exactly() {
    let coeffs = vec![
        vec![0.3, -1.2, 0.7, 0.9],
        vec![-0.5, 0.4, -2.0, 1.1],
        vec![1.0, 0.0, 0.0, -0.6],
        vec![0.0, 2.0, 0.5, 0.0],
    ];
    let (spec, a) = with_coeffs(Transcription::HermiteSimpson, coeffs);
    for t in times(&a) {
        let s = a.sample(t);
        let want = |k| spec.q_coeffs.iter().map(|c| poly(c, t, k)).collect::<Vec<_>>();
        assert_vec_close(&s.q, &want(0), 1e-12, &format!("q({t})"));
        assert_vec_close(&s.v, &want(1), 1e-12, &format!("v({t})"));
        assert_vec_close(&s.a, &want(2), 1e-12, &format!("a({t})"));
        assert_vec_close(&s.tau, &want(2)[spec.n_unactuated..], 1e-12, &format!("tau({t})"));
        // The CoM follows q_0, q_1 and is interpolated the same way.
        assert!(close(s.com[0], want(0)[0], 1e-12) && close(s.com_vel[1], want(1)[1], 1e-12));
    }
}

#[test]
fn hermite_simpson_reproduces_a_quadratic_a_with_midpoints() {
    // Quartic q: a quadratic, v cubic — both reproduced; q is not (degree 4).
    let coeffs = vec![vec![0.1, 0.2, -0.4, 0.8, -0.9], vec![0.0, -1.0, 0.3, 0.0, 0.6], vec![2.0, 0.0, 1.0, -0.2, 0.25]];
    let (spec, a) = with_coeffs(Transcription::HermiteSimpson, coeffs);
    let mut q_error = 0.0f64;
    for t in times(&a) {
        let s = a.sample(t);
        let want = |k| spec.q_coeffs.iter().map(|c| poly(c, t, k)).collect::<Vec<_>>();
        assert_vec_close(&s.a, &want(2), 1e-12, &format!("a({t})"));
        assert_vec_close(&s.v, &want(1), 1e-12, &format!("v({t})"));
        assert_vec_close(&s.tau, &want(2)[spec.n_unactuated..], 1e-12, &format!("tau({t})"));
        q_error = q_error.max((s.q[0] - want(0)[0]).abs());
    }
    // The quartic is not reproduced: the test data really is quartic.
    assert!(q_error > 1e-8, "q error {q_error}");
}

#[test]
fn trapezoidal_reproduces_a_linear_a_exactly() {
    // Cubic q: a linear, v quadratic — both reproduced by the trapezoidal
    // interpolation; q (cubic) is not.
    let coeffs = vec![vec![0.3, -1.2, 0.7, 0.9], vec![-0.5, 0.4, -2.0, 1.1], vec![1.0, 0.0, 0.0, -0.6]];
    let (spec, a) = with_coeffs(Transcription::Trapezoidal, coeffs);
    assert!(a.knots.iter().all(|k| !k.is_midpoint));
    for t in times(&a) {
        let s = a.sample(t);
        let want = |k| spec.q_coeffs.iter().map(|c| poly(c, t, k)).collect::<Vec<_>>();
        assert_vec_close(&s.a, &want(2), 1e-12, &format!("a({t})"));
        assert_vec_close(&s.v, &want(1), 1e-12, &format!("v({t})"));
        assert_vec_close(&s.tau, &want(2)[spec.n_unactuated..], 1e-12, &format!("tau({t})"));
    }
    // A quadratic q (constant a) is reproduced in q as well.
    let (spec, a) = with_coeffs(Transcription::Trapezoidal, vec![vec![0.3, -1.2, 0.7], vec![1.0, 0.5, -0.25]]);
    for t in times(&a) {
        let want = spec.q_coeffs.iter().map(|c| poly(c, t, 0)).collect::<Vec<_>>();
        assert_vec_close(&a.sample(t).q, &want, 1e-12, &format!("q({t})"));
    }
}

/// Knot values perturbed away from any polynomial (collocation defects),
/// so that continuity comes from the interpolation itself.
fn perturbed(transcription: Transcription) -> Artifact {
    let mut a = synthetic(&SyntheticSpec { transcription, ..SyntheticSpec::default() });
    let mut x = 0x1234_5678_9abc_def0u64;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for k in &mut a.knots {
        for v in k.q.iter_mut().chain(&mut k.v).chain(&mut k.a).chain(&mut k.tau) {
            *v += rnd();
        }
    }
    a.validate().unwrap();
    a
}

#[test]
fn sampling_at_knot_times_returns_the_knot_values() {
    for transcription in [Transcription::HermiteSimpson, Transcription::Trapezoidal] {
        let a = perturbed(transcription);
        for (i, k) in a.knots.iter().enumerate() {
            // At a boundary the later domain's knot is the one returned.
            let boundary_end = i + 1 < a.knots.len() && a.knots[i + 1].t == k.t;
            if k.is_midpoint || boundary_end {
                continue;
            }
            let s = a.sample(k.t);
            assert_eq!(s.domain, k.domain as usize, "knot {i}");
            assert_vec_close(&s.q, &k.q, 1e-14, &format!("q at knot {i}"));
            assert_vec_close(&s.v, &k.v, 1e-14, &format!("v at knot {i}"));
            assert_vec_close(&s.a, &k.a, 1e-14, &format!("a at knot {i}"));
            assert_vec_close(&s.tau, &k.tau, 1e-14, &format!("tau at knot {i}"));
            assert_eq!(s.wrenches, k.wrenches, "wrenches at knot {i}");
        }
    }
    // Hermite–Simpson controls pass through the midpoint values too.
    let a = perturbed(Transcription::HermiteSimpson);
    for (i, k) in a.knots.iter().enumerate().filter(|(_, k)| k.is_midpoint) {
        let s = a.sample(k.t);
        assert_vec_close(&s.a, &k.a, 1e-12, &format!("a at midpoint {i}"));
        assert_vec_close(&s.tau, &k.tau, 1e-12, &format!("tau at midpoint {i}"));
    }
}

#[test]
fn hermite_simpson_is_continuous_at_knots() {
    let a = perturbed(Transcription::HermiteSimpson);
    let eps = 1e-9;
    let mut checked = 0;
    for (i, k) in a.knots.iter().enumerate().skip(1) {
        // Domain boundaries hold two knots whose values may differ.
        if k.is_midpoint || i + 1 == a.knots.len() || a.knots[i - 1].t == k.t || a.knots[i + 1].t == k.t {
            continue;
        }
        let (l, r) = (a.sample(k.t - eps), a.sample(k.t + eps));
        for (what, x, y) in [("q", &l.q, &r.q), ("v", &l.v, &r.v), ("a", &l.a, &r.a), ("tau", &l.tau, &r.tau)] {
            for (x, y) in x.iter().zip(y.iter()) {
                assert!((x - y).abs() < 1e-6, "{what} jumps by {} at knot {i}", x - y);
            }
        }
        checked += 1;
    }
    assert!(checked >= 6, "{checked} interior knots checked");
}

#[test]
fn domain_boundary_belongs_to_the_later_domain() {
    let mut a = hs();
    // Make a and τ discontinuous at the boundaries, as contact changes do.
    let bounds: Vec<usize> = (1..a.knots.len()).filter(|&i| a.knots[i].t == a.knots[i - 1].t).collect();
    assert_eq!(bounds.len(), a.domains.len() - 1);
    for &i in &bounds {
        a.knots[i].a[0] += 10.0;
        a.knots[i].tau[0] += 10.0;
    }
    for &i in &bounds {
        let (before, at) = (&a.knots[i - 1], &a.knots[i]);
        let s = a.sample(at.t);
        assert_eq!(s.domain, at.domain as usize);
        assert_eq!(s.a, at.a);
        assert_eq!(s.tau, at.tau);
        assert_eq!(s.wrenches.len(), a.domains[at.domain as usize].contacts.len());
        let just_before = a.sample(at.t - 1e-9);
        assert_eq!(just_before.domain, before.domain as usize);
        assert!((just_before.a[0] - before.a[0]).abs() < 1e-6);
    }
}

#[test]
fn time_is_clamped() {
    let a = perturbed(Transcription::HermiteSimpson);
    let (first, last) = (&a.knots[0], a.knots.last().unwrap());
    for t in [-1.0, -1e-12, f64::NEG_INFINITY, f64::NAN] {
        let s = a.sample(t);
        assert_eq!(s.t, 0.0);
        assert_eq!(
            (s.q.as_slice(), s.v.as_slice(), s.a.as_slice()),
            (first.q.as_slice(), first.v.as_slice(), first.a.as_slice())
        );
    }
    for t in [a.duration(), a.duration() + 1e-12, 1e9, f64::INFINITY] {
        let s = a.sample(t);
        assert_eq!(s.t, a.duration());
        assert_eq!(s.domain, a.domains.len() - 1);
        assert_eq!((s.q.as_slice(), s.tau.as_slice()), (last.q.as_slice(), last.tau.as_slice()));
    }
}

#[test]
fn sample_into_reuses_its_buffers() {
    let a = hs();
    let mut s = exo_model::artifact::Sample::for_artifact(&a);
    let ptrs = (s.q.as_ptr(), s.tau.as_ptr(), s.wrenches.as_ptr());
    for t in times(&a) {
        a.sample_into(t, &mut s);
        assert_eq!(s, a.sample(t));
    }
    assert_eq!(ptrs, (s.q.as_ptr(), s.tau.as_ptr(), s.wrenches.as_ptr()), "no reallocation");
}

// ------------------------------------------------------------------ rejection

fn expect_err(bytes: &[u8]) -> ArtifactError {
    Artifact::from_bytes(bytes, "test.exotraj").expect_err("must be rejected")
}

#[test]
fn another_version_is_rejected() {
    let good = small().to_bytes().unwrap();
    // 1.0 (without embedded sources) was never released and is not read.
    assert_eq!((FORMAT_MAJOR, FORMAT_OLDEST_MINOR, FORMAT_MINOR), (1, 1, 2));
    for (major, minor) in [(FORMAT_MAJOR + 1, 0), (0, 0), (FORMAT_MAJOR, 0), (FORMAT_MAJOR, FORMAT_MINOR + 1)] {
        let mut bytes = good.clone();
        bytes[8..10].copy_from_slice(&major.to_le_bytes());
        bytes[10..12].copy_from_slice(&minor.to_le_bytes());
        format::reseal(&mut bytes);
        match expect_err(&bytes) {
            ArtifactError::UnsupportedVersion { path, found, supported } => {
                assert_eq!(path, "test.exotraj");
                assert_eq!(found, (major, minor));
                assert_eq!(supported, (FORMAT_MAJOR, FORMAT_MINOR));
                let message = ArtifactError::UnsupportedVersion { path, found, supported }.to_string();
                assert!(message.contains(&format!("{major}.{minor} is not supported")), "{message}");
                assert!(message.contains("reads versions 1.1 to 1.2"), "{message}");
            }
            e => panic!("{major}.{minor}: unexpected {e}"),
        }
    }
}

#[test]
fn every_truncation_is_an_error() {
    let bytes = small().to_bytes().unwrap();
    assert!(bytes.len() < 4096, "keep the loop small: {} bytes", bytes.len());
    for len in 0..bytes.len() {
        match expect_err(&bytes[..len]) {
            ArtifactError::Truncated { at, needed, .. } => {
                assert_eq!(at, len as u64);
                assert!(needed > at);
            }
            e => panic!("prefix of {len} bytes: unexpected {e}"),
        }
    }
    assert!(Artifact::from_bytes(&bytes, "x").is_ok());
    // A byte too many is rejected as well.
    let mut long = bytes.clone();
    long.push(0);
    assert!(matches!(expect_err(&long), ArtifactError::Malformed { .. }));
}

#[test]
fn every_flipped_byte_is_detected() {
    let bytes = small().to_bytes().unwrap();
    for pos in 0..bytes.len() {
        for bit in [0, 7] {
            let mut bad = bytes.clone();
            bad[pos] ^= 1 << bit;
            let err = expect_err(&bad);
            let ok = match pos {
                0..8 => matches!(err, ArtifactError::BadMagic { .. }),
                8..12 => matches!(err, ArtifactError::UnsupportedVersion { .. }),
                12..20 => matches!(err, ArtifactError::Truncated { .. } | ArtifactError::Malformed { .. }),
                _ => matches!(err, ArtifactError::Checksum { .. }),
            };
            assert!(ok, "byte {pos} bit {bit}: unexpected {err}");
        }
    }
}

#[test]
fn bad_magic_is_rejected() {
    let mut bytes = small().to_bytes().unwrap();
    bytes[..8].copy_from_slice(b"\x89PNG\r\n\x1a\n");
    let err = expect_err(&bytes);
    assert!(matches!(err, ArtifactError::BadMagic { .. }), "{err}");
    assert!(err.to_string().starts_with("test.exotraj: "), "{err}");
    assert!(matches!(expect_err(b"hello"), ArtifactError::BadMagic { .. }));
    assert!(matches!(expect_err(b""), ArtifactError::Truncated { .. }));
}

#[test]
fn model_hash_mismatch_names_both_hashes() {
    let dir = TempDir::new("model");
    let urdf_a = "<robot name=\"a\"/>".to_string();
    let urdf_b = "<robot name=\"b\"/>".to_string();
    let a = synthetic(&SyntheticSpec { model_urdf: urdf_a.clone(), ..SyntheticSpec::default() });
    let path = dir.path().join("a.exotraj");
    a.write(&path).unwrap();
    assert_eq!(Artifact::read_for_model(&path, urdf_a.as_bytes()).unwrap(), a);
    let err = Artifact::read_for_model(&path, urdf_b.as_bytes()).unwrap_err();
    let message = err.to_string();
    match err {
        ArtifactError::ModelMismatch { path: p, artifact_hash, model_hash } => {
            assert_eq!(p, path.display().to_string());
            assert_eq!(artifact_hash, content_hash(urdf_a.as_bytes()));
            assert_eq!(model_hash, content_hash(urdf_b.as_bytes()));
            assert!(message.contains(&hex(&artifact_hash)) && message.contains(&hex(&model_hash)), "{message}");
            assert!(message.contains(&path.display().to_string()), "{message}");
        }
        e => panic!("unexpected {e}"),
    }
}

/// File offset of the nq field of `a`, computed from the layout.
fn offset_of_nq(a: &Artifact) -> usize {
    let h = &a.header;
    20 + 4 + h.tool_version.len() + 4 + h.problem_name.len() + 32 + 32 + 4 + h.solver_status.len() + 4 + 3 * 8 + 1
}

/// File offsets of the length fields of the embedded problem TOML and model
/// URDF, and of the joint-name count.
fn offsets_after_nv(a: &Artifact) -> (usize, usize, usize) {
    let problem_at = offset_of_nq(a) + 8;
    let urdf_at = problem_at + 4 + a.problem_toml.len();
    (problem_at, urdf_at, urdf_at + 4 + a.model_urdf.len())
}

#[test]
fn the_sources_are_embedded_after_the_header() {
    let a = small();
    let bytes = a.to_bytes().unwrap();
    let (problem_at, urdf_at, names_at) = offsets_after_nv(&a);
    let text_at = |at: usize| {
        let n = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        std::str::from_utf8(&bytes[at + 4..at + 4 + n]).unwrap().to_string()
    };
    assert_eq!(text_at(problem_at), a.problem_toml);
    assert_eq!(text_at(urdf_at), a.model_urdf);
    assert_eq!(u32::from_le_bytes(bytes[names_at..names_at + 4].try_into().unwrap()) as usize, a.joint_names.len());
    assert!(!a.problem_toml.is_empty() && a.model_urdf.contains("<robot"));
    // The hashes are those of the embedded texts, and survive a round trip.
    assert_eq!(a.header.problem_hash, content_hash(a.problem_toml.as_bytes()));
    assert_eq!(a.header.model_hash, content_hash(a.model_urdf.as_bytes()));
    let read = Artifact::from_bytes(&bytes, "x").unwrap();
    assert_eq!(
        (read.problem_toml.as_str(), read.model_urdf.as_str()),
        (a.problem_toml.as_str(), a.model_urdf.as_str())
    );
    read.check_model(a.model_urdf.as_bytes(), "x").unwrap();
    // Empty sources are allowed when their hashes match.
    let mut empty = a.clone();
    empty.problem_toml.clear();
    empty.model_urdf.clear();
    empty.header.problem_hash = content_hash(b"");
    empty.header.model_hash = content_hash(b"");
    assert_eq!(Artifact::from_bytes(&empty.to_bytes().unwrap(), "x").unwrap(), empty);
}

#[test]
fn embedded_sources_must_match_their_hashes() {
    let good = small();
    let mut a = good.clone();
    a.problem_toml.push(' ');
    let err = a.validate().unwrap_err();
    assert!(err.to_string().contains("problem description hash"), "{err}");
    let mut a = good.clone();
    a.model_urdf = a.model_urdf.replace("synthetic", "other");
    let err = a.validate().unwrap_err();
    assert!(err.to_string().contains("model URDF hash"), "{err}");
    assert!(err.to_string().contains(&hex(&good.header.model_hash)), "{err}");
    // A sealed file whose embedded text was edited is malformed too (the
    // checksum is recomputed, the content hash is not).
    let mut bytes = good.to_bytes().unwrap();
    let (problem_at, _, _) = offsets_after_nv(&good);
    bytes[problem_at + 4] ^= 0x01;
    format::reseal(&mut bytes);
    assert!(matches!(expect_err(&bytes), ArtifactError::Malformed { .. }));
    // The size cap: a source above 16 MiB is refused on write.
    let mut big = good.clone();
    big.problem_toml = "#".repeat(exo_model::artifact::limits::MAX_SOURCE + 1);
    big.header.problem_hash = content_hash(big.problem_toml.as_bytes());
    let err = big.to_bytes().unwrap_err();
    assert!(err.to_string().contains("more than"), "{err}");
}

#[test]
fn absurd_counts_are_malformed_without_allocating() {
    let a = small();
    let good = a.to_bytes().unwrap();
    let nq_at = offset_of_nq(&a);
    assert_eq!(u32::from_le_bytes(good[nq_at..nq_at + 4].try_into().unwrap()) as usize, a.header.nq);
    let (problem_at, urdf_at, names_at) = offsets_after_nv(&a);
    // tool-version length, nq, the embedded sources' lengths, the joint-name
    // count, the first joint name's length.
    for at in [20, nq_at, problem_at, urdf_at, names_at, names_at + 4] {
        for value in [u32::MAX, 1 << 30, 100_000] {
            let mut bytes = good.clone();
            bytes[at..at + 4].copy_from_slice(&value.to_le_bytes());
            format::reseal(&mut bytes);
            let err = expect_err(&bytes);
            assert!(matches!(err, ArtifactError::Malformed { .. }), "offset {at} = {value}: {err}");
        }
    }
    // A wrong but plausible count fails validation or decoding, never panics.
    let mut bytes = good.clone();
    bytes[nq_at..nq_at + 4].copy_from_slice(&(a.header.nq as u32 + 1).to_le_bytes());
    format::reseal(&mut bytes);
    assert!(matches!(expect_err(&bytes), ArtifactError::Malformed { .. }));
}

/// The multipliers' section (1.2) is the payload's end: its flag, then the two counted vectors.
fn offsets_of_duals(a: &Artifact) -> (usize, usize) {
    let bytes = a.to_bytes().unwrap();
    let d = a.duals.as_ref().unwrap();
    let end = bytes.len() - 32;
    let bounds_at = end - 8 * d.bounds.len() - 4;
    (bounds_at - 8 * d.constraints.len() - 4, bounds_at)
}

#[test]
fn the_multipliers_are_the_payloads_end_and_round_trip() {
    let a = small();
    let d = a.duals.clone().expect("the synthetic artifact carries multipliers");
    let bytes = a.to_bytes().unwrap();
    let (constraints_at, bounds_at) = offsets_of_duals(&a);
    assert_eq!(bytes[constraints_at - 1], 1, "the flag");
    assert_eq!(
        u32::from_le_bytes(bytes[constraints_at..constraints_at + 4].try_into().unwrap()) as usize,
        d.constraints.len()
    );
    assert_eq!(u32::from_le_bytes(bytes[bounds_at..bounds_at + 4].try_into().unwrap()) as usize, d.bounds.len());
    assert_eq!(Artifact::from_bytes(&bytes, "t").unwrap().duals, Some(d));
    // Absurd counts are malformed before any allocation.
    for at in [constraints_at, bounds_at] {
        for value in [u32::MAX, 1 << 30, 100_000] {
            let mut b = bytes.clone();
            b[at..at + 4].copy_from_slice(&value.to_le_bytes());
            format::reseal(&mut b);
            assert!(matches!(expect_err(&b), ArtifactError::Malformed { .. }), "offset {at} = {value}");
        }
    }
    // Without multipliers: the flag alone.
    let none = Artifact { duals: None, ..a.clone() };
    let b = none.to_bytes().unwrap();
    assert_eq!((b.len(), b[b.len() - 33]), (constraints_at + 32, 0));
    assert_eq!(Artifact::from_bytes(&b, "t").unwrap().duals, None);
}

#[test]
fn a_1_1_artifact_is_read_without_multipliers() {
    // A 1.1 file is a 1.2 file without multipliers and without their flag byte.
    let a = Artifact { duals: None, ..small() };
    let mut bytes = a.to_bytes().unwrap();
    let flag = bytes.len() - 33;
    bytes.remove(flag);
    bytes[10..12].copy_from_slice(&1u16.to_le_bytes());
    let payload = u64::from_le_bytes(bytes[12..20].try_into().unwrap()) - 1;
    bytes[12..20].copy_from_slice(&payload.to_le_bytes());
    format::reseal(&mut bytes);
    let read = Artifact::from_bytes(&bytes, "old.exotraj").unwrap();
    assert_eq!(read.header.format_version, (1, 1));
    assert_eq!(Artifact { header: a.header.clone(), ..read }, a);
    // A 1.1 file with the bytes of a flag after its knots has unread bytes.
    let mut longer = a.to_bytes().unwrap();
    longer[10..12].copy_from_slice(&1u16.to_le_bytes());
    format::reseal(&mut longer);
    let err = expect_err(&longer);
    assert!(err.to_string().contains("unread bytes"), "{err}");
}

#[test]
fn validation_rejects_inconsistent_artifacts() {
    let good = hs();
    good.validate().unwrap();
    type Edit = fn(&mut Artifact);
    let cases: Vec<(&str, Edit)> = vec![
        ("unsorted knots", |a| a.knots.swap(1, 3)),
        ("short q", |a| {
            a.knots[2].q.pop();
        }),
        ("long tau", |a| a.knots[2].tau.push(0.0)),
        ("wrench count", |a| {
            a.knots[0].wrenches.pop();
        }),
        ("non-finite value", |a| a.knots[4].v[1] = f64::NAN),
        ("non-finite com", |a| a.knots[4].dcm[1] = f64::INFINITY),
        ("non-finite objective", |a| a.header.objective = f64::NAN),
        ("non-finite constraint multiplier", |a| a.duals.as_mut().unwrap().constraints[1] = f64::NAN),
        ("non-finite bound multiplier", |a| a.duals.as_mut().unwrap().bounds[0] = f64::NEG_INFINITY),
        ("gap between domains", |a| a.domains[1].t_start += 0.01),
        ("domain not at 0", |a| a.domains[0].t_start = 0.1),
        ("mirror not a permutation", |a| a.domains.last_mut().unwrap().mirror.as_mut().unwrap().perm[0] = 1),
        ("mirror size", |a| {
            let m = a.domains.last_mut().unwrap().mirror.as_mut().unwrap();
            m.perm.pop();
            m.sign.pop();
        }),
        ("mirror sign", |a| a.domains.last_mut().unwrap().mirror.as_mut().unwrap().sign[0] = 0.5),
        ("mirror actuated onto base", |a| {
            let m = a.domains.last_mut().unwrap().mirror.as_mut().unwrap();
            m.perm.swap(0, 7);
        }),
        ("unknown contact frame", |a| a.domains[0].contacts[0].frame = "nose".into()),
        ("clockwise polygon", |a| a.domains[0].support_polygon.reverse()),
        ("missing midpoint", |a| {
            a.knots.remove(1);
        }),
        ("midpoint off centre", |a| a.knots[1].t += 1e-3),
        ("midpoint in trapezoidal", |a| a.header.transcription = Transcription::Trapezoidal),
        ("knot domain out of range", |a| a.knots[0].domain = 9),
        ("joint names", |a| {
            a.joint_names.pop();
        }),
        ("actuated not increasing", |a| a.actuated.swap(0, 1)),
        ("boundary times differ", |a| {
            let i = (1..a.knots.len()).find(|&i| a.knots[i].domain != a.knots[i - 1].domain).unwrap();
            a.knots[i].t += 1e-12;
        }),
    ];
    for (what, edit) in cases {
        let mut a = good.clone();
        edit(&mut a);
        let err = a.validate().expect_err(what);
        assert!(matches!(err, ArtifactError::Malformed { .. }), "{what}: {err}");
        assert!(a.to_bytes().is_err(), "{what}: encoded anyway");
    }
}

// ------------------------------------------------------------------ atomic write

#[test]
fn write_into_a_missing_directory_is_an_io_error() {
    let dir = TempDir::new("missing");
    let path = dir.path().join("no/such/dir/t.exotraj");
    let err = hs().write(&path).unwrap_err();
    assert!(matches!(err, ArtifactError::Io { .. }), "{err}");
    assert!(err.to_string().contains("no/such/dir/t.exotraj"), "{err}");
    assert!(dir.entries().is_empty());
}

#[test]
fn write_into_a_read_only_directory_is_an_io_error() {
    use std::os::unix::fs::PermissionsExt;
    // A target whose parent is a regular file cannot be created by anyone, root included
    // (ENOTDIR): this part runs everywhere, CI's root user included.
    let dir = TempDir::new("readonly");
    let file = dir.path().join("a_file");
    std::fs::write(&file, b"not a directory").unwrap();
    let under = file.join("t.exotraj");
    let err = hs().write(&under).unwrap_err();
    assert!(matches!(err, ArtifactError::Io { .. }), "{err}");
    assert!(err.to_string().contains("a_file/t.exotraj"), "the error names the target: {err}");
    assert_eq!(dir.entries(), vec!["a_file".to_string()], "nothing left beside the file");
    assert_eq!(std::fs::read(&file).unwrap(), b"not a directory", "the file is untouched");
    // Mode 0555: refused to an ordinary user. Root ignores directory permissions, so the
    // probe tells which case this is, and the root case asserts that the write then succeeds
    // (the writer does not refuse on its own what the system allows).
    let ro = TempDir::new("readonly_mode");
    std::fs::set_permissions(ro.path(), std::fs::Permissions::from_mode(0o555)).unwrap();
    let probe = ro.path().join("probe");
    let privileged = std::fs::write(&probe, b"").is_ok();
    let _ = std::fs::remove_file(&probe);
    let result = hs().write(ro.path().join("t.exotraj"));
    std::fs::set_permissions(ro.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    if privileged {
        result.expect("root may write into a 0555 directory");
        assert_eq!(ro.entries(), vec!["t.exotraj".to_string()], "only the target, no temporary file");
    } else {
        let err = result.unwrap_err();
        assert!(matches!(err, ArtifactError::Io { .. }), "{err}");
        assert!(ro.entries().is_empty());
    }
}

#[test]
fn a_failed_rename_leaves_no_temporary_file() {
    // The target is a non-empty directory: the temporary file is written,
    // then the rename fails and the temporary file must be removed.
    let dir = TempDir::new("rename");
    let target = dir.path().join("t.exotraj");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("keep"), b"x").unwrap();
    let err = hs().write(&target).unwrap_err();
    assert!(matches!(err, ArtifactError::Io { .. }), "{err}");
    assert_eq!(dir.entries(), vec!["t.exotraj".to_string()]);
    assert!(target.join("keep").exists());
}

#[test]
fn a_failed_validation_leaves_the_existing_file_untouched() {
    let dir = TempDir::new("validation");
    let path = dir.path().join("t.exotraj");
    let good = hs();
    good.write(&path).unwrap();
    let before = std::fs::read(&path).unwrap();
    let mut bad = good.clone();
    bad.header.problem_name = "changed".into();
    bad.knots[3].q.pop();
    let err = bad.write(&path).unwrap_err();
    assert!(matches!(err, ArtifactError::Malformed { .. }), "{err}");
    assert!(err.to_string().contains("t.exotraj"), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(dir.entries(), vec!["t.exotraj".to_string()]);
    // Overwriting with a valid artifact replaces the file.
    let mut other = good.clone();
    other.header.problem_name = "changed".into();
    other.write(&path).unwrap();
    assert_eq!(Artifact::read(&path).unwrap(), other);
    assert_eq!(dir.entries(), vec!["t.exotraj".to_string()]);
}

#[test]
fn reading_a_missing_file_is_an_io_error_naming_it() {
    let err = Artifact::read("/nonexistent/dir/x.exotraj").unwrap_err();
    assert!(matches!(err, ArtifactError::Io { .. }), "{err}");
    assert!(err.to_string().starts_with("/nonexistent/dir/x.exotraj: "), "{err}");
}

#[test]
fn sampling_within_a_domain_keeps_its_own_knot_at_its_end() {
    for transcription in [Transcription::HermiteSimpson, Transcription::Trapezoidal] {
        let mut art = synthetic(&SyntheticSpec { transcription, ..SyntheticSpec::default() });
        // Make every domain's first knot differ from the previous domain's
        // last one in a (as at a support switch), so that taking the wrong
        // one shows.
        for i in 1..art.knots.len() {
            if art.knots[i].domain != art.knots[i - 1].domain {
                art.knots[i].a[0] += 1.0;
            }
        }
        assert!(art.domains.len() > 1);
        let (mut a, mut b) =
            (exo_model::artifact::Sample::for_artifact(&art), exo_model::artifact::Sample::for_artifact(&art));
        for (d, dom) in art.domains.iter().enumerate() {
            // Inside the domain: the same as sampling the whole trajectory.
            for i in 0..=20 {
                let t = dom.t_start + dom.duration * (0.001 + 0.998 * i as f64 / 20.0);
                art.sample_domain_into(d, t, &mut a);
                art.sample_into(t, &mut b);
                assert_eq!(a, b, "domain {d} at t = {t}");
            }
            // At its end: this domain's last knot, not the next one's first.
            let last = art.knots.iter().rfind(|k| k.domain as usize == d).unwrap();
            art.sample_domain_into(d, dom.t_start + dom.duration + 1.0, &mut a);
            assert_eq!(a.domain, d);
            assert_eq!(
                (a.a.clone(), a.tau.clone(), a.wrenches.clone()),
                (last.a.clone(), last.tau.clone(), last.wrenches.clone())
            );
        }
    }
}
