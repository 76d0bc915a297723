//! Mutation fuzzing of the URDF reader (`parse_urdf`) on the reference model
//! (`problems/atalante/atalante_patient.urdf`) and the test biped: elements deleted or
//! duplicated (duplicate names), attributes deleted, link references pointed at unknown links or
//! at a descendant (cycles), parent and child swapped, numbers replaced by NaN, ±inf, huge,
//! negative or non-numbers, truncations, byte garbage. Properties: no panic, no case slower
//! than the limit, every error names the origin, and an accepted model is sane (finite masses,
//! placements and armatures, parents before children, limits ordered, finite kinematics and
//! mass matrix at q = 0 unless a
//! number beyond 1e100 was accepted). docs/fuzzing.md.

mod common;

use common::fuzz::{self, Campaign, Outcome, Rng};
use exo_model::{BaseKind, Data, crba, forward_kinematics, parse_urdf};

const ORIGIN: &str = "fuzz/robot.urdf";

/// Byte ranges of the `<tag ...>...</tag>` and `<tag .../>` elements of `t`.
fn elements(t: &[u8], tag: &str) -> Vec<(usize, usize)> {
    let open = format!("<{tag}");
    let close = format!("</{tag}>");
    let find = |from: usize, pat: &[u8]| t[from..].windows(pat.len()).position(|w| w == pat).map(|i| from + i);
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(s) = find(at, open.as_bytes()) {
        at = s + 1;
        if !matches!(t.get(s + open.len()), Some(b' ' | b'>' | b'\n' | b'\t')) {
            continue;
        }
        let Some(gt) = find(s, b">") else { break };
        let e =
            if t[gt - 1] == b'/' { gt + 1 } else { find(gt, close.as_bytes()).map_or(t.len(), |c| c + close.len()) };
        out.push((s, e));
    }
    out
}

/// Value ranges of the attributes `attr="..."` of `t`.
fn attribute_values(t: &[u8], attr: &str) -> Vec<(usize, usize)> {
    let pat = format!(" {attr}=\"");
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(i) = t[at..].windows(pat.len()).position(|w| w == pat.as_bytes()) {
        let s = at + i + pat.len();
        let e = t[s..].iter().position(|&c| c == b'"').map_or(t.len(), |j| s + j);
        out.push((s, e));
        at = s;
    }
    out
}

/// Whole attribute ranges ` name="..."` of `t`.
fn attributes(t: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, w) in t.windows(2).enumerate() {
        if w == b"=\"" {
            let s = t[..i].iter().rposition(|&c| c == b' ').unwrap_or(i);
            if let Some(j) = t[i + 2..].iter().position(|&c| c == b'"') {
                out.push((s, i + 3 + j));
            }
        }
    }
    out
}

fn replace(t: &mut Vec<u8>, (s, e): (usize, usize), with: &[u8]) {
    t.splice(s..e, with.iter().copied());
}

fn mutate(rng: &mut Rng, seed: &str) -> Vec<u8> {
    let mut t = seed.as_bytes().to_vec();
    for _ in 0..1 + rng.below(3) {
        match rng.below(12) {
            0 => {
                // Delete an element.
                let tag = *rng.pick(&["link", "joint", "inertial", "origin", "axis", "limit", "mass", "inertia"]);
                let els = elements(&t, tag);
                if !els.is_empty() {
                    let (s, e) = *rng.pick(&els);
                    t.drain(s..e);
                }
            }
            1 => {
                // Duplicate an element (duplicate names, two parents, two <inertial>s).
                let tag = *rng.pick(&["link", "joint", "inertial", "origin", "limit", "transmission"]);
                let els = elements(&t, tag);
                if !els.is_empty() {
                    let (s, e) = *rng.pick(&els);
                    let el = t[s..e].to_vec();
                    let at = rng.pick(&els).0;
                    t.splice(at..at, el);
                }
            }
            2 => {
                // Delete an attribute.
                let attrs = attributes(&t);
                if !attrs.is_empty() {
                    let (s, e) = *rng.pick(&attrs);
                    t.drain(s..e);
                }
            }
            3 | 4 => {
                // A link reference (or a name) pointed elsewhere: an unknown link, another
                // link (a cycle when it is a descendant, a duplicate name for `name`), empty.
                let links = attribute_values(&t, "link");
                let names = attribute_values(&t, "name");
                let spans = if rng.chance(0.7) { &links } else { &names };
                if !spans.is_empty() {
                    let target = *rng.pick(spans);
                    let with = match rng.below(4) {
                        0 => b"nowhere".to_vec(),
                        1 => Vec::new(),
                        _ => {
                            let (s, e) = *rng.pick(&links.iter().chain(&names).copied().collect::<Vec<_>>());
                            t[s..e].to_vec()
                        }
                    };
                    replace(&mut t, target, &with);
                }
            }
            5 => {
                // Swap a joint's parent and child: the child becomes its ancestor's parent.
                let joints = elements(&t, "joint");
                if !joints.is_empty() {
                    let (s, e) = *rng.pick(&joints);
                    let links = attribute_values(&t[s..e], "link");
                    if links.len() >= 2 {
                        let (a, b) = (links[0], links[1]);
                        let (va, vb) = (t[s + a.0..s + a.1].to_vec(), t[s + b.0..s + b.1].to_vec());
                        replace(&mut t, (s + b.0, s + b.1), &va);
                        replace(&mut t, (s + a.0, s + a.1), &vb);
                    }
                }
            }
            6 => {
                // A joint type or an axis changed.
                let (attr, values): (&str, &[&str]) = if rng.chance(0.5) {
                    ("type", &["revolute", "continuous", "prismatic", "fixed", "floating", "planar", "spherical", "x"])
                } else {
                    ("xyz", &["0 0 0", "1 1 1", "nan 0 0", "inf 0 0", "1e308 1e308 0", "1 0", "1 0 0 0", "", "0 0 -1"])
                };
                let spans = attribute_values(&t, attr);
                if !spans.is_empty() {
                    let at = *rng.pick(&spans);
                    replace(&mut t, at, rng.pick(values).as_bytes());
                }
            }
            _ => fuzz::mutate_text(rng, &mut t, &[]),
        }
    }
    t
}

fn finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

fn check(input: &[u8]) -> Result<Outcome, String> {
    let text = String::from_utf8_lossy(input);
    let m = match parse_urdf(&text, ORIGIN, BaseKind::Floating) {
        Ok(m) => m,
        Err(e) => {
            let e = e.to_string();
            if !e.starts_with(&format!("{ORIGIN}: ")) {
                return Err(format!("the error does not start with the origin: {e}"));
            }
            return Ok(Outcome::Refused);
        }
    };
    for (k, j) in m.joints.iter().enumerate() {
        let at = |what: &str| Err(format!("accepted, joint {k} `{}`: {what}", j.name));
        if j.parent.is_some_and(|p| p >= k) {
            return at("a parent after its child");
        }
        let i = &j.inertia;
        if !(i.mass.is_finite() && i.mass >= 0.0 && finite(&i.h.0) && i.i_o.0.iter().all(|r| finite(r))) {
            return at("a non-finite or negative inertia");
        }
        if !(finite(&j.placement.trans.0) && j.placement.rot.0.iter().all(|r| finite(r))) {
            return at("a non-finite placement");
        }
        if !(j.armature.is_finite() && j.armature >= 0.0) {
            return at("a non-finite or negative armature");
        }
        let l = &j.limits;
        if l.lower.is_nan() || l.upper.is_nan() || l.lower > l.upper || l.effort.is_nan() || l.velocity.is_nan() {
            return at("limits unordered or NaN");
        }
    }
    if !(m.mass.is_finite() && m.mass > 0.0) {
        return Err(format!("accepted with total mass {}", m.mass));
    }
    let mut data = Data::new(&m);
    let q = vec![0.0; m.nq()];
    forward_kinematics(&m, &mut data, &q);
    let kinematics_finite = data.o_x_i.iter().all(|x| finite(&x.trans.0));
    let mass_matrix_finite = crba(&m, &mut data, &q).iter().all(|x| x.is_finite());
    // Absurd but finite magnitudes (a 1e308 m offset) are accepted and may overflow in the
    // algorithms; below 1e100 they must not.
    let magnitude = m
        .joints
        .iter()
        .flat_map(|j| j.placement.trans.0.into_iter().chain(j.inertia.h.0).chain([j.inertia.mass, j.armature]))
        .chain(m.joints.iter().flat_map(|j| j.inertia.i_o.0.into_iter().flatten()))
        .fold(0.0f64, |a, x| a.max(x.abs()));
    if magnitude < 1e100 {
        if !kinematics_finite {
            return Err("accepted, the kinematics at q = 0 are not finite".into());
        }
        if !mass_matrix_finite {
            return Err("accepted, the mass matrix at q = 0 is not finite".into());
        }
    }
    Ok(Outcome::Accepted)
}

#[test]
fn fuzz_urdf() {
    let mut c = Campaign::new("urdf", "urdf");
    if c.replay(&check) {
        return;
    }
    let reference =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../problems/atalante/atalante_patient.urdf"))
            .unwrap();
    let seeds = [reference, common::biped_urdf()];
    for s in &seeds {
        assert_eq!(check(s.as_bytes()), Ok(Outcome::Accepted));
    }
    let mut rng = c.rng();
    for case in 0..fuzz::cases(3000) {
        let seed = rng.pick(&seeds);
        let input = mutate(&mut rng, seed);
        c.case(case, &input, &check);
    }
    c.report();
    assert!(c.ok > 0 && c.err > 0);
}
