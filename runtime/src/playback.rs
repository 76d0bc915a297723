//! Playback of a gait artifact as an endless walk (thesis §2.1.1, §2.2.1):
//! the start domains, then the cycle and its mirror image in turn for as
//! long as the requested duration allows, then the stop domains.
//!
//! The cycle is the run of consecutive cyclic domains: [CS] for the
//! flat-foot gait (§2.2.2), [CD, CS] for the foot-rolling gait (§2.2.3). The
//! periodicity constraint (2.12e) holds across the run: its end state is
//! the mirror image of its start state moved forward by one step,
//! `x(T) = M x(0) + s e_x`. So the run R followed by `M R + s e_x` (the
//! mirrored copy, moved forward by s) is continuous, and so is `M R + s e_x`
//! followed by `R + 2 s e_x`: an odd number of copies ends in the state R
//! ends in, moved forward by an even number of steps, where the stop domains
//! take over. Inside a copy the domains follow each other as in the
//! artifact, continuous by (2.12c)–(2.14).
//!
//! A mirrored copy swaps the left and right contacts; a contact keeps its
//! kind (a mirrored heel contact is a heel contact of the other foot).
//!
//! [`Playback::sample_into`] allocates nothing: it is called every tick.

use std::ops::Range;

use exo_model::artifact::{Artifact, ContactKind, MirrorSpec, Sample};

/// Errors building a [`Playback`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlaybackError {
    #[error("{origin}: the artifact has no cyclic domain to play in a loop (domains: {domains})")]
    NoCyclicDomain { origin: String, domains: String },
    /// The cycle is one run of consecutive cyclic domains (thesis (2.12e) across the run).
    #[error(
        "{origin}: the cyclic domains ({cyclic}) are not consecutive: playback loops one run of consecutive cyclic domains (domains: {domains})"
    )]
    CyclicDomainsNotConsecutive { origin: String, cyclic: String, domains: String },
    #[error("{origin}: no domain of the cyclic run {domain} has a mirror map")]
    NoMirror { origin: String, domain: String },
    #[error("{origin}: cyclic domain `{domain}`: {message}")]
    BadMirror { origin: String, domain: String, message: String },
    #[error("requested duration {0} s is not a positive finite number")]
    BadDuration(f64),
}

/// One piece of the walk: a domain of the artifact, possibly mirrored,
/// moved forward along x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Index in [`Artifact::domains`].
    pub domain: usize,
    /// Played as the mirror image (left and right swapped).
    pub mirrored: bool,
    /// Walk time at which the segment starts [s].
    pub start: f64,
    pub duration: f64,
    /// Added to every x coordinate (base, CoM, CoP, DCM, support polygon) [m].
    pub x_offset: f64,
}

/// The reference at one instant of the walk, in world coordinates.
#[derive(Clone, Debug)]
pub struct Reference {
    /// Walk time [s].
    pub t: f64,
    /// Index in [`Playback::segments`].
    pub segment: usize,
    /// Index in [`Artifact::domains`].
    pub domain: usize,
    pub mirrored: bool,
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    /// Actuated torques.
    pub tau: Vec<f64>,
    pub com: [f64; 3],
    pub com_vel: [f64; 3],
    pub com_acc: [f64; 3],
    /// CoP (2.9), world x-y.
    pub cop: [f64; 2],
    /// DCM (2.8), world x-y.
    pub dcm: [f64; 2],
    /// Indices in [`Artifact::contact_frames`] of the feet on the ground
    /// (after mirroring); the support foot of §2.1.1 is the first.
    pub contacts: Vec<usize>,
    /// The kind of each of [`Reference::contacts`], in the same order: flat,
    /// or rolling on the heel or toe edge (§2.2.3). Mirroring keeps it.
    pub contact_kinds: Vec<ContactKind>,
    sample: Sample,
}

impl Reference {
    /// Copies `src` (a reference of the same walk) into `self` without allocating.
    pub fn copy_from(&mut self, src: &Reference) {
        self.t = src.t;
        self.segment = src.segment;
        self.domain = src.domain;
        self.mirrored = src.mirrored;
        self.q.copy_from_slice(&src.q);
        self.v.copy_from_slice(&src.v);
        self.a.copy_from_slice(&src.a);
        self.tau.copy_from_slice(&src.tau);
        self.com = src.com;
        self.com_vel = src.com_vel;
        self.com_acc = src.com_acc;
        self.cop = src.cop;
        self.dcm = src.dcm;
        self.contacts.clear();
        self.contacts.extend_from_slice(&src.contacts);
        self.contact_kinds.clear();
        self.contact_kinds.extend_from_slice(&src.contact_kinds);
    }
}

/// A rigid motion of the ground plane: a rotation by `yaw` about the vertical through the world
/// origin, then the horizontal `translation`. It places the walk's *local frame* (thesis §2.1.1:
/// "lying on the ground, under one of the exoskeleton feet", "updated during the walk") in the
/// world: [`LocalFrame::between`] the planned footprint of the support foot and the actual one,
/// it is the motion that puts the plan on the ground where the robot's support foot is, and
/// [`Reference::move_by`] moves a reference of the plan with it.
///
/// Heights, roll, pitch and every joint are unchanged by it: the ground stays the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalFrame {
    /// Rotation about the vertical [rad], in (−π, π].
    pub yaw: f64,
    /// Horizontal translation, after the rotation [m].
    pub translation: [f64; 2],
}

impl Default for LocalFrame {
    fn default() -> LocalFrame {
        LocalFrame::IDENTITY
    }
}

impl LocalFrame {
    /// The plan where it was solved: the world frame.
    pub const IDENTITY: LocalFrame = LocalFrame { yaw: 0.0, translation: [0.0, 0.0] };

    /// The motion that takes the footprint `planned` (x, y, yaw: a contact point of the plan on
    /// the ground and its sole's yaw) onto `actual`: `between(a, b).footprint(a) = b`. `None`
    /// when an input is not finite.
    pub fn between(planned: [f64; 3], actual: [f64; 3]) -> Option<LocalFrame> {
        if !planned.iter().chain(&actual).all(|x| x.is_finite()) {
            return None;
        }
        let yaw = wrap_angle(actual[2] - planned[2]);
        let (s, c) = yaw.sin_cos();
        let translation =
            [actual[0] - (c * planned[0] - s * planned[1]), actual[1] - (s * planned[0] + c * planned[1])];
        Some(LocalFrame { yaw, translation })
    }

    /// A horizontal vector (velocity, acceleration) rotated by the motion.
    pub fn vector(&self, v: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [c * v[0] - s * v[1], s * v[0] + c * v[1]]
    }

    /// A point of the ground plane (or the horizontal part of any point) moved.
    pub fn point(&self, p: [f64; 2]) -> [f64; 2] {
        let v = self.vector(p);
        [v[0] + self.translation[0], v[1] + self.translation[1]]
    }

    /// A footprint (x, y, yaw) moved.
    pub fn footprint(&self, f: [f64; 3]) -> [f64; 3] {
        let [x, y] = self.point([f[0], f[1]]);
        [x, y, wrap_angle(f[2] + self.yaw)]
    }

    /// The inverse motion: `f.inverse().point(f.point(p)) = p`.
    pub fn inverse(&self) -> LocalFrame {
        let back = LocalFrame { yaw: -self.yaw, translation: [0.0, 0.0] };
        let t = back.vector(self.translation);
        LocalFrame { yaw: -self.yaw, translation: [-t[0], -t[1]] }
    }

    /// `self ∘ inner`: first `inner`, then `self`.
    pub fn after(&self, inner: &LocalFrame) -> LocalFrame {
        let t = self.point(inner.translation);
        LocalFrame { yaw: wrap_angle(self.yaw + inner.yaw), translation: t }
    }
}

/// `a` in (−π, π].
fn wrap_angle(a: f64) -> f64 {
    let w = a - std::f64::consts::TAU * (a / std::f64::consts::TAU).round();
    if w <= -std::f64::consts::PI { w + std::f64::consts::TAU } else { w }
}

impl Reference {
    /// Moves the reference by the rigid motion `frame` of the ground plane (a reference of the
    /// plan re-anchored in the local frame `frame` places, thesis §2.1.1): the base position,
    /// CoM, CoP and DCM as points; the base's linear velocity and acceleration and the CoM's as
    /// vectors; the base yaw turned by `frame.yaw`. With the base orientation as roll, pitch,
    /// yaw (docs/model.md), a rotation about the vertical changes only the yaw, and neither the
    /// roll, pitch and yaw rates nor the joints, torques and contacts. Allocates nothing.
    pub fn move_by(&mut self, frame: &LocalFrame) {
        if *frame == LocalFrame::IDENTITY {
            return;
        }
        let point = |p: &mut [f64]| {
            let m = frame.point([p[0], p[1]]);
            p[..2].copy_from_slice(&m);
        };
        let vector = |v: &mut [f64]| {
            let m = frame.vector([v[0], v[1]]);
            v[..2].copy_from_slice(&m);
        };
        if self.q.len() >= 6 && self.v.len() >= 3 && self.a.len() >= 3 {
            point(&mut self.q);
            self.q[5] += frame.yaw;
            vector(&mut self.v);
            vector(&mut self.a);
        }
        point(&mut self.com);
        vector(&mut self.com_vel);
        vector(&mut self.com_acc);
        point(&mut self.cop);
        point(&mut self.dcm);
    }
}

/// The walk: segments and the artifact they play.
#[derive(Clone, Debug)]
pub struct Playback {
    artifact: Artifact,
    segments: Vec<Segment>,
    duration: f64,
    /// The cyclic run, indices in [`Artifact::domains`].
    cyclic: Range<usize>,
    mirror: MirrorSpec,
    /// The mirror map restricted to the actuated coordinates.
    tau_perm: Vec<usize>,
    tau_sign: Vec<f64>,
    /// Mirror image of each contact frame (index in `contact_frames`).
    frame_mirror: Vec<usize>,
    /// Contacts of each domain, as indices in `contact_frames`, and their
    /// kinds.
    domain_contacts: Vec<Vec<usize>>,
    domain_kinds: Vec<Vec<ContactKind>>,
    /// Step of the cycle, s of (2.12e) [m].
    step: f64,
}

impl Playback {
    /// The walk of `artifact` that fits in `duration` seconds: the start
    /// and stop domains once, and the largest odd number of copies of the
    /// cyclic run (at least one) that keeps the total within `duration`.
    /// `origin` names the artifact in errors.
    ///
    /// The cyclic run is the consecutive domains whose `cyclic` flag is set
    /// (an error if they are not consecutive); its mirror map is the one its
    /// domains carry (an error if none does, or if two differ).
    pub fn new(artifact: Artifact, duration: f64, origin: &str) -> Result<Playback, PlaybackError> {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(PlaybackError::BadDuration(duration));
        }
        let origin = origin.to_owned();
        let names = |ds: &mut dyn Iterator<Item = usize>| {
            ds.map(|d| artifact.domains[d].name.as_str()).collect::<Vec<_>>().join(", ")
        };
        let cyclic: Vec<usize> = (0..artifact.domains.len()).filter(|&d| artifact.domains[d].cyclic).collect();
        let (Some(&c0), Some(&c1)) = (cyclic.first(), cyclic.last()) else {
            let domains = names(&mut (0..artifact.domains.len()));
            return Err(PlaybackError::NoCyclicDomain { origin, domains });
        };
        if c1 + 1 - c0 != cyclic.len() {
            return Err(PlaybackError::CyclicDomainsNotConsecutive {
                cyclic: names(&mut cyclic.iter().copied()),
                domains: names(&mut (0..artifact.domains.len())),
                origin,
            });
        }
        let run = c0..c1 + 1;
        let run_name = format!("[{}]", names(&mut run.clone()));
        let bad =
            |message: String| PlaybackError::BadMirror { origin: origin.clone(), domain: run_name.clone(), message };
        let mut mirrors = run.clone().filter_map(|d| artifact.domains[d].mirror.as_ref().map(|m| (d, m)));
        let (_, mirror) = mirrors
            .next()
            .ok_or_else(|| PlaybackError::NoMirror { origin: origin.clone(), domain: run_name.clone() })?;
        let mirror = mirror.clone();
        if let Some((d, _)) = mirrors.find(|(_, m)| **m != mirror) {
            return Err(bad(format!(
                "domain `{}` has another mirror map than `{}`",
                artifact.domains[d].name, artifact.domains[c0].name
            )));
        }
        let nq = artifact.header.nq;
        if mirror.perm.len() != nq || mirror.sign.len() != nq || mirror.perm.iter().any(|&p| p >= nq) {
            return Err(bad(format!("the map has {} entries for nq = {nq}", mirror.perm.len())));
        }
        // τ: the map restricted to the actuated coordinates.
        let mut tau_perm = Vec::with_capacity(artifact.actuated.len());
        let mut tau_sign = Vec::with_capacity(artifact.actuated.len());
        for &j in &artifact.actuated {
            let image = mirror.perm[j];
            let k =
                artifact.actuated.iter().position(|&a| a == image).ok_or_else(|| {
                    bad(format!("actuated coordinate {j} mirrors onto {image}, which is not actuated"))
                })?;
            tau_perm.push(k);
            tau_sign.push(mirror.sign[j]);
        }
        let frame_mirror = mirror_frames(&artifact).map_err(bad)?;
        let domain_contacts = artifact
            .domains
            .iter()
            .map(|d| {
                d.contacts
                    .iter()
                    .map(|ct| artifact.contact_frames.iter().position(|f| *f == ct.frame).unwrap_or(0))
                    .collect()
            })
            .collect();
        let domain_kinds = artifact.domains.iter().map(|d| d.contacts.iter().map(|ct| ct.kind).collect()).collect();
        // The step s of (2.12e) across the run: x(T) = M x(0) + s e_x, read
        // off the base x at the start of its first domain and the end of its
        // last.
        let first = artifact.knots.iter().find(|k| k.domain as usize == c0).expect("validated: every domain has knots");
        let last = artifact.knots.iter().rev().find(|k| k.domain as usize == c1).expect("validated");
        let step = last.q[0] - mirror.sign[0] * first.q[mirror.perm[0]];
        // Segments: start domains, 2k + 1 copies of the run, stop domains.
        let run_duration: f64 = run.clone().map(|d| artifact.domains[d].duration).sum();
        let fixed: f64 =
            artifact.domains.iter().enumerate().filter(|(d, _)| !run.contains(d)).map(|(_, d)| d.duration).sum();
        let copies = {
            let room = ((duration - fixed) / run_duration).floor();
            let n = if room.is_finite() && room >= 1.0 { room.min(1e6) as usize } else { 1 };
            if n % 2 == 0 { n - 1 } else { n }
        };
        let mut segments = Vec::new();
        let mut t = 0.0;
        let mut push = |domain: usize, mirrored: bool, x_offset: f64, segments: &mut Vec<Segment>| {
            let duration = artifact.domains[domain].duration;
            segments.push(Segment { domain, mirrored, start: t, duration, x_offset });
            t += duration;
        };
        for d in 0..c0 {
            push(d, false, 0.0, &mut segments);
        }
        for i in 0..copies {
            // Copy i starts where copy i − 1 ended: copy i is moved by i s,
            // and mirrored when i is odd.
            for d in run.clone() {
                push(d, i % 2 == 1, step * i as f64, &mut segments);
            }
        }
        let stop_offset = step * (copies - 1) as f64;
        for d in run.end..artifact.domains.len() {
            push(d, false, stop_offset, &mut segments);
        }
        let duration = t;
        Ok(Playback {
            segments,
            duration,
            cyclic: run,
            mirror,
            tau_perm,
            tau_sign,
            frame_mirror,
            domain_contacts,
            domain_kinds,
            step,
            artifact,
        })
    }

    pub fn artifact(&self) -> &Artifact {
        &self.artifact
    }
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }
    /// Total duration of the walk [s].
    pub fn duration(&self) -> f64 {
        self.duration
    }
    /// The cyclic run: its domains' indices in [`Artifact::domains`]
    /// (`CS` alone for the flat-foot gait, `CD, CS` for the foot-rolling one).
    pub fn cyclic_domains(&self) -> Range<usize> {
        self.cyclic.clone()
    }
    /// The step s of (2.12e) [m].
    pub fn step(&self) -> f64 {
        self.step
    }
    /// Number of steps walked: the single-support segments.
    pub fn steps(&self) -> usize {
        self.segments.iter().filter(|s| self.artifact.domains[s.domain].contacts.len() == 1).count()
    }

    /// A reference sized for this walk, so that [`Playback::sample_into`]
    /// never allocates.
    pub fn reference(&self) -> Reference {
        let h = &self.artifact.header;
        let most_contacts = self.domain_contacts.iter().map(Vec::len).max().unwrap_or(0);
        Reference {
            t: 0.0,
            segment: 0,
            domain: 0,
            mirrored: false,
            q: vec![0.0; h.nq],
            v: vec![0.0; h.nv],
            a: vec![0.0; h.nv],
            tau: vec![0.0; self.artifact.actuated.len()],
            com: [0.0; 3],
            com_vel: [0.0; 3],
            com_acc: [0.0; 3],
            cop: [0.0; 2],
            dcm: [0.0; 2],
            contacts: Vec::with_capacity(most_contacts),
            contact_kinds: Vec::with_capacity(most_contacts),
            sample: Sample::for_artifact(&self.artifact),
        }
    }

    /// The segment playing at walk time `t` (clamped into [0, duration];
    /// at a boundary, the later segment).
    pub fn segment_at(&self, t: f64) -> usize {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, self.duration) };
        let k = self.segments.partition_point(|s| s.start <= t);
        k.saturating_sub(1).min(self.segments.len() - 1)
    }

    /// The reference at walk time `t` into `out` (from
    /// [`Playback::reference`]); allocates nothing.
    pub fn sample_into(&self, t: f64, out: &mut Reference) {
        let k = self.segment_at(t);
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, self.duration) };
        self.sample_segment_into(k, t - self.segments[k].start, out);
        out.t = t;
    }

    /// The reference `local` seconds into segment `k` (clamped into the
    /// segment), e.g. both sides of a boundary exactly.
    pub fn sample_segment_into(&self, k: usize, local: f64, out: &mut Reference) {
        let seg = self.segments[k];
        let dom = &self.artifact.domains[seg.domain];
        let local = local.clamp(0.0, seg.duration);
        let s = &mut out.sample;
        self.artifact.sample_domain_into(seg.domain, dom.t_start + local, s);
        out.t = seg.start + local;
        out.segment = k;
        out.domain = seg.domain;
        out.mirrored = seg.mirrored;
        out.contacts.clear();
        out.contact_kinds.clear();
        out.contact_kinds.extend_from_slice(&self.domain_kinds[seg.domain]);
        let m = &self.mirror;
        if seg.mirrored {
            m.apply_into(&s.q, &mut out.q);
            m.apply_into(&s.v, &mut out.v);
            m.apply_into(&s.a, &mut out.a);
            for (i, t) in out.tau.iter_mut().enumerate() {
                *t = self.tau_sign[i] * s.tau[self.tau_perm[i]];
            }
            let flip = |v: [f64; 3]| [v[0], -v[1], v[2]];
            out.com = flip(s.com);
            out.com_vel = flip(s.com_vel);
            out.com_acc = flip(s.com_acc);
            out.cop = [s.cop[0], -s.cop[1]];
            out.dcm = [s.dcm[0], -s.dcm[1]];
            out.contacts.extend(self.domain_contacts[seg.domain].iter().map(|&f| self.frame_mirror[f]));
        } else {
            out.q.copy_from_slice(&s.q);
            out.v.copy_from_slice(&s.v);
            out.a.copy_from_slice(&s.a);
            out.tau.copy_from_slice(&s.tau);
            out.com = s.com;
            out.com_vel = s.com_vel;
            out.com_acc = s.com_acc;
            out.cop = s.cop;
            out.dcm = s.dcm;
            out.contacts.extend_from_slice(&self.domain_contacts[seg.domain]);
        }
        out.q[0] += seg.x_offset;
        out.com[0] += seg.x_offset;
        out.cop[0] += seg.x_offset;
        out.dcm[0] += seg.x_offset;
    }

    /// The support polygon of segment `k`, world x-y (mirrored and moved
    /// like the segment).
    pub fn support_polygon(&self, k: usize) -> Vec<[f64; 2]> {
        let seg = self.segments[k];
        let poly = &self.artifact.domains[seg.domain].support_polygon;
        let mut out: Vec<[f64; 2]> =
            poly.iter().map(|p| [p[0] + seg.x_offset, if seg.mirrored { -p[1] } else { p[1] }]).collect();
        if seg.mirrored {
            out.reverse(); // keep counter-clockwise
        }
        out
    }
}

/// The mirror image of each contact frame, by the `[symmetry]` name
/// fragments of the problem the artifact was solved from (`left`/`right`
/// by default).
fn mirror_frames(artifact: &Artifact) -> Result<Vec<usize>, String> {
    let (left, right) = toml::from_str::<toml::Table>(&artifact.problem_toml)
        .ok()
        .and_then(|t| {
            let s = t.get("symmetry")?.as_table()?;
            Some((s.get("left")?.as_str()?.to_owned(), s.get("right")?.as_str()?.to_owned()))
        })
        .unwrap_or_else(|| ("left".to_owned(), "right".to_owned()));
    let frames = &artifact.contact_frames;
    frames
        .iter()
        .map(|f| {
            let image = if f.contains(&left) {
                f.replace(&left, &right)
            } else if f.contains(&right) {
                f.replace(&right, &left)
            } else {
                f.clone()
            };
            frames
                .iter()
                .position(|g| *g == image)
                .ok_or_else(|| format!("contact frame `{f}` mirrors onto `{image}`, which is not a contact frame"))
        })
        .collect()
}
