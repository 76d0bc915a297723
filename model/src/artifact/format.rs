//! Byte-level encoding and decoding of an [`Artifact`], little-endian, as
//! specified in `docs/artifact-format.md`:
//!
//! ```text
//! magic "EXOTRAJ\0" | u16 major | u16 minor | u64 payload length | payload | SHA-256 of all bytes before it
//! ```
//!
//! The payload starts with the header fields, then the embedded problem
//! description (TOML) and model URDF texts (version 1.1), the model layout,
//! the domains, the knots and (version 1.2) the solver's multipliers.
//!
//! The decoder never panics: it reads through a bounds-checked cursor,
//! checks every count against a cap and against the bytes that remain before
//! allocating, and reports every failure as an [`ArtifactError`].

use sha2::{Digest, Sha256};

use super::limits::*;
use super::{
    Artifact, ArtifactError, Contact, ContactKind, Domain, Duals, FORMAT_MAJOR, FORMAT_MINOR, FORMAT_OLDEST_MINOR,
    Header, Knot, MAGIC, MirrorSpec, Transcription,
};

/// Bytes before the payload: magic, major, minor, payload length.
pub const PREAMBLE_LEN: usize = 8 + 2 + 2 + 8;
/// Bytes of the trailing checksum.
pub const CHECKSUM_LEN: usize = 32;

const TRANSCRIPTION_HS: u8 = 0;
const TRANSCRIPTION_TRAPEZOIDAL: u8 = 1;

fn contact_kind_code(kind: ContactKind) -> u8 {
    match kind {
        ContactKind::Flat => 0,
        ContactKind::HeelEdge => 1,
        ContactKind::ToeEdge => 2,
    }
}

fn contact_kind_from(code: u8) -> Option<ContactKind> {
    match code {
        0 => Some(ContactKind::Flat),
        1 => Some(ContactKind::HeelEdge),
        2 => Some(ContactKind::ToeEdge),
        _ => None,
    }
}

// ---------------------------------------------------------------- encoding

struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, x: u8) {
        self.0.push(x);
    }
    fn u16(&mut self, x: u16) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u32(&mut self, x: u32) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    /// A count or index; validation bounds them far below `u32::MAX`.
    fn len(&mut self, n: usize) {
        self.u32(u32::try_from(n).expect("validated counts fit in u32"));
    }
    fn f64(&mut self, x: f64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn f64s(&mut self, xs: &[f64]) {
        for &x in xs {
            self.f64(x);
        }
    }
    fn str(&mut self, s: &str) {
        self.len(s.len());
        self.0.extend_from_slice(s.as_bytes());
    }
    fn strs(&mut self, v: &[String]) {
        self.len(v.len());
        for s in v {
            self.str(s);
        }
    }
}

/// Encodes an artifact that satisfies [`Artifact::validate`] (the caller
/// checks; on an invalid artifact the output may not decode).
pub fn encode(a: &Artifact) -> Vec<u8> {
    let mut w = Writer(Vec::with_capacity(PREAMBLE_LEN + 64 * 1024));
    w.0.extend_from_slice(&MAGIC);
    w.u16(FORMAT_MAJOR);
    w.u16(FORMAT_MINOR);
    w.0.extend_from_slice(&[0; 8]); // payload length, patched below

    let h = &a.header;
    w.str(&h.tool_version);
    w.str(&h.problem_name);
    w.0.extend_from_slice(&h.problem_hash);
    w.0.extend_from_slice(&h.model_hash);
    w.str(&h.solver_status);
    w.u32(h.iterations);
    w.f64(h.objective);
    w.f64(h.max_constraint_violation);
    w.f64(h.solve_wall_time_s);
    w.u8(match h.transcription {
        Transcription::HermiteSimpson => TRANSCRIPTION_HS,
        Transcription::Trapezoidal => TRANSCRIPTION_TRAPEZOIDAL,
    });
    w.len(h.nq);
    w.len(h.nv);
    w.str(&a.problem_toml);
    w.str(&a.model_urdf);

    w.strs(&a.joint_names);
    w.len(a.actuated.len());
    for &i in &a.actuated {
        w.len(i);
    }
    w.strs(&a.contact_frames);

    w.len(a.domains.len());
    for d in &a.domains {
        w.str(&d.name);
        w.f64(d.t_start);
        w.f64(d.duration);
        w.len(d.contacts.len());
        for c in &d.contacts {
            w.str(&c.frame);
            w.u8(contact_kind_code(c.kind));
        }
        w.len(d.support_polygon.len());
        for p in &d.support_polygon {
            w.f64s(p);
        }
        w.u8(d.cyclic as u8);
        match &d.mirror {
            None => w.u8(0),
            Some(m) => {
                w.u8(1);
                w.len(m.perm.len());
                for &p in &m.perm {
                    w.len(p);
                }
                w.len(m.sign.len());
                w.f64s(&m.sign);
            }
        }
    }

    w.len(a.knots.len());
    for k in &a.knots {
        w.f64(k.t);
        w.u16(k.domain);
        w.u8(k.is_midpoint as u8);
        w.f64s(&k.q);
        w.f64s(&k.v);
        w.f64s(&k.a);
        w.f64s(&k.tau);
        for f in &k.wrenches {
            w.f64s(f);
        }
        w.f64s(&k.com);
        w.f64s(&k.com_vel);
        w.f64s(&k.com_acc);
        w.f64s(&k.cop);
        w.f64s(&k.dcm);
    }
    match &a.duals {
        None => w.u8(0),
        Some(d) => {
            w.u8(1);
            for v in [&d.constraints, &d.bounds] {
                w.len(v.len());
                w.f64s(v);
            }
        }
    }

    let mut bytes = w.0;
    let payload_len = (bytes.len() - PREAMBLE_LEN) as u64;
    bytes[12..20].copy_from_slice(&payload_len.to_le_bytes());
    let checksum = Sha256::digest(&bytes);
    bytes.extend_from_slice(&checksum);
    bytes
}

// ---------------------------------------------------------------- decoding

/// Bounds-checked little-endian cursor over the payload. Running out of
/// payload is `Malformed`: the checksum already vouched for the bytes, so the
/// writer's counts and its data disagree.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    origin: &'a str,
}

impl<'a> Reader<'a> {
    fn malformed(&self, what: String) -> ArtifactError {
        ArtifactError::Malformed { path: self.origin.to_string(), what }
    }

    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], ArtifactError> {
        if n > self.remaining() {
            return Err(self.malformed(format!(
                "the payload ends inside {what} (payload offset {}, {n} bytes needed, {} left)",
                self.pos,
                self.remaining()
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], ArtifactError> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N, what)?);
        Ok(out)
    }

    fn u8(&mut self, what: &str) -> Result<u8, ArtifactError> {
        Ok(self.array::<1>(what)?[0])
    }

    fn bool(&mut self, what: &str) -> Result<bool, ArtifactError> {
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(self.malformed(format!("{what} is {b}, neither 0 nor 1"))),
        }
    }

    fn u16(&mut self, what: &str) -> Result<u16, ArtifactError> {
        Ok(u16::from_le_bytes(self.array(what)?))
    }

    fn u32(&mut self, what: &str) -> Result<u32, ArtifactError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    fn f64(&mut self, what: &str) -> Result<f64, ArtifactError> {
        Ok(f64::from_le_bytes(self.array(what)?))
    }

    fn f64_array<const N: usize>(&mut self, what: &str) -> Result<[f64; N], ArtifactError> {
        let mut out = [0.0; N];
        for x in &mut out {
            *x = self.f64(what)?;
        }
        Ok(out)
    }

    fn f64_vec(&mut self, n: usize, what: &str) -> Result<Vec<f64>, ArtifactError> {
        self.fits(n, 8, what)?;
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// Rejects `n` items of at least `min_size` bytes each when they cannot
    /// fit in what remains, before anything is allocated for them.
    fn fits(&self, n: usize, min_size: usize, what: &str) -> Result<(), ArtifactError> {
        if n.checked_mul(min_size).is_none_or(|b| b > self.remaining()) {
            return Err(self.malformed(format!(
                "{what}: {n} items of at least {min_size} bytes cannot fit in the {} bytes left of the payload",
                self.remaining()
            )));
        }
        Ok(())
    }

    /// A u32 count, at most `cap`, of items of at least `min_size` bytes.
    fn count(&mut self, cap: usize, min_size: usize, what: &str) -> Result<usize, ArtifactError> {
        let n = self.u32(what)? as usize;
        if n > cap {
            return Err(self.malformed(format!("{what}: count {n} exceeds the limit {cap}")));
        }
        self.fits(n, min_size, what)?;
        Ok(n)
    }

    fn str(&mut self, what: &str) -> Result<String, ArtifactError> {
        self.str_capped(MAX_STRING, what)
    }

    /// A `str` of at most `cap` bytes.
    fn str_capped(&mut self, cap: usize, what: &str) -> Result<String, ArtifactError> {
        let n = self.count(cap, 1, what)?;
        let at = self.pos;
        let bytes = self.take(n, what)?;
        String::from_utf8(bytes.to_vec())
            .map_err(|_| self.malformed(format!("{what} at payload offset {at} is not valid UTF-8")))
    }

    fn strs(&mut self, cap: usize, what: &str) -> Result<Vec<String>, ArtifactError> {
        let n = self.count(cap, 4, what)?;
        (0..n).map(|_| self.str(what)).collect()
    }

    fn indices(&mut self, cap: usize, what: &str) -> Result<Vec<usize>, ArtifactError> {
        let n = self.count(cap, 4, what)?;
        (0..n).map(|_| self.u32(what).map(|i| i as usize)).collect()
    }
}

/// Decodes the envelope and the payload; the caller validates the result.
pub fn decode(bytes: &[u8], origin: &str) -> Result<Artifact, ArtifactError> {
    let path = || origin.to_string();
    let len = bytes.len() as u64;
    let min_len = (PREAMBLE_LEN + CHECKSUM_LEN) as u64;
    let magic_len = bytes.len().min(MAGIC.len());
    if bytes[..magic_len] != MAGIC[..magic_len] {
        return Err(ArtifactError::BadMagic { path: path() });
    }
    if bytes.len() < 12 {
        return Err(ArtifactError::Truncated { path: path(), at: len, needed: min_len });
    }
    let major = u16::from_le_bytes([bytes[8], bytes[9]]);
    let minor = u16::from_le_bytes([bytes[10], bytes[11]]);
    if major != FORMAT_MAJOR || !(FORMAT_OLDEST_MINOR..=FORMAT_MINOR).contains(&minor) {
        return Err(ArtifactError::UnsupportedVersion {
            path: path(),
            found: (major, minor),
            supported: (FORMAT_MAJOR, FORMAT_MINOR),
        });
    }
    if bytes.len() < PREAMBLE_LEN {
        return Err(ArtifactError::Truncated { path: path(), at: len, needed: min_len });
    }
    let mut payload_len = [0; 8];
    payload_len.copy_from_slice(&bytes[12..20]);
    let payload_len = u64::from_le_bytes(payload_len);
    let needed = payload_len.saturating_add(min_len);
    if len < needed {
        return Err(ArtifactError::Truncated { path: path(), at: len, needed });
    }
    if len > needed {
        return Err(ArtifactError::Malformed {
            path: path(),
            what: format!("{} bytes follow the checksum (the header declares {needed} bytes in all)", len - needed),
        });
    }
    let body_len = bytes.len() - CHECKSUM_LEN;
    let computed = Sha256::digest(&bytes[..body_len]);
    if computed.as_slice() != &bytes[body_len..] {
        return Err(ArtifactError::Checksum { path: path() });
    }
    let mut r = Reader { buf: &bytes[PREAMBLE_LEN..body_len], pos: 0, origin };
    let artifact = decode_payload(&mut r, (major, minor))?;
    if r.remaining() != 0 {
        return Err(r.malformed(format!("{} unread bytes at the end of the payload", r.remaining())));
    }
    Ok(artifact)
}

fn decode_payload(r: &mut Reader, version: (u16, u16)) -> Result<Artifact, ArtifactError> {
    let tool_version = r.str("tool version")?;
    let problem_name = r.str("problem name")?;
    let problem_hash = r.array("problem hash")?;
    let model_hash = r.array("model hash")?;
    let solver_status = r.str("solver status")?;
    let iterations = r.u32("iteration count")?;
    let objective = r.f64("objective")?;
    let max_constraint_violation = r.f64("max constraint violation")?;
    let solve_wall_time_s = r.f64("solve wall time")?;
    let transcription = match r.u8("transcription")? {
        TRANSCRIPTION_HS => Transcription::HermiteSimpson,
        TRANSCRIPTION_TRAPEZOIDAL => Transcription::Trapezoidal,
        b => return Err(r.malformed(format!("unknown transcription code {b}"))),
    };
    let nq = r.u32("nq")? as usize;
    let nv = r.u32("nv")? as usize;
    if !(1..=MAX_DIM).contains(&nq) || !(1..=MAX_DIM).contains(&nv) {
        return Err(r.malformed(format!("nq = {nq}, nv = {nv}: each must be in 1..={MAX_DIM}")));
    }
    let problem_toml = r.str_capped(MAX_SOURCE, "problem description")?;
    let model_urdf = r.str_capped(MAX_SOURCE, "model URDF")?;
    let header = Header {
        format_version: version,
        tool_version,
        problem_name,
        problem_hash,
        model_hash,
        solver_status,
        iterations,
        objective,
        max_constraint_violation,
        solve_wall_time_s,
        transcription,
        nq,
        nv,
    };

    let joint_names = r.strs(MAX_DIM, "joint names")?;
    let actuated = r.indices(MAX_DIM, "actuated indices")?;
    let contact_frames = r.strs(MAX_CONTACTS, "contact frames")?;

    let n_domains = r.count(MAX_DOMAINS, 4 + 8 + 8 + 4 + 4 + 1 + 1, "domains")?;
    let mut domains = Vec::with_capacity(n_domains);
    for j in 0..n_domains {
        let name = r.str(&format!("domain {j} name"))?;
        let t_start = r.f64("domain start")?;
        let duration = r.f64("domain duration")?;
        let n_contacts = r.count(MAX_CONTACTS, 5, &format!("domain {j} contacts"))?;
        let mut contacts = Vec::with_capacity(n_contacts);
        for _ in 0..n_contacts {
            let frame = r.str(&format!("domain {j} contact frame"))?;
            let code = r.u8("contact kind")?;
            let kind = contact_kind_from(code)
                .ok_or_else(|| r.malformed(format!("domain {j}: unknown contact kind code {code}")))?;
            contacts.push(Contact { frame, kind });
        }
        let n_vertices = r.count(MAX_POLYGON, 16, &format!("domain {j} support polygon"))?;
        let support_polygon =
            (0..n_vertices).map(|_| r.f64_array::<2>("support polygon vertex")).collect::<Result<_, _>>()?;
        let cyclic = r.bool(&format!("domain {j} cyclic flag"))?;
        let mirror = if r.bool(&format!("domain {j} mirror flag"))? {
            let perm = r.indices(MAX_DIM, &format!("domain {j} mirror permutation"))?;
            let n_sign = r.count(MAX_DIM, 8, &format!("domain {j} mirror signs"))?;
            let sign = r.f64_vec(n_sign, "mirror sign")?;
            Some(MirrorSpec { perm, sign })
        } else {
            None
        };
        domains.push(Domain { name, t_start, duration, contacts, support_polygon, cyclic, mirror });
    }

    let nu = actuated.len();
    let fixed = 8 + 2 + 1 + 8 * (nq + 2 * nv + nu) + 8 * (3 * 3 + 2 + 2);
    let n_knots = r.count(MAX_KNOTS, fixed, "knots")?;
    let mut knots = Vec::with_capacity(n_knots);
    for i in 0..n_knots {
        let t = r.f64("knot time")?;
        let domain = r.u16("knot domain")?;
        let Some(d) = domains.get(domain as usize) else {
            return Err(r.malformed(format!("knot {i} names domain {domain}, there are {n_domains}")));
        };
        let nc = d.contacts.len();
        let is_midpoint = r.bool(&format!("knot {i} midpoint flag"))?;
        let q = r.f64_vec(nq, "knot q")?;
        let v = r.f64_vec(nv, "knot v")?;
        let a = r.f64_vec(nv, "knot a")?;
        let tau = r.f64_vec(nu, "knot tau")?;
        r.fits(nc, 48, "knot wrenches")?;
        let wrenches = (0..nc).map(|_| r.f64_array::<6>("knot wrench")).collect::<Result<_, _>>()?;
        let com = r.f64_array("knot CoM")?;
        let com_vel = r.f64_array("knot CoM velocity")?;
        let com_acc = r.f64_array("knot CoM acceleration")?;
        let cop = r.f64_array("knot CoP")?;
        let dcm = r.f64_array("knot DCM")?;
        knots.push(Knot { t, domain, is_midpoint, q, v, a, tau, wrenches, com, com_vel, com_acc, cop, dcm });
    }
    let duals = if version.1 >= 2 && r.bool("multipliers flag")? {
        let n = r.count(MAX_DUALS, 8, "constraint multipliers")?;
        let constraints = r.f64_vec(n, "constraint multiplier")?;
        let n = r.count(MAX_DUALS, 8, "bound multipliers")?;
        let bounds = r.f64_vec(n, "bound multiplier")?;
        Some(Duals { constraints, bounds })
    } else {
        None
    };
    Ok(Artifact { header, problem_toml, model_urdf, domains, knots, joint_names, actuated, contact_frames, duals })
}

/// Recomputes the trailing checksum of an encoded artifact in place (for
/// tools and tests that patch bytes on purpose). Does nothing on a buffer
/// shorter than a checksum.
pub fn reseal(bytes: &mut [u8]) {
    if bytes.len() < CHECKSUM_LEN {
        return;
    }
    let body_len = bytes.len() - CHECKSUM_LEN;
    let checksum = Sha256::digest(&bytes[..body_len]);
    bytes[body_len..].copy_from_slice(&checksum);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifact::testing::{SyntheticSpec, synthetic};

    fn reader(buf: &[u8]) -> Reader<'_> {
        Reader { buf, pos: 0, origin: "unit" }
    }

    #[test]
    fn cursor_rejects_reads_past_the_end() {
        let mut r = reader(&[1, 2, 3]);
        assert_eq!(r.u16("x").unwrap(), 0x0201);
        assert!(matches!(r.u16("x"), Err(ArtifactError::Malformed { .. })));
        assert_eq!(r.u8("x").unwrap(), 3);
        assert!(r.u8("x").is_err());
    }

    #[test]
    fn counts_are_capped_before_allocation() {
        // A count that passes its cap but cannot fit in what remains.
        let mut buf = 1000u32.to_le_bytes().to_vec();
        buf.extend_from_slice(&[0; 100]);
        assert!(matches!(reader(&buf).count(4096, 8, "x"), Err(ArtifactError::Malformed { .. })));
        assert!(reader(&buf).count(4096, 0, "x").is_ok());
        assert!(matches!(reader(&buf).count(999, 0, "x"), Err(ArtifactError::Malformed { .. })));
        // usize overflow of count × size.
        assert!(reader(&[]).fits(usize::MAX, 2, "x").is_err());
    }

    #[test]
    fn booleans_and_utf8_are_checked() {
        assert!(reader(&[2]).bool("flag").is_err());
        let mut buf = 2u32.to_le_bytes().to_vec();
        buf.extend_from_slice(&[0xff, 0xfe]);
        assert!(matches!(reader(&buf).str("s"), Err(ArtifactError::Malformed { .. })));
    }

    #[test]
    fn a_sealed_but_invalid_artifact_is_malformed() {
        // The checksum vouches for the bytes, validation still runs on read.
        let mut a = synthetic(&SyntheticSpec::default());
        a.knots[3].v[0] = f64::NAN;
        let bytes = encode(&a);
        assert!(decode(&bytes, "unit").is_ok());
        let err = Artifact::from_bytes(&bytes, "unit").unwrap_err();
        assert!(matches!(err, ArtifactError::Malformed { .. }), "{err}");
        // An unknown contact kind code is rejected by the decoder. `left_sole`
        // appears first in the contact-frame list, then as domain 0's first
        // contact, followed by its kind code.
        let mut bytes = encode(&synthetic(&SyntheticSpec::default()));
        let name = b"left_sole";
        let hits: Vec<usize> = (0..bytes.len() - name.len()).filter(|&i| &bytes[i..i + name.len()] == name).collect();
        let kind_at = hits[1] + name.len();
        assert_eq!(bytes[kind_at], 0, "Flat");
        bytes[kind_at] = 7;
        reseal(&mut bytes);
        assert!(matches!(decode(&bytes, "unit"), Err(ArtifactError::Malformed { .. })));
    }
}
