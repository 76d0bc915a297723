//! The versioned trajectory artifact written by `exo-opt` and played by
//! `exo-run`: one reader/writer shared by both.
//!
//! An artifact holds the solution of the walking OCP (thesis Problem 2.1,
//! §2.2.2–2.2.3) as the direct-collocation knots of every domain, the solver
//! outcome, and the exact text of the problem description (TOML) and of the
//! model URDF it was solved for, with their hashes: an artifact is
//! self-contained. Between knots [`Artifact::sample`] evaluates the collocation's own
//! interpolation, so a consumer gets q(t), v(t), a(t), τ(t) at any t — the
//! trajectory 𝒬 of thesis (2.15).
//!
//! The byte layout, the versioning policy and the interpolation formulas are
//! specified in `docs/artifact-format.md`; [`format`](mod@format) implements them.
//!
//! Reading never panics, whatever the input: every failure is an
//! [`ArtifactError`] naming the file and what is wrong. Writing is atomic.

pub mod format;
pub mod interpolation;
pub mod testing;

use std::fs;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use sha2::{Digest, Sha256};
use thiserror::Error;

use crate::symmetry::SymmetryMap;

pub use interpolation::Sample;

/// Major version of the format this crate reads and writes. A reader rejects
/// every other major version.
pub const FORMAT_MAJOR: u16 = 1;
/// Minor version this crate writes; it reads minors [`FORMAT_OLDEST_MINOR`]
/// to this one. 1.2 added the solver's multipliers ([`Duals`]) after the knots.
pub const FORMAT_MINOR: u16 = 2;
/// Oldest minor version this crate reads. Version 1.0 (no embedded sources)
/// was never released and is not read.
pub const FORMAT_OLDEST_MINOR: u16 = 1;
/// The version written by [`Artifact::write`] and [`Artifact::to_bytes`].
pub const FORMAT_VERSION: (u16, u16) = (FORMAT_MAJOR, FORMAT_MINOR);
/// The first 8 bytes of every artifact.
pub const MAGIC: [u8; 8] = *b"EXOTRAJ\0";

/// SHA-256 of `bytes`: the content hash of a problem description or of a
/// model URDF, as stored in [`Header::problem_hash`] and [`Header::model_hash`]
/// (the hashes of [`Artifact::problem_toml`] and [`Artifact::model_urdf`]).
pub fn content_hash(bytes: &[u8]) -> [u8; 32] {
    Sha256::digest(bytes).into()
}

/// Lower-case hexadecimal spelling of a hash.
pub fn hex(hash: &[u8; 32]) -> String {
    hash.iter().map(|b| format!("{b:02x}")).collect()
}

/// Why an artifact could not be read or written. Every variant names the
/// file (`path`; `<memory>` for in-memory buffers without a name).
#[derive(Debug, Error)]
pub enum ArtifactError {
    #[error("{path}: cannot {op}: {source}")]
    Io { path: String, op: &'static str, source: std::io::Error },
    #[error("{path}: not an exo trajectory artifact: the file does not start with the magic bytes \"EXOTRAJ\\0\"")]
    BadMagic { path: String },
    /// `supported` is the newest version the reader reads; it reads minors
    /// [`FORMAT_OLDEST_MINOR`] to `supported.1` of major `supported.0`.
    #[error(
        "{path}: artifact format version {}.{} is not supported: this reader reads versions {}.{FORMAT_OLDEST_MINOR} to {}.{}",
        found.0, found.1, supported.0, supported.0, supported.1
    )]
    UnsupportedVersion { path: String, found: (u16, u16), supported: (u16, u16) },
    #[error("{path}: truncated artifact: the file has {at} bytes, at least {needed} are needed")]
    Truncated { path: String, at: u64, needed: u64 },
    #[error("{path}: corrupted artifact: the SHA-256 checksum does not match the content")]
    Checksum { path: String },
    #[error("{path}: malformed artifact: {what}")]
    Malformed { path: String, what: String },
    #[error(
        "{path}: the artifact was computed for another model: artifact model hash {}, loaded model hash {}",
        hex(artifact_hash),
        hex(model_hash)
    )]
    ModelMismatch { path: String, artifact_hash: [u8; 32], model_hash: [u8; 32] },
}

/// The collocation scheme of the optimizer; it fixes the interpolation
/// between knots (see [`interpolation`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transcription {
    /// Hermite–Simpson: a midpoint knot inside every mesh segment; q, v
    /// cubic Hermite, a and τ quadratic.
    HermiteSimpson,
    /// Trapezoidal: mesh knots only; a and τ linear, q and v quadratic.
    Trapezoidal,
}

/// Solver outcome and provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Version of the file this header was read from. [`Artifact::write`]
    /// always writes [`FORMAT_VERSION`], whatever this field holds.
    pub format_version: (u16, u16),
    /// Version of the tool that wrote the artifact (e.g. `exo-opt 0.1.0`).
    pub tool_version: String,
    pub problem_name: String,
    /// [`content_hash`] of the problem description file
    /// ([`Artifact::problem_toml`]).
    pub problem_hash: [u8; 32],
    /// [`content_hash`] of the model URDF the problem was solved for
    /// ([`Artifact::model_urdf`]).
    pub model_hash: [u8; 32],
    /// Solver status as the solver spells it (e.g. `Solve_Succeeded`).
    pub solver_status: String,
    pub iterations: u32,
    pub objective: f64,
    /// Largest constraint violation of the returned point (≥ 0).
    pub max_constraint_violation: f64,
    /// Wall time of the solve (s) (≥ 0).
    pub solve_wall_time_s: f64,
    pub transcription: Transcription,
    /// Number of position coordinates (length of every knot's q).
    pub nq: usize,
    /// Number of velocity coordinates (length of v and a).
    pub nv: usize,
}

/// The kind of a contact: how the foot touches the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ContactKind {
    /// The sole rests flat on the ground.
    Flat,
    /// The foot rolls on its heel edge (foot-rolling gait, thesis §2.2.3).
    HeelEdge,
    /// The foot rolls on its toe edge (foot-rolling gait, thesis §2.2.3).
    ToeEdge,
}

impl ContactKind {
    /// The contact point in the contact (sole) frame, for a sole of length
    /// `length`: the frame's origin for a flat contact, the centre of the
    /// heel edge `(−length/2, 0, 0)` or of the toe edge `(+length/2, 0, 0)`,
    /// the point that stays still while the foot pitches about the edge
    /// (thesis §2.2.3). Wrenches of an edge contact act there
    /// (docs/artifact-format.md).
    pub fn point(self, length: f64) -> [f64; 3] {
        match self {
            ContactKind::Flat => [0.0; 3],
            ContactKind::HeelEdge => [-0.5 * length, 0.0, 0.0],
            ContactKind::ToeEdge => [0.5 * length, 0.0, 0.0],
        }
    }
}

/// One contact of a domain.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// A name of [`Artifact::contact_frames`].
    pub frame: String,
    pub kind: ContactKind,
}

/// The signed permutation used to play the mirrored copy of a cyclic domain:
/// `mirror(x)[i] = sign[i] · x[perm[i]]` for x = q, v, a (size nq = nv); τ is
/// mirrored by the same map restricted to the actuated coordinates. The same
/// structure as [`SymmetryMap`]'s `perm`/`sign`.
#[derive(Debug, Clone, PartialEq)]
pub struct MirrorSpec {
    pub perm: Vec<usize>,
    pub sign: Vec<f64>,
}

impl From<&SymmetryMap> for MirrorSpec {
    fn from(map: &SymmetryMap) -> Self {
        MirrorSpec { perm: map.perm.clone(), sign: map.sign.clone() }
    }
}

impl MirrorSpec {
    /// Mirrors a coordinate vector (q, v or a) into `out`.
    pub fn apply_into(&self, x: &[f64], out: &mut [f64]) {
        for i in 0..self.perm.len() {
            out[i] = self.sign[i] * x[self.perm[i]];
        }
    }
}

/// A contact phase (thesis §2.2.1 "domains"): STARTD, STARTS, CS, …
#[derive(Debug, Clone, PartialEq)]
pub struct Domain {
    pub name: String,
    /// Start time (s); domains are contiguous, the first starts at 0.
    pub t_start: f64,
    /// Duration (s), > 0.
    pub duration: f64,
    pub contacts: Vec<Contact>,
    /// Support polygon 𝒮𝒫 (thesis §2.1.3): convex, world x-y, counter-clockwise.
    pub support_polygon: Vec<[f64; 2]>,
    /// The domain can be looped onto itself by symmetrization (thesis (2.12e)).
    pub cyclic: bool,
    /// How the mirrored copy of the domain is played.
    pub mirror: Option<MirrorSpec>,
}

/// One collocation point.
#[derive(Debug, Clone, PartialEq)]
pub struct Knot {
    pub t: f64,
    /// Index in [`Artifact::domains`].
    pub domain: u16,
    /// Hermite–Simpson interior collocation point (the segment midpoint).
    pub is_midpoint: bool,
    /// Generalized positions (2.1), size nq.
    pub q: Vec<f64>,
    /// Generalized velocities (2.2), size nv.
    pub v: Vec<f64>,
    /// Generalized accelerations (2.2), size nv.
    pub a: Vec<f64>,
    /// Actuated joint torques (2.6), one per [`Artifact::actuated`] coordinate.
    pub tau: Vec<f64>,
    /// One wrench per contact of the knot's domain, in its order: force then
    /// moment about the contact point ([`ContactKind::point`]: the contact frame's origin for a
    /// flat contact, the centre of the edge for a heel or toe contact), world axes.
    pub wrenches: Vec<[f64; 6]>,
    /// CoM c (2.7), world frame.
    pub com: [f64; 3],
    pub com_vel: [f64; 3],
    pub com_acc: [f64; 3],
    /// CoP p (2.9), world x-y.
    pub cop: [f64; 2],
    /// DCM ξ = c^{x,y} + ċ^{x,y}/ω, ω = √(g/c^z) (2.8), world x-y.
    pub dcm: [f64; 2],
}

/// A solved walking trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Artifact {
    pub header: Header,
    /// The exact text of the problem description file (TOML);
    /// [`Header::problem_hash`] is its [`content_hash`].
    pub problem_toml: String,
    /// The exact URDF text of the model the problem was solved for;
    /// [`Header::model_hash`] is its [`content_hash`].
    pub model_urdf: String,
    pub domains: Vec<Domain>,
    /// Sorted by t; a domain boundary holds two knots with the same t, the
    /// last of one domain then the first of the next.
    pub knots: Vec<Knot>,
    /// One name per velocity coordinate, in model order (`Model::joints`).
    pub joint_names: Vec<String>,
    /// Indices in v of the actuated coordinates, increasing: τ\[i\] acts on
    /// v\[actuated\[i\]\] (the matrix H of (2.10)).
    pub actuated: Vec<usize>,
    /// The frames contacts refer to.
    pub contact_frames: Vec<String>,
    /// The solver's multipliers at the solution (since 1.2; `None` in a 1.1 file or when the
    /// writer had none), so that a warm start from this artifact can start from them too.
    pub duals: Option<Duals>,
}

/// The multipliers of the nonlinear program at its solution, in its own order of rows and
/// variables (those of the transcription that solved it, `exo_opt::transcription`), in the
/// units of the artifact's physical variables: with `∇f + Jᵀλ − z_l + z_u = 0` (Ipopt's
/// convention), `constraints` is λ and `bounds` is `z_l − z_u`, one per variable (a variable's
/// two bounds are not active at once at a solution, and the inactive one's multiplier, of the
/// order of the barrier parameter, is dropped; a variable fixed by equal bounds is a
/// parameter to Ipopt 3.11, which gives it none: 0). They mean something only to a problem with
/// the same rows and variables; a reader that cannot tell ignores them.
#[derive(Debug, Clone, PartialEq)]
pub struct Duals {
    pub constraints: Vec<f64>,
    pub bounds: Vec<f64>,
}

/// Caps on sizes: a reader rejects larger values before allocating.
pub mod limits {
    /// Bytes of one string.
    pub const MAX_STRING: usize = 1 << 20;
    /// Bytes of each embedded source text (problem TOML, model URDF): 16 MiB.
    pub const MAX_SOURCE: usize = 16 << 20;
    /// nq, nv.
    pub const MAX_DIM: usize = 4096;
    /// Contact frames, and contacts of one domain.
    pub const MAX_CONTACTS: usize = 256;
    /// Vertices of one support polygon.
    pub const MAX_POLYGON: usize = 1024;
    /// Domains (knots address them by u16).
    pub const MAX_DOMAINS: usize = 1 << 16;
    /// Knots.
    pub const MAX_KNOTS: usize = 1 << 24;
    /// Entries of each vector of [`super::Duals`].
    pub const MAX_DUALS: usize = 1 << 26;
}

/// Tolerance on times that are derived from one another (domain starts and
/// ends, midpoints): `TIME_RTOL · max(1, |t|)`.
const TIME_RTOL: f64 = 1e-9;

fn time_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TIME_RTOL * a.abs().max(b.abs()).max(1.0)
}

impl Artifact {
    /// Adds to `model` (the embedded one, or a model given for this artifact) the frames the
    /// problem's `[feet]` define ([`crate::feet::add_frames`]: sole frames given as offsets on
    /// a link, force-sensor points) and resolves the feet, in `[feet]` order. Idempotent.
    pub fn feet(&self, model: &mut crate::Model) -> Result<Vec<crate::feet::Foot>, String> {
        let specs = crate::feet::parse(&self.problem_toml).map_err(|e| format!("embedded problem: {e}"))?;
        crate::feet::add_frames(model, &specs).map_err(|e| format!("embedded problem: {e}"))
    }

    /// Reads and validates an artifact.
    pub fn read(path: impl AsRef<Path>) -> Result<Artifact, ArtifactError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let bytes = fs::read(path).map_err(|source| ArtifactError::Io { path: name.clone(), op: "read", source })?;
        Artifact::from_bytes(&bytes, &name)
    }

    /// Reads an artifact and checks it was computed for the model whose URDF
    /// is `model_urdf_bytes`: [`ArtifactError::ModelMismatch`] otherwise.
    pub fn read_for_model(path: impl AsRef<Path>, model_urdf_bytes: &[u8]) -> Result<Artifact, ArtifactError> {
        let artifact = Artifact::read(path.as_ref())?;
        artifact.check_model(model_urdf_bytes, &path.as_ref().display().to_string())?;
        Ok(artifact)
    }

    /// [`ArtifactError::ModelMismatch`] unless the artifact's model hash is
    /// the [`content_hash`] of `model_urdf_bytes`; `origin` names the artifact.
    pub fn check_model(&self, model_urdf_bytes: &[u8], origin: &str) -> Result<(), ArtifactError> {
        let model_hash = content_hash(model_urdf_bytes);
        if model_hash != self.header.model_hash {
            return Err(ArtifactError::ModelMismatch {
                path: origin.to_string(),
                artifact_hash: self.header.model_hash,
                model_hash,
            });
        }
        Ok(())
    }

    /// Decodes and validates an artifact; `origin` names it in errors.
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Artifact, ArtifactError> {
        let artifact = format::decode(bytes, origin)?;
        artifact.validate_named(origin)?;
        Ok(artifact)
    }

    /// Validates and encodes the artifact (layout in `docs/artifact-format.md`).
    pub fn to_bytes(&self) -> Result<Vec<u8>, ArtifactError> {
        self.validate()?;
        Ok(format::encode(self))
    }

    /// Validates, then writes atomically: the bytes go to a temporary file in
    /// the same directory, which is fsynced and renamed onto `path`. On any
    /// error `path` is untouched and no temporary file is left behind.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), ArtifactError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        self.validate_named(&name)?;
        let bytes = format::encode(self);
        write_atomic(path, &bytes).map_err(|(op, source)| ArtifactError::Io { path: name, op, source })
    }

    /// End time T of the trajectory (the last knot's t).
    pub fn duration(&self) -> f64 {
        self.knots.last().map_or(0.0, |k| k.t)
    }

    /// Checks the invariants every reader relies on (see
    /// `docs/artifact-format.md`, "Validity"): [`ArtifactError::Malformed`]
    /// naming the first violation.
    pub fn validate(&self) -> Result<(), ArtifactError> {
        self.validate_named("<artifact>")
    }

    fn validate_named(&self, path: &str) -> Result<(), ArtifactError> {
        self.check().map_err(|what| ArtifactError::Malformed { path: path.to_string(), what })
    }

    fn check(&self) -> Result<(), String> {
        use limits::*;
        let h = &self.header;
        let (nq, nv) = (h.nq, h.nv);
        let strings =
            [("tool version", &h.tool_version), ("problem name", &h.problem_name), ("solver status", &h.solver_status)];
        for (what, s) in strings {
            if s.len() > MAX_STRING {
                return Err(format!("{what} is {} bytes long, more than {MAX_STRING}", s.len()));
            }
        }
        let sources = [
            ("problem description", &self.problem_toml, &h.problem_hash),
            ("model URDF", &self.model_urdf, &h.model_hash),
        ];
        for (what, text, hash) in sources {
            if text.len() > MAX_SOURCE {
                return Err(format!("the embedded {what} is {} bytes long, more than {MAX_SOURCE}", text.len()));
            }
            let actual = content_hash(text.as_bytes());
            if actual != *hash {
                return Err(format!(
                    "the {what} hash {} is not the SHA-256 {} of the embedded {what}",
                    hex(hash),
                    hex(&actual)
                ));
            }
        }
        if !(1..=MAX_DIM).contains(&nq) || !(1..=MAX_DIM).contains(&nv) {
            return Err(format!("nq = {nq}, nv = {nv}: each must be in 1..={MAX_DIM}"));
        }
        if !h.objective.is_finite() {
            return Err(format!("objective {} is not finite", h.objective));
        }
        for (what, x) in
            [("max constraint violation", h.max_constraint_violation), ("solve wall time", h.solve_wall_time_s)]
        {
            if !x.is_finite() || x < 0.0 {
                return Err(format!("{what} {x} is not a finite non-negative number"));
            }
        }
        if self.joint_names.len() != nv {
            return Err(format!("{} joint names for nv = {nv} velocity coordinates", self.joint_names.len()));
        }
        if let Some(s) = self.joint_names.iter().find(|s| s.len() > MAX_STRING) {
            return Err(format!("a joint name is {} bytes long, more than {MAX_STRING}", s.len()));
        }
        if self.actuated.len() > nv {
            return Err(format!("{} actuated coordinates for nv = {nv}", self.actuated.len()));
        }
        for (i, &j) in self.actuated.iter().enumerate() {
            if j >= nv || (i > 0 && j <= self.actuated[i - 1]) {
                return Err(format!("actuated indices {:?} are not increasing indices below nv = {nv}", self.actuated));
            }
        }
        if self.contact_frames.len() > MAX_CONTACTS {
            return Err(format!("{} contact frames, more than {MAX_CONTACTS}", self.contact_frames.len()));
        }
        for (i, f) in self.contact_frames.iter().enumerate() {
            if f.len() > MAX_STRING {
                return Err(format!("a contact frame name is {} bytes long, more than {MAX_STRING}", f.len()));
            }
            if self.contact_frames[..i].contains(f) {
                return Err(format!("contact frame `{f}` is listed twice"));
            }
        }
        self.check_domains()?;
        self.check_knots()?;
        self.check_duals()
    }

    fn check_domains(&self) -> Result<(), String> {
        use limits::*;
        let (nq, nv) = (self.header.nq, self.header.nv);
        if self.domains.is_empty() || self.domains.len() > MAX_DOMAINS {
            return Err(format!("{} domains: there must be 1 to {MAX_DOMAINS}", self.domains.len()));
        }
        for (j, d) in self.domains.iter().enumerate() {
            let name = &d.name;
            if name.len() > MAX_STRING {
                return Err(format!("domain {j}: name is {} bytes long, more than {MAX_STRING}", name.len()));
            }
            if !d.t_start.is_finite() || !d.duration.is_finite() || d.duration <= 0.0 {
                return Err(format!(
                    "domain {j} `{name}`: start {} and duration {} must be finite, the duration positive",
                    d.t_start, d.duration
                ));
            }
            let expected = if j == 0 { 0.0 } else { self.domains[j - 1].t_start + self.domains[j - 1].duration };
            if !time_close(d.t_start, expected) {
                return Err(format!(
                    "domain {j} `{name}` starts at {} s, not at {expected} s: domains must be contiguous from 0",
                    d.t_start
                ));
            }
            if d.contacts.len() > MAX_CONTACTS {
                return Err(format!("domain {j} `{name}`: {} contacts, more than {MAX_CONTACTS}", d.contacts.len()));
            }
            for (c, contact) in d.contacts.iter().enumerate() {
                if !self.contact_frames.contains(&contact.frame) {
                    return Err(format!(
                        "domain {j} `{name}`: contact frame `{}` is not a contact frame",
                        contact.frame
                    ));
                }
                if d.contacts[..c].iter().any(|o| o.frame == contact.frame) {
                    return Err(format!("domain {j} `{name}`: contact frame `{}` appears twice", contact.frame));
                }
            }
            check_polygon(&d.support_polygon).map_err(|e| format!("domain {j} `{name}`: support polygon {e}"))?;
            if let Some(m) = &d.mirror {
                self.check_mirror(m, nq, nv).map_err(|e| format!("domain {j} `{name}`: mirror {e}"))?;
            }
        }
        Ok(())
    }

    fn check_mirror(&self, m: &MirrorSpec, nq: usize, nv: usize) -> Result<(), String> {
        if nq != nv {
            return Err(format!("needs nq = nv (nq = {nq}, nv = {nv})"));
        }
        if m.perm.len() != nq || m.sign.len() != nq {
            return Err(format!("has {} indices and {} signs for nq = {nq}", m.perm.len(), m.sign.len()));
        }
        let mut seen = vec![false; nq];
        for &p in &m.perm {
            if p >= nq || seen[p] {
                return Err(format!("{:?} is not a permutation of 0..{nq}", m.perm));
            }
            seen[p] = true;
        }
        if let Some(s) = m.sign.iter().find(|&&s| s != 1.0 && s != -1.0) {
            return Err(format!("sign {s} is not ±1"));
        }
        if let Some(&i) = self.actuated.iter().find(|&&i| self.actuated.binary_search(&m.perm[i]).is_err()) {
            return Err(format!("maps actuated coordinate {i} onto unactuated coordinate {}", m.perm[i]));
        }
        Ok(())
    }

    fn check_duals(&self) -> Result<(), String> {
        let Some(d) = &self.duals else { return Ok(()) };
        for (what, v) in [("constraint multipliers", &d.constraints), ("bound multipliers", &d.bounds)] {
            if v.len() > limits::MAX_DUALS {
                return Err(format!("{} {what}, more than {}", v.len(), limits::MAX_DUALS));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(format!("{what}: entry {i} is not finite ({})", v[i]));
            }
        }
        Ok(())
    }

    fn check_knots(&self) -> Result<(), String> {
        let h = &self.header;
        let n = self.knots.len();
        if !(2..=limits::MAX_KNOTS).contains(&n) {
            return Err(format!("{n} knots: there must be 2 to {}", limits::MAX_KNOTS));
        }
        let nu = self.actuated.len();
        for (i, k) in self.knots.iter().enumerate() {
            let at = || format!("knot {i} (t = {} s)", k.t);
            let Some(d) = self.domains.get(k.domain as usize) else {
                return Err(format!("{}: domain {} does not exist", at(), k.domain));
            };
            let lens =
                [("q", k.q.len(), h.nq), ("v", k.v.len(), h.nv), ("a", k.a.len(), h.nv), ("tau", k.tau.len(), nu)];
            for (what, len, want) in lens.into_iter().chain([("wrenches", k.wrenches.len(), d.contacts.len())]) {
                if len != want {
                    return Err(format!("{}: {what} has {len} entries, {want} expected", at()));
                }
            }
            let finite = k.t.is_finite()
                && [&k.q, &k.v, &k.a, &k.tau].iter().all(|x| x.iter().all(|x| x.is_finite()))
                && k.wrenches.iter().flatten().chain(&k.com).chain(&k.com_vel).chain(&k.com_acc).all(|x| x.is_finite())
                && k.cop.iter().chain(&k.dcm).all(|x| x.is_finite());
            if !finite {
                return Err(format!("{}: a value is not finite", at()));
            }
            if k.is_midpoint && h.transcription == Transcription::Trapezoidal {
                return Err(format!("{}: a midpoint knot in a trapezoidal artifact", at()));
            }
            let first_of_domain = i == 0 || self.knots[i - 1].domain != k.domain;
            let last_of_domain = i + 1 == n || self.knots[i + 1].domain != k.domain;
            if first_of_domain {
                let want = if i == 0 { 0 } else { self.knots[i - 1].domain as usize + 1 };
                if k.domain as usize != want {
                    return Err(format!(
                        "{}: domain {} follows domain {}: knots must visit domains in order",
                        at(),
                        k.domain,
                        want as i64 - 1
                    ));
                }
                if !time_close(k.t, d.t_start) {
                    return Err(format!(
                        "{}: the first knot of domain `{}` is not at its start {} s",
                        at(),
                        d.name,
                        d.t_start
                    ));
                }
                if i > 0 && k.t != self.knots[i - 1].t {
                    return Err(format!(
                        "{}: the first knot of domain `{}` is not at the time of the last knot of the previous domain ({} s)",
                        at(),
                        d.name,
                        self.knots[i - 1].t
                    ));
                }
            } else if k.t <= self.knots[i - 1].t {
                return Err(format!("{}: knots are not sorted by increasing t", at()));
            }
            if last_of_domain {
                if first_of_domain {
                    return Err(format!("{}: domain `{}` has a single knot", at(), d.name));
                }
                let end = d.t_start + d.duration;
                if !time_close(k.t, end) {
                    return Err(format!("{}: the last knot of domain `{}` is not at its end {end} s", at(), d.name));
                }
            }
            if k.is_midpoint {
                if first_of_domain || last_of_domain || self.knots[i - 1].is_midpoint || self.knots[i + 1].is_midpoint {
                    return Err(format!("{}: a midpoint knot must lie between two mesh knots of its domain", at()));
                }
                let mid = 0.5 * (self.knots[i - 1].t + self.knots[i + 1].t);
                if !time_close(k.t, mid) {
                    return Err(format!("{}: a midpoint knot not at its segment's midpoint {mid} s", at()));
                }
            } else if h.transcription == Transcription::HermiteSimpson
                && !first_of_domain
                && !self.knots[i - 1].is_midpoint
            {
                return Err(format!("{}: Hermite–Simpson mesh segment without a midpoint knot", at()));
            }
        }
        Ok(())
    }
}

/// A support polygon is empty, a point, a segment, or a convex
/// counter-clockwise polygon with positive area.
fn check_polygon(p: &[[f64; 2]]) -> Result<(), String> {
    if p.len() > limits::MAX_POLYGON {
        return Err(format!("has {} vertices, more than {}", p.len(), limits::MAX_POLYGON));
    }
    if p.iter().flatten().any(|x| !x.is_finite()) {
        return Err("has a non-finite vertex".into());
    }
    if p.len() < 3 {
        return Ok(());
    }
    let n = p.len();
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let scale = p.iter().flatten().fold(1.0f64, |m, x| m.max(x.abs()));
    let tol = 1e-12 * scale * scale;
    let mut area = 0.0;
    for i in 0..n {
        let (a, b, c) = (p[i], p[(i + 1) % n], p[(i + 2) % n]);
        if cross(a, b, c) < -tol {
            return Err(format!("is not convex counter-clockwise at vertex {}", (i + 1) % n));
        }
        area += a[0] * b[1] - b[0] * a[1];
    }
    if area <= tol {
        return Err(format!("has non-positive signed area {}", 0.5 * area));
    }
    Ok(())
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Temp file in the target's directory, fsync, rename, fsync the directory; on error the step
/// that failed and its I/O error, and the target untouched. Also the campaign outputs' writer
/// (`exo-run campaign`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), (&'static str, std::io::Error)> {
    let file_name = path
        .file_name()
        .ok_or(("write", std::io::Error::new(std::io::ErrorKind::InvalidInput, "the path names no file")))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let (tmp, mut file) = loop {
        let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut name = std::ffi::OsString::from(".");
        name.push(file_name);
        name.push(format!(".{}.{n}.tmp", std::process::id()));
        let tmp = dir.join(name);
        match fs::OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => break (tmp, f),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && n < 1 << 20 => continue,
            Err(e) => return Err(("create a temporary file in the target directory", e)),
        }
    };
    let result = (|| {
        file.write_all(bytes).map_err(|e| ("write the temporary file", e))?;
        file.sync_all().map_err(|e| ("fsync the temporary file", e))?;
        drop(file);
        fs::rename(&tmp, path).map_err(|e| ("rename the temporary file onto the target", e))
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    // Make the rename durable; not every file system can fsync a directory.
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}
