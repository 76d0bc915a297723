//! The runtime's description of the robot (docs/your-robot.md): what the URDF does not say and
//! the closed loop needs — the IMU frame (thesis §2.1.2: the estimator's and the back task's
//! frame), the plant's contact and crash geometry, and the controller's gains. A TOML file
//! beside the URDF (`exo-run play --robot FILE`, `robot = "FILE"` in a campaign), or a `[robot]`
//! table of the problem, which the artifact then carries ([`RobotDescription::of_artifact`],
//! used when no file is given); every key is
//! optional, and what a file leaves out is derived from the model, so that a robot without a
//! hand-tuned file starts from something sane:
//!
//! - `imu_frame`: the model's only frame whose name contains `imu`, else the root link;
//! - `[plant] crash_radius`: 5 cm, at most half a body's height above the soles
//!   ([`crate::plant::mjcf::crash_radii`]);
//! - `[joint_groups]`: the legs are the joints between the root and a sole, the torso those
//!   between the root and the IMU, the arms every other actuated joint ([`JointGroups::derive`]);
//! - `[gains]`: [`PassiveSettings`], whose joint PD is derived from each joint's effort limit
//!   and reflected inertia ([`crate::passive_controller::joint_pd_gains`]), its task gains from
//!   the LIP frequency ω₀ = √(g/z₀) of the model ([`crate::passive_controller::TaskGains::derive`])
//!   and its joint acceleration bounds from the effort limits and the drives' inertia
//!   ([`crate::passive_controller::joint_acceleration_caps`]).
//!
//! ```toml
//! imu_frame = "back_imu"
//! [locked_joints]          # held in the plant at these angles [rad]
//! waist = 0.0
//! [joint_groups]           # the arms are held by the posture task, above the balance tasks
//! arms = ["left_shoulder", "left_elbow", "right_shoulder", "right_elbow"]
//! [plant]
//! crash_radius = 0.05      # m, the largest crash sphere
//! sole_thickness = 0.02    # m, the sole collision box
//! friction = 0.7           # sole–ground sliding friction
//! noslip_iterations = 5
//! substeps = 2             # physics steps per 1 ms tick
//! [gains]                  # the keys of `exo-run play --gains FILE`
//! admittance = [30.0, 30.0]
//! ```

use std::path::Path;

use exo_model::Model;
use serde::Deserialize;

use crate::passive_controller::PassiveSettings;
use crate::plant::{PlantSettings, SoleShape};

/// The IMU frame a model implies: its only frame whose name contains `imu` (any case), else its
/// root link.
pub fn derived_imu_frame(model: &Model) -> String {
    let imu: Vec<&str> =
        model.frames.iter().map(|f| f.name.as_str()).filter(|n| n.to_ascii_lowercase().contains("imu")).collect();
    match imu.as_slice() {
        [one] => one.to_string(),
        _ => model.root_link.clone(),
    }
}

/// `name`, or [`derived_imu_frame`] when it is empty (the default of [`PlantSettings::new`]).
pub fn imu_frame_or_derived(model: &Model, name: &str) -> String {
    if name.is_empty() { derived_imu_frame(model) } else { name.to_string() }
}

/// `[plant]` of a robot description.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantDescription {
    /// [`PlantSettings::crash_radius`] [m].
    pub crash_radius: Option<f64>,
    /// Thickness of the sole collision box [m] ([`SoleShape::Box`]).
    pub sole_thickness: Option<f64>,
    /// [`PlantSettings::friction`].
    pub friction: Option<f64>,
    /// [`PlantSettings::noslip_iterations`].
    pub noslip_iterations: Option<usize>,
    /// Physics steps per control tick ([`PlantSettings::substeps`]); the physics step is the tick
    /// (1 ms) over them. Default 2.
    pub substeps: Option<usize>,
}

/// `[joint_groups]` of a robot description: actuated joints by name; a group left out is
/// derived ([`JointGroups::derive`]), less the joints the description puts in another group.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointGroupsDescription {
    pub legs: Option<Vec<String>>,
    pub torso: Option<Vec<String>>,
    pub arms: Option<Vec<String>>,
}

/// The actuated joints by role, as velocity indices in model order; every actuated joint is in
/// exactly one group.
///
/// - `legs`: moved by the feet tasks (2.38)–(2.40) and, for a swing leg, by the Virtual Guides.
/// - `torso`: moved by the back orientation task (2.43)–(2.44), with the legs.
/// - `arms`: held by the posture task (2.45) on their own, at the top priority of the stack (the
///   level of the feet tasks): the balance tasks, CoM (2.41)–(2.42) and back, do not move them
///   but account for their motion. The thesis' exoskeleton has no arms; a humanoid whose arms
///   chase its DCM would flail them.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct JointGroups {
    pub legs: Vec<usize>,
    pub torso: Vec<usize>,
    pub arms: Vec<usize>,
}

impl JointGroups {
    /// The groups the kinematic tree implies: a joint between the root and one of the frames
    /// `feet` is a leg joint; else, between the root and the frame `imu`, a torso joint; else an
    /// arm joint.
    pub fn derive(model: &Model, feet: &[&str], imu: &str) -> Result<JointGroups, String> {
        let path = |frame: &str| -> Result<Vec<usize>, String> {
            let id =
                model.frame_id(frame).ok_or_else(|| format!("no frame `{frame}` in the model `{}`", model.name))?;
            Ok(match model.frames[id].parent {
                Some(body) => model.supports[body]
                    .iter()
                    .map(|&j| &model.joints[j])
                    .filter(|j| !j.is_base)
                    .map(|j| j.idx)
                    .collect(),
                None => Vec::new(),
            })
        };
        let mut legs = Vec::new();
        for f in feet {
            legs.extend(path(f)?);
        }
        let torso_path = path(imu)?;
        let mut g = JointGroups::default();
        for j in model.actuated() {
            if legs.contains(&j.idx) {
                g.legs.push(j.idx);
            } else if torso_path.contains(&j.idx) {
                g.torso.push(j.idx);
            } else {
                g.arms.push(j.idx);
            }
        }
        Ok(g)
    }

    /// The group of each name, for messages and logs.
    pub fn names(&self, model: &Model) -> [(&'static str, Vec<String>); 3] {
        let names = |g: &[usize]| {
            g.iter()
                .filter_map(|&i| model.joints.iter().find(|j| j.idx == i && !j.is_base))
                .map(|j| j.name.clone())
                .collect()
        };
        [("legs", names(&self.legs)), ("torso", names(&self.torso)), ("arms", names(&self.arms))]
    }
}

/// A robot description (module docs). `Default`: everything derived.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription {
    /// The IMU frame (a model frame).
    pub imu_frame: Option<String>,
    #[serde(default)]
    pub plant: PlantDescription,
    /// Actuated joints the plant holds at a fixed angle [rad] (`[locked_joints] waist = 0.0`):
    /// [`PlantSettings::locked_joints`]. Default none.
    #[serde(default)]
    pub locked_joints: std::collections::BTreeMap<String, f64>,
    /// The joints by role ([`JointGroups`]); what is left out is derived.
    #[serde(default)]
    pub joint_groups: JointGroupsDescription,
    /// The controller's gains over [`PassiveSettings::default`] (`--gains FILE` and `--gain k=v`
    /// apply over these).
    #[serde(default)]
    pub gains: toml::Table,
    /// Where it was read from, for messages (empty: derived).
    #[serde(skip)]
    pub origin: String,
    /// The text it was parsed from (empty: derived), which a campaign's manifest identifies it by.
    #[serde(skip)]
    pub text: String,
}

impl RobotDescription {
    /// Reads a robot description file; errors name the file and the key.
    pub fn load(path: &Path) -> Result<RobotDescription, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        RobotDescription::parse(&text, &path.display().to_string())
    }

    /// The description an artifact carries: the `[robot]` table of its embedded problem, if any.
    pub fn of_artifact(
        artifact: &exo_model::artifact::Artifact,
        origin: &str,
    ) -> Result<Option<RobotDescription>, String> {
        let table: toml::Table = toml::from_str(&artifact.problem_toml)
            .map_err(|e| format!("{origin}: embedded problem: {}", e.to_string().trim_end()))?;
        let Some(robot) = table.get("robot") else { return Ok(None) };
        let text = toml::to_string(robot).map_err(|e| format!("{origin}: embedded problem: [robot]: {e}"))?;
        RobotDescription::parse(&text, &format!("{origin} (embedded problem) [robot]")).map(Some)
    }

    /// `--robot FILE` if given, else the artifact's own (`of_artifact`), else everything derived.
    pub fn for_play(
        file: Option<&Path>,
        artifact: &exo_model::artifact::Artifact,
        origin: &str,
    ) -> Result<RobotDescription, String> {
        match file {
            Some(p) => RobotDescription::load(p),
            None => Ok(RobotDescription::of_artifact(artifact, origin)?.unwrap_or_default()),
        }
    }

    /// Parses a robot description; `origin` names it in messages.
    pub fn parse(text: &str, origin: &str) -> Result<RobotDescription, String> {
        let mut d: RobotDescription =
            toml::from_str(text).map_err(|e| format!("{origin}: {}", e.to_string().trim_end()))?;
        d.origin = origin.to_string();
        d.text = text.to_string();
        // The plant's values are checked as the plant will read them.
        let mut plant = PlantSettings::new(vec![]);
        d.apply_plant(&mut plant);
        plant.validate().map_err(|e| format!("{origin}: [plant]: {e}"))?;
        // The gains are checked whole, as the controller will read them.
        d.passive_settings(None, &[]).map_err(|e| format!("{origin}: [gains]: {e}"))?;
        Ok(d)
    }

    /// The IMU frame: the description's, else the model's only frame whose name contains `imu`
    /// (any case), else the root link. Checked to be a model frame.
    pub fn imu_frame(&self, model: &Model) -> Result<String, String> {
        if let Some(f) = &self.imu_frame {
            return match model.frame_id(f) {
                Some(_) => Ok(f.clone()),
                None => Err(format!("{}: imu_frame `{f}`: no such frame in the model `{}`", self.origin, model.name)),
            };
        }
        Ok(derived_imu_frame(model))
    }

    /// The plant's settings for `feet`: [`PlantSettings::new`] with what the description sets.
    pub fn plant_settings(&self, model: &Model, feet: Vec<crate::plant::FootSpec>) -> Result<PlantSettings, String> {
        let mut s = PlantSettings::new(feet);
        s.imu_frame = self.imu_frame(model)?;
        self.apply_plant(&mut s);
        Ok(s)
    }

    fn apply_plant(&self, s: &mut PlantSettings) {
        let p = &self.plant;
        if let Some(r) = p.crash_radius {
            s.crash_radius = r;
        }
        if let Some(t) = p.sole_thickness {
            s.sole = SoleShape::Box { thickness: t };
        }
        if let Some(f) = p.friction {
            s.friction = f;
        }
        if let Some(n) = p.noslip_iterations {
            s.noslip_iterations = n;
        }
        if let Some(n) = p.substeps {
            let tick = s.tick();
            s.substeps = n;
            s.timestep = tick / n.max(1) as f64;
        }
        s.locked_joints = self.locked_joints.iter().map(|(k, v)| (k.clone(), *v)).collect();
    }

    /// The joint groups for `model` with the sole frames `feet` and the IMU frame `imu`: those the
    /// description names, the others derived ([`JointGroups::derive`]) less the named joints.
    /// A name that is not an actuated joint, or a joint named in two groups, is refused naming
    /// the group.
    pub fn joint_groups(&self, model: &Model, feet: &[&str], imu: &str) -> Result<JointGroups, String> {
        let derived =
            JointGroups::derive(model, feet, imu).map_err(|e| format!("{}: [joint_groups]: {e}", self.origin))?;
        let d = &self.joint_groups;
        let mut named: Vec<(usize, &'static str)> = Vec::new();
        let mut resolve = |group: &'static str, names: &Option<Vec<String>>| -> Result<Option<Vec<usize>>, String> {
            let Some(names) = names else { return Ok(None) };
            let mut out = Vec::new();
            for n in names {
                let j = model.joint_id(n).map(|j| &model.joints[j]).filter(|j| !j.is_base).ok_or_else(|| {
                    format!(
                        "{}: [joint_groups] {group}: `{n}` is not an actuated joint of the model `{}`",
                        self.origin, model.name
                    )
                })?;
                if let Some((_, other)) = named.iter().find(|(i, _)| *i == j.idx) {
                    return Err(format!("{}: [joint_groups] {group}: `{n}` is also in {other}", self.origin));
                }
                named.push((j.idx, group));
                out.push(j.idx);
            }
            out.sort_unstable();
            Ok(Some(out))
        };
        let legs = resolve("legs", &d.legs)?;
        let torso = resolve("torso", &d.torso)?;
        let arms = resolve("arms", &d.arms)?;
        let rest = |g: Vec<usize>| g.into_iter().filter(|i| !named.iter().any(|(k, _)| k == i)).collect::<Vec<_>>();
        let g = JointGroups {
            legs: legs.unwrap_or_else(|| rest(derived.legs.clone())),
            torso: torso.unwrap_or_else(|| rest(derived.torso.clone())),
            arms: arms.unwrap_or_else(|| rest(derived.arms.clone())),
        };
        let name = |i: usize| model.joints.iter().find(|j| j.idx == i && !j.is_base).map_or("?", |j| j.name.as_str());
        // An arm joint is held by the posture task at the feet tasks' level: it must not move a sole.
        if let Some(&i) = g.arms.iter().find(|i| derived.legs.contains(i)) {
            return Err(format!(
                "{}: [joint_groups] arms: `{}` moves a sole; the posture task cannot hold it against the feet tasks",
                self.origin,
                name(i)
            ));
        }
        for j in model.actuated() {
            if !(g.legs.contains(&j.idx) || g.torso.contains(&j.idx) || g.arms.contains(&j.idx)) {
                let was = if derived.legs.contains(&j.idx) {
                    "legs"
                } else if derived.torso.contains(&j.idx) {
                    "torso"
                } else {
                    "arms"
                };
                return Err(format!(
                    "{}: [joint_groups] {was}: `{}` is in no group (it would be in {was}, which the description gives without it)",
                    self.origin, j.name
                ));
            }
        }
        Ok(g)
    }

    /// The controller's gains: [`PassiveSettings::default`], then `[gains]`, then `file` and
    /// `overrides` (`--gains FILE --gain k=v`).
    pub fn passive_settings(&self, file: Option<&Path>, overrides: &[String]) -> Result<PassiveSettings, String> {
        PassiveSettings::load_over(self.gains.clone(), file, overrides)
    }
}
