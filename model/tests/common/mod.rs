//! Shared fixtures: a small mirror-symmetric biped URDF with every joint
//! kind the loader supports, and a deterministic random generator.
#![allow(dead_code)]

use exo_model::{BaseKind, Model, parse_urdf};

/// xorshift64*: deterministic, no dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E3779B97F4A7C15) | 1)
    }
    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545F4914F6CDD1D);
        (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    pub fn vec(&mut self, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| scale * self.uniform()).collect()
    }
}

fn inertial(m: f64, c: [f64; 3], i: [f64; 6], s: f64) -> String {
    // Mirror: y of the CoM and the ixy, iyz products change sign.
    format!(
        r#"<inertial><origin xyz="{} {} {}" rpy="0 0 0"/><mass value="{m}"/><inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/></inertial>"#,
        c[0],
        s * c[1],
        c[2],
        i[0],
        s * i[1],
        i[2],
        i[3],
        s * i[4],
        i[5]
    )
}

type JointSpec = (&'static str, &'static str, &'static str, [f64; 3], [f64; 3]);

fn leg(side: &str, s: f64) -> String {
    let henke = 37f64.to_radians();
    let mut x = String::new();
    // (name, type, axis, origin xyz, origin rpy) of the left leg.
    let joints: [JointSpec; 6] = [
        ("hip_roll", "revolute", "1 0 0", [0.0, 0.1, -0.05], [0.1, 0.05, 0.2]),
        ("hip_yaw", "revolute", "0 0 1", [0.01, 0.02, -0.04], [0.0, 0.0, 0.0]),
        ("hip_pitch", "revolute", "0 1 0", [0.0, 0.03, -0.05], [0.0, 0.0, 0.0]),
        ("knee", "revolute", "0 1 0", [0.02, 0.0, -0.4], [0.0, 0.0, 0.0]),
        ("ankle_pitch", "revolute", "0 1 0", [-0.01, 0.0, -0.38], [0.0, 0.0, 0.0]),
        ("ankle_henke", "revolute", "", [0.0, 0.0, -0.03], [0.0, 0.0, 0.0]),
    ];
    let mut parent = "pelvis".to_string();
    for (k, (name, kind, axis, xyz, rpy)) in joints.iter().enumerate() {
        let axis = if axis.is_empty() { format!("{} 0 {}", henke.cos(), henke.sin()) } else { axis.to_string() };
        let child = format!("{side}_{name}_link");
        x += &format!(
            r#"<joint name="{side}_{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="{} {} {}" rpy="{} {} {}"/><axis xyz="{axis}"/><limit lower="-2" upper="2" effort="{}" velocity="6"/></joint>"#,
            xyz[0],
            s * xyz[1],
            xyz[2],
            s * rpy[0],
            rpy[1],
            s * rpy[2],
            100 + 10 * k
        );
        let m = 1.0 + 0.7 * k as f64;
        x += &format!(
            r#"<link name="{child}">{}</link>"#,
            inertial(m, [0.02, 0.01, -0.1], [0.05, 0.002, 0.003, 0.04, 0.001, 0.02], s)
        );
        parent = child;
    }
    // Fixed children: a massive toe (merged) and a massless sole frame.
    x += &format!(
        r#"<joint name="{side}_toe_joint" type="fixed"><parent link="{parent}"/><child link="{side}_toe"/><origin xyz="0.12 {} -0.05" rpy="0 0.1 0"/></joint><link name="{side}_toe">{}</link>"#,
        s * 0.01,
        inertial(0.3, [0.01, 0.0, 0.0], [0.001, 0.0, 0.0, 0.002, 0.0, 0.002], s)
    );
    x += &format!(
        r#"<joint name="{side}_sole_joint" type="fixed"><parent link="{side}_toe"/><child link="{side}_sole"/><origin xyz="-0.1 0 -0.02"/></joint><link name="{side}_sole"/>"#
    );
    x
}

/// A 12-joint mirror-symmetric biped plus a prismatic and a continuous
/// joint on the sagittal plane: 6 + 14 coordinates.
pub fn biped_urdf() -> String {
    let mut x = String::from(r#"<?xml version="1.0"?><robot name="test_biped" xmlns:drake="http://drake.mit.edu">"#);
    x += &format!(
        r#"<link name="pelvis">{}</link>"#,
        inertial(10.0, [0.01, 0.0, 0.1], [0.3, 0.0, 0.02, 0.25, 0.0, 0.2], 1.0)
    );
    x += &leg("left", 1.0);
    x += &leg("right", -1.0);
    x += r#"<joint name="backpack" type="prismatic"><parent link="pelvis"/><child link="pack"/><origin xyz="-0.15 0 0.2"/><axis xyz="0 0 1"/><limit lower="-0.1" upper="0.1" effort="50" velocity="1"/></joint>"#;
    x += &format!(
        r#"<link name="pack">{}</link>"#,
        inertial(2.0, [0.0, 0.0, 0.05], [0.02, 0.0, 0.0, 0.02, 0.0, 0.01], 1.0)
    );
    x += r#"<joint name="head_yaw" type="continuous"><parent link="pelvis"/><child link="head"/><origin xyz="0 0 0.5"/><axis xyz="0 0 1"/></joint>"#;
    x += &format!(
        r#"<link name="head">{}</link>"#,
        inertial(4.0, [0.03, 0.0, 0.1], [0.02, 0.0, 0.001, 0.02, 0.0, 0.015], 1.0)
    );
    // Geared actuators (the reflected inertia J N² of thesis §2.1.1's gearboxes), in both the
    // ROS and the Drake spellings, on joints of both kinds, so every dynamics identity of the
    // tests also covers the armature: knees 1e-4 × 100², hip pitches 2e-5 × 60², backpack 0.5 kg.
    for side in ["left", "right"] {
        x += &format!(
            r#"<transmission name="{side}_knee_tr"><type>transmission_interface/SimpleTransmission</type><joint name="{side}_knee"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="{side}_knee_motor"><mechanicalReduction>100</mechanicalReduction><drake:rotor_inertia value="1e-4"/></actuator></transmission>"#
        );
        x += &format!(
            r#"<transmission name="{side}_hip_pitch_tr"><joint name="{side}_hip_pitch"/><actuator name="m"><drake:gear_ratio value="-60"/><drake:rotor_inertia value="2e-5"/></actuator></transmission>"#
        );
    }
    x += r#"<transmission name="pack_tr"><joint name="backpack"/><actuator name="pack_motor"><drake:rotor_inertia value="0.5"/></actuator></transmission>"#;
    x += "</robot>";
    x
}

/// Reflected inertia the test biped's transmissions declare, by joint name.
pub const BIPED_ARMATURE: [(&str, f64); 5] =
    [("left_knee", 1.0), ("right_knee", 1.0), ("left_hip_pitch", 0.072), ("right_hip_pitch", 0.072), ("backpack", 0.5)];

pub fn biped() -> Model {
    parse_urdf(&biped_urdf(), "test_biped.urdf", BaseKind::Floating).expect("test biped loads")
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// `f` evaluated after forward kinematics at `q + h e_k` and `q − h e_k`:
/// the two sides of a central difference along coordinate `k`.
pub fn at_q_plus_minus<T>(
    model: &Model,
    data: &mut exo_model::Data<f64>,
    q: &[f64],
    k: usize,
    h: f64,
    mut f: impl FnMut(&mut exo_model::Data<f64>) -> T,
) -> (T, T) {
    let mut qs = q.to_vec();
    qs[k] += h;
    exo_model::forward_kinematics(model, data, &qs);
    let plus = f(data);
    qs[k] -= 2.0 * h;
    exo_model::forward_kinematics(model, data, &qs);
    (plus, f(data))
}
pub mod fuzz;
pub mod independent;
