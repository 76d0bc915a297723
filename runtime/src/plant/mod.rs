//! The simulated plant: MuJoCo 2.2.2 (Debian `libmujoco-dev`, through `exo-mujoco-sys`) running
//! a model generated from the same `exo_model::Model` as the controller's (docs/plant.md).
//!
//! [`Plant::step`] is one control tick: it applies the motor torques (after the optional
//! actuation delay), runs [`PlantSettings::substeps`] physics steps of
//! [`PlantSettings::timestep`], then evaluates the sensors at the new state. The sensors are
//! those of the robot (thesis §2.1.2): joint encoders (velocity by finite differences of the
//! encoder positions over the tick), an IMU on the back (orientation, angular velocity, proper
//! acceleration), and 4 single-axis force sensors under each foot. Ground truth (the exact state,
//! CoM, contact forces) is for judging a run only, never for the controller.
//!
//! Units are SI throughout: m, rad, s, kg, N, N·m.

pub mod convert;
pub mod mjcf;
pub mod perturbation;

use std::collections::VecDeque;
use std::ffi::{CStr, CString, c_char, c_int};
use std::ptr::NonNull;

use exo_model::Model;
use exo_model::spatial::{Mat3, Transform, Vec3};
use exo_mujoco_sys as mj;

pub use convert::CoordinateMap;
pub use mjcf::{FootSpec, PlantSettings, SoleShape};
pub use perturbation::{PlantPerturbations, Push};

use perturbation::NoiseRng;

/// Errors of building or running the plant.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error("plant settings: {0}")]
    Settings(String),
    #[error("plant model: {0}")]
    Model(String),
    #[error("plant perturbations: {0}")]
    Perturbation(String),
    #[error("MuJoCo could not compile the generated model: {0}")]
    Compile(String),
    #[error("plant input: {0}")]
    Input(String),
    #[error("the simulation diverged at t = {time} s ({what})")]
    Diverged { time: f64, what: String },
}

/// The readings of the robot's sensors after a tick (SI units).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorReadings {
    /// Simulation time of the readings (s).
    pub time: f64,
    /// Joint encoder positions (rad), in model order of the actuated joints.
    pub encoder_position: Vec<f64>,
    /// Joint velocities (rad/s) by backward differences of the encoder positions over one tick,
    /// as on the robot.
    pub encoder_velocity: Vec<f64>,
    /// IMU orientation in the world, unit quaternion `(w, x, y, z)` of the IMU frame.
    pub imu_orientation: [f64; 4],
    /// IMU angular velocity (rad/s), in the IMU frame.
    pub imu_angular_velocity: [f64; 3],
    /// IMU proper acceleration (m/s²), in the IMU frame: `Rᵀ (a − g)`, so `+9.81` along the
    /// upward axis at rest.
    pub imu_acceleration: [f64; 3],
    /// Per foot (in [`PlantSettings::feet`] order), the 4 force sensors (N, compression
    /// positive, along the sole normal) in the order front-left, front-right, back-left,
    /// back-right.
    pub foot_forces: Vec<[f64; 4]>,
}

impl SensorReadings {
    /// Roll, pitch, yaw of the IMU orientation (`R = Rz Ry Rx`).
    pub fn imu_rpy(&self) -> [f64; 3] {
        convert::quat_to_rpy(self.imu_orientation)
    }
}

/// One contact between the robot and the ground (ground truth).
#[derive(Clone, Debug, PartialEq)]
pub struct GroundContact {
    /// The robot geom's name (`exo_sole_left`, `exo_crash_left_shin`, …).
    pub geom: String,
    /// The body of that geom.
    pub body: String,
    /// Index of the foot when the geom is a sole.
    pub foot: Option<usize>,
    /// Contact point (world, m).
    pub position: [f64; 3],
    /// Force of the ground on the robot (world, N).
    pub force: [f64; 3],
}

/// A robot–ground contact without names (ids of the model), as the per-tick paths read it.
struct ContactForce {
    geom: i32,
    body: i32,
    foot: Option<usize>,
    position: [f64; 3],
    force: [f64; 3],
}

/// A foot's runtime data.
#[derive(Clone, Debug)]
struct FootRt {
    body: c_int,
    /// The sole frame in the foot body frame.
    sole_in_body: Transform<f64>,
    /// The sensor rectangle in the sole frame: x of the front and back rows, y of the left and
    /// right columns.
    x_front: f64,
    x_back: f64,
    y_left: f64,
    y_right: f64,
}

/// The simulated plant. Owns MuJoCo's `mjModel` and `mjData`.
pub struct Plant {
    m: NonNull<mj::mjModel>,
    d: NonNull<mj::mjData>,
    xml: String,
    settings: PlantSettings,
    perturbations: PlantPerturbations,
    map: CoordinateMap,
    n_act: usize,
    feet: Vec<FootRt>,
    /// Geom id → foot index, for the sole geoms.
    geom_foot: Vec<Option<usize>>,
    floor: c_int,
    imu_adr: [usize; 3],
    push_bodies: Vec<c_int>,
    /// Per fault: the actuated joint or foot it acts on (0 when it names none).
    fault_targets: Vec<usize>,
    /// Per fault: the readings a frozen or stuck sensor repeats (taken at the fault's onset).
    fault_memory: Vec<Option<[f64; 10]>>,
    delay: VecDeque<Vec<f64>>,
    rng: NoiseRng,
    prev_encoder: Vec<f64>,
    readings: SensorReadings,
    /// The readings of the last `sensing.delay_ticks` ticks before `readings`, oldest first.
    sensing_delay: VecDeque<SensorReadings>,
    yaw: f64,
    /// The data's position and velocity stages are those of the current `qpos`, `qvel`: the last
    /// call on it was a whole `mj_forward` ([`Plant::reset`], the end of [`Plant::step`]).
    forward_current: bool,
    q: Vec<f64>,
    v: Vec<f64>,
    total_mass: f64,
    /// Joint torques of the simulated patient (actuated order), applied without delay and not
    /// seen by any sensor.
    patient_torques: Vec<f64>,
}

// SAFETY: mjModel and mjData are plain heap memory owned by this value alone; MuJoCo keeps no
// thread-local state tied to them.
unsafe impl Send for Plant {}

fn cstr(s: &str) -> CString {
    CString::new(s).unwrap_or_else(|_| CString::new("?").expect("no NUL"))
}

/// Loads MJCF text through a MuJoCo virtual file system (nothing touches the disk).
pub(crate) fn load_xml(xml: &str) -> Result<NonNull<mj::mjModel>, PlantError> {
    let name = cstr("exo_plant.xml");
    let layout = std::alloc::Layout::new::<mj::mjVFS>();
    // SAFETY: mjVFS is plain old data (a few MB of arrays); zeroed is a valid empty VFS, and
    // mj_defaultVFS initializes it anyway. The file buffer is allocated by MuJoCo
    // (mj_makeEmptyFileVFS) with the size we give, we fill exactly that many bytes, and
    // mj_deleteVFS frees it before the VFS itself is deallocated.
    unsafe {
        let vfs = std::alloc::alloc_zeroed(layout) as *mut mj::mjVFS;
        if vfs.is_null() {
            std::alloc::handle_alloc_error(layout);
        }
        mj::mj_defaultVFS(vfs);
        let bytes = xml.as_bytes();
        let rc = mj::mj_makeEmptyFileVFS(vfs, name.as_ptr(), bytes.len() as c_int);
        let idx = mj::mj_findFileVFS(vfs, name.as_ptr());
        if rc != 0 || idx < 0 {
            mj::mj_deleteVFS(vfs);
            std::alloc::dealloc(vfs as *mut u8, layout);
            return Err(PlantError::Compile(format!("could not create the in-memory file (code {rc})")));
        }
        let dst = (*vfs).filedata[idx as usize] as *mut u8;
        std::ptr::copy_nonoverlapping(bytes.as_ptr(), dst, bytes.len());
        let mut err = [0 as c_char; 1000];
        let m = mj::mj_loadXML(name.as_ptr(), vfs, err.as_mut_ptr(), err.len() as c_int);
        mj::mj_deleteVFS(vfs);
        std::alloc::dealloc(vfs as *mut u8, layout);
        NonNull::new(m).ok_or_else(|| {
            let msg = CStr::from_ptr(err.as_ptr()).to_string_lossy().trim().to_string();
            PlantError::Compile(msg)
        })
    }
}

impl Plant {
    /// Builds the plant of `model` (the controller's model, e.g. `atalante_patient.urdf`).
    /// `robot` is the robot-only model (same kinematics, exoskeleton masses only), used to find
    /// the patient share for [`perturbation::PatientScaling`]; without it the scaling applies to
    /// whole bodies. The state is `model.neutral()` at rest until [`Plant::reset`].
    pub fn new(
        model: &Model,
        robot: Option<&Model>,
        settings: PlantSettings,
        perturbations: PlantPerturbations,
    ) -> Result<Plant, PlantError> {
        perturbations.validate().map_err(PlantError::Perturbation)?;
        let plant_model = perturbations.scaled_model(model, robot)?;
        let xml = mjcf::generate(&plant_model, &settings)?;
        let m = load_xml(&xml)?;
        // SAFETY: m is a valid compiled model; mj_makeData returns NULL only on allocation failure.
        let d = unsafe { mj::mj_makeData(m.as_ptr()) };
        let Some(d) = NonNull::new(d) else {
            // SAFETY: m came from mj_loadXML and is not used afterwards.
            unsafe { mj::mj_deleteModel(m.as_ptr()) };
            return Err(PlantError::Compile("mj_makeData failed".into()));
        };
        let mut plant = Plant {
            m,
            d,
            xml,
            settings,
            perturbations,
            map: CoordinateMap { floating: false, qpos_adr: vec![], dof_adr: vec![], mj_nq: 0, mj_nv: 0 },
            n_act: 0,
            feet: vec![],
            geom_foot: vec![],
            floor: -1,
            imu_adr: [0; 3],
            push_bodies: vec![],
            fault_targets: vec![],
            fault_memory: vec![],
            patient_torques: vec![],
            delay: VecDeque::new(),
            sensing_delay: VecDeque::new(),
            rng: NoiseRng::new(0),
            prev_encoder: vec![],
            readings: SensorReadings {
                time: 0.0,
                encoder_position: vec![],
                encoder_velocity: vec![],
                imu_orientation: [1.0, 0.0, 0.0, 0.0],
                imu_angular_velocity: [0.0; 3],
                imu_acceleration: [0.0; 3],
                foot_forces: vec![],
            },
            yaw: 0.0,
            forward_current: false,
            q: vec![],
            v: vec![],
            total_mass: plant_model.mass,
        };
        plant.bind(&plant_model)?;
        let q0 = model.neutral();
        let v0 = vec![0.0; model.nv()];
        plant.reset(&q0, &v0)?;
        Ok(plant)
    }

    fn id(&self, obj: mj::mjtObj, name: &str) -> Option<c_int> {
        let c = cstr(name);
        // SAFETY: valid model and NUL-terminated name.
        let id = unsafe { mj::mj_name2id(self.m.as_ptr(), obj as c_int, c.as_ptr()) };
        (id >= 0).then_some(id)
    }

    /// Looks up every id the plant needs.
    fn bind(&mut self, model: &Model) -> Result<(), PlantError> {
        // SAFETY: the model outlives this function and is not mutated while `m` is alive.
        let m: &mj::mjModel = unsafe { &*self.m.as_ptr() };
        let miss = |what: &str| PlantError::Model(format!("generated MJCF lacks {what}"));
        let floating = model.n_base() == 6;
        let (mut qpos_adr, mut dof_adr) = (vec![], vec![]);
        for j in model.actuated() {
            let id = self.id(mj::mjtObj__mjOBJ_JOINT, &j.name).ok_or_else(|| miss(&format!("joint {}", j.name)))?;
            // SAFETY: id < njnt.
            unsafe {
                qpos_adr.push(*m.jnt_qposadr.add(id as usize) as usize);
                dof_adr.push(*m.jnt_dofadr.add(id as usize) as usize);
            }
            let a =
                self.id(mj::mjtObj__mjOBJ_ACTUATOR, &j.name).ok_or_else(|| miss(&format!("actuator {}", j.name)))?;
            if a as usize != qpos_adr.len() - 1 {
                return Err(PlantError::Model("actuators are not in model order".into()));
            }
        }
        self.n_act = qpos_adr.len();
        self.map = CoordinateMap { floating, qpos_adr, dof_adr, mj_nq: m.nq as usize, mj_nv: m.nv as usize };
        if m.nu as usize != self.n_act || self.map.exo_n() != model.nv() {
            return Err(PlantError::Model("MuJoCo's sizes do not match the model".into()));
        }
        self.floor = self.id(mj::mjtObj__mjOBJ_GEOM, mjcf::names::FLOOR).ok_or_else(|| miss("the floor"))?;
        let sens = |name: &str| -> Result<usize, PlantError> {
            let id = self.id(mj::mjtObj__mjOBJ_SENSOR, name).ok_or_else(|| miss(name))?;
            // SAFETY: id < nsensor.
            Ok(unsafe { *m.sensor_adr.add(id as usize) } as usize)
        };
        self.imu_adr = [sens(mjcf::names::IMU_QUAT)?, sens(mjcf::names::IMU_GYRO)?, sens(mjcf::names::IMU_ACC)?];
        self.geom_foot = vec![None; m.ngeom as usize];
        self.feet.clear();
        for (k, foot) in self.settings.feet.iter().enumerate() {
            let fid = model.frame_id(&foot.frame).expect("checked by mjcf::generate");
            let frame = &model.frames[fid];
            let link = &model.joints[frame.parent.expect("checked by mjcf::generate")].link;
            let body = self.id(mj::mjtObj__mjOBJ_BODY, link).ok_or_else(|| miss(&format!("body {link}")))?;
            let sole_inv = frame.placement.inverse();
            let corners: Vec<Vec3<f64>> = foot
                .sensor_frame_names()
                .iter()
                .map(|s| {
                    let f = &model.frames[model.frame_id(s).expect("checked by mjcf::generate")];
                    if f.parent != frame.parent {
                        return Err(PlantError::Model(format!(
                            "force sensor `{s}` is not on the body of `{}`",
                            foot.frame
                        )));
                    }
                    Ok(sole_inv.act_point(&f.placement.trans))
                })
                .collect::<Result<_, _>>()?;
            let (fl, fr, bl, br) = (corners[0].0, corners[1].0, corners[2].0, corners[3].0);
            let rect = FootRt {
                body,
                sole_in_body: frame.placement,
                x_front: 0.5 * (fl[0] + fr[0]),
                x_back: 0.5 * (bl[0] + br[0]),
                y_left: 0.5 * (fl[1] + bl[1]),
                y_right: 0.5 * (fr[1] + br[1]),
            };
            let tol = 1e-6;
            let aligned = (fl[0] - fr[0]).abs() < tol
                && (bl[0] - br[0]).abs() < tol
                && (fl[1] - bl[1]).abs() < tol
                && (fr[1] - br[1]).abs() < tol
                && corners.iter().all(|c| c.0[2].abs() < tol)
                && rect.x_front - rect.x_back > tol
                && rect.y_left - rect.y_right > tol;
            if !aligned {
                return Err(PlantError::Model(format!(
                    "foot `{}`: the 4 force sensors must form a rectangle in the sole plane, aligned with the sole \
                     axes (front-left, front-right, back-left, back-right)",
                    foot.name
                )));
            }
            self.feet.push(rect);
            let mut found = false;
            for g in 0..m.ngeom {
                // SAFETY: g < ngeom.
                let gb = unsafe { *m.geom_bodyid.add(g as usize) };
                let name = self.geom_name(g);
                if gb == body && name.starts_with(&mjcf::names::sole(&foot.name)) {
                    self.geom_foot[g as usize] = Some(k);
                    found = true;
                }
            }
            if !found {
                return Err(miss(&format!("the sole geom of foot {}", foot.name)));
            }
        }
        self.push_bodies = self
            .perturbations
            .push
            .iter()
            .enumerate()
            .map(|(i, p)| {
                self.id(mj::mjtObj__mjOBJ_BODY, &p.body).filter(|&b| b > 0).ok_or_else(|| {
                    PlantError::Perturbation(format!("push[{i}]: no moving body `{}` in the model", p.body))
                })
            })
            .collect::<Result<_, _>>()?;
        let joint_names: Vec<&str> = model.actuated().map(|j| j.name.as_str()).collect();
        self.fault_targets = self
            .perturbations
            .fault
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let k = f.kind.name();
                if let Some(j) = &f.joint {
                    return joint_names.iter().position(|n| n == j).ok_or_else(|| {
                        PlantError::Perturbation(format!("fault[{i}] ({k}): no actuated joint `{j}` in the model"))
                    });
                }
                if let Some(foot) = &f.foot {
                    return self.settings.feet.iter().position(|x| &x.name == foot).ok_or_else(|| {
                        let names: Vec<&str> = self.settings.feet.iter().map(|x| x.name.as_str()).collect();
                        PlantError::Perturbation(format!("fault[{i}] ({k}): no foot `{foot}` (feet: {names:?})"))
                    });
                }
                Ok(0)
            })
            .collect::<Result<_, _>>()?;
        self.fault_memory = vec![None; self.perturbations.fault.len()];
        self.rng = NoiseRng::new(self.perturbations.noise.seed);
        Ok(())
    }

    fn raw(&self) -> (&mj::mjModel, &mj::mjData) {
        // SAFETY: both pointers are valid for the plant's lifetime and only mutated through &mut self.
        unsafe { (self.m.as_ref(), self.d.as_ref()) }
    }

    fn geom_name(&self, g: c_int) -> String {
        // SAFETY: g < ngeom; mj_id2name returns NULL or a NUL-terminated name inside the model.
        unsafe {
            let p = mj::mj_id2name(self.m.as_ptr(), mj::mjtObj__mjOBJ_GEOM as c_int, g);
            if p.is_null() { String::new() } else { CStr::from_ptr(p).to_string_lossy().into_owned() }
        }
    }
    fn body_name(&self, b: c_int) -> String {
        // SAFETY: as geom_name.
        unsafe {
            let p = mj::mj_id2name(self.m.as_ptr(), mj::mjtObj__mjOBJ_BODY as c_int, b);
            if p.is_null() { String::new() } else { CStr::from_ptr(p).to_string_lossy().into_owned() }
        }
    }

    /// The generated MJCF.
    pub fn xml(&self) -> &str {
        &self.xml
    }
    /// The settings.
    pub fn settings(&self) -> &PlantSettings {
        &self.settings
    }
    /// The perturbations.
    pub fn perturbations(&self) -> &PlantPerturbations {
        &self.perturbations
    }
    /// The coordinate map between exo and MuJoCo.
    pub fn coordinate_map(&self) -> &CoordinateMap {
        &self.map
    }
    /// Raw MuJoCo pointers, for tests and tools that need more than this wrapper offers. Do not
    /// free them, and do not write the state (`qpos`, `qvel`) through them: [`Plant::step`]
    /// reuses the position and velocity stages of the data's last `mj_forward`
    /// ([`Plant::reset`] sets a state).
    pub fn raw_ptrs(&self) -> (*mut mj::mjModel, *mut mj::mjData) {
        (self.m.as_ptr(), self.d.as_ptr())
    }
    /// MuJoCo's `qpos` (its own convention: free joint position and quaternion, then the hinges):
    /// what poses a model generated from the same MJCF, e.g. the renderer's ([`crate::video`]).
    pub fn mujoco_qpos(&self) -> &[f64] {
        let (m, d) = self.raw();
        // SAFETY: qpos holds nq numbers for as long as the data lives, which is as long as self.
        unsafe { std::slice::from_raw_parts(d.qpos, m.nq as usize) }
    }
    /// Simulation time (s).
    pub fn time(&self) -> f64 {
        self.raw().1.time
    }
    /// Number of actuated joints (the length of `tau`).
    pub fn n_actuated(&self) -> usize {
        self.n_act
    }
    /// Total mass of the plant (kg), after the patient scaling.
    pub fn total_mass(&self) -> f64 {
        self.total_mass
    }

    /// Sets the state (exo convention, docs/model.md), time 0, and evaluates the sensors. The
    /// encoders' previous reading is set to `q − v·tick`, so that the first finite-difference
    /// velocity is `v`; the actuation delay line is filled with zero torques; the noise generator
    /// restarts from its seed.
    pub fn reset(&mut self, q: &[f64], v: &[f64]) -> Result<(), PlantError> {
        let n = self.map.exo_n();
        if q.len() != n || v.len() != n {
            return Err(PlantError::Input(format!(
                "reset: q and v must have {n} entries, got {} and {}",
                q.len(),
                v.len()
            )));
        }
        if q.iter().chain(v).any(|x| !x.is_finite()) {
            return Err(PlantError::Input("reset: non-finite state".into()));
        }
        // SAFETY: valid model/data; qpos/qvel have nq/nv entries; the slices are dropped before
        // mj_forward.
        unsafe {
            mj::mj_resetData(self.m.as_ptr(), self.d.as_ptr());
            let d = self.d.as_mut();
            let qpos = std::slice::from_raw_parts_mut(d.qpos, self.map.mj_nq);
            let qvel = std::slice::from_raw_parts_mut(d.qvel, self.map.mj_nv);
            self.map.exo_to_mujoco(q, v, qpos, qvel);
            mj::mj_forward(self.m.as_ptr(), self.d.as_ptr());
        }
        self.forward_current = true;
        self.yaw = if self.map.floating { q[5] } else { 0.0 };
        self.rng = NoiseRng::new(self.perturbations.noise.seed);
        self.delay = (0..self.perturbations.actuation.delay_ticks).map(|_| vec![0.0; self.n_act]).collect();
        self.patient_torques = vec![0.0; self.n_act];
        self.update_truth();
        let nb = self.map.n_base();
        let tick = self.settings.tick();
        self.prev_encoder = (0..self.n_act).map(|k| q[nb + k] - v[nb + k] * tick).collect();
        self.update_sensors();
        self.sensing_delay = (0..self.perturbations.sensing.delay_ticks).map(|_| self.readings.clone()).collect();
        Ok(())
    }

    /// The simulated patient's joint torques (N·m, actuated joints in model order), applied from
    /// the next [`Plant::step`] on, until set again: at once (no actuation delay), not clamped by
    /// the drives' effort limits, not seen by the sensors (thesis §3.3.1: the patient's efforts
    /// on the exoskeleton's links). Reset sets them to zero.
    pub fn set_patient_torques(&mut self, tau: &[f64]) -> Result<(), PlantError> {
        if tau.len() != self.n_act {
            return Err(PlantError::Input(format!(
                "patient torques: expected {} entries, got {}",
                self.n_act,
                tau.len()
            )));
        }
        if let Some(k) = tau.iter().position(|x| !x.is_finite()) {
            return Err(PlantError::Input(format!("patient torques: entry {k} is not finite")));
        }
        self.patient_torques.clear();
        self.patient_torques.extend_from_slice(tau);
        Ok(())
    }

    /// One control tick: `tau` (N·m, actuated joints in model order; clamped by MuJoCo to
    /// ±effort) is applied after the actuation delay, then `substeps` physics steps run and the
    /// sensors are evaluated at the new state.
    pub fn step(&mut self, tau: &[f64]) -> Result<(), PlantError> {
        if tau.len() != self.n_act {
            return Err(PlantError::Input(format!("step: tau must have {} entries, got {}", self.n_act, tau.len())));
        }
        if tau.iter().any(|x| !x.is_finite()) {
            return Err(PlantError::Input("step: non-finite torque".into()));
        }
        self.delay.push_back(tau.to_vec());
        let mut applied = self.delay.pop_front().expect("just pushed");
        let now = self.raw().1.time;
        for (f, &k) in self.perturbations.fault.iter().zip(&self.fault_targets) {
            if f.kind == perturbation::FaultKind::WeakActuator && f.active(now) {
                applied[k] *= f.fraction;
            }
        }
        let (m, d) = (self.m.as_ptr(), self.d.as_ptr());
        // SAFETY: valid model.
        // The hand-written mj_step below is MuJoCo's for Euler without the forward-inverse
        // comparison (an option this plant never enables; MuJoCo's own mj_step otherwise).
        let euler = unsafe {
            (*m).opt.integrator == mj::mjtIntegrator__mjINT_EULER as c_int
                && (*m).opt.enableflags & mj::mjtEnableBit__mjENBL_FWDINV as c_int == 0
        };
        for sub in 0..self.settings.substeps {
            // SAFETY: valid model/data; ctrl has nu entries, xfrc_applied 6·nbody.
            unsafe {
                let dd = &mut *d;
                std::ptr::copy_nonoverlapping(applied.as_ptr(), dd.ctrl, self.n_act);
                let nbody = (*m).nbody as usize;
                let qfrc = std::slice::from_raw_parts_mut(dd.qfrc_applied, self.map.mj_nv);
                qfrc.fill(0.0);
                for (k, &t) in self.patient_torques.iter().enumerate() {
                    qfrc[self.map.dof_adr[k]] += t;
                }
                let xfrc = std::slice::from_raw_parts_mut(dd.xfrc_applied, 6 * nbody);
                xfrc.fill(0.0);
                for (p, &b) in self.perturbations.push.iter().zip(&self.push_bodies) {
                    if p.active(dd.time) {
                        for k in 0..3 {
                            xfrc[6 * b as usize + k] += p.force[k];
                        }
                    }
                }
                if euler {
                    // mj_step (MuJoCo 2.2.2: check, mj_forward, check, mj_Euler) without the
                    // sensors: the tick's closing mj_forward computes them at the new state, and
                    // nothing in the dynamics reads them, so the state is the same to the bit.
                    // The first substep also skips the position and velocity stages: the last
                    // tick's closing mj_forward evaluated them (kinematics, contacts, constraint
                    // Jacobians, velocity terms) at this very qpos and qvel; since then only the
                    // inputs of the acceleration stage (ctrl, qfrc_applied, xfrc_applied)
                    // changed. The one difference there is rounding: mj_kinematics normalizes
                    // the free joint's quaternion in qpos, and normalizing it a second time can
                    // move its last bit (docs/plant.md, "Ticks").
                    let skip = if sub == 0 && self.forward_current {
                        mj::mjtStage__mjSTAGE_VEL
                    } else {
                        mj::mjtStage__mjSTAGE_NONE
                    };
                    mj::mj_checkPos(m, d);
                    mj::mj_checkVel(m, d);
                    mj::mj_forwardSkip(m, d, skip as c_int, 1);
                    mj::mj_checkAcc(m, d);
                    mj::mj_Euler(m, d);
                } else {
                    mj::mj_step(m, d);
                }
            }
        }
        // SAFETY: as above; mj_forward evaluates positions, velocities, contacts, constraint
        // forces and sensors at the new state without integrating.
        unsafe { mj::mj_forward(m, d) };
        self.forward_current = true;
        let (_, dd) = self.raw();
        let bad = dd.warning[mj::mjtWarning__mjWARN_BADQACC as usize].number > 0
            || dd.warning[mj::mjtWarning__mjWARN_BADQPOS as usize].number > 0
            || dd.warning[mj::mjtWarning__mjWARN_BADQVEL as usize].number > 0;
        if bad {
            return Err(PlantError::Diverged {
                time: dd.time,
                what: "MuJoCo reported a bad qpos, qvel or qacc".into(),
            });
        }
        self.update_truth();
        self.update_sensors();
        Ok(())
    }

    fn update_truth(&mut self) {
        let n = self.map.exo_n();
        let (mut q, mut v) = (vec![0.0; n], vec![0.0; n]);
        {
            let (_, d) = self.raw();
            // SAFETY: qpos/qvel have nq/nv entries.
            let (qpos, qvel) = unsafe {
                (std::slice::from_raw_parts(d.qpos, self.map.mj_nq), std::slice::from_raw_parts(d.qvel, self.map.mj_nv))
            };
            self.map.mujoco_to_exo(qpos, qvel, Some(self.yaw), &mut q, &mut v);
        }
        if self.map.floating {
            self.yaw = q[5];
        }
        self.q = q;
        self.v = v;
    }

    fn update_sensors(&mut self) {
        let noise = self.perturbations.noise.clone();
        let nb = self.map.n_base();
        let tick = self.settings.tick();
        let now = self.raw().1.time;
        let active = |kind: perturbation::FaultKind| {
            self.perturbations
                .fault
                .iter()
                .zip(&self.fault_targets)
                .filter(move |(f, _)| f.kind == kind && f.active(now))
        };
        // A dropped tick: the controller gets the last readings again (the drives' state too).
        if active(perturbation::FaultKind::DroppedTick).next().is_some() && !self.readings.encoder_position.is_empty() {
            // The generator still draws, so that the noise after the fault is the same as without it.
            for _ in 0..self.n_act {
                self.rng.gauss(noise.encoder);
            }
            return;
        }
        let mut enc: Vec<f64> = (0..self.n_act).map(|k| self.q[nb + k] + self.rng.gauss(noise.encoder)).collect();
        for (f, &k) in active(perturbation::FaultKind::EncoderJump) {
            enc[k] += f.magnitude;
        }
        for (_, &k) in active(perturbation::FaultKind::EncoderNan) {
            enc[k] = f64::NAN;
        }
        let vel: Vec<f64> = enc.iter().zip(&self.prev_encoder).map(|(a, b)| (a - b) / tick).collect();
        self.prev_encoder.clone_from(&enc);
        let (_, d) = self.raw();
        // SAFETY: sensor addresses come from sensor_adr; framequat has 4 values, gyro and
        // accelerometer 3.
        let (quat, gyro, acc) = unsafe {
            let s = d.sensordata;
            let [a0, a1, a2] = self.imu_adr;
            (
                [*s.add(a0), *s.add(a0 + 1), *s.add(a0 + 2), *s.add(a0 + 3)],
                [*s.add(a1), *s.add(a1 + 1), *s.add(a1 + 2)],
                [*s.add(a2), *s.add(a2 + 1), *s.add(a2 + 2)],
            )
        };
        let time = d.time;
        let forces = self.foot_sensor_forces();
        let rng = &mut self.rng;
        let gyro = gyro.map(|x| x + rng.gauss(noise.gyro));
        let acc = acc.map(|x| x + rng.gauss(noise.accelerometer));
        let quat = if noise.orientation > 0.0 {
            let dv = [rng.gauss(noise.orientation), rng.gauss(noise.orientation), rng.gauss(noise.orientation)];
            perturb_quat(quat, dv)
        } else {
            quat
        };
        let mut forces: Vec<[f64; 4]> = forces.into_iter().map(|f| f.map(|x| x + rng.gauss(noise.force))).collect();
        let (mut quat, mut gyro, mut acc) = (quat, gyro, acc);
        for (i, f) in self.perturbations.fault.iter().enumerate() {
            if !f.active(time) {
                self.fault_memory[i] = None;
                continue;
            }
            let k = self.fault_targets[i];
            let last = &self.readings;
            match f.kind {
                perturbation::FaultKind::ImuNan => {
                    quat = [f64::NAN; 4];
                    gyro = [f64::NAN; 3];
                    acc = [f64::NAN; 3];
                }
                perturbation::FaultKind::ImuFrozen => {
                    let m = self.fault_memory[i].get_or_insert_with(|| {
                        let mut m = [0.0; 10];
                        m[..4].copy_from_slice(&last.imu_orientation);
                        m[4..7].copy_from_slice(&last.imu_angular_velocity);
                        m[7..].copy_from_slice(&last.imu_acceleration);
                        m
                    });
                    quat.copy_from_slice(&m[..4]);
                    gyro.copy_from_slice(&m[4..7]);
                    acc.copy_from_slice(&m[7..]);
                }
                perturbation::FaultKind::ForceSensorStuck => {
                    let before = last.foot_forces.get(k).copied().unwrap_or(forces[k]);
                    let m = self.fault_memory[i].get_or_insert_with(|| {
                        let mut m = [0.0; 10];
                        m[..4].copy_from_slice(&before);
                        m
                    });
                    forces[k].copy_from_slice(&m[..4]);
                }
                perturbation::FaultKind::ForceSensorDead => forces[k] = [0.0; 4],
                _ => {}
            }
        }
        let readings = SensorReadings {
            time,
            encoder_position: enc,
            encoder_velocity: vel,
            imu_orientation: quat,
            imu_angular_velocity: gyro,
            imu_acceleration: acc,
            foot_forces: forces,
        };
        let previous = std::mem::replace(&mut self.readings, readings);
        if !self.sensing_delay.is_empty() {
            self.sensing_delay.push_back(previous);
            self.sensing_delay.pop_front();
        }
    }

    /// The sensor readings the controller gets: those of the last tick (or of the reset), or,
    /// with a sensing delay of `n` ticks, those of `n` ticks before (the reset's until then).
    pub fn sensors(&self) -> &SensorReadings {
        self.sensing_delay.front().unwrap_or(&self.readings)
    }

    /// Ground truth: the configuration in exo's convention (yaw continuous across ±π).
    pub fn q(&self) -> &[f64] {
        &self.q
    }
    /// Ground truth: `v = q̇` in exo's convention.
    pub fn v(&self) -> &[f64] {
        &self.v
    }
    /// Ground truth: the centre of mass of the whole robot (world, m).
    pub fn com(&self) -> [f64; 3] {
        let (_, d) = self.raw();
        // SAFETY: subtree_com has 3·nbody entries; body 0 (the world) holds the whole model.
        unsafe { [*d.subtree_com, *d.subtree_com.add(1), *d.subtree_com.add(2)] }
    }

    /// Ground truth: every contact between the robot and the ground at the current state.
    pub fn ground_contacts(&self) -> Vec<GroundContact> {
        let mut out = Vec::new();
        self.visit_ground_contacts(|c| {
            out.push(GroundContact {
                geom: self.geom_name(c.geom),
                body: self.body_name(c.body),
                foot: c.foot,
                position: c.position,
                force: c.force,
            })
        });
        out
    }

    /// Calls `visit` on every robot–ground contact of the last `mj_forward`, in MuJoCo's order,
    /// without allocating (the per-tick ground truth: falls, CoP, force sensors).
    fn visit_ground_contacts(&self, mut visit: impl FnMut(&ContactForce)) {
        let (m, d) = self.raw();
        for i in 0..d.ncon {
            // SAFETY: i < ncon; contact and efc arrays are those of the last mj_forward.
            let c = unsafe { &*d.contact.add(i as usize) };
            let (robot_geom, sign) = if c.geom1 == self.floor {
                (c.geom2, 1.0) // force on geom2 is along +normal
            } else if c.geom2 == self.floor {
                (c.geom1, -1.0)
            } else {
                continue;
            };
            let mut f = [0.0; 6];
            // SAFETY: valid model/data and contact id; f has 6 entries.
            unsafe { mj::mj_contactForce(self.m.as_ptr(), self.d.as_ptr(), i, f.as_mut_ptr()) };
            // The contact frame's rows are its axes in the world (normal first).
            let r = &c.frame;
            let world = [0, 1, 2].map(|k| sign * (r[k] * f[0] + r[3 + k] * f[1] + r[6 + k] * f[2]));
            // SAFETY: robot_geom < ngeom.
            let body = unsafe { *m.geom_bodyid.add(robot_geom as usize) };
            visit(&ContactForce {
                geom: robot_geom,
                body,
                foot: self.geom_foot[robot_geom as usize],
                position: c.pos,
                force: world,
            });
        }
    }

    /// Ground truth: whether a geom other than a sole touches the ground (a fall).
    pub fn non_foot_ground_contact(&self) -> bool {
        let mut any = false;
        self.visit_ground_contacts(|c| any |= c.foot.is_none());
        any
    }

    /// Ground truth: the CoP (2.9) of all the ground contacts, world x-y;
    /// `None` below `min_normal_force` [N] of total normal force.
    pub fn ground_truth_cop(&self, min_normal_force: f64) -> Option<[f64; 2]> {
        let (mut fz, mut mx, mut my) = (0.0, 0.0, 0.0);
        self.visit_ground_contacts(|c| {
            fz += c.force[2];
            mx += c.position[0] * c.force[2];
            my += c.position[1] * c.force[2];
        });
        (fz > min_normal_force).then(|| [mx / fz, my / fz])
    }

    /// Ground truth: total force of the ground on each foot (world, N).
    pub fn foot_contact_forces(&self) -> Vec<[f64; 3]> {
        let mut out = vec![[0.0; 3]; self.feet.len()];
        self.visit_ground_contacts(|c| {
            if let Some(k) = c.foot {
                for (o, f) in out[k].iter_mut().zip(c.force) {
                    *o += f;
                }
            }
        });
        out
    }

    /// The noise-free force sensors: each contact's force on the sole, projected on the sole
    /// normal, is split among the 4 sensors by bilinear weights of the contact point in the
    /// sensor rectangle — the static load sharing of a rigid plate on 4 load cells, which
    /// preserves the total normal force and the centre of pressure (thesis §2.1.2: the CoP is
    /// estimated from these 4 sensors). A contact outside the rectangle extrapolates (a
    /// negative reading is a cell in tension).
    fn foot_sensor_forces(&self) -> Vec<[f64; 4]> {
        let (_, d) = self.raw();
        let mut out = vec![[0.0; 4]; self.feet.len()];
        let soles: Vec<Transform<f64>> = self
            .feet
            .iter()
            .map(|foot| {
                // SAFETY: xpos/xmat have 3/9 entries per body.
                let (p, r) = unsafe {
                    let b = foot.body as usize;
                    let p = Vec3([*d.xpos.add(3 * b), *d.xpos.add(3 * b + 1), *d.xpos.add(3 * b + 2)]);
                    let mut r = Mat3([[0.0; 3]; 3]);
                    for i in 0..3 {
                        for j in 0..3 {
                            r.0[i][j] = *d.xmat.add(9 * b + 3 * i + j);
                        }
                    }
                    (p, r)
                };
                Transform { rot: r, trans: p }.compose(&foot.sole_in_body)
            })
            .collect();
        let inverses: Vec<Transform<f64>> = soles.iter().map(|s| s.inverse()).collect();
        // Each foot's sums run over its contacts in MuJoCo's order, as before.
        self.visit_ground_contacts(|c| {
            let Some(k) = c.foot else { return };
            let (foot, sole) = (&self.feet[k], &soles[k]);
            let local = inverses[k].act_point(&Vec3(c.position)).0;
            let fz = sole.rot.tr_mul_vec(&Vec3(c.force)).0[2];
            let u = (local[0] - foot.x_back) / (foot.x_front - foot.x_back); // 1 at the front
            let w = (local[1] - foot.y_right) / (foot.y_left - foot.y_right); // 1 at the left
            out[k][0] += fz * u * w;
            out[k][1] += fz * u * (1.0 - w);
            out[k][2] += fz * (1.0 - u) * w;
            out[k][3] += fz * (1.0 - u) * (1.0 - w);
        });
        out
    }

    /// MuJoCo's joint-space inertia matrix at the current state, dense row-major `nv × nv` in
    /// MuJoCo's velocity coordinates (for tests and diagnostics).
    pub fn mujoco_mass_matrix(&self) -> Vec<f64> {
        let nv = self.map.mj_nv;
        let mut out = vec![0.0; nv * nv];
        // SAFETY: qM is valid after mj_forward; out has nv·nv entries.
        unsafe { mj::mj_fullM(self.m.as_ptr(), out.as_mut_ptr(), self.d.as_ref().qM) };
        out
    }

    /// MuJoCo's bias forces `C(q, v) + g(q)` at the current state (MuJoCo velocity coordinates).
    pub fn mujoco_bias(&self) -> Vec<f64> {
        let (_, d) = self.raw();
        // SAFETY: qfrc_bias has nv entries.
        unsafe { std::slice::from_raw_parts(d.qfrc_bias, self.map.mj_nv).to_vec() }
    }
}

impl Drop for Plant {
    fn drop(&mut self) {
        // SAFETY: both were created by MuJoCo for this plant and are never used again.
        unsafe {
            mj::mj_deleteData(self.d.as_ptr());
            mj::mj_deleteModel(self.m.as_ptr());
        }
    }
}

/// `q ⊗ exp(δ/2)`: the orientation rotated by the small body-frame rotation vector `δ` (rad).
fn perturb_quat(q: [f64; 4], dv: [f64; 3]) -> [f64; 4] {
    let a = (dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]).sqrt();
    let (s, c) = (a * 0.5).sin_cos();
    let k = if a > 1e-12 { s / a } else { 0.5 };
    let e = [c, k * dv[0], k * dv[1], k * dv[2]];
    let r = [
        q[0] * e[0] - q[1] * e[1] - q[2] * e[2] - q[3] * e[3],
        q[0] * e[1] + q[1] * e[0] + q[2] * e[3] - q[3] * e[2],
        q[0] * e[2] - q[1] * e[3] + q[2] * e[0] + q[3] * e[1],
        q[0] * e[3] + q[1] * e[2] - q[2] * e[1] + q[3] * e[0],
    ];
    let n = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]).sqrt();
    r.map(|x| x / n)
}
