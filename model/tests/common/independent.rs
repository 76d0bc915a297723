//! An independent reading of a URDF, for tests: a minimal XML tree reader and forward
//! kinematics, energy and CoM written from the URDF specification. It shares no code with
//! exo-model or urdf-rs (rotations from rpy as `Rz(y) Ry(p) Rx(r)`, joint rotations by
//! Rodrigues' formula, origins composed along the tree by hand), so agreement with the loader
//! is evidence rather than a tautology. Also included by `optimizer/tests/cli.rs`.
#![allow(dead_code)]

use std::collections::HashMap;

pub type M3 = [[f64; 3]; 3];
pub type V3 = [f64; 3];

/// One XML element: its name, attributes and child elements (text is dropped).
#[derive(Debug, Default)]
pub struct Element {
    pub name: String,
    pub attrs: Vec<(String, String)>,
    pub children: Vec<Element>,
}

impl Element {
    pub fn attr(&self, key: &str) -> Option<&str> {
        self.attrs.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
    pub fn child(&self, name: &str) -> Option<&Element> {
        self.children.iter().find(|c| c.name == name)
    }
    pub fn all<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Element> {
        self.children.iter().filter(move |c| c.name == name)
    }
}

/// The root element of well-formed XML text; comments, declarations and text are skipped.
pub fn parse_xml(text: &str) -> Element {
    let mut stack: Vec<Element> = vec![Element::default()];
    let mut rest = text;
    while let Some(at) = rest.find('<') {
        rest = &rest[at..];
        let skip_to = |r: &str, end: &str| r.find(end).map(|k| k + end.len()).expect("unterminated markup");
        if rest.starts_with("<!--") {
            rest = &rest[skip_to(rest, "-->")..];
            continue;
        }
        if rest.starts_with("<?") {
            rest = &rest[skip_to(rest, "?>")..];
            continue;
        }
        // The tag ends at the first `>` outside quotes.
        let mut quote = None;
        let end = rest
            .char_indices()
            .find(|&(_, c)| match quote {
                Some(q) => {
                    if c == q {
                        quote = None;
                    }
                    false
                }
                None => {
                    if c == '"' || c == '\'' {
                        quote = Some(c);
                    }
                    c == '>'
                }
            })
            .expect("unterminated tag")
            .0;
        let tag = &rest[1..end];
        rest = &rest[end + 1..];
        if let Some(name) = tag.strip_prefix('/') {
            let done = stack.pop().expect("balanced");
            assert_eq!(done.name, name.trim(), "mismatched closing tag");
            stack.last_mut().expect("balanced").children.push(done);
            continue;
        }
        let (tag, closed) = match tag.strip_suffix('/') {
            Some(t) => (t, true),
            None => (tag, false),
        };
        let name_end = tag.find(char::is_whitespace).unwrap_or(tag.len());
        let mut e = Element { name: tag[..name_end].to_string(), ..Element::default() };
        let mut a = tag[name_end..].trim_start();
        while !a.is_empty() {
            let eq = a.find('=').expect("attribute without value");
            let key = a[..eq].trim().to_string();
            let v = a[eq + 1..].trim_start();
            let q = v.chars().next().expect("attribute value");
            let close = v[1..].find(q).expect("unterminated attribute") + 1;
            e.attrs.push((key, v[1..close].to_string()));
            a = v[close + 1..].trim_start();
        }
        if closed {
            stack.last_mut().expect("balanced").children.push(e);
        } else {
            stack.push(e);
        }
    }
    assert_eq!(stack.len(), 1, "unclosed elements");
    stack.pop().unwrap().children.into_iter().next().expect("a root element")
}

fn numbers<const N: usize>(s: Option<&str>, default: [f64; N]) -> [f64; N] {
    match s {
        None => default,
        Some(s) => {
            let v: Vec<f64> = s.split_whitespace().map(|x| x.parse().expect("a number")).collect();
            v.try_into().expect("the right count of numbers")
        }
    }
}

pub fn mul(a: &M3, b: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

pub fn tr(a: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a[j][i];
        }
    }
    r
}

pub fn apply(a: &M3, v: &V3) -> V3 {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

pub fn add(a: &V3, b: &V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn cross(a: &V3, b: &V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Rotation about a unit axis by `angle` (Rodrigues).
pub fn axis_angle(u: &V3, angle: f64) -> M3 {
    let (s, c) = angle.sin_cos();
    let mut r = [[0.0; 3]; 3];
    let k = [[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = if i == j { c } else { 0.0 } + s * k[i][j] + (1.0 - c) * u[i] * u[j];
        }
    }
    r
}

/// URDF `rpy`: fixed-axis roll about x, then pitch about y, then yaw about z.
pub fn rpy(r: [f64; 3]) -> M3 {
    let x = axis_angle(&[1.0, 0.0, 0.0], r[0]);
    let y = axis_angle(&[0.0, 1.0, 0.0], r[1]);
    let z = axis_angle(&[0.0, 0.0, 1.0], r[2]);
    mul(&z, &mul(&y, &x))
}

/// A link's `<inertial>`: mass, CoM and rotational inertia at the CoM in the link frame.
#[derive(Debug)]
pub struct Link {
    pub name: String,
    pub mass: f64,
    pub com: V3,
    pub inertia: M3,
}

#[derive(Debug)]
pub struct JointSpec {
    pub name: String,
    pub kind: String,
    pub parent: String,
    pub child: String,
    pub rot: M3,
    pub xyz: V3,
    /// Unit axis in the joint frame.
    pub axis: V3,
}

#[derive(Debug)]
pub struct Robot {
    pub links: Vec<Link>,
    pub joints: Vec<JointSpec>,
}

fn origin(e: Option<&Element>) -> (M3, V3) {
    let o = e.and_then(|e| e.child("origin"));
    (rpy(numbers(o.and_then(|o| o.attr("rpy")), [0.0; 3])), numbers(o.and_then(|o| o.attr("xyz")), [0.0; 3]))
}

/// Reads the links and joints of URDF text (revolute, continuous, prismatic and fixed joints).
pub fn read_robot(text: &str) -> Robot {
    let root = parse_xml(text);
    assert_eq!(root.name, "robot");
    let links = root
        .all("link")
        .map(|l| {
            let name = l.attr("name").unwrap().to_string();
            let Some(inertial) = l.child("inertial") else {
                return Link { name, mass: 0.0, com: [0.0; 3], inertia: [[0.0; 3]; 3] };
            };
            let (r, com) = origin(Some(inertial));
            let mass: f64 = inertial.child("mass").unwrap().attr("value").unwrap().parse().unwrap();
            let i = inertial.child("inertia").unwrap();
            let g = |k: &str| -> f64 { i.attr(k).unwrap().parse().unwrap() };
            let t = [[g("ixx"), g("ixy"), g("ixz")], [g("ixy"), g("iyy"), g("iyz")], [g("ixz"), g("iyz"), g("izz")]];
            Link { name, mass, com, inertia: mul(&r, &mul(&t, &tr(&r))) }
        })
        .collect();
    let joints = root
        .all("joint")
        .map(|j| {
            let (rot, xyz) = origin(Some(j));
            let axis = numbers(j.child("axis").and_then(|a| a.attr("xyz")), [1.0, 0.0, 0.0]);
            let n = dot(&axis, &axis).sqrt();
            JointSpec {
                name: j.attr("name").unwrap().to_string(),
                kind: j.attr("type").unwrap().to_string(),
                parent: j.child("parent").unwrap().attr("link").unwrap().to_string(),
                child: j.child("child").unwrap().attr("link").unwrap().to_string(),
                rot,
                xyz,
                axis: axis.map(|x| x / n),
            }
        })
        .collect();
    Robot { links, joints }
}

/// What forward kinematics gives every link: placement in the world and twist.
#[derive(Clone, Copy, Debug)]
pub struct LinkState {
    pub rot: M3,
    pub pos: V3,
    /// Angular velocity and velocity of the link origin, world axes.
    pub omega: V3,
    pub vel: V3,
}

impl Robot {
    /// The link that is no joint's child.
    pub fn root(&self) -> &str {
        let l = self.links.iter().find(|l| !self.joints.iter().any(|j| j.child == l.name)).expect("a root");
        &l.name
    }

    /// Every link's state for joint positions and velocities by joint name (absent: 0), the root
    /// link fixed at the world origin.
    pub fn states(&self, q: &HashMap<String, f64>, qd: &HashMap<String, f64>) -> HashMap<String, LinkState> {
        let mut out = HashMap::new();
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        out.insert(self.root().to_string(), LinkState { rot: id, pos: [0.0; 3], omega: [0.0; 3], vel: [0.0; 3] });
        let mut todo = vec![self.root().to_string()];
        while let Some(parent) = todo.pop() {
            let p = out[&parent];
            for j in self.joints.iter().filter(|j| j.parent == parent) {
                let (qj, vj) = (q.get(&j.name).copied().unwrap_or(0.0), qd.get(&j.name).copied().unwrap_or(0.0));
                let rot_j = mul(&p.rot, &j.rot);
                let pos_j = add(&p.pos, &apply(&p.rot, &j.xyz));
                let a = apply(&rot_j, &j.axis);
                let vel_j = add(&p.vel, &cross(&p.omega, &sub(&pos_j, &p.pos)));
                let s = match j.kind.as_str() {
                    "revolute" | "continuous" => LinkState {
                        rot: mul(&rot_j, &axis_angle(&j.axis, qj)),
                        pos: pos_j,
                        omega: add(&p.omega, &a.map(|x| x * vj)),
                        vel: vel_j,
                    },
                    "prismatic" => LinkState {
                        rot: rot_j,
                        pos: add(&pos_j, &a.map(|x| x * qj)),
                        omega: p.omega,
                        vel: add(&add(&vel_j, &cross(&p.omega, &a.map(|x| x * qj))), &a.map(|x| x * vj)),
                    },
                    "fixed" => LinkState { rot: rot_j, pos: pos_j, omega: p.omega, vel: vel_j },
                    other => panic!("joint type {other}"),
                };
                out.insert(j.child.clone(), s);
                todo.push(j.child.clone());
            }
        }
        out
    }

    /// Total mass and CoM (world) at joint positions `q`.
    pub fn mass_and_com(&self, q: &HashMap<String, f64>) -> (f64, V3) {
        let st = self.states(q, &HashMap::new());
        let mut m = 0.0;
        let mut h = [0.0; 3];
        for l in &self.links {
            let s = &st[&l.name];
            let c = add(&s.pos, &apply(&s.rot, &l.com));
            m += l.mass;
            h = add(&h, &c.map(|x| x * l.mass));
        }
        (m, h.map(|x| x / m))
    }

    /// Kinetic energy `Σ ½ m |ċ|² + ½ ωᵀ I ω` of the links.
    pub fn kinetic_energy(&self, q: &HashMap<String, f64>, qd: &HashMap<String, f64>) -> f64 {
        let st = self.states(q, qd);
        self.links
            .iter()
            .map(|l| {
                let s = &st[&l.name];
                let c = apply(&s.rot, &l.com);
                let vc = add(&s.vel, &cross(&s.omega, &c));
                let i_w = mul(&s.rot, &mul(&l.inertia, &tr(&s.rot)));
                0.5 * l.mass * dot(&vc, &vc) + 0.5 * dot(&s.omega, &apply(&i_w, &s.omega))
            })
            .sum()
    }
}
