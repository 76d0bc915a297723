//! The MCAP run log (docs/run-log.md): a synthetic run of analytic signals
//! is written, then read back with the `mcap` crate's reader.

use std::collections::BTreeMap;
use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

use exo_run::run_log::{
    BalanceRecord, EstimatorRecord, FootContactRecord, MESSAGE_ENCODING, RunLog, RunLogConfig, RunLogError,
    RunLogSummary, SCHEMA_ENCODING, SotStatusRecord, TOPICS, TickRecord, VirtualGuidesRecord, plots,
};
use serde_json::{Value, json};

const TICKS: u64 = 400;
const DT_NS: u64 = 1_000_000;
/// A tick whose measured CoP is undefined (logged as `null`).
const NAN_TICK: u64 = 123;

fn joints() -> Vec<String> {
    ["hip_flexion", "knee", "ankle"].iter().flat_map(|j| [format!("left_{j}"), format!("right_{j}")]).collect()
}

fn config() -> RunLogConfig {
    RunLogConfig {
        joint_names: joints(),
        foot_names: vec!["left".into(), "right".into()],
        sot_levels: vec!["contacts".into(), "com".into(), "posture".into()],
        metadata: BTreeMap::from([("artifact".to_string(), "synthetic".to_string())]),
    }
}

fn dir(test: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("run_log").join(test);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The owned data of tick `k`: analytic signals of the time.
struct Tick {
    time_ns: u64,
    reference: BalanceRecord,
    measured: BalanceRecord,
    q: Vec<f64>,
    targets: Vec<f64>,
    tau: Vec<f64>,
    contacts: Vec<FootContactRecord>,
    errors: Vec<f64>,
    sot_status: SotStatusRecord,
    estimator: EstimatorRecord,
    duration_us: f64,
    vg: VirtualGuidesRecord,
}

fn tick_data(k: u64) -> Tick {
    let t = k as f64 * 1e-3;
    let s = (TAU * t).sin();
    let c = (TAU * t).cos();
    let reference = BalanceRecord {
        com: [0.3 * t, 0.05 * s, 0.9],
        com_velocity: [0.3, 0.05 * TAU * c, 0.0],
        dcm: [0.3 * t + 0.1, 0.05 * s + 0.01 * c],
        cop: [0.3 * t - 0.02, 0.08 * s, 0.0],
    };
    let mut measured = reference;
    measured.com[0] += 1e-3 * c;
    measured.dcm[1] -= 2e-3 * s;
    measured.cop[1] += 5e-3 * (3.0 * TAU * t).sin();
    if k == NAN_TICK {
        measured.cop = [f64::NAN; 3];
    }
    let n = joints().len();
    let q: Vec<f64> = (0..n).map(|i| 0.1 * (i as f64 + 1.0) * (TAU * t + i as f64).sin()).collect();
    Tick {
        time_ns: k * DT_NS,
        reference,
        measured,
        targets: q.iter().map(|x| x + 1e-4).collect(),
        tau: (0..n).map(|i| 20.0 * (i as f64 - 2.5) * c).collect(),
        q,
        contacts: vec![
            FootContactRecord { in_contact: true, force: [1.0, -2.0, 400.0 + 10.0 * s], cop: [0.3 * t, 0.1, 0.0] },
            FootContactRecord { in_contact: s > 0.0, force: [0.0, 0.0, 300.0 * s.max(0.0)], cop: [0.3 * t, -0.1, 0.0] },
        ],
        errors: vec![1e-9 * (1.0 + s * s), 1e-3 * c.abs(), 0.02 + 1e-12 * t],
        sot_status: SotStatusRecord { fallback: (k % 3) as u8, relaxed_bounds: (k % 5) as u32 },
        estimator: EstimatorRecord {
            base_position: [0.3 * t, 0.05 * s, 1.0],
            base_rpy: [0.01 * s, 0.02 * c, 0.001 * t],
            base_linear_velocity: [0.3, 0.05 * TAU * c, 0.0],
            base_angular_velocity: [0.01 * TAU * c, -0.02 * TAU * s, 0.001],
            support_foot: usize::from(s < 0.0),
            omega: (9.81f64 / 0.9).sqrt(),
        },
        duration_us: 150.0 + 20.0 * s,
        vg: VirtualGuidesRecord {
            split: k.is_multiple_of(2),
            step: (k / 10) as u32,
            sigma: 0.5 * t,
            sigma_dot: 0.5 + 0.1 * s,
            sigma_dot_patient: 0.5 + 0.2 * c,
            length: 1.27,
            t_r: 0.9 * t,
            rate: 0.9 + 0.01 * s,
            pulls_on_ground: k == 57,
        },
    }
}

fn record(d: &Tick) -> TickRecord<'_> {
    TickRecord {
        time_ns: d.time_ns,
        reference: d.reference,
        measured: d.measured,
        q: &d.q,
        joint_targets: &d.targets,
        tau: &d.tau,
        contacts: &d.contacts,
        task_errors: &d.errors,
        sot_status: d.sot_status,
        estimator: d.estimator,
        tick_duration_us: d.duration_us,
        virtual_guides: d.vg,
        faults: exo_run::run_log::FaultRecord {
            stale: d.time_ns.is_multiple_of(3),
            imu: d.vg.pulls_on_ground,
            encoders: d.time_ns % 7,
            feet: 2,
            torque_clamped: 1,
            torque_non_finite: 0,
        },
    }
}

fn write_run(path: &Path) -> RunLogSummary {
    let mut log = RunLog::create(path, &config()).unwrap();
    for k in 0..TICKS {
        log.tick(&record(&tick_data(k))).unwrap();
    }
    log.finish().unwrap()
}

/// Every message: (topic, log_time, publish_time, sequence, JSON).
fn read_messages(bytes: &[u8]) -> Vec<(String, u64, u64, u32, Value)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            (m.channel.topic.clone(), m.log_time, m.publish_time, m.sequence, v)
        })
        .collect()
}

fn v3(v: [f64; 3]) -> Value {
    json!({"x": v[0], "y": v[1], "z": v[2]})
}

fn named(names: &[String], values: &[f64]) -> Value {
    Value::Object(names.iter().cloned().zip(values.iter().map(|&x| json!(x))).collect())
}

/// The message expected on `topic` at tick `k`; non-finite numbers are `null`.
fn expected(topic: &str, k: u64) -> Value {
    let d = tick_data(k);
    let cfg = config();
    let com = |b: &BalanceRecord| json!({"position": v3(b.com), "velocity": v3(b.com_velocity)});
    let dcm = |b: &BalanceRecord| json!({"x": b.dcm[0], "y": b.dcm[1]});
    let cop = |b: &BalanceRecord| v3(b.cop);
    let e = &d.estimator;
    match topic {
        "/reference/com" => com(&d.reference),
        "/measured/com" => com(&d.measured),
        "/reference/dcm" => dcm(&d.reference),
        "/measured/dcm" => dcm(&d.measured),
        "/reference/cop" => cop(&d.reference),
        "/measured/cop" => cop(&d.measured),
        "/state/q" => named(&cfg.joint_names, &d.q),
        "/control/joint_targets" => named(&cfg.joint_names, &d.targets),
        "/control/tau" => named(&cfg.joint_names, &d.tau),
        "/contact/forces" => Value::Object(
            cfg.foot_names
                .iter()
                .zip(&d.contacts)
                .map(|(n, c)| (n.clone(), json!({"in_contact": c.in_contact, "force": v3(c.force), "cop": v3(c.cop)})))
                .collect(),
        ),
        "/sot/task_errors" => named(&cfg.sot_levels, &d.errors),
        "/sot/status" => json!({"fallback": d.sot_status.fallback, "relaxed_bounds": d.sot_status.relaxed_bounds}),
        "/estimator" => json!({
            "base_position": v3(e.base_position),
            "base_rpy": {"roll": e.base_rpy[0], "pitch": e.base_rpy[1], "yaw": e.base_rpy[2]},
            "base_linear_velocity": v3(e.base_linear_velocity),
            "base_angular_velocity": v3(e.base_angular_velocity),
            "support_foot": e.support_foot,
            "omega": e.omega,
        }),
        "/timing/tick" => json!({"tick": k, "duration_us": d.duration_us}),
        "/virtual_guides" => json!({
            "split": d.vg.split, "step": d.vg.step, "sigma": d.vg.sigma, "sigma_dot": d.vg.sigma_dot,
            "sigma_dot_patient": d.vg.sigma_dot_patient, "length": d.vg.length, "t_r": d.vg.t_r,
            "rate": d.vg.rate, "pulls_on_ground": d.vg.pulls_on_ground,
        }),
        "/faults" => json!({
            "stale": d.time_ns.is_multiple_of(3), "imu": d.vg.pulls_on_ground, "encoders": d.time_ns % 7, "feet": 2,
            "torque_clamped": 1, "torque_non_finite": 0,
        }),
        other => panic!("unexpected topic {other}"),
    }
}

fn json_type(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(n) if n.is_u64() || n.is_i64() => "integer",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    }
}

/// A small JSON Schema check: the value's type is the schema's (`integer`
/// counts as a `number`, and `null` too: the log's convention for a
/// non-finite number), every property of an object is declared with a
/// matching schema, every required property is present.
fn check_shape(value: &Value, schema: &Value, at: &str) -> Result<(), String> {
    let want = schema["type"].as_str().ok_or(format!("{at}: schema type is not a string"))?;
    let ty = json_type(value);
    if !(ty == want || (want == "number" && (ty == "integer" || ty == "null"))) {
        return Err(format!("{at}: {ty} where the schema says {want}"));
    }
    if let Value::Object(members) = value {
        let props = schema["properties"].as_object().ok_or(format!("{at}: object schema without properties"))?;
        for (k, v) in members {
            let s = props.get(k).ok_or(format!("{at}.{k}: not declared in the schema"))?;
            check_shape(v, s, &format!("{at}.{k}"))?;
        }
        for r in schema["required"].as_array().into_iter().flatten() {
            let r = r.as_str().unwrap();
            if !members.contains_key(r) {
                return Err(format!("{at}.{r}: required but missing"));
            }
        }
    }
    Ok(())
}

/// What Foxglove's JSON Schema parser (`parseJsonSchema` of
/// `@foxglove/mcap-support`) accepts: every node an `object` with
/// `properties`, each property's `type` a single string among `object`,
/// `number`, `integer`, `boolean`, `string` (no type arrays, no `null`).
fn check_foxglove_compatible(schema: &Value, at: &str) -> Result<(), String> {
    if schema["type"] != "object" {
        return Err(format!("{at}: not an object schema"));
    }
    let props = schema["properties"].as_object().ok_or(format!("{at}: no properties"))?;
    for (k, p) in props {
        match p["type"].as_str() {
            Some("object") => check_foxglove_compatible(p, &format!("{at}.{k}"))?,
            Some("number" | "integer" | "boolean" | "string") => {}
            _ => return Err(format!("{at}.{k}: type {} unsupported by Foxglove", p["type"])),
        }
    }
    Ok(())
}

#[test]
fn every_channel_has_its_schema_and_one_message_per_tick() {
    let path = dir("channels").join("run.mcap");
    let summary = write_run(&path);
    assert_eq!((summary.ticks, summary.messages), (TICKS, TICKS * TOPICS.len() as u64));
    let bytes = std::fs::read(&path).unwrap();
    let s = mcap::Summary::read(&bytes).unwrap().expect("the log has a summary section");
    assert_eq!(s.channels.len(), TOPICS.len());
    let stats = s.stats.as_ref().expect("statistics record");
    assert_eq!(stats.message_count, TICKS * TOPICS.len() as u64);
    assert!(!s.chunk_indexes.is_empty() && s.chunk_indexes.iter().all(|c| c.compression == "lz4"));
    for topic in TOPICS {
        let ch = s.channels.values().find(|c| c.topic == topic).unwrap_or_else(|| panic!("{topic} missing"));
        assert_eq!(ch.message_encoding, MESSAGE_ENCODING, "{topic}");
        let schema = ch.schema.as_ref().unwrap_or_else(|| panic!("{topic} has no schema"));
        assert_eq!(schema.encoding, SCHEMA_ENCODING, "{topic}");
        assert!(schema.name.starts_with("exo."), "{topic}: {}", schema.name);
        let doc: Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(doc["type"], "object", "{topic}");
        assert!(doc["title"].is_string() && doc["description"].is_string(), "{topic}");
        check_foxglove_compatible(&doc, topic).unwrap();
        assert_eq!(stats.channel_message_counts.get(&ch.id), Some(&TICKS), "{topic}");
    }
    // Names given at construction are the fields of the per-joint and per-level channels.
    let schema_of = |topic: &str| -> Value {
        let ch = s.channels.values().find(|c| c.topic == topic).unwrap();
        serde_json::from_slice(&ch.schema.as_ref().unwrap().data).unwrap()
    };
    for j in joints() {
        for topic in ["/state/q", "/control/joint_targets", "/control/tau"] {
            assert!(schema_of(topic)["properties"][&j].is_object(), "{topic} lacks {j}");
        }
    }
    for level in config().sot_levels {
        assert!(schema_of("/sot/task_errors")["properties"][&level].is_object(), "{level}");
    }
    // The metadata record lists the names.
    assert_eq!(s.metadata_indexes.len(), 1);
    let meta = mcap::read::metadata(&bytes, &s.metadata_indexes[0]).unwrap();
    assert_eq!(meta.name, "exo-run");
    assert_eq!(meta.metadata["artifact"], "synthetic");
    let listed: Vec<String> = serde_json::from_str(&meta.metadata["joint_names"]).unwrap();
    assert_eq!(listed, joints());
}

#[test]
fn messages_equal_the_values_written_and_match_their_schemas() {
    let path = dir("values").join("run.mcap");
    write_run(&path);
    let bytes = std::fs::read(&path).unwrap();
    let s = mcap::Summary::read(&bytes).unwrap().unwrap();
    let schemas: BTreeMap<String, Value> = s
        .channels
        .values()
        .map(|c| (c.topic.clone(), serde_json::from_slice(&c.schema.as_ref().unwrap().data).unwrap()))
        .collect();
    let messages = read_messages(&bytes);
    assert_eq!(messages.len() as u64, TICKS * TOPICS.len() as u64);
    let mut compared = 0;
    for (topic, log_time, _, _, v) in &messages {
        check_shape(v, &schemas[topic], topic).unwrap();
        let k = log_time / DT_NS;
        if [0, 1, 57, NAN_TICK, TICKS - 1].contains(&k) {
            assert_eq!(v, &expected(topic, k), "{topic} at tick {k}");
            compared += 1;
        }
    }
    assert_eq!(compared, 5 * TOPICS.len());
    // The undefined CoP was logged as null.
    let nan_cop = messages.iter().find(|m| m.0 == "/measured/cop" && m.1 == NAN_TICK * DT_NS).unwrap();
    assert!(nan_cop.4["x"].is_null());
}

#[test]
fn timestamps_are_the_simulated_time_and_monotonic() {
    let path = dir("time").join("run.mcap");
    write_run(&path);
    let bytes = std::fs::read(&path).unwrap();
    let messages = read_messages(&bytes);
    let mut last: BTreeMap<&str, (u64, u32)> = BTreeMap::new();
    let mut count: BTreeMap<&str, u64> = BTreeMap::new();
    for (topic, log_time, publish_time, seq, _) in &messages {
        assert_eq!(log_time, publish_time);
        assert_eq!(log_time % DT_NS, 0);
        if let Some(&(t, s)) = last.get(topic.as_str()) {
            assert!(*log_time > t && *seq > s, "{topic}: {t} then {log_time}");
        }
        last.insert(topic, (*log_time, *seq));
        *count.entry(topic).or_default() += 1;
    }
    for topic in TOPICS {
        assert_eq!(count[topic], TICKS, "{topic}");
        assert_eq!(last[topic].0, (TICKS - 1) * DT_NS, "{topic}");
    }
    let stats = mcap::Summary::read(&bytes).unwrap().unwrap().stats.unwrap();
    assert_eq!((stats.message_start_time, stats.message_end_time), (0, (TICKS - 1) * DT_NS));
}

#[test]
fn the_file_appears_only_after_finish() {
    let d = dir("atomic");
    let path = d.join("run.mcap");
    let listing = || -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    };
    let mut log = RunLog::create(&path, &config()).unwrap();
    for k in 0..50 {
        log.tick(&record(&tick_data(k))).unwrap();
    }
    assert!(!path.exists());
    let during = listing();
    assert_eq!(during.len(), 1);
    assert!(during[0].starts_with("run.partial-") && during[0].ends_with(".mcap"), "{during:?}");
    log.finish().unwrap();
    assert_eq!(listing(), vec!["run.mcap".to_string()]);
    assert!(mcap::Summary::read(&std::fs::read(&path).unwrap()).unwrap().is_some());

    // A log dropped unfinished leaves the previous file untouched and no temporary file.
    let before = std::fs::read(&path).unwrap();
    let mut log = RunLog::create(&path, &config()).unwrap();
    log.tick(&record(&tick_data(0))).unwrap();
    drop(log);
    assert_eq!(listing(), vec!["run.mcap".to_string()]);
    assert_eq!(std::fs::read(&path).unwrap(), before);
}

#[test]
fn a_bad_path_is_an_error_naming_it() {
    let path = dir("bad_path").join("no_such_dir").join("run.mcap");
    let err = RunLog::create(&path, &config()).unwrap_err();
    assert!(matches!(err, RunLogError::Io { .. }), "{err:?}");
    assert!(err.to_string().contains(&path.display().to_string()), "{err}");
    let err = RunLog::create(Path::new("/"), &config()).unwrap_err();
    assert!(err.to_string().contains('/'), "{err}");
}

#[test]
fn malformed_ticks_and_configs_are_errors() {
    let path = dir("malformed").join("run.mcap");
    let mut cfg = config();
    cfg.joint_names.push("left_knee".into());
    let err = RunLog::create(&path, &cfg).unwrap_err();
    assert!(err.to_string().contains("duplicate joint name `left_knee`"), "{err}");

    let mut log = RunLog::create(&path, &config()).unwrap();
    let d = tick_data(5);
    let mut r = record(&d);
    r.tau = &d.tau[..2];
    let err = log.tick(&r).unwrap_err();
    assert!(err.to_string().contains("`tau` has 2 entries") && err.to_string().contains("run.mcap"), "{err}");
    log.tick(&record(&d)).unwrap();
    let err = log.tick(&record(&tick_data(4))).unwrap_err();
    assert!(err.to_string().contains("before the previous tick"), "{err}");
    let mut r = record(&d);
    r.estimator.support_foot = 2;
    assert!(log.tick(&r).is_err());
    assert_eq!(log.finish().unwrap().ticks, 1);
}

#[test]
fn plots_are_valid_pngs() {
    let d = dir("plots");
    let summary = write_run(&d.join("run.mcap"));
    assert_eq!(summary.balance.len(), TICKS as usize);
    assert_eq!(summary.balance.reference[7].com[0], tick_data(7).reference.com[0]);
    let out = d.join("plots");
    let written = plots::write_balance_plots(&summary.balance, &out).unwrap();
    assert_eq!(written.len(), plots::FILES.len());
    for (p, name) in written.iter().zip(plots::FILES) {
        assert_eq!(p, &out.join(name));
        let bytes = std::fs::read(p).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{}", p.display());
        assert!(bytes.len() > 20_000, "{}: {} bytes", p.display(), bytes.len());
        // IHDR: width and height.
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!(w, 1200, "{}", p.display());
        assert!(h >= 600, "{}", p.display());
    }
    let err = plots::write_balance_plots(&Default::default(), &out).unwrap_err();
    assert!(err.to_string().contains("no sample"), "{err}");
}
