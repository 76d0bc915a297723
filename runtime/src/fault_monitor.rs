//! Sensor fault detection and the reactions to it (docs/faults.md).
//!
//! Between the sensors and the estimator, every tick, [`FaultMonitor::check`] inspects the raw
//! [`SensorReadings`] and hands on a cleaned copy in which no value is non-finite or out of
//! range:
//!
//! | signal | detected | reaction |
//! |---|---|---|
//! | readings | not refreshed (the sensor time did not advance: a dropped tick) | the stale readings are used again, counted |
//! | IMU | a non-finite value, an orientation that is not a unit quaternion, \|ω\| or \|a\| beyond [`FaultMonitorSettings::max_angular_velocity`] / [`FaultMonitorSettings::max_acceleration`], or every value bit-identical for [`FaultMonitorSettings::frozen_ticks`] ticks | with [`FaultMonitor::with_leg_odometry`], the orientation from the support sole (heading held, roll and pitch the reference's) through the encoders' kinematics, ω its finite difference; without, the last valid orientation held, ω zero |
//! | encoder | a non-finite value; a jump: a velocity beyond [`FaultMonitorSettings::jump_velocity_factor`] × the URDF velocity limit | non-finite: the last valid position is held; a jump: its size is estimated (the reading minus the position predicted from the last valid one) and compensated from then on, until the opposite jump |
//! | foot force sensors | a non-finite value, a reading below [`FaultMonitorSettings::min_sensor_force`] or above [`FaultMonitorSettings::max_foot_force_weights`] body weights, four loaded readings bit-identical for `frozen_ticks` ticks (stuck), or a foot the reference puts alone on the ground reading less than [`FaultMonitorSettings::support_weight_fraction`] of the body weight for [`FaultMonitorSettings::inconsistent_ticks`] ticks while all the feet together read less than half of it (dead, or inconsistent with the kinematics; an early touch-down of the other foot carries the weight and is not a fault) | the foot's readings are replaced by the reference's load on that foot (the body weight on a single support foot, half of it in double support, none in swing), and the measured CoP by the reference CoP: the DCM and admittance feedback (2.18)–(2.19) stop acting on a CoP that is not measured |
//!
//! A signal is valid again after [`FaultMonitorSettings::recovery_ticks`] consecutive good
//! ticks. Every fault episode is recorded ([`FaultEvent`]: signal, kind, start, end, ticks,
//! reaction) for the JSON summary; the per-tick flags ([`FaultFlags`]) go to the MCAP log.
//!
//! The monitor allocates only in [`FaultMonitor::new`]: the cleaned readings, the last valid
//! ones, and room for [`FaultMonitor::MAX_EVENTS`] episodes (more are counted, not kept).

use exo_model::spatial::Mat3;
use exo_model::{Data, FrameId, Model, forward_kinematics, frame_placement};

use crate::plant::SensorReadings;
use crate::plant::convert::{mat_to_quat, quat_to_mat};

/// Detection thresholds (defaults: docs/faults.md gives the rationale of each).
#[derive(Clone, Debug, PartialEq)]
pub struct FaultMonitorSettings {
    /// Ticks of bit-identical readings before an IMU or a loaded force sensor is called frozen.
    /// A real sensor's noise, or a simulated walk's motion, changes some digit every tick.
    pub frozen_ticks: usize,
    /// rad/s: beyond, the gyro is out of range (the IMU's range; a walking trunk stays under 2).
    pub max_angular_velocity: f64,
    /// m/s²: beyond, the accelerometer is out of range (16 g).
    pub max_acceleration: f64,
    /// Largest |‖q‖ − 1| of the IMU quaternion.
    pub quaternion_tolerance: f64,
    /// A joint velocity beyond this factor times its URDF velocity limit is an encoder jump.
    pub jump_velocity_factor: f64,
    /// N: a force sensor below this is out of range (compression is positive).
    pub min_sensor_force: f64,
    /// A foot reading more than this many body weights is out of range.
    pub max_foot_force_weights: f64,
    /// A foot alone on the ground per the reference reading less than this fraction of the body
    /// weight for `inconsistent_ticks` ticks is faulty (dead or disagreeing with the kinematics).
    pub support_weight_fraction: f64,
    pub inconsistent_ticks: usize,
    /// Consecutive good ticks before a faulty signal is trusted again.
    pub recovery_ticks: usize,
    /// Consecutive stale ticks after which the walk stops safely (the controller has been
    /// blind that long).
    pub max_stale_ticks: usize,
}

impl Default for FaultMonitorSettings {
    fn default() -> Self {
        FaultMonitorSettings {
            frozen_ticks: 20,
            max_angular_velocity: 35.0,
            max_acceleration: 160.0,
            quaternion_tolerance: 0.05,
            jump_velocity_factor: 3.0,
            min_sensor_force: -50.0,
            max_foot_force_weights: 5.0,
            support_weight_fraction: 0.2,
            inconsistent_ticks: 20,
            recovery_ticks: 50,
            max_stale_ticks: 50,
        }
    }
}

/// A monitored signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Signal {
    /// The readings as a whole (their time stamp).
    Readings,
    Imu,
    /// An actuated joint's encoder (index in model order of the actuated joints).
    Encoder(usize),
    /// A foot's four force sensors (index in the plant's feet).
    FootForces(usize),
}

/// What was wrong with a signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    Stale,
    NonFinite,
    OutOfRange,
    Frozen,
    Jump,
    Inconsistent,
}

/// One fault episode.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultEvent {
    pub signal: Signal,
    pub kind: FaultKind,
    /// s, the tick the fault was detected.
    pub start_s: f64,
    /// s, the tick the signal was trusted again (`None`: still faulty at the end).
    pub end_s: Option<f64>,
    /// Ticks with the reaction in force.
    pub ticks: usize,
}

impl FaultEvent {
    /// What the controller does meanwhile (docs/faults.md).
    pub fn reaction(&self) -> &'static str {
        match (self.signal, self.kind) {
            (Signal::Readings, _) => "the previous readings are used again",
            (Signal::Imu, _) => "orientation from the support sole by leg odometry (or held)",
            (Signal::Encoder(_), FaultKind::Jump) => "the jump is estimated and compensated",
            (Signal::Encoder(_), _) => "the last valid encoder position is held",
            (Signal::FootForces(_), _) => "the foot's load comes from the reference, CoP feedback off",
        }
    }
}

/// The faulty signals of one tick (for the log).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultFlags {
    pub stale: bool,
    pub imu: bool,
    /// Bit k: actuated joint k's encoder is faulty or compensated.
    pub encoders: u64,
    /// Bit k: foot k's force sensors are replaced.
    pub feet: u64,
    /// Why the walk should stop safely, when a fault outlasts what the reactions make up for:
    /// readings stale for [`FaultMonitorSettings::max_stale_ticks`] ticks, an encoder that reads
    /// no number, or the IMU and the support foot's force sensors faulty together.
    pub stop: Option<&'static str>,
}

impl FaultFlags {
    /// Whether the measured CoP must not be used.
    pub fn cop_unreliable(&self) -> bool {
        self.feet != 0
    }
}

/// Per-signal state: consecutive bad and good ticks, the open episode.
#[derive(Clone, Copy, Debug, Default)]
struct Track {
    faulty: bool,
    good: usize,
    event: Option<usize>,
}

/// The monitor. See the module docs.
#[derive(Clone, Debug)]
pub struct FaultMonitor {
    settings: FaultMonitorSettings,
    dt: f64,
    body_weight: f64,
    velocity_limit: Vec<f64>,
    clean: SensorReadings,
    last_valid: SensorReadings,
    previous_raw: Option<SensorReadings>,
    offset: Vec<f64>,
    imu: Track,
    imu_same: usize,
    encoders: Vec<Track>,
    feet: Vec<Track>,
    feet_same: Vec<usize>,
    feet_low: Vec<usize>,
    stale: Track,
    flags: FaultFlags,
    events: Vec<FaultEvent>,
    dropped_events: usize,
    started: bool,
    /// Time of the last refreshed readings.
    last_valid_time: f64,
    /// Consecutive stale ticks.
    stale_run: usize,
    /// The IMU substitute: the model, its kinematics workspace, the IMU and sole frames, the
    /// support sole's world orientation (from the last valid IMU reading, or carried over).
    kinematics: Option<ImuSubstitute>,
}

/// What replaces a faulty IMU: the support sole's world orientation, known from the last valid
/// IMU reading and held while the sole is on the ground, composed with the kinematics of the
/// encoders (leg odometry of the orientation).
#[derive(Clone, Debug)]
struct ImuSubstitute {
    model: Model,
    data: Data<f64>,
    q: Vec<f64>,
    imu: FrameId,
    soles: Vec<FrameId>,
    support: usize,
    sole_world: Option<Mat3<f64>>,
    previous: Option<Mat3<f64>>,
}

impl FaultMonitor {
    /// Most fault episodes kept for the summary.
    pub const MAX_EVENTS: usize = 256;

    /// A monitor for `model`'s actuated joints (their URDF velocity limits) and `n_feet` feet,
    /// at the control period `dt`, for a body of weight `body_weight` [N].
    pub fn new(model: &Model, n_feet: usize, dt: f64, body_weight: f64, settings: FaultMonitorSettings) -> Self {
        let velocity_limit: Vec<f64> =
            model.actuated().map(|j| if j.limits.velocity.is_finite() { j.limits.velocity } else { 50.0 }).collect();
        let n = velocity_limit.len();
        let empty = SensorReadings {
            time: 0.0,
            encoder_position: vec![0.0; n],
            encoder_velocity: vec![0.0; n],
            imu_orientation: [1.0, 0.0, 0.0, 0.0],
            imu_angular_velocity: [0.0; 3],
            imu_acceleration: [0.0, 0.0, 9.81],
            foot_forces: vec![[0.0; 4]; n_feet],
        };
        FaultMonitor {
            settings,
            dt,
            body_weight,
            velocity_limit,
            clean: empty.clone(),
            last_valid: empty.clone(),
            previous_raw: Some(empty),
            offset: vec![0.0; n],
            imu: Track::default(),
            imu_same: 0,
            encoders: vec![Track::default(); n],
            feet: vec![Track::default(); n_feet],
            feet_same: vec![0; n_feet],
            feet_low: vec![0; n_feet],
            stale: Track::default(),
            flags: FaultFlags::default(),
            events: Vec::with_capacity(Self::MAX_EVENTS),
            dropped_events: 0,
            started: false,
            last_valid_time: 0.0,
            stale_run: 0,
            kinematics: None,
        }
    }

    /// With the IMU frame and the soles' frames (in foot order), a faulty IMU is replaced by
    /// the orientation of the support sole, held from the last valid reading, through the
    /// kinematics of the encoders, instead of the last valid IMU orientation; the angular
    /// velocity is the finite difference of that orientation. Exact while the support sole stays
    /// flat on the ground (not on a heel or toe edge, where it pitches).
    pub fn with_leg_odometry(mut self, model: &Model, imu: FrameId, soles: &[FrameId]) -> Self {
        let mut q = model.neutral();
        q[..6].fill(0.0);
        self.kinematics = Some(ImuSubstitute {
            model: model.clone(),
            data: Data::new(model),
            q,
            imu,
            soles: soles.to_vec(),
            support: 0,
            sole_world: None,
            previous: None,
        });
        self
    }

    /// The fault episodes so far (at most [`FaultMonitor::MAX_EVENTS`]).
    pub fn events(&self) -> &[FaultEvent] {
        &self.events
    }

    /// Episodes not kept beyond [`FaultMonitor::MAX_EVENTS`].
    pub fn dropped_events(&self) -> usize {
        self.dropped_events
    }

    /// This tick's flags.
    pub fn flags(&self) -> FaultFlags {
        self.flags
    }

    /// Updates a signal's track: `bad` this tick (with its kind); opens or closes an episode.
    fn track(
        track: &mut Track,
        bad: Option<FaultKind>,
        signal: Signal,
        t: f64,
        recovery: usize,
        events: &mut Vec<FaultEvent>,
        dropped: &mut usize,
    ) -> bool {
        match bad {
            Some(kind) => {
                track.good = 0;
                if !track.faulty {
                    track.faulty = true;
                    track.event = if events.len() < Self::MAX_EVENTS {
                        events.push(FaultEvent { signal, kind, start_s: t, end_s: None, ticks: 0 });
                        Some(events.len() - 1)
                    } else {
                        *dropped += 1;
                        None
                    };
                }
            }
            None if track.faulty => {
                track.good += 1;
                if track.good >= recovery {
                    track.faulty = false;
                    if let Some(e) = track.event.take() {
                        events[e].end_s = Some(t);
                    }
                }
            }
            None => {}
        }
        if track.faulty
            && let Some(e) = track.event
        {
            events[e].ticks += 1;
        }
        track.faulty
    }

    /// Checks the raw readings of the tick at time `t` ([`FaultMonitor::cleaned`] then has the
    /// cleaned readings) and returns this tick's flags. `support` and `reference_q` are the
    /// reference's support foot and configuration (for the IMU substitute of
    /// [`FaultMonitor::with_leg_odometry`]).
    /// `reference_load[k]` is the fraction of the body weight the reference puts on foot k
    /// (1 alone on the ground, ½ in double support, 0 in swing). Allocation-free; the sizes of
    /// `raw` must be those of the plant the monitor was made for (else every signal is refused
    /// as non-finite would be: held at its last valid value).
    pub fn check(
        &mut self,
        raw: &SensorReadings,
        t: f64,
        reference_load: &[f64],
        support: usize,
        reference_q: &[f64],
    ) -> FaultFlags {
        let s = &self.settings;
        let (rec, n) = (s.recovery_ticks, self.velocity_limit.len());
        let sizes_ok = raw.encoder_position.len() == n
            && raw.encoder_velocity.len() == n
            && raw.foot_forces.len() == self.feet.len()
            && reference_load.len() == self.feet.len();
        let mut flags = FaultFlags::default();
        let (events, dropped) = (&mut self.events, &mut self.dropped_events);
        // Stale readings.
        let prev = self.previous_raw.as_ref().expect("set in new");
        let stale = self.started && raw.time == prev.time;
        flags.stale =
            Self::track(&mut self.stale, stale.then_some(FaultKind::Stale), Signal::Readings, t, 1, events, dropped);
        self.clean.time = raw.time;
        // IMU.
        let imu_values = raw.imu_orientation.iter().chain(&raw.imu_angular_velocity).chain(&raw.imu_acceleration);
        let norm = raw.imu_orientation.iter().map(|x| x * x).sum::<f64>().sqrt();
        let same = raw.imu_orientation == prev.imu_orientation
            && raw.imu_angular_velocity == prev.imu_angular_velocity
            && raw.imu_acceleration == prev.imu_acceleration;
        self.imu_same = if same && !stale {
            self.imu_same + 1
        } else if same {
            self.imu_same
        } else {
            0
        };
        let imu_bad = if imu_values.clone().any(|x| !x.is_finite()) {
            Some(FaultKind::NonFinite)
        } else if (norm - 1.0).abs() > s.quaternion_tolerance
            || raw.imu_angular_velocity.iter().map(|x| x * x).sum::<f64>().sqrt() > s.max_angular_velocity
            || raw.imu_acceleration.iter().map(|x| x * x).sum::<f64>().sqrt() > s.max_acceleration
        {
            Some(FaultKind::OutOfRange)
        } else if self.imu_same >= s.frozen_ticks {
            Some(FaultKind::Frozen)
        } else {
            None
        };
        flags.imu = Self::track(&mut self.imu, imu_bad, Signal::Imu, t, rec, events, dropped);
        if flags.imu {
            // Replaced below (after the encoders) when leg odometry is available.
            self.clean.imu_orientation = self.last_valid.imu_orientation;
            self.clean.imu_angular_velocity = [0.0; 3];
            self.clean.imu_acceleration = self.last_valid.imu_acceleration;
        } else {
            // Normalised when it is not a unit quaternion to rounding (so good readings pass as they are).
            let q = if (norm - 1.0).abs() > 1e-9 { raw.imu_orientation.map(|x| x / norm) } else { raw.imu_orientation };
            self.clean.imu_orientation = q;
            self.clean.imu_angular_velocity = raw.imu_angular_velocity;
            self.clean.imu_acceleration = raw.imu_acceleration;
            self.last_valid.imu_orientation = q;
            self.last_valid.imu_acceleration = raw.imu_acceleration;
        }
        // Encoders: a reading departing from the prediction (the last valid position moved at
        // the last valid velocity over the time since) by more than the joint's velocity limit
        // times the jump factor could do is a jump; from then on it is offset back onto the
        // prediction, until the opposite jump brings the offset back to zero.
        let since = if self.started { (raw.time - self.last_valid_time).max(self.dt) } else { self.dt };
        for k in 0..n {
            let (p, v) =
                if sizes_ok { (raw.encoder_position[k], raw.encoder_velocity[k]) } else { (f64::NAN, f64::NAN) };
            let (lp, lv) = (self.last_valid.encoder_position[k], self.last_valid.encoder_velocity[k]);
            let threshold = s.jump_velocity_factor * self.velocity_limit[k] * since;
            let predicted = lp + lv * since;
            let bad = if !(p.is_finite() && v.is_finite()) {
                Some(FaultKind::NonFinite)
            } else if self.started && !stale && (p + self.offset[k] - predicted).abs() > threshold {
                self.offset[k] += predicted - (p + self.offset[k]);
                // Below what a jump can be detected at, the offset is the opposite jump's residue.
                if self.offset[k].abs() < 0.5 * s.jump_velocity_factor * self.velocity_limit[k] * self.dt {
                    self.offset[k] = 0.0;
                }
                Some(FaultKind::Jump)
            } else {
                None
            };
            let compensated = self.offset[k] != 0.0;
            let faulty = Self::track(
                &mut self.encoders[k],
                bad.or(compensated.then_some(FaultKind::Jump)),
                Signal::Encoder(k),
                t,
                rec,
                events,
                dropped,
            );
            if faulty {
                flags.encoders |= 1u64 << k.min(63);
            }
            match bad {
                Some(FaultKind::NonFinite) => {
                    self.clean.encoder_position[k] = lp;
                    self.clean.encoder_velocity[k] = 0.0;
                }
                Some(_) => {
                    self.clean.encoder_position[k] = p + self.offset[k];
                    self.clean.encoder_velocity[k] = lv;
                    self.last_valid.encoder_position[k] = p + self.offset[k];
                }
                None => {
                    let cp = p + self.offset[k];
                    // After readings that were not refreshed, the drive's backward difference
                    // spans several ticks: the velocity is the position change over the time since.
                    let cv = if since > 1.5 * self.dt { (cp - lp) / since } else { v };
                    self.clean.encoder_position[k] = cp;
                    self.clean.encoder_velocity[k] = cv;
                    if !stale {
                        self.last_valid.encoder_position[k] = cp;
                        self.last_valid.encoder_velocity[k] = cv;
                    }
                }
            }
        }
        // The IMU substitute (leg odometry of the orientation), from the cleaned encoders; on a
        // healthy tick only the orientation is kept (no kinematics on the hot path).
        if let Some(k) = self.kinematics.as_mut()
            && k.soles.len() == self.feet.len()
            && support < k.soles.len()
        {
            if flags.imu {
                for (i, j) in k.model.actuated().enumerate() {
                    if i < n {
                        k.q[j.idx] = self.clean.encoder_position[i];
                    }
                }
                forward_kinematics(&k.model, &mut k.data, &k.q);
                let base_imu = frame_placement(&k.model, &k.data, k.imu).rot;
                let base_sole = frame_placement(&k.model, &k.data, k.soles[support]).rot;
                // The support sole's world orientation, from the last orientation known (the last
                // valid reading, or the substitute when the support changes during the fault).
                let held = match k.sole_world {
                    Some(r) if k.support == support => r,
                    _ => k
                        .previous
                        .unwrap_or_else(|| quat_to_mat(self.clean.imu_orientation))
                        .mul_mat(&base_imu.transpose())
                        .mul_mat(&base_sole),
                };
                k.sole_world = Some(held);
                // Its heading held; its roll and pitch the reference's (flat, or pitching about a
                // heel or toe edge as planned).
                let planned = if reference_q.len() == k.q.len() && reference_q.iter().all(|x| x.is_finite()) {
                    forward_kinematics(&k.model, &mut k.data, reference_q);
                    let [roll, pitch, _] = frame_placement(&k.model, &k.data, k.soles[support]).rot.to_rpy();
                    Mat3::from_rpy(roll, pitch, held.to_rpy()[2])
                } else {
                    held
                };
                let imu_now = planned.mul_mat(&base_sole.transpose()).mul_mat(&base_imu);
                self.clean.imu_orientation = mat_to_quat(&imu_now);
                // ω in the IMU frame from the change of orientation over the tick.
                if let Some(prev) = k.previous {
                    let d = prev.transpose().mul_mat(&imu_now);
                    let w = [d.0[2][1] - d.0[1][2], d.0[0][2] - d.0[2][0], d.0[1][0] - d.0[0][1]];
                    self.clean.imu_angular_velocity = w.map(|x| 0.5 * x / self.dt);
                }
                k.previous = Some(imu_now);
            } else {
                k.sole_world = None;
                k.previous = Some(quat_to_mat(self.clean.imu_orientation));
            }
            k.support = support;
        }
        // Foot force sensors. A foot the reference puts alone on the ground that reads little is
        // only suspect when the weight is nowhere else either: an early touch-down of the other
        // foot (a push, a stumble) moves the weight onto it, and that is not a sensor fault.
        let weight = self.body_weight;
        let all_feet: f64 = if sizes_ok { raw.foot_forces.iter().flatten().sum() } else { 0.0 };
        let weight_missing = all_feet < 0.5 * weight;
        #[allow(clippy::needless_range_loop)] // k indexes five per-foot arrays and names the foot
        for k in 0..self.feet.len() {
            let f = if sizes_ok { raw.foot_forces[k] } else { [f64::NAN; 4] };
            let total: f64 = f.iter().sum();
            let loaded = total > 0.05 * weight;
            let same = sizes_ok && prev.foot_forces.get(k) == Some(&f);
            self.feet_same[k] = if same && loaded && !stale {
                self.feet_same[k] + 1
            } else if same && loaded {
                self.feet_same[k]
            } else {
                0
            };
            let alone = sizes_ok && reference_load[k] >= 0.999;
            self.feet_low[k] = if alone && weight_missing && total < s.support_weight_fraction * weight {
                self.feet_low[k] + 1
            } else {
                0
            };
            let bad = if f.iter().any(|x| !x.is_finite()) {
                Some(FaultKind::NonFinite)
            } else if f.iter().any(|&x| x < s.min_sensor_force) || total > s.max_foot_force_weights * weight {
                Some(FaultKind::OutOfRange)
            } else if self.feet_same[k] >= s.frozen_ticks {
                Some(FaultKind::Frozen)
            } else if self.feet_low[k] >= s.inconsistent_ticks {
                Some(FaultKind::Inconsistent)
            } else {
                None
            };
            if Self::track(&mut self.feet[k], bad, Signal::FootForces(k), t, rec, events, dropped) {
                flags.feet |= 1u64 << k.min(63);
                let share = if sizes_ok { reference_load[k].clamp(0.0, 1.0) } else { 0.0 };
                self.clean.foot_forces[k] = [0.25 * share * weight; 4];
            } else {
                self.clean.foot_forces[k] = f;
            }
        }
        if sizes_ok && let Some(p) = self.previous_raw.as_mut() {
            p.time = raw.time;
            p.imu_orientation = raw.imu_orientation;
            p.imu_angular_velocity = raw.imu_angular_velocity;
            p.imu_acceleration = raw.imu_acceleration;
            p.foot_forces.copy_from_slice(&raw.foot_forces);
        }
        if !stale {
            self.last_valid_time = raw.time;
        }
        self.stale_run = if stale { self.stale_run + 1 } else { 0 };
        let encoder_lost =
            sizes_ok && (0..n).any(|k| !(raw.encoder_position[k].is_finite() && raw.encoder_velocity[k].is_finite()));
        let support_feet_faulty = support < self.feet.len() && flags.feet & (1u64 << support.min(63)) != 0;
        flags.stop = if self.stale_run >= s.max_stale_ticks {
            Some("the readings stayed stale for max_stale_ticks ticks")
        } else if encoder_lost || !sizes_ok {
            Some("an encoder reads no number")
        } else if flags.imu && support_feet_faulty {
            Some("the IMU and the support foot's force sensors are faulty together")
        } else {
            None
        };
        self.started = true;
        self.flags = flags;
        flags
    }

    /// The cleaned readings of the last [`FaultMonitor::check`].
    pub fn cleaned(&self) -> &SensorReadings {
        &self.clean
    }
}
