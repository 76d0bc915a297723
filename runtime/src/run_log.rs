//! The MCAP run log of `exo-run` (docs/run-log.md): one channel per signal
//! group, each with a JSON Schema (schema encoding `jsonschema`) and JSON
//! messages (message encoding `json`), so that Foxglove plots every field.
//!
//! The 1 kHz loop calls [`RunLog::tick`] with a [`TickRecord`] of plain
//! arrays and slices; the log time and publish time of every message is the
//! simulated time of the tick (ns). The file is written atomically: messages
//! go to a file next to the target (`<stem>.partial-<pid>-<n>.mcap`), renamed
//! onto the target by [`RunLog::finish`]; a log dropped without `finish`
//! removes that file and leaves the target untouched. A process killed outright
//! (SIGKILL, power loss) leaves the partial file: an MCAP file without its
//! summary section, which readers open up to its last complete chunk.
//!
//! The reference and measured CoM, CoP and DCM are also kept in memory (13
//! numbers per tick) and returned by `finish` as a [`BalanceSeries`], which
//! [`plots::write_balance_plots`] draws (`--plots`).
//!
//! Serialization reuses one `String`; logging is not on the real-time path
//! in simulation (13 messages, about 1 kB of JSON per tick).

mod json;
pub mod plots;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use mcap::records::{MessageHeader, Metadata};
use mcap::{WriteOptions, Writer};
use serde_json::Value;

use json::JsonBuf;

/// The channels of the log, in the order of [`Channel`]'s variants.
pub const TOPICS: [&str; 16] = [
    "/reference/com",
    "/measured/com",
    "/reference/dcm",
    "/measured/dcm",
    "/reference/cop",
    "/measured/cop",
    "/state/q",
    "/control/joint_targets",
    "/control/tau",
    "/contact/forces",
    "/sot/task_errors",
    "/sot/status",
    "/estimator",
    "/timing/tick",
    "/virtual_guides",
    "/faults",
];

/// Schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";

/// One channel of the log (index into [`TOPICS`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(usize)]
pub enum Channel {
    ReferenceCom,
    MeasuredCom,
    ReferenceDcm,
    MeasuredDcm,
    ReferenceCop,
    MeasuredCop,
    Q,
    JointTargets,
    Tau,
    ContactForces,
    TaskErrors,
    SotStatus,
    Estimator,
    Tick,
    VirtualGuides,
    Faults,
}

impl Channel {
    /// Every channel, in [`TOPICS`] order.
    pub const ALL: [Channel; 16] = [
        Channel::ReferenceCom,
        Channel::MeasuredCom,
        Channel::ReferenceDcm,
        Channel::MeasuredDcm,
        Channel::ReferenceCop,
        Channel::MeasuredCop,
        Channel::Q,
        Channel::JointTargets,
        Channel::Tau,
        Channel::ContactForces,
        Channel::TaskErrors,
        Channel::SotStatus,
        Channel::Estimator,
        Channel::Tick,
        Channel::VirtualGuides,
        Channel::Faults,
    ];

    /// The channel's topic.
    pub fn topic(self) -> &'static str {
        TOPICS[self as usize]
    }
}

/// Errors of the run log. Every variant names the log file.
#[derive(Debug, thiserror::Error)]
pub enum RunLogError {
    /// The configuration given to [`RunLog::create`] is unusable.
    #[error("{path}: run log configuration: {message}")]
    Config { path: String, message: String },
    /// A file-system operation failed.
    #[error("{path}: cannot {action}: {source}")]
    Io { path: String, action: &'static str, source: std::io::Error },
    /// The MCAP writer failed (usually an I/O error underneath).
    #[error("{path}: cannot write the MCAP log: {source}")]
    Mcap { path: String, source: mcap::McapError },
    /// A tick record does not match the configuration, or goes back in time.
    #[error("{path}: tick {tick}: {message}")]
    Record { path: String, tick: u64, message: String },
}

/// What the log is about: names of the per-joint, per-foot and per-level
/// fields, and free-form metadata written in an MCAP metadata record.
#[derive(Clone, Debug, Default)]
pub struct RunLogConfig {
    /// Actuated joint names, in the order of `q`, `joint_targets` and `tau`.
    pub joint_names: Vec<String>,
    /// Foot names, in the order of [`TickRecord::contacts`] (e.g. `left`, `right`).
    pub foot_names: Vec<String>,
    /// Stack-of-Tasks level names, highest priority first, in the order of
    /// [`TickRecord::task_errors`].
    pub sot_levels: Vec<String>,
    /// Written as the `exo-run` metadata record (artifact, seed, …), together
    /// with the joint, foot and level names.
    pub metadata: BTreeMap<String, String>,
}

/// Centre of mass, DCM and CoP at one tick (world frame, m, m/s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BalanceRecord {
    /// CoM position c.
    pub com: [f64; 3],
    /// CoM velocity ċ.
    pub com_velocity: [f64; 3],
    /// Horizontal DCM ξ = c + ċ/ω (thesis 2.8).
    pub dcm: [f64; 2],
    /// CoP p (thesis 2.9); NaN (logged as `null`) when undefined.
    pub cop: [f64; 3],
}

/// One foot's contact at one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FootContactRecord {
    /// Whether the foot is loaded (in contact).
    pub in_contact: bool,
    /// Force of the ground on the foot (world, N).
    pub force: [f64; 3],
    /// The foot's CoP (world, m); NaN (logged as `null`) when unloaded.
    pub cop: [f64; 3],
}

/// The estimator's outputs at one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EstimatorRecord {
    /// Base position (world, m).
    pub base_position: [f64; 3],
    /// Base orientation, roll, pitch, yaw (rad).
    pub base_rpy: [f64; 3],
    /// Base linear velocity (world, m/s).
    pub base_linear_velocity: [f64; 3],
    /// Base angular velocity (world, rad/s).
    pub base_angular_velocity: [f64; 3],
    /// Index of the support foot in [`RunLogConfig::foot_names`].
    pub support_foot: usize,
    /// LIP natural frequency ω = √(g / (c_z − ground)) (1/s).
    pub omega: f64,
}

/// How the Stack of Tasks was solved at one tick (`passive_controller::SotFallback`, the
/// joint-limit bounds relaxed by `passive_controller::joint_limit_bounds`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SotStatusRecord {
    /// 0: the stack with every bound; 1: with the acceleration bound only; 2: the posture task.
    pub fallback: u8,
    /// Joint-limit bounds relaxed at this tick.
    pub relaxed_bounds: u32,
}

/// The sensor faults and torque limiting of one tick (`fault_monitor`, docs/faults.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultRecord {
    /// The readings were not refreshed (a dropped tick).
    pub stale: bool,
    /// The IMU is faulty (its orientation comes from leg odometry, docs/faults.md).
    pub imu: bool,
    /// Bit k: actuated joint k's encoder is faulty or compensated.
    pub encoders: u64,
    /// Bit k: foot k's force sensors are replaced by the reference's load.
    pub feet: u64,
    /// Joint torques clamped to their URDF effort limit at this tick.
    pub torque_clamped: u32,
    /// Non-finite joint torques replaced by zero at this tick.
    pub torque_non_finite: u32,
}

/// The swing leg's schedule at one tick (thesis §3.1, the rehabilitation controller); all zero
/// with `split` false for the passive controller and in double support.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VirtualGuidesRecord {
    /// The legs are split (single support under Virtual Guides).
    pub split: bool,
    /// Single-support step index.
    pub step: u32,
    /// σ, σ̇ (3.14) or the patient's, the patient's σ̇ᵘ, L_max.
    pub sigma: f64,
    pub sigma_dot: f64,
    pub sigma_dot_patient: f64,
    pub length: f64,
    /// The nominal time reached t_r and its rate ṫ_r = σ̇ / ṡ (Time Rescaling (3.33)).
    pub t_r: f64,
    pub rate: f64,
    /// The rescaled motion needs the ground to pull.
    pub pulls_on_ground: bool,
}

/// Everything logged at one tick. Slices have the lengths of the
/// corresponding [`RunLogConfig`] names.
#[derive(Clone, Copy, Debug)]
pub struct TickRecord<'a> {
    /// Simulated time (ns): log and publish time of every message of the tick.
    pub time_ns: u64,
    /// Reference CoM, DCM and CoP (from the artifact or the planner).
    pub reference: BalanceRecord,
    /// Measured (estimated) CoM, DCM and CoP.
    pub measured: BalanceRecord,
    /// Actuated joint positions (rad).
    pub q: &'a [f64],
    /// Joint position targets sent to the drives (rad).
    pub joint_targets: &'a [f64],
    /// Joint torques commanded (N·m).
    pub tau: &'a [f64],
    /// Per foot contact.
    pub contacts: &'a [FootContactRecord],
    /// Per SoT level, the norm of its task error (level units: m, rad, N…).
    pub task_errors: &'a [f64],
    /// How the stack was solved.
    pub sot_status: SotStatusRecord,
    /// Estimator outputs.
    pub estimator: EstimatorRecord,
    /// Wall-clock duration of the control tick (µs).
    pub tick_duration_us: f64,
    /// Sensor faults and torque limiting.
    pub faults: FaultRecord,
    /// The swing leg's schedule.
    pub virtual_guides: VirtualGuidesRecord,
}

/// The reference and measured horizontal CoM, CoP and DCM over the run, for
/// the figures of [`plots`].
///
/// Bounded: at most [`BalanceSeries::MAX_SAMPLES`] samples are kept. When the
/// series is full, every other sample is dropped and from then on only every
/// second pushed sample is kept (the stride doubles), so a run of any length
/// keeps between half and all of `MAX_SAMPLES` evenly spaced samples, and a
/// 10 s run (10 000 ticks) keeps every tick.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BalanceSeries {
    /// Simulated time of each sample (s).
    pub time: Vec<f64>,
    /// Reference samples.
    pub reference: Vec<PlanarBalance>,
    /// Measured samples.
    pub measured: Vec<PlanarBalance>,
    /// One pushed sample in `stride` is kept (a power of two; 0 before the first push means 1).
    stride: u64,
    /// Samples pushed so far.
    pushed: u64,
}

/// CoM, CoP and DCM in the horizontal plane (m).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanarBalance {
    pub com: [f64; 2],
    pub cop: [f64; 2],
    pub dcm: [f64; 2],
}

impl From<&BalanceRecord> for PlanarBalance {
    fn from(b: &BalanceRecord) -> PlanarBalance {
        PlanarBalance { com: [b.com[0], b.com[1]], cop: [b.cop[0], b.cop[1]], dcm: b.dcm }
    }
}

impl BalanceSeries {
    /// Most samples kept: 50 000 (about 5 MB), 50 s of 1 kHz ticks at full rate; the plots
    /// draw at most 4000 points of them.
    pub const MAX_SAMPLES: usize = 50_000;

    /// Appends one sample (or skips it, once the series has been decimated).
    pub fn push(&mut self, time: f64, reference: &BalanceRecord, measured: &BalanceRecord) {
        let stride = self.stride.max(1);
        let keep = self.pushed.is_multiple_of(stride);
        self.pushed += 1;
        if !keep {
            return;
        }
        if self.time.len() >= Self::MAX_SAMPLES {
            // Keep the samples at even positions: those at multiples of the doubled stride.
            let mut k = 0;
            self.time.retain(|_| {
                k += 1;
                k % 2 == 1
            });
            let mut k = 0;
            self.reference.retain(|_| {
                k += 1;
                k % 2 == 1
            });
            let mut k = 0;
            self.measured.retain(|_| {
                k += 1;
                k % 2 == 1
            });
            self.stride = 2 * stride;
            if !(self.pushed - 1).is_multiple_of(self.stride) {
                return;
            }
        }
        self.time.push(time);
        self.reference.push(reference.into());
        self.measured.push(measured.into());
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Whether there is no sample.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }
}

/// What [`RunLog::finish`] returns.
#[derive(Clone, Debug)]
pub struct RunLogSummary {
    /// The log file.
    pub path: PathBuf,
    /// Ticks logged.
    pub ticks: u64,
    /// Messages written (ticks × channels).
    pub messages: u64,
    /// The balance series, for [`plots::write_balance_plots`].
    pub balance: BalanceSeries,
}

/// The MCAP run-log writer. See the module docs.
pub struct RunLog {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<Writer<BufWriter<File>>>,
    channel_ids: [u16; TOPICS.len()],
    sequence: u32,
    ticks: u64,
    last_time_ns: Option<u64>,
    /// Names, JSON-escaped once.
    joints: Vec<String>,
    feet: Vec<String>,
    levels: Vec<String>,
    json: JsonBuf,
    balance: BalanceSeries,
}

impl std::fmt::Debug for RunLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunLog").field("path", &self.path).field("ticks", &self.ticks).finish_non_exhaustive()
    }
}

fn shown(path: &Path) -> String {
    path.display().to_string()
}

/// `<stem>.partial-<pid>-<n>.mcap` next to `path`: visible, and with the `.mcap` extension, so
/// that the log of a killed run is found beside the target and opens in Foxglove as it is.
fn temp_path(path: &Path) -> Result<PathBuf, RunLogError> {
    let name = path
        .file_name()
        .ok_or_else(|| RunLogError::Config { path: shown(path), message: "the path names no file".into() })?;
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let stem = Path::new(name).file_stem().unwrap_or(name).to_string_lossy().into_owned();
    let tmp_name = format!("{stem}.partial-{}-{n}.mcap", std::process::id());
    Ok(path.with_file_name(tmp_name))
}

fn check_names(path: &Path, what: &str, names: &[String]) -> Result<(), RunLogError> {
    let mut seen = std::collections::BTreeSet::new();
    for n in names {
        if n.is_empty() || !seen.insert(n.as_str()) {
            let message =
                if n.is_empty() { format!("an empty {what} name") } else { format!("duplicate {what} name `{n}`") };
            return Err(RunLogError::Config { path: shown(path), message });
        }
    }
    Ok(())
}

impl RunLog {
    /// Creates the log that [`RunLog::finish`] will write at `path`, writing
    /// the schemas, channels and metadata into its temporary file.
    pub fn create(path: impl AsRef<Path>, config: &RunLogConfig) -> Result<RunLog, RunLogError> {
        let path = path.as_ref().to_path_buf();
        check_names(&path, "joint", &config.joint_names)?;
        check_names(&path, "foot", &config.foot_names)?;
        check_names(&path, "SoT level", &config.sot_levels)?;
        let tmp = temp_path(&path)?;
        let file = File::create(&tmp).map_err(|source| RunLogError::Io {
            path: shown(&path),
            action: "create the log file",
            source,
        })?;
        let mcap_err = |source| RunLogError::Mcap { path: shown(&path), source };
        let options = WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .profile("")
            .library(concat!("exo-run ", env!("CARGO_PKG_VERSION")));
        let mut log = RunLog {
            path: path.clone(),
            tmp,
            writer: None,
            channel_ids: [0; TOPICS.len()],
            sequence: 0,
            ticks: 0,
            last_time_ns: None,
            joints: config.joint_names.iter().map(|n| json::escape_key(n)).collect(),
            feet: config.foot_names.iter().map(|n| json::escape_key(n)).collect(),
            levels: config.sot_levels.iter().map(|n| json::escape_key(n)).collect(),
            json: JsonBuf::default(),
            balance: BalanceSeries::default(),
        };
        // From here on, dropping `log` removes the temporary file.
        log.writer = Some(options.create(BufWriter::new(file)).map_err(mcap_err)?);
        let writer = log.writer.as_mut().expect("just set");
        for ch in Channel::ALL {
            let (name, schema) = schema(ch, config);
            let data = serde_json::to_vec_pretty(&schema).expect("a JSON value serializes");
            let schema_id = writer.add_schema(name, SCHEMA_ENCODING, &data).map_err(mcap_err)?;
            log.channel_ids[ch as usize] =
                writer.add_channel(schema_id, ch.topic(), MESSAGE_ENCODING, &BTreeMap::new()).map_err(mcap_err)?;
        }
        let mut metadata = config.metadata.clone();
        let list = |names: &[String]| Value::from(names.to_vec()).to_string();
        metadata.insert("joint_names".into(), list(&config.joint_names));
        metadata.insert("foot_names".into(), list(&config.foot_names));
        metadata.insert("sot_levels".into(), list(&config.sot_levels));
        writer.write_metadata(&Metadata { name: "exo-run".into(), metadata }).map_err(mcap_err)?;
        Ok(log)
    }

    /// The file [`RunLog::finish`] writes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Ticks logged so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    fn record_error(&self, message: String) -> RunLogError {
        RunLogError::Record { path: shown(&self.path), tick: self.ticks, message }
    }

    fn check_len(&self, what: &str, got: usize, expected: usize) -> Result<(), RunLogError> {
        if got == expected {
            Ok(())
        } else {
            Err(self.record_error(format!("`{what}` has {got} entries, the log was created with {expected}")))
        }
    }

    /// Logs one tick: one message on every channel, at `record.time_ns`.
    /// Lengths are checked against the configuration and time must not go
    /// back; on error nothing of the tick is written.
    pub fn tick(&mut self, record: &TickRecord) -> Result<(), RunLogError> {
        self.check_len("q", record.q.len(), self.joints.len())?;
        self.check_len("joint_targets", record.joint_targets.len(), self.joints.len())?;
        self.check_len("tau", record.tau.len(), self.joints.len())?;
        self.check_len("contacts", record.contacts.len(), self.feet.len())?;
        self.check_len("task_errors", record.task_errors.len(), self.levels.len())?;
        if let Some(last) = self.last_time_ns
            && record.time_ns < last
        {
            return Err(
                self.record_error(format!("time {} ns is before the previous tick's {last} ns", record.time_ns))
            );
        }
        if record.estimator.support_foot >= self.feet.len().max(1) {
            return Err(self.record_error(format!(
                "support foot {} out of range ({} feet)",
                record.estimator.support_foot,
                self.feet.len()
            )));
        }
        for ch in Channel::ALL {
            self.encode(ch, record);
            let header = MessageHeader {
                channel_id: self.channel_ids[ch as usize],
                sequence: self.sequence,
                log_time: record.time_ns,
                publish_time: record.time_ns,
            };
            let writer = self.writer.as_mut().expect("a RunLog holds its writer until finish");
            if let Err(source) = writer.write_to_known_channel(&header, self.json.finish()) {
                return Err(RunLogError::Mcap { path: shown(&self.path), source });
            }
        }
        self.sequence = self.sequence.wrapping_add(1);
        self.last_time_ns = Some(record.time_ns);
        self.balance.push(record.time_ns as f64 * 1e-9, &record.reference, &record.measured);
        self.ticks += 1;
        Ok(())
    }

    /// Serializes the message of `ch` into `self.json` (without the closing brace).
    fn encode(&mut self, ch: Channel, r: &TickRecord) {
        let j = &mut self.json;
        j.begin();
        let balance = |j: &mut JsonBuf, b: &BalanceRecord, what: Channel| match what {
            Channel::ReferenceCom | Channel::MeasuredCom => {
                j.vec3("position", &b.com);
                j.vec3("velocity", &b.com_velocity);
            }
            Channel::ReferenceDcm | Channel::MeasuredDcm => {
                j.num("x", b.dcm[0]);
                j.num("y", b.dcm[1]);
            }
            _ => j.xyz(&b.cop),
        };
        match ch {
            Channel::ReferenceCom | Channel::ReferenceDcm | Channel::ReferenceCop => balance(j, &r.reference, ch),
            Channel::MeasuredCom | Channel::MeasuredDcm | Channel::MeasuredCop => balance(j, &r.measured, ch),
            Channel::Q => j.named(&self.joints, r.q),
            Channel::JointTargets => j.named(&self.joints, r.joint_targets),
            Channel::Tau => j.named(&self.joints, r.tau),
            Channel::ContactForces => {
                for (name, c) in self.feet.iter().zip(r.contacts) {
                    j.open(name);
                    j.boolean("in_contact", c.in_contact);
                    j.vec3("force", &c.force);
                    j.vec3("cop", &c.cop);
                    j.close();
                }
            }
            Channel::TaskErrors => j.named(&self.levels, r.task_errors),
            Channel::Faults => {
                let f = &r.faults;
                j.boolean("stale", f.stale);
                j.boolean("imu", f.imu);
                j.uint("encoders", f.encoders);
                j.uint("feet", f.feet);
                j.uint("torque_clamped", u64::from(f.torque_clamped));
                j.uint("torque_non_finite", u64::from(f.torque_non_finite));
            }
            Channel::SotStatus => {
                j.uint("fallback", u64::from(r.sot_status.fallback));
                j.uint("relaxed_bounds", u64::from(r.sot_status.relaxed_bounds));
            }
            Channel::Estimator => {
                let e = &r.estimator;
                j.vec3("base_position", &e.base_position);
                j.open("base_rpy");
                j.num("roll", e.base_rpy[0]);
                j.num("pitch", e.base_rpy[1]);
                j.num("yaw", e.base_rpy[2]);
                j.close();
                j.vec3("base_linear_velocity", &e.base_linear_velocity);
                j.vec3("base_angular_velocity", &e.base_angular_velocity);
                j.uint("support_foot", e.support_foot as u64);
                j.num("omega", e.omega);
            }
            Channel::Tick => {
                j.uint("tick", self.ticks);
                j.num("duration_us", r.tick_duration_us);
            }
            Channel::VirtualGuides => {
                let v = &r.virtual_guides;
                j.boolean("split", v.split);
                j.uint("step", u64::from(v.step));
                j.num("sigma", v.sigma);
                j.num("sigma_dot", v.sigma_dot);
                j.num("sigma_dot_patient", v.sigma_dot_patient);
                j.num("length", v.length);
                j.num("t_r", v.t_r);
                j.num("rate", v.rate);
                j.boolean("pulls_on_ground", v.pulls_on_ground);
            }
        }
    }

    /// Writes the summary, flushes and syncs the temporary file and renames
    /// it onto the target path.
    pub fn finish(mut self) -> Result<RunLogSummary, RunLogError> {
        let path = shown(&self.path);
        let mut writer = self.writer.take().expect("a RunLog holds its writer until finish");
        let result = (|| {
            writer.finish().map_err(|source| RunLogError::Mcap { path: path.clone(), source })?;
            let file = writer.into_inner().into_inner().map_err(|e| RunLogError::Io {
                path: path.clone(),
                action: "write the log file",
                source: e.into_error(),
            })?;
            file.sync_all().map_err(|source| RunLogError::Io {
                path: path.clone(),
                action: "sync the log file",
                source,
            })?;
            drop(file);
            std::fs::rename(&self.tmp, &self.path).map_err(|source| RunLogError::Io {
                path: path.clone(),
                action: "rename the temporary log file onto it",
                source,
            })
        })();
        result?;
        self.tmp = PathBuf::new();
        Ok(RunLogSummary {
            path: self.path.clone(),
            ticks: self.ticks,
            messages: self.ticks * Channel::ALL.len() as u64,
            balance: std::mem::take(&mut self.balance),
        })
    }
}

impl Drop for RunLog {
    fn drop(&mut self) {
        // Not finished (or finish failed): the target stays untouched.
        drop(self.writer.take());
        if !self.tmp.as_os_str().is_empty() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// The schema name and JSON Schema of channel `ch`.
fn schema(ch: Channel, config: &RunLogConfig) -> (&'static str, Value) {
    use json::{boolean, integer, number, object, top_level, vec3};
    let named = |names: &[String], unit: &str, what: &str| -> Vec<(String, Value)> {
        names.iter().map(|n| (n.clone(), number(&format!("{what} of `{n}` ({unit})")))).collect()
    };
    let side = |ch: Channel| match ch {
        Channel::ReferenceCom | Channel::ReferenceDcm | Channel::ReferenceCop => "reference",
        _ => "measured",
    };
    match ch {
        Channel::ReferenceCom | Channel::MeasuredCom => (
            "exo.CenterOfMass",
            top_level(
                "exo.CenterOfMass",
                &format!("The {} centre of mass c and its velocity, world frame", side(ch)),
                vec![
                    ("position".into(), vec3("CoM position c", "m")),
                    ("velocity".into(), vec3("CoM velocity ċ", "m/s")),
                ],
            ),
        ),
        Channel::ReferenceDcm | Channel::MeasuredDcm => (
            "exo.DivergentComponentOfMotion",
            top_level(
                "exo.DivergentComponentOfMotion",
                &format!("The {} horizontal DCM ξ = c + ċ/ω (thesis 2.8), world frame", side(ch)),
                vec![("x".into(), number("ξ x (m)")), ("y".into(), number("ξ y (m)"))],
            ),
        ),
        Channel::ReferenceCop | Channel::MeasuredCop => (
            "exo.CenterOfPressure",
            top_level(
                "exo.CenterOfPressure",
                &format!("The {} CoP p (thesis 2.9), world frame; null when no foot is loaded", side(ch)),
                ["x", "y", "z"].iter().map(|k| (k.to_string(), number(&format!("p {k} (m)")))).collect(),
            ),
        ),
        Channel::Q => (
            "exo.JointPositions",
            top_level(
                "exo.JointPositions",
                "Actuated joint positions q, one field per joint",
                named(&config.joint_names, "rad", "position"),
            ),
        ),
        Channel::JointTargets => (
            "exo.JointTargets",
            top_level(
                "exo.JointTargets",
                "Joint position targets sent to the drives, one field per joint",
                named(&config.joint_names, "rad", "target position"),
            ),
        ),
        Channel::Tau => (
            "exo.JointTorques",
            top_level(
                "exo.JointTorques",
                "Commanded joint torques τ, one field per joint",
                named(&config.joint_names, "N·m", "torque"),
            ),
        ),
        Channel::ContactForces => (
            "exo.ContactForces",
            top_level(
                "exo.ContactForces",
                "Per foot: contact flag, ground reaction force and CoP, world frame",
                config
                    .foot_names
                    .iter()
                    .map(|n| {
                        (
                            n.clone(),
                            object(
                                &format!("Foot `{n}`"),
                                vec![
                                    ("in_contact".into(), boolean("whether the foot is loaded")),
                                    ("force".into(), vec3("force of the ground on the foot", "N")),
                                    ("cop".into(), vec3("the foot's CoP, null when unloaded", "m")),
                                ],
                            ),
                        )
                    })
                    .collect(),
            ),
        ),
        Channel::TaskErrors => (
            "exo.TaskErrors",
            top_level(
                "exo.TaskErrors",
                "Norm of each Stack-of-Tasks level's task error, highest priority first",
                config
                    .sot_levels
                    .iter()
                    .enumerate()
                    .map(|(i, n)| (n.clone(), number(&format!("level {i} `{n}`: ‖task error‖ (level units)"))))
                    .collect(),
            ),
        ),
        Channel::Faults => (
            "exo.Faults",
            top_level(
                "exo.Faults",
                "Sensor faults detected and torques limited at this tick (docs/faults.md)",
                vec![
                    ("stale".into(), boolean("the readings were not refreshed (a dropped tick)")),
                    ("imu".into(), boolean("the IMU is faulty: its orientation comes from leg odometry")),
                    ("encoders".into(), integer("bit k: actuated joint k's encoder is faulty or compensated")),
                    ("feet".into(), integer("bit k: foot k's force sensors are replaced by the reference's load")),
                    ("torque_clamped".into(), integer("joint torques clamped to their URDF effort limit")),
                    ("torque_non_finite".into(), integer("non-finite joint torques replaced by zero")),
                ],
            ),
        ),
        Channel::SotStatus => (
            "exo.SotStatus",
            top_level(
                "exo.SotStatus",
                "How the Stack of Tasks was solved: fallback 0 (every joint-limit bound), 1 (acceleration bound only), 2 (posture task clipped to the bounds); joint-limit bounds relaxed",
                vec![
                    ("fallback".into(), integer("0: normal, 1: acceleration bound only, 2: posture task")),
                    ("relaxed_bounds".into(), integer("joint-limit bounds relaxed at this tick")),
                ],
            ),
        ),
        Channel::Estimator => (
            "exo.EstimatorState",
            top_level(
                "exo.EstimatorState",
                "State estimator outputs: floating-base pose and velocity, support foot, LIP ω",
                vec![
                    ("base_position".into(), vec3("base position, world frame", "m")),
                    (
                        "base_rpy".into(),
                        object(
                            "base orientation, roll-pitch-yaw",
                            ["roll", "pitch", "yaw"]
                                .iter()
                                .map(|k| (k.to_string(), number(&format!("{k} (rad)"))))
                                .collect(),
                        ),
                    ),
                    ("base_linear_velocity".into(), vec3("base linear velocity, world frame", "m/s")),
                    ("base_angular_velocity".into(), vec3("base angular velocity, world frame", "rad/s")),
                    ("support_foot".into(), integer("index of the support foot in the metadata's foot_names")),
                    ("omega".into(), number("LIP natural frequency ω = √(g / (c_z − ground)) (1/s)")),
                ],
            ),
        ),
        Channel::Tick => (
            "exo.TickTiming",
            top_level(
                "exo.TickTiming",
                "Control tick index and wall-clock duration",
                vec![
                    ("tick".into(), integer("tick index, from 0")),
                    ("duration_us".into(), number("wall-clock duration of the control tick (µs)")),
                ],
            ),
        ),
        Channel::VirtualGuides => (
            "exo.VirtualGuides",
            top_level(
                "exo.VirtualGuides",
                "The swing leg's schedule under Virtual Guides (thesis §3.1) and Time Rescaling (3.33); split false in double support and for the passive controller",
                vec![
                    ("split".into(), boolean("single support under Virtual Guides")),
                    ("step".into(), integer("single-support step index, from 0")),
                    ("sigma".into(), number("σ, arc length along the swing path P (rad)")),
                    ("sigma_dot".into(), number("σ̇ (rad/s)")),
                    (
                        "sigma_dot_patient".into(),
                        number("the patient's σ̇ᵘ (3.42), or σ̇ of (3.14) before clamping (rad/s)"),
                    ),
                    ("length".into(), number("L_max of the step's path (rad)")),
                    ("t_r".into(), number("nominal walk time reached, s⁻¹(σ) (s)")),
                    ("rate".into(), number("ṫ_r = σ̇ / ṡ, 1 at the nominal pace")),
                    ("pulls_on_ground".into(), boolean("the time-rescaled motion needs the ground to pull")),
                ],
            ),
        ),
    }
}
