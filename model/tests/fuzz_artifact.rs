//! Mutation fuzzing of the artifact reader (`Artifact::from_bytes`, `Artifact::read`): bit
//! flips, byte changes, insertions, deletions, truncations at field boundaries, count and
//! length fields set past the end or to huge values, of the committed gaits and of synthetic
//! artifacts, mostly resealed (payload length and checksum recomputed) so that the mutation
//! reaches the decoder. Properties: no panic, no case slower than the limit, no allocation
//! larger than a small multiple of the input, every error names the origin, and an accepted
//! input re-encodes to the same bytes and samples without panicking. docs/fuzzing.md.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::{Duration, Instant};

use common::fuzz::{self, Campaign, INTERESTING_F64, INTERESTING_U32, Outcome, Rng};
use exo_model::artifact::format::{self, CHECKSUM_LEN, PREAMBLE_LEN};
use exo_model::artifact::testing::{SyntheticSpec, synthetic};
use exo_model::artifact::{Artifact, Transcription};

/// Records the largest single allocation of the current thread.
struct PeakAlloc;

thread_local! {
    static PEAK: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = PEAK.try_with(|p| p.set(p.get().max(layout.size())));
        unsafe { System.alloc(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = PEAK.try_with(|p| p.set(p.get().max(new_size)));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: PeakAlloc = PeakAlloc;

/// The largest single allocation `f` makes on this thread.
fn peak_of<T>(f: impl FnOnce() -> T) -> (T, usize) {
    PEAK.with(|p| p.set(0));
    let out = f();
    (out, PEAK.with(|p| p.get()))
}

/// The allocation bound of the reader: a few times the input (the decoded structures are
/// larger than their encoding) plus a constant.
fn allocation_bound(input_len: usize) -> usize {
    8 * input_len + (1 << 20)
}

/// Offsets in an encoded artifact (absolute, from the file's start) of its fields, found by
/// walking the layout of docs/artifact-format.md.
#[derive(Default)]
struct Layout_ {
    /// u32 counts and string lengths, with the size of one item.
    counts: Vec<(usize, usize)>,
    /// u8 codes and flags.
    flags: Vec<usize>,
    /// f64 fields (header and domains; knots are sampled by `knot_starts`).
    floats: Vec<usize>,
    /// Starts of the fields: where a truncation cuts.
    boundaries: Vec<usize>,
    /// The knot count, with the smallest size of one knot.
    knot_count: (usize, usize),
}

fn layout(b: &[u8]) -> Layout_ {
    let mut l = Layout_::default();
    let mut p = PREAMBLE_LEN;
    let u32_at = |p: usize| u32::from_le_bytes(b[p..p + 4].try_into().unwrap()) as usize;
    macro_rules! count {
        ($size:expr) => {{
            l.boundaries.push(p);
            l.counts.push((p, $size));
            let n = u32_at(p);
            p += 4;
            n
        }};
    }
    macro_rules! string {
        () => {{
            let n = count!(1);
            p += n;
        }};
    }
    macro_rules! float {
        ($n:expr) => {{
            for _ in 0..$n {
                l.boundaries.push(p);
                l.floats.push(p);
                p += 8;
            }
        }};
    }
    macro_rules! flag {
        () => {{
            l.boundaries.push(p);
            l.flags.push(p);
            p += 1;
        }};
    }
    string!(); // tool version
    string!(); // problem name
    l.boundaries.push(p);
    p += 64; // hashes
    string!(); // solver status
    l.boundaries.push(p);
    p += 4; // iterations
    float!(3);
    flag!(); // transcription
    let nq = count!(8);
    let nv = count!(8);
    string!(); // problem TOML
    string!(); // model URDF
    let nj = count!(4);
    for _ in 0..nj {
        string!();
    }
    let nu = count!(4);
    p += 4 * nu;
    let nc = count!(4);
    for _ in 0..nc {
        string!();
    }
    let nd = count!(30);
    let mut contacts = Vec::new();
    for _ in 0..nd {
        string!();
        float!(2);
        let n = count!(5);
        contacts.push(n);
        for _ in 0..n {
            string!();
            flag!();
        }
        let nv = count!(16);
        float!(2 * nv);
        flag!(); // cyclic
        let mirror = b[p] == 1;
        flag!();
        if mirror {
            let n = count!(4);
            p += 4 * n;
            let n = count!(8);
            float!(n);
        }
    }
    let fixed = 8 + 2 + 1 + 8 * (nq + 2 * nv + nu) + 8 * 13;
    l.knot_count = (p, fixed);
    let nk = count!(fixed);
    for _ in 0..nk {
        l.boundaries.push(p);
        l.floats.push(p);
        let d = u16::from_le_bytes([b[p + 8], b[p + 9]]) as usize;
        l.flags.push(p + 10);
        p += fixed + 48 * contacts[d];
    }
    // Version 1.2: the multipliers' flag, then two counted f64 vectors.
    if u16::from_le_bytes([b[10], b[11]]) >= 2 {
        let duals = b[p] == 1;
        flag!();
        if duals {
            for _ in 0..2 {
                let n = count!(8);
                float!(n.min(8));
                p += 8 * n.saturating_sub(8);
            }
        }
    }
    assert_eq!(p + CHECKSUM_LEN, b.len(), "the layout walk ends at the checksum");
    l
}

fn seeds() -> Vec<(String, Vec<u8>)> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut out = Vec::new();
    for name in ["flatfoot.bin", "footrolling.bin"] {
        out.push((name.to_string(), std::fs::read(root.join("generated").join(name)).unwrap()));
    }
    let hs = SyntheticSpec::default();
    let trapezoidal = SyntheticSpec { transcription: Transcription::Trapezoidal, ..SyntheticSpec::default() };
    let tiny = SyntheticSpec {
        q_coeffs: vec![vec![0.1, 0.2], vec![-0.3, 0.0], vec![0.0, 1.0]],
        n_unactuated: 1,
        durations: vec![0.4, 0.6],
        segments_per_domain: 2,
        ..SyntheticSpec::default()
    };
    for (name, spec) in [("synthetic-hs", hs), ("synthetic-trapezoidal", trapezoidal), ("synthetic-tiny", tiny)] {
        out.push((name.to_string(), synthetic(&spec).to_bytes().unwrap()));
    }
    out
}

/// Payload length patched to the body and the checksum recomputed.
fn seal(mut body: Vec<u8>) -> Vec<u8> {
    if body.len() >= PREAMBLE_LEN {
        let n = (body.len() - PREAMBLE_LEN) as u64;
        body[12..20].copy_from_slice(&n.to_le_bytes());
    }
    body.extend_from_slice(&[0; CHECKSUM_LEN]);
    format::reseal(&mut body);
    body
}

/// A count field set to a value that cannot hold: past the end, off by one, huge.
fn bad_count(rng: &mut Rng, value: u32, remaining: usize, item: usize) -> u32 {
    match rng.below(6) {
        0 => *rng.pick(&INTERESTING_U32),
        1 => value.wrapping_add(1),
        2 => value.wrapping_sub(1),
        3 => (remaining / item.max(1) + 1) as u32,
        4 => value.wrapping_add(1 + rng.below(1000) as u32),
        _ => rng.next_u64() as u32,
    }
}

fn mutate(rng: &mut Rng, seed: &[u8], l: &Layout_) -> Vec<u8> {
    let mode = rng.below(20);
    if mode == 0 {
        // Raw: the whole file, checksum and all, not resealed (the envelope's checks).
        let mut b = seed.to_vec();
        for _ in 0..1 + rng.below(3) {
            fuzz::mutate_bytes(rng, &mut b);
        }
        if rng.chance(0.3) {
            b.truncate(rng.below(64.min(b.len())));
        }
        return b;
    }
    let mut body = seed[..seed.len() - CHECKSUM_LEN].to_vec();
    for _ in 0..1 + rng.below(3) {
        match rng.below(8) {
            0 | 1 => {
                let &(at, item) = rng.pick(&l.counts);
                if at + 4 <= body.len() {
                    let v = u32::from_le_bytes(body[at..at + 4].try_into().unwrap());
                    let x = bad_count(rng, v, body.len() - at, item);
                    body[at..at + 4].copy_from_slice(&x.to_le_bytes());
                }
            }
            2 => {
                let &at = rng.pick(&l.flags);
                if at < body.len() {
                    body[at] = *rng.pick(&[0u8, 1, 2, 3, 0x7f, 0xff]);
                }
            }
            3 => {
                let &at = rng.pick(&l.floats);
                if at + 8 <= body.len() {
                    body[at..at + 8].copy_from_slice(&rng.pick(&INTERESTING_F64).to_le_bytes());
                }
            }
            4 => {
                // Truncation at a field boundary, or one byte either side of it.
                let &at = rng.pick(&l.boundaries);
                let at = (at + rng.below(3)).saturating_sub(1).min(body.len());
                body.truncate(at);
            }
            5 if body.len() > PREAMBLE_LEN => {
                // The version and the payload length, in the preamble.
                let at = 8 + rng.below(12);
                body[at] = rng.next_u64() as u8;
            }
            _ => fuzz::mutate_bytes(rng, &mut body),
        }
    }
    match rng.below(10) {
        0 => {
            // Resealed without fixing the payload length.
            body.extend_from_slice(&[0; CHECKSUM_LEN]);
            format::reseal(&mut body);
            body
        }
        _ => seal(body),
    }
}

fn check(input: &[u8], origin: &str) -> Result<Outcome, String> {
    let (result, peak) = peak_of(|| Artifact::from_bytes(input, origin));
    if peak > allocation_bound(input.len()) {
        return Err(format!("allocated {peak} bytes at once for an input of {} bytes", input.len()));
    }
    match result {
        Ok(a) => {
            let again = a.to_bytes().map_err(|e| format!("an accepted artifact does not re-encode: {e}"))?;
            // A file of this version re-encodes byte for byte; an older one (1.1) re-encodes as
            // this version, which reads back as the same artifact.
            if a.header.format_version == exo_model::artifact::FORMAT_VERSION {
                if again != input {
                    return Err("an accepted artifact re-encodes to other bytes".into());
                }
            } else {
                let back = Artifact::from_bytes(&again, origin).map_err(|e| format!("a re-encoded artifact: {e}"))?;
                if (Artifact { header: a.header.clone(), ..back }) != a {
                    return Err("an accepted older artifact re-encodes to another artifact".into());
                }
            }
            let t_end = a.duration();
            for t in [0.0, 0.37 * t_end, t_end, -1.0, f64::NAN, f64::INFINITY] {
                let s = a.sample(t);
                if s.q.len() != a.header.nq {
                    return Err(format!("sample at {t} has {} q for nq = {}", s.q.len(), a.header.nq));
                }
            }
            Ok(Outcome::Accepted)
        }
        Err(e) => {
            let e = e.to_string();
            if !e.starts_with(&format!("{origin}: ")) {
                return Err(format!("the error does not start with the origin `{origin}`: {e}"));
            }
            Ok(Outcome::Refused)
        }
    }
}

#[test]
fn fuzz_artifact_bytes() {
    let origin = "fuzz/artifact.bin";
    let mut c = Campaign::new("artifact", "bin");
    if c.replay(&|b| check(b, origin)) {
        return;
    }
    let seeds = seeds();
    let layouts: Vec<Layout_> = seeds.iter().map(|(_, b)| layout(b)).collect();
    for (name, b) in &seeds {
        assert_eq!(check(b, origin), Ok(Outcome::Accepted), "seed {name}");
    }
    let mut rng = c.rng();
    let n = fuzz::cases(5000);
    for case in 0..n {
        let k = rng.below(seeds.len());
        let input = mutate(&mut rng, &seeds[k].1, &layouts[k]);
        c.case(case, &input, &|b| check(b, origin));
    }
    c.report();
    assert!(c.err > 0, "no mutation was refused: the mutators do nothing");
}

/// `Artifact::read` on mutated files: the error names the path.
#[test]
fn fuzz_artifact_read_names_the_path() {
    let dir = fuzz::failure_dir().join(format!("read-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("mutated.exotraj");
    let origin = path.display().to_string();
    let check_file = |b: &[u8]| -> Result<Outcome, String> {
        std::fs::write(&path, b).map_err(|e| e.to_string())?;
        match Artifact::read(&path) {
            Ok(_) => Ok(Outcome::Accepted),
            Err(e) => fuzz::refused(&e.to_string(), &origin),
        }
    };
    let mut c = Campaign::new("artifact-read", "bin");
    if c.replay(&check_file) {
        return;
    }
    let seeds = seeds();
    let (_, seed) = &seeds[2];
    let l = layout(seed);
    let mut rng = c.rng();
    for case in 0..fuzz::cases(300) {
        let input = mutate(&mut rng, seed, &l);
        c.case(case, &input, &check_file);
    }
    c.report();
    let _ = std::fs::remove_dir_all(&dir);
}

/// Counts claiming far more than the file holds (every count field set to `u32::MAX`; the
/// payload length set to 2⁴⁰ and to `u64::MAX`; a 1 KB file whose knot count claims
/// 2³² − 1 knots of 171 bytes, 2³⁹·⁴ bytes, the most a u32 count can claim here, and one at the
/// knot cap 2²⁴) are refused before anything is allocated for them, and fast.
#[test]
fn huge_counts_are_refused_before_allocating() {
    let tiny = SyntheticSpec {
        transcription: Transcription::Trapezoidal,
        q_coeffs: vec![vec![0.1], vec![0.2]],
        n_unactuated: 1,
        durations: vec![0.5],
        segments_per_domain: 1,
        model_urdf: String::new(),
        problem_toml: String::new(),
    };
    let mut tiny = synthetic(&tiny);
    if let Some(d) = tiny.duals.as_mut() {
        d.constraints.truncate(1);
        d.bounds.truncate(1);
    }
    let seed = tiny.to_bytes().unwrap();
    assert!(seed.len() < 1024, "{} bytes", seed.len());
    let l = layout(&seed);
    let body = &seed[..seed.len() - CHECKSUM_LEN];
    let time = |b: &[u8]| {
        let t0 = Instant::now();
        let (r, peak) = peak_of(|| Artifact::from_bytes(b, "huge.bin"));
        (r, peak, t0.elapsed())
    };
    let mut cases: Vec<(String, Vec<u8>)> = Vec::new();
    for &(at, _) in &l.counts {
        let mut b = body.to_vec();
        b[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        cases.push((format!("count at byte {at} = u32::MAX"), seal(b)));
    }
    // The knot count: 2^32 − 1 knots of at least `fixed` bytes, in a file padded to 1 KB.
    let (knots_at, fixed) = l.knot_count;
    let mut b = body[..knots_at + 4].to_vec();
    b[knots_at..knots_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    b.resize(1024 - CHECKSUM_LEN, 0);
    let claimed = u32::MAX as u128 * fixed as u128;
    assert!(claimed >= 1 << 39, "{claimed}");
    cases.push((format!("2^32 knots ({claimed} bytes) in 1 KB"), seal(b.clone())));
    // Below the knot cap, still far past the end.
    let cap = exo_model::artifact::limits::MAX_KNOTS as u32;
    b[knots_at..knots_at + 4].copy_from_slice(&cap.to_le_bytes());
    cases.push((format!("{cap} knots in 1 KB"), seal(b)));
    for len in [1u64 << 40, u64::MAX] {
        let mut b = seed.clone();
        b[12..20].copy_from_slice(&len.to_le_bytes());
        cases.push((format!("payload length {len}"), b));
    }
    for (what, b) in cases {
        let (r, peak, dt) = time(&b);
        let e = r.expect_err(&what).to_string();
        assert!(e.starts_with("huge.bin: "), "{what}: {e}");
        assert!(peak <= 64 * 1024, "{what}: allocated {peak} bytes at once for {} bytes: {e}", b.len());
        assert!(dt < Duration::from_millis(50), "{what}: {dt:?}");
    }
}
