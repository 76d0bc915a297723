//! Seeded mutation fuzzing for the `fuzz_*` tests of the three crates (the optimizer's and the
//! runtime's include this file by path): a deterministic generator, byte- and text-level
//! mutators, and [`Campaign`], which runs each case under `catch_unwind` with a time bound,
//! counts the outcomes and, on a failure, writes the input (and a minimised one) under the
//! target directory for reproduction. See docs/fuzzing.md.
#![allow(dead_code)] // each test binary uses a part

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// xorshift64*, seeded; `below`, `chance` and `pick` on top.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (((self.next_u64() >> 11) as u128 * n as u128) >> 53) as usize
    }
    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64) < p
    }
    pub fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[self.below(xs.len())]
    }
}

fn env_num<T: std::str::FromStr>(name: &str, default: T) -> T {
    match std::env::var(name) {
        Ok(s) => s.trim().parse().unwrap_or_else(|_| panic!("{name}={s}: not a number")),
        Err(_) => default,
    }
}

/// Cases per target: `EXO_FUZZ_CASES`, else the target's default (the short pass of `make test`).
pub fn cases(default: usize) -> usize {
    env_num("EXO_FUZZ_CASES", default)
}

/// Base seed: `EXO_FUZZ_SEED` (default 1); each target mixes in its own name.
pub fn seed() -> u64 {
    env_num("EXO_FUZZ_SEED", 1)
}

/// Longest a single case may take: `EXO_FUZZ_CASE_LIMIT_S` seconds (default 2).
pub fn case_limit() -> Duration {
    Duration::from_secs_f64(env_num("EXO_FUZZ_CASE_LIMIT_S", 2.0))
}

/// Where failing inputs are written: `<target>/tmp/fuzz/`.
pub fn failure_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz")
}

/// What the code under test did with an input (a property violation is an `Err(String)` of the
/// check instead).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Accepted,
    Refused,
}

/// Checks the error text of a refused input: it must name `origin`. Returns `Ok(Refused)` or
/// the violation.
pub fn refused(err: &str, origin: &str) -> Result<Outcome, String> {
    if err.contains(origin) { Ok(Outcome::Refused) } else { Err(format!("the error does not name `{origin}`: {err}")) }
}

type Check<'a> = dyn Fn(&[u8]) -> Result<Outcome, String> + 'a;

struct Watched {
    case: usize,
    started: Instant,
    input: Vec<u8>,
}

/// One fuzz target: runs cases, counts outcomes, bounds time, reports failures.
pub struct Campaign {
    pub name: String,
    pub ext: &'static str,
    pub ok: usize,
    pub err: usize,
    pub slowest: Duration,
    start: Instant,
    watched: Arc<Mutex<Option<Watched>>>,
    done: Arc<AtomicBool>,
}

impl Campaign {
    /// A target named `name` whose inputs are written as `.ext` files. A watchdog thread aborts
    /// the process (after writing the input) if one case runs 5 × the case limit: a hang.
    pub fn new(name: &str, ext: &'static str) -> Campaign {
        let watched: Arc<Mutex<Option<Watched>>> = Arc::new(Mutex::new(None));
        let done = Arc::new(AtomicBool::new(false));
        let (w, d, n) = (watched.clone(), done.clone(), name.to_string());
        let hang = 5 * case_limit();
        std::thread::spawn(move || {
            while !d.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(100));
                let guard = w.lock().unwrap_or_else(|p| p.into_inner());
                if let Some(c) = guard.as_ref()
                    && c.started.elapsed() > hang
                {
                    let path = write_input(&n, c.case, "hang", ext, &c.input);
                    eprintln!(
                        "fuzz {n}: case {} runs for more than {hang:?}: a hang; input in {}",
                        c.case,
                        path.display()
                    );
                    std::process::abort();
                }
            }
        });
        Campaign {
            name: name.into(),
            ext,
            ok: 0,
            err: 0,
            slowest: Duration::ZERO,
            start: Instant::now(),
            watched,
            done,
        }
    }

    /// The target's generator seeded from the base seed and the target's name.
    pub fn rng(&self) -> Rng {
        let h = self.name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
        Rng::new(seed() ^ h)
    }

    /// Runs one case. A panic, a violated property or a case slower than the limit fails the
    /// test, after writing the input and a minimised one to [`failure_dir`].
    pub fn case(&mut self, case: usize, input: &[u8], check: &Check) {
        *self.watched.lock().unwrap_or_else(|p| p.into_inner()) =
            Some(Watched { case, started: Instant::now(), input: input.to_vec() });
        let t0 = Instant::now();
        let result = run(check, input);
        let dt = t0.elapsed();
        *self.watched.lock().unwrap_or_else(|p| p.into_inner()) = None;
        self.slowest = self.slowest.max(dt);
        let failure = match result {
            Ok(_) if dt > case_limit() => Some(format!("took {dt:?}, more than {:?}", case_limit())),
            Ok(Outcome::Accepted) => {
                self.ok += 1;
                None
            }
            Ok(Outcome::Refused) => {
                self.err += 1;
                None
            }
            Err(e) => Some(e),
        };
        if let Some(failure) = failure {
            let path = write_input(&self.name, case, "input", self.ext, input);
            let small = minimise(check, input);
            let small_path = write_input(&self.name, case, "min", self.ext, &small);
            panic!(
                "fuzz {}: case {case} (EXO_FUZZ_SEED={}): {failure}\n  input: {}\n  minimised ({} of {} bytes): {}\n  replay: EXO_FUZZ_REPLAY={} cargo test --release ...",
                self.name,
                seed(),
                path.display(),
                small.len(),
                input.len(),
                small_path.display(),
                path.display()
            );
        }
    }

    /// The cases to run: `0..cases(default)`, or none when `EXO_FUZZ_REPLAY` names a file, which
    /// is then run once through `check` (whatever the target that wrote it: pick the target by
    /// its test name).
    pub fn replay(&mut self, check: &Check) -> bool {
        let Ok(path) = std::env::var("EXO_FUZZ_REPLAY") else { return false };
        let name = PathBuf::from(&path).file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        if !name.starts_with(&format!("{}-", self.name)) {
            return true; // another target's input: this target runs nothing
        }
        let input = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        eprintln!("fuzz {}: replaying {path} ({} bytes)", self.name, input.len());
        self.case(0, &input, check);
        true
    }

    /// Prints the tally (cases, Ok, Err, slowest case, wall time).
    pub fn report(&self) {
        eprintln!(
            "fuzz {}: {} cases, {} Ok, {} Err, slowest case {:.1} ms, {:.2} s",
            self.name,
            self.ok + self.err,
            self.ok,
            self.err,
            1e3 * self.slowest.as_secs_f64(),
            self.start.elapsed().as_secs_f64()
        );
    }
}

impl Drop for Campaign {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Relaxed);
    }
}

fn run(check: &Check, input: &[u8]) -> Result<Outcome, String> {
    match catch_unwind(AssertUnwindSafe(|| check(input))) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(non-string payload)".into());
            Err(format!("panicked: {msg}"))
        }
    }
}

fn write_input(name: &str, case: usize, what: &str, ext: &str, input: &[u8]) -> PathBuf {
    let dir = failure_dir();
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("{name}-seed{}-case{case}-{what}.{ext}", seed()));
    let _ = std::fs::write(&path, input);
    path
}

/// Deletes chunks (halving their size down to one byte) while the input still fails; at most
/// 2000 attempts. Panics are silenced meanwhile.
fn minimise(check: &Check, input: &[u8]) -> Vec<u8> {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut cur = input.to_vec();
    let mut chunk = cur.len().div_ceil(2).max(1);
    let mut attempts = 0;
    while attempts < 2000 {
        let mut at = 0;
        let mut progress = false;
        while at < cur.len() && attempts < 2000 {
            let mut cand = cur.clone();
            cand.drain(at..(at + chunk).min(cur.len()));
            attempts += 1;
            if run(check, &cand).is_err() {
                cur = cand;
                progress = true;
            } else {
                at += chunk;
            }
        }
        if chunk == 1 && !progress {
            break;
        }
        chunk = (chunk / 2).max(1);
    }
    std::panic::set_hook(hook);
    cur
}

/// Every number of `text` has a magnitude in [1e-100, 1e100] or is 0 (no overflow to expect).
pub fn moderate(text: &[u8]) -> bool {
    let lower = String::from_utf8_lossy(text).to_lowercase();
    if lower.contains("inf") || lower.contains("nan") {
        return false;
    }
    number_spans(text).iter().all(|&(s, e)| {
        std::str::from_utf8(&text[s..e]).ok().and_then(|n| n.replace('_', "").parse::<f64>().ok()).is_none_or(|x| {
            let a = x.abs();
            a == 0.0 || (1e-100..=1e100).contains(&a)
        })
    })
}

// ----------------------------------------------------------------- mutators --

/// Values a corrupted integer field likes to hold.
pub const INTERESTING_U32: [u32; 10] = [0, 1, 2, 0x7f, 0xff, 0xffff, 0x7fff_ffff, 0x8000_0000, 0xffff_fffe, u32::MAX];

/// Values a corrupted float field likes to hold.
pub const INTERESTING_F64: [f64; 12] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    -1.0,
    1e308,
    -1e308,
    f64::MIN_POSITIVE,
    5e-324,
    f64::EPSILON,
    1e-300,
];

/// One random byte-level mutation: bit flip, byte change, insertion, deletion, duplication of a
/// range, an interesting u32/u64/f64 written over, truncation.
pub fn mutate_bytes(rng: &mut Rng, b: &mut Vec<u8>) {
    if b.is_empty() {
        b.push(rng.next_u64() as u8);
        return;
    }
    let at = rng.below(b.len());
    match rng.below(10) {
        0 => b[at] ^= 1 << rng.below(8),
        1 => b[at] = rng.next_u64() as u8,
        2 => b[at] = *rng.pick(&[0u8, 0xff, 0x7f, 0x80, 1]),
        3 => {
            let n = 1 + rng.below(8);
            for _ in 0..n {
                b.insert(at, rng.next_u64() as u8);
            }
        }
        4 => {
            let n = (1 + rng.below(16)).min(b.len() - at);
            b.drain(at..at + n);
        }
        5 => {
            let n = (1 + rng.below(64)).min(b.len() - at);
            let span = b[at..at + n].to_vec();
            let to = rng.below(b.len() + 1);
            b.splice(to..to, span);
        }
        6 if at + 4 <= b.len() => b[at..at + 4].copy_from_slice(&rng.pick(&INTERESTING_U32).to_le_bytes()),
        7 if at + 8 <= b.len() => {
            let x = *rng.pick(&[0u64, 1, u32::MAX as u64, 1 << 32, 1 << 40, i64::MAX as u64, u64::MAX]);
            b[at..at + 8].copy_from_slice(&x.to_le_bytes());
        }
        8 if at + 8 <= b.len() => b[at..at + 8].copy_from_slice(&rng.pick(&INTERESTING_F64).to_le_bytes()),
        _ => b.truncate(at),
    }
}

/// Replacement tokens for a value in a text format (TOML or XML attribute).
pub const VALUE_TOKENS: [&str; 34] = [
    "nan",
    "+nan",
    "-nan",
    "inf",
    "-inf",
    "NaN",
    "1e309",
    "-1e309",
    "0",
    "-0.0",
    "-1",
    "1e308",
    "-1e308",
    "5e-324",
    "1e-300",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "1e3",
    "0.5",
    "\"\"",
    "\"x\"",
    "\"left\"",
    "[]",
    "[1, 2]",
    "[nan, nan]",
    "[0.1, 0.2, 0.3]",
    "{}",
    "true",
    "false",
    "1979-05-27",
    "'''",
    "\"\\u0000\"",
];

/// Byte ranges of the numbers of `text` (digits with sign, dot, exponent).
pub fn number_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let c = text[i];
        if c.is_ascii_digit()
            || ((c == b'-' || c == b'+' || c == b'.') && text.get(i + 1).is_some_and(u8::is_ascii_digit))
        {
            let s = i;
            i += 1;
            while i < text.len()
                && (text[i].is_ascii_digit()
                    || matches!(text[i], b'.' | b'e' | b'E' | b'_')
                    || (matches!(text[i], b'-' | b'+') && matches!(text[i - 1], b'e' | b'E')))
            {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

/// Byte ranges of the words (identifiers) of `text`.
pub fn word_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        if text[i].is_ascii_alphabetic() || text[i] == b'_' {
            let s = i;
            while i < text.len() && (text[i].is_ascii_alphanumeric() || text[i] == b'_') {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

/// Line ranges (each with its newline).
pub fn line_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut s = 0;
    for (i, &c) in text.iter().enumerate() {
        if c == b'\n' {
            out.push((s, i + 1));
            s = i + 1;
        }
    }
    if s < text.len() {
        out.push((s, text.len()));
    }
    out
}

/// One random text mutation: a number replaced by a hostile value (NaN, ±inf, huge, negative,
/// zero, wrong type), a word replaced by another word of the text or a hostile value, a line
/// deleted, duplicated or moved, a line of `extra` inserted, a truncation, or a byte-level
/// mutation (garbage).
pub fn mutate_text(rng: &mut Rng, t: &mut Vec<u8>, extra: &[&str]) {
    match rng.below(12) {
        0..=2 => {
            let spans = number_spans(t);
            if let Some(&(s, e)) = (!spans.is_empty()).then(|| rng.pick(&spans)) {
                t.splice(s..e, rng.pick(&VALUE_TOKENS).bytes());
            }
        }
        3 => {
            let spans = word_spans(t);
            if !spans.is_empty() {
                let (s, e) = *rng.pick(&spans);
                let replacement: Vec<u8> = if rng.chance(0.5) {
                    let (s2, e2) = *rng.pick(&spans);
                    t[s2..e2].to_vec()
                } else {
                    rng.pick(&VALUE_TOKENS).as_bytes().to_vec()
                };
                t.splice(s..e, replacement);
            }
        }
        4 | 5 => {
            let lines = line_spans(t);
            if !lines.is_empty() {
                let (s, e) = *rng.pick(&lines);
                match rng.below(3) {
                    0 => {
                        t.drain(s..e);
                    }
                    1 => {
                        let l = t[s..e].to_vec();
                        t.splice(s..s, l);
                    }
                    _ => {
                        let l: Vec<u8> = t.drain(s..e).collect();
                        let lines = line_spans(t);
                        let at = if lines.is_empty() { 0 } else { rng.pick(&lines).0 };
                        t.splice(at..at, l);
                    }
                }
            }
        }
        6 if !extra.is_empty() => {
            let lines = line_spans(t);
            let at = if lines.is_empty() { 0 } else { rng.pick(&lines).0 };
            let mut l = rng.pick(extra).as_bytes().to_vec();
            l.push(b'\n');
            t.splice(at..at, l);
        }
        7 => {
            let at = rng.below(t.len() + 1);
            t.truncate(at);
        }
        _ => mutate_bytes(rng, t),
    }
}
