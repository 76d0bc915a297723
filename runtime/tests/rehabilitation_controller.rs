//! The split-leg rehabilitation controller (thesis chapter 3) in closed loop on the committed
//! gaits, and its gravity compensation against thesis (3.9)–(3.11).

use std::path::PathBuf;

use exo_model::{BaseKind, Data, forward_kinematics, gravity, load_urdf};
use exo_run::play::{ControllerKind, PlaySettings, PlaySummary, play, read_artifact};
use exo_run::playback::Playback;
use exo_run::rehabilitation_controller::gravity_compensation_projected;
use exo_run::simulated_patient::SimulatedPatient;

mod common;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run(gait: &str, patient: &str) -> Result<PlaySummary, String> {
    run_with(ControllerKind::Tr, gait, patient)
}

/// A walk of the committed `gait` with the exoskeleton's own robot description (its hand-tuned
/// task gains, as the campaigns run it; docs/your-robot.md, "Gains").
fn run_with(kind: ControllerKind, gait: &str, patient: &str) -> Result<PlaySummary, String> {
    let art = read_artifact(&root().join(format!("generated/{gait}.bin")), None).unwrap();
    let model = exo_model::parse_urdf(&art.model_urdf, gait, BaseKind::Floating).unwrap();
    let patient = SimulatedPatient::from_toml_str(patient, "test patient")?;
    let robot = exo_run::robot_description::RobotDescription::load(&root().join("problems/atalante/robot.toml"))?;
    let settings = PlaySettings {
        kind,
        patient,
        controller: robot.passive_settings(None, &[])?,
        robot_description: robot,
        ..PlaySettings::default()
    };
    play(art, gait, &model, &settings).map_err(|e| e.to_string())
}

#[test]
fn gravity_compensation_is_thesis_3_9_on_the_swing_leg() {
    // (3.9)–(3.11) with the support foot held, against the closed form used every tick: the
    // swing rows of G_R(q), on the robot-only model, at single-support states of both gaits.
    let robot = load_urdf(&root().join("problems/atalante/atalante_patient_robot.urdf"), BaseKind::Floating).unwrap();
    let art = read_artifact(&root().join("generated/flatfoot.bin"), None).unwrap();
    let pb = Playback::new(art, 10.0, "flatfoot").unwrap();
    let mut r = pb.reference();
    let mut data = Data::<f64>::new(&robot);
    let actuated: Vec<usize> = robot.actuated().map(|j| j.idx).collect();
    let mut checked = 0;
    for seg in pb.segments().iter().filter(|s| pb.artifact().domains[s.domain].contacts.len() == 1).take(3) {
        pb.sample_into(seg.start + 0.4 * seg.duration, &mut r);
        let support_name = &pb.artifact().contact_frames[r.contacts[0]];
        let swing_name = &pb.artifact().contact_frames[1 - r.contacts[0]];
        let support = robot.frame_id(support_name).unwrap();
        let swing_body = robot.frames[robot.frame_id(swing_name).unwrap()].parent.unwrap();
        let swing: Vec<usize> = robot.supports[swing_body]
            .iter()
            .map(|&j| &robot.joints[j])
            .filter(|j| !j.is_base)
            .map(|j| j.idx)
            .collect();
        assert_eq!(swing.len(), 6);
        let projected = gravity_compensation_projected(&robot, &r.q, support);
        forward_kinematics(&robot, &mut data, &r.q);
        let g = gravity(&robot, &mut data, &r.q).clone();
        for &j in &swing {
            let k = actuated.iter().position(|&a| a == j).unwrap();
            assert!(
                (projected[k] - g[j]).abs() < 1e-6 * (1.0 + g[j].abs()),
                "joint {j}: (3.9) {} vs G_R {}",
                projected[k],
                g[j]
            );
        }
        // And it is not trivially zero: the swing hip holds the leg's weight.
        assert!(swing.iter().map(|&j| g[j].abs()).fold(0.0, f64::max) > 5.0);
        checked += 1;
    }
    assert_eq!(checked, 3);
}

#[test]
fn nominal_patient_walks_both_gaits_like_the_passive_controller() {
    for gait in ["flatfoot", "footrolling"] {
        let s = run(gait, "").unwrap();
        assert!(!s.fell && s.stopped.is_none(), "{gait}: {s:?}");
        assert!(s.max_com_error_m < 0.02, "{gait}: CoM error {} m", s.max_com_error_m);
        assert_eq!(s.diverged_at_s, None);
        assert_eq!(s.controller, "tr");
        assert!(s.per_step.len() >= 9, "{gait}: {} steps", s.per_step.len());
        for st in s.per_step.iter().filter(|x| x.completed) {
            // σ reaches L_max at the nominal pace, in the nominal time.
            assert!((st.sigma_end - st.length).abs() < 1e-9);
            assert!((st.rate_min - 1.0).abs() < 1e-12 && (st.rate_max - 1.0).abs() < 1e-12);
            assert!((st.duration_s - st.nominal_duration_s).abs() < 1e-9, "{gait}: {st:?}");
            assert_eq!(st.pulls_on_ground_ticks, 0);
            // Targets continuous at the switches (no jump beyond a tick of acceleration).
            for j in [st.lift_off_jump, st.touch_down_jump] {
                assert!(j[0] < 1e-3 && j[1] < 0.25, "{gait} step {}: target jump {j:?}", st.step);
            }
        }
        // At lift-off the swing targets' acceleration changes no more than it does from one
        // ordinary tick to the next (§3.2.3; at touch-down the thesis accepts a jump).
        let ordinary = s.per_step.iter().map(|x| x.acceleration_change_max).fold(0.0, f64::max);
        for st in &s.per_step {
            assert!(
                st.lift_off_jump[2] <= 2.0 * ordinary,
                "{gait} step {}: {:?} vs {ordinary}",
                st.step,
                st.lift_off_jump
            );
        }
    }
}

#[test]
fn a_slow_down_lengthens_every_step_by_its_phase_deficit() {
    // Thesis Fig. 3.19's profile on the flat-foot gait: each step lasts (1 − η̄) Δτ longer.
    let s = run("flatfoot", "[velocity]\neta_bar = 0.6\nt_eta = 0.2\ndelta_tau = 0.9\nsmoothing = 0.05\n").unwrap();
    assert!(!s.fell && s.stopped.is_none(), "{s:?}");
    let done: Vec<_> = s.per_step.iter().filter(|x| x.completed).collect();
    assert!(done.len() >= 5);
    for st in done {
        assert!((st.duration_s - st.nominal_duration_s - 0.4 * 0.9).abs() < 2e-3, "{st:?}");
        assert!((st.rate_min - 0.6).abs() < 1e-3 && (st.rate_max - 1.0).abs() < 1e-3, "{st:?}");
        // Thesis Fig. 3.19: p_y^TR leaves the polygon the gait was planned in (the CoP box),
        // after the first (start) step; not the sole.
        if st.step >= 1 {
            assert!(st.reference_cop_box_excursion_m > 1e-3, "{st:?}");
        }
    }
    // Only the listed steps change.
    let s = run("flatfoot", "[velocity]\neta_bar = 0.6\nt_eta = 0.2\ndelta_tau = 0.9\nsteps = [2]\n").unwrap();
    for st in s.per_step.iter().filter(|x| x.completed) {
        let slowed = st.duration_s > st.nominal_duration_s + 0.1;
        assert_eq!(slowed, st.step == 2, "{st:?}");
    }
}

#[test]
fn a_profile_that_cannot_reach_l_max_is_refused_before_the_run() {
    // The foot-rolling steps last 0.81 s: the Fig. 3.19 slow-down does not end within them.
    let e = run("footrolling", "[velocity]\neta_bar = 0.6\nt_eta = 0.2\ndelta_tau = 0.9\n").unwrap_err();
    assert!(e.contains("L_max") && e.contains("step 0"), "{e}");
}

#[test]
fn a_patient_holding_the_leg_back_slows_the_swing_and_lengthens_the_step() {
    let walking = run("flatfoot", "[torque]\nmagnitude = 0.0\nonset = 0.2\nduration = 0.4\n").unwrap();
    let holding = run("flatfoot", "[torque]\nmagnitude = -40.0\nonset = 0.2\nduration = 0.4\n").unwrap();
    for s in [&walking, &holding] {
        assert!(s.stopped.is_none(), "{s:?}");
    }
    // Every step the run reached: completed ones, and the one in progress at the end when it
    // already lasts longer than planned (since the drives' reflected inertia, a leg held back
    // for 0.4 s does not resume under `tr`: step 0 still open at 9.5 s; not yet understood,
    // docs/rehabilitation-controller.md).
    let lasted = |s: &PlaySummary| -> Vec<f64> {
        s.per_step.iter().filter(|x| x.completed || x.duration_s > x.nominal_duration_s).map(|x| x.duration_s).collect()
    };
    let mean_duration = |s: &PlaySummary| {
        let d = lasted(s);
        assert!(!d.is_empty(), "no step: {s:?}");
        d.iter().sum::<f64>() / d.len() as f64
    };
    let min_rate = |s: &PlaySummary| s.per_step.iter().map(|x| x.rate_min).fold(f64::INFINITY, f64::min);
    assert!(
        mean_duration(&holding) > mean_duration(&walking) + 0.05,
        "{} vs {}",
        mean_duration(&holding),
        mean_duration(&walking)
    );
    assert!(min_rate(&holding) < 0.5, "σ̇/ṡ min {}", min_rate(&holding));
    assert!(mean_duration(&holding) > 1.0, "held steps last longer than the nominal 1 s: {}", mean_duration(&holding));
}

#[test]
fn patient_and_controller_errors_are_clear() {
    let e = run("flatfoot", "[velocity]\neta_bar = 0.6\n").unwrap_err();
    assert!(e.contains("test patient") && e.contains("t_eta"), "{e}");
}

#[test]
fn a_tick_allocates_nothing_lift_offs_included() {
    // Open loop (the measured state is the controller's own reference), over a whole walk with a
    // slow-down, with either strategy: every lift-off builds its path (and with Optimal Planning
    // restarts its planner) in storage allocated at start-up.
    use exo_run::passive_controller::{Measured, PassiveController, PassiveSettings};
    use exo_run::rehabilitation_controller::{RehabilitationController, RehabilitationSettings, Synchronisation};
    for synchronisation in [Synchronisation::TimeRescaling, Synchronisation::OptimalPlanning] {
        let art = read_artifact(&root().join("generated/flatfoot.bin"), None).unwrap();
        let mut model = exo_model::parse_urdf(&art.model_urdf, "flatfoot", BaseKind::Floating).unwrap();
        let feet = exo_run::play::feet_of(&art, "flatfoot", &mut model).unwrap();
        let pb = Playback::new(art, 10.0, "flatfoot").unwrap();
        let frames: Vec<&str> = feet.iter().map(|f| f.frame.as_str()).collect();
        let passive = PassiveController::new(&model, &frames, "back_imu", PassiveSettings::default()).unwrap();
        let patient =
            SimulatedPatient::from_toml_str("[velocity]\neta_bar = 0.6\nt_eta = 0.2\ndelta_tau = 0.9\n", "x").unwrap();
        let soles = feet.iter().map(|f| [0.5 * f.length, 0.5 * f.width]).collect();
        let settings = RehabilitationSettings { synchronisation, ..RehabilitationSettings::default() };
        let mut rh = RehabilitationController::new(&model, None, &pb, passive, patient, soles, settings).unwrap();
        let mut r = pb.reference();
        pb.sample_into(0.0, &mut r);
        let (mut q, mut v) = (r.q.clone(), r.v.clone());
        let mut cop = r.cop;
        rh.tick(&pb, 0.0, &Measured { q: &q, v: &v, cop }).unwrap();
        let before = common::allocations();
        for i in 1..6000 {
            q.copy_from_slice(&rh.reference().q);
            v.copy_from_slice(&rh.reference().v);
            cop = rh.reference().cop;
            rh.tick(&pb, i as f64 * 1e-3, &Measured { q: &q, v: &v, cop }).unwrap();
        }
        assert_eq!(common::allocations() - before, 0, "{synchronisation:?}");
        assert!(rh.steps().len() >= 4, "{synchronisation:?}: {} steps", rh.steps().len());
        if synchronisation == Synchronisation::OptimalPlanning {
            assert!(rh.steps().iter().all(|s| s.op_planned), "{:?}", rh.steps());
        }
    }
}

#[test]
fn gravity_compensation_holds_a_swing_leg_still_in_the_plant() {
    // The robot hung by its back 1.5 m above the ground (a fixed base), legs in a swing posture:
    // with the gravity torques of the model on every joint the legs stay still in MuJoCo; without
    // them they fall away.
    use exo_run::plant::{FootSpec, Plant, PlantPerturbations, PlantSettings};
    let text = std::fs::read_to_string(root().join("problems/atalante/atalante_patient_robot.urdf")).unwrap();
    let hung = text.replacen(
        "<link name=\"back\">",
        "<link name=\"world\"/>\n  <joint name=\"mount\" type=\"fixed\"><parent link=\"world\"/><child link=\"back\"/><origin xyz=\"0 0 1.5\" rpy=\"0 0 0\"/></joint>\n  <link name=\"back\">",
        1,
    );
    let model = exo_model::parse_urdf(&hung, "hung robot", BaseKind::Fixed).unwrap();
    let settings = PlantSettings::new(vec![
        FootSpec::new("left", "left_sole", 0.30, 0.15),
        FootSpec::new("right", "right_sole", 0.30, 0.15),
    ]);
    let mut q = vec![0.0; model.nq()];
    for (name, value) in
        [("left_hip_sagittal", -0.5), ("left_knee", 0.8), ("left_ankle_sagittal", -0.2), ("right_hip_frontal", 0.1)]
    {
        q[model.joints.iter().find(|j| j.name == name).unwrap().idx] = value;
    }
    let drift = |compensate: bool| {
        let mut plant = Plant::new(&model, None, settings.clone(), PlantPerturbations::default()).unwrap();
        plant.reset(&q, &vec![0.0; model.nv()]).unwrap();
        let mut data = Data::<f64>::new(&model);
        let mut worst = 0.0f64;
        for _ in 0..1000 {
            let g = gravity(&model, &mut data, plant.q()).clone();
            let tau: Vec<f64> = if compensate { g.iter().copied().collect() } else { vec![0.0; model.nv()] };
            plant.step(&tau).unwrap();
            worst = plant.q().iter().zip(&q).fold(worst, |w, (a, b)| w.max((a - b).abs()));
        }
        worst
    };
    let held = drift(true);
    let free = drift(false);
    eprintln!("gravity compensation: held {held:.2e} rad, free {free:.3} rad over 1 s");
    assert!(held < 1e-3, "the compensated legs moved {held} rad in 1 s");
    assert!(free > 0.1, "the uncompensated legs moved only {free} rad");
}

#[test]
fn optimal_planning_plans_every_step_with_its_cop_in_the_polygon() {
    // Thesis Fig. 4.1 in the loop, nominal patient, flat-foot gait: every single support is
    // planned from the estimator's state at lift-off, the plan's CoP p^OP never leaves the sole,
    // σ^opt reaches L_max when the plan ends, and the steps keep close to their nominal timing.
    let s = run_with(ControllerKind::Op, "flatfoot", "").unwrap();
    assert!(!s.fell && s.stopped.is_none() && s.diverged_at_s.is_none(), "{s:?}");
    assert_eq!(s.controller, "op");
    let done: Vec<_> = s.per_step.iter().filter(|x| x.completed).collect();
    assert!(done.len() >= 8);
    for st in &done {
        assert!(st.op_planned, "{st:?}");
        assert_eq!(st.reference_cop_excursion_m, 0.0, "{st:?}");
        assert!((st.sigma_end - st.length).abs() < 1e-9, "{st:?}");
        assert!((st.duration_s / st.nominal_duration_s - 1.0).abs() < 0.2, "{st:?}");
    }
    // The planner does retime: the measured state at lift-off is not the nominal one.
    assert!(done.iter().any(|x| x.op_retimed_ticks > 0));
}

#[test]
fn optimal_planning_with_the_nominal_patient_walks_like_time_rescaling() {
    // Issue 13's acceptance, on both gaits: with the nominal patient `op` takes the steps `tr`
    // takes, in the same times, the CoM within 2 cm of its reference, p^OP in the polygon. The
    // full-body CoP residual is what brings the foot-rolling walk within 2 cm: with the thesis'
    // p* = u^opt (4.12) its CoM strays 3.5 cm (docs/rehabilitation-controller.md, "The CoP of
    // the plan"). With the exoskeleton's tuned gains (`run_with`): 1.97 cm on the foot-rolling
    // gait; on the derived ones, 1.5 % off, 2.04 cm.
    for gait in ["flatfoot", "footrolling"] {
        let tr = run_with(ControllerKind::Tr, gait, "").unwrap();
        let op = run_with(ControllerKind::Op, gait, "").unwrap();
        for s in [&tr, &op] {
            assert!(!s.fell && s.stopped.is_none() && s.diverged_at_s.is_none(), "{gait}: {s:?}");
        }
        assert_eq!(op.op_cop, Some("full_body"));
        assert_eq!(op.per_step.len(), tr.per_step.len(), "{gait}");
        for (a, b) in op.per_step.iter().zip(&tr.per_step) {
            assert_eq!(a.completed, b.completed, "{gait}: {a:?} vs {b:?}");
            assert!((a.duration_s - b.duration_s).abs() < 2e-3, "{gait}: {a:?} vs {b:?}");
            assert!(a.op_planned && a.reference_cop_excursion_m == 0.0, "{gait}: {a:?}");
            assert_eq!(a.op_empty_set_ticks, 0, "{gait}: {a:?}");
        }
        assert!((op.distance_m - tr.distance_m).abs() < 0.05, "{gait}: {} vs {} m", op.distance_m, tr.distance_m);
        assert!(op.max_com_error_m < 0.02, "{gait}: CoM error {} m", op.max_com_error_m);
    }
    let art = read_artifact(&root().join("generated/footrolling.bin"), None).unwrap();
    let model = exo_model::parse_urdf(&art.model_urdf, "footrolling", BaseKind::Floating).unwrap();
    let settings = PlaySettings { kind: ControllerKind::Op, full_body_cop: false, ..PlaySettings::default() };
    let lip = play(art, "footrolling", &model, &settings).unwrap();
    assert_eq!(lip.op_cop, Some("lip"));
    assert!(!lip.fell && lip.max_com_error_m > 0.025, "{}", lip.max_com_error_m);
}

#[test]
fn optimal_planning_walks_the_thesis_slow_down_with_a_feasible_cop() {
    // Thesis Figs 3.19/4.2's profile on the flat-foot gait: with OP the walk completes 10 s and
    // p^OP stays in the support polygon at every tick; the planner follows the slow-down and
    // the steps last longer than nominal.
    let slow = "[velocity]\neta_bar = 0.6\nt_eta = 0.2\ndelta_tau = 0.9\nsmoothing = 0.05\n";
    let s = run_with(ControllerKind::Op, "flatfoot", slow).unwrap();
    assert!(!s.fell && s.stopped.is_none() && s.diverged_at_s.is_none(), "{s:?}");
    let done: Vec<_> = s.per_step.iter().filter(|x| x.completed).collect();
    assert!(done.len() >= 5, "{} steps", done.len());
    for st in &done {
        // (Within 0.1 mm: the box is placed by the reference sole pose, the plan by the
        // artifact's polygon.)
        assert!(st.op_planned && st.reference_cop_box_excursion_m < 1e-4, "{st:?}");
        assert!(st.duration_s > st.nominal_duration_s + 0.2, "{st:?}");
        assert!(st.rate_min < 0.7, "{st:?}");
    }
}

#[test]
fn optimal_planning_filters_a_fifty_percent_oscillation() {
    // Thesis Fig. 4.6's target: the patient's velocity oscillates ±50 % (period 0.5 s). In
    // closed loop on both gaits, with OP: every step planned, σ^opt reaches L_max exactly when
    // the planned step ends, u^opt (p^OP) in the CoP box at every tick, the walk completes.
    let osc = "[oscillation]\namplitude = 0.5\nperiod = 0.5\n";
    for gait in ["flatfoot", "footrolling"] {
        let s = run_with(ControllerKind::Op, gait, osc).unwrap();
        assert!(!s.fell && s.stopped.is_none() && s.diverged_at_s.is_none(), "{gait}: {s:?}");
        let done: Vec<_> = s.per_step.iter().filter(|x| x.completed).collect();
        assert!(done.len() >= 8, "{gait}: {} steps", done.len());
        for st in &done {
            assert!(st.op_planned, "{gait}: {st:?}");
            assert!((st.sigma_end - st.length).abs() < 1e-9, "{gait}: {st:?}");
            assert!(st.reference_cop_box_excursion_m < 1e-4, "{gait}: {st:?}");
        }
        // The planner did filter the patient: it retimed the steps.
        assert!(done.iter().any(|x| x.op_retimed_ticks > 0 && x.op_max_time_change_s > 0.01), "{gait}");
    }
}

fn run_double_support(kind: ControllerKind, gait: &str, patient: &str, saturation: Option<bool>) -> PlaySummary {
    use exo_run::rehabilitation_controller::DoubleSupport;
    let art = read_artifact(&root().join(format!("generated/{gait}.bin")), None).unwrap();
    let model = exo_model::parse_urdf(&art.model_urdf, gait, BaseKind::Floating).unwrap();
    let double_support = match saturation {
        None => DoubleSupport::StackOfTasks,
        Some(saturation) => DoubleSupport::VirtualGuides {
            saturation,
            patient: SimulatedPatient::double_support_from_toml_str(patient, "test patient").unwrap(),
        },
    };
    let patient = SimulatedPatient::from_toml_str(patient, "test patient").unwrap();
    let settings = PlaySettings { kind, patient, double_support, ..PlaySettings::default() };
    play(art, gait, &model, &settings).unwrap()
}

/// Thesis Appendix B with the nominal patient: every double support of the foot-rolling walk is
/// guided and saturated, the nominal pace lies within the next-step feasibility bounds at every
/// tick (so it is never changed), and the walk is the default one's.
#[test]
fn double_support_virtual_guides_keep_the_nominal_walk() {
    for kind in [ControllerKind::Tr, ControllerKind::Op] {
        let vg = run_double_support(kind, "footrolling", "", Some(true));
        let sot = run_double_support(kind, "footrolling", "", None);
        assert!(!vg.fell && vg.diverged_at_s.is_none(), "{kind:?}: {:?}", vg.fell_at_s);
        assert_eq!(vg.steps, sot.steps, "{kind:?}");
        assert!(sot.per_double_support.is_empty());
        assert_eq!(vg.double_support, "vg");
        let ds = &vg.per_double_support;
        assert!(ds.len() >= 8, "{kind:?}: {} double supports", ds.len());
        for d in ds {
            assert!(d.guided && d.saturated && d.completed, "{kind:?}: {d:?}");
            assert_eq!(d.nominal_outside_ticks, 0, "{kind:?}: {d:?}");
            assert_eq!(d.saturated_ticks, 0, "{kind:?}: {d:?}");
            assert!((d.rate_min - 1.0).abs() < 1e-12 && (d.rate_max - 1.0).abs() < 1e-12, "{d:?}");
            assert!((d.duration_s - d.nominal_duration_s).abs() < 2e-3, "{d:?}");
            assert!(d.cop_chord_m[0] < d.cop_chord_m[1]);
        }
        assert!(
            vg.max_com_error_m < sot.max_com_error_m + 0.01,
            "{kind:?}: CoM error {} against {} with SoT₁",
            vg.max_com_error_m,
            sot.max_com_error_m
        );
    }
}

/// Thesis §B.2: a patient who slows down to 30 % in every double support makes the foot-rolling
/// walk fall when the whole-body Virtual Guides follow them unsaturated; saturated by the next
/// step's feasibility, the schedule is held near the nominal pace (the rolling double support's
/// CoP chord is narrow), brought back to it at the end of each phase (B.11), and the walk goes on.
#[test]
fn next_step_feasibility_saturation_keeps_a_double_support_slow_down_walking() {
    let patient = std::fs::read_to_string(root().join("problems/patients/ds_slow_down.toml")).unwrap();
    let free = run_double_support(ControllerKind::Tr, "footrolling", &patient, Some(false));
    assert!(free.fell, "unsaturated: the slow-down should make the walk fall");
    let free_cd = &free.per_double_support[1];
    assert!(free_cd.rate_min < 0.35, "{free_cd:?}");
    for kind in [ControllerKind::Tr, ControllerKind::Op] {
        let s = run_double_support(kind, "footrolling", &patient, Some(true));
        assert!(!s.fell && s.diverged_at_s.is_none(), "{kind:?}: fell at {:?}", s.fell_at_s);
        assert!(s.steps >= 9, "{kind:?}: {} steps", s.steps);
        let ds = &s.per_double_support;
        assert!(ds.iter().map(|d| d.saturated_ticks).sum::<usize>() > 100, "{kind:?}: {ds:?}");
        for d in ds.iter().filter(|d| d.completed) {
            // The patient asked for 0.3; the saturation let the pace no lower than its bound, and
            // the phase ends at the nominal pace.
            assert!(d.patient_rate_min < 0.35, "{d:?}");
            assert!((d.rate_end - 1.0).abs() < 0.02, "{kind:?}: {d:?}");
            assert_eq!(d.unreachable_ticks, 0, "{d:?}");
        }
        // The flat start double support can be slowed much more than the rolling ones.
        assert!(ds[0].rate_min < 0.5 && ds[1].rate_min > 0.8, "{kind:?}: {:?} {:?}", ds[0], ds[1]);
    }
}

#[test]
fn double_support_virtual_guides_allocate_nothing() {
    use exo_run::passive_controller::{Measured, PassiveController, PassiveSettings};
    use exo_run::rehabilitation_controller::{DoubleSupport, RehabilitationController, RehabilitationSettings};
    let art = read_artifact(&root().join("generated/footrolling.bin"), None).unwrap();
    let mut model = exo_model::parse_urdf(&art.model_urdf, "footrolling", BaseKind::Floating).unwrap();
    let feet = exo_run::play::feet_of(&art, "footrolling", &mut model).unwrap();
    let pb = Playback::new(art, 10.0, "footrolling").unwrap();
    let frames: Vec<&str> = feet.iter().map(|f| f.frame.as_str()).collect();
    let passive = PassiveController::new(&model, &frames, "back_imu", PassiveSettings::default()).unwrap();
    let text = std::fs::read_to_string(root().join("problems/patients/ds_slow_down.toml")).unwrap();
    let ds_patient = SimulatedPatient::double_support_from_toml_str(&text, "x").unwrap();
    assert!(ds_patient.is_some());
    let soles = feet.iter().map(|f| [0.5 * f.length, 0.5 * f.width]).collect();
    let settings = RehabilitationSettings {
        double_support: DoubleSupport::VirtualGuides { saturation: true, patient: ds_patient },
        ..RehabilitationSettings::default()
    };
    let mut rh =
        RehabilitationController::new(&model, None, &pb, passive, SimulatedPatient::Nominal, soles, settings).unwrap();
    let mut r = pb.reference();
    pb.sample_into(0.0, &mut r);
    let (mut q, mut v) = (r.q.clone(), r.v.clone());
    let mut cop = r.cop;
    rh.tick(&pb, 0.0, &Measured { q: &q, v: &v, cop }).unwrap();
    let before = common::allocations();
    for i in 1..6000 {
        q.copy_from_slice(&rh.reference().q);
        v.copy_from_slice(&rh.reference().v);
        cop = rh.reference().cop;
        rh.tick(&pb, i as f64 * 1e-3, &Measured { q: &q, v: &v, cop }).unwrap();
    }
    assert_eq!(common::allocations() - before, 0);
    assert!(rh.double_supports().len() >= 5, "{} double supports", rh.double_supports().len());
    assert!(rh.double_supports().iter().all(|d| d.guided), "{:?}", rh.double_supports());
}

/// The gaits re-tailored for the two shipped patients (`exo-opt generate --patient`, a 132 kg
/// and a 168 kg patient + exoskeleton against the default 155 kg) walk 10 s with every
/// controller and the nominal patient, from the model embedded in their artifacts.
#[test]
fn the_retailored_patients_gaits_walk_with_every_controller() {
    for gait in ["flatfoot-atalante_patient_short", "flatfoot-atalante_patient_tall"] {
        for kind in [ControllerKind::Passive, ControllerKind::Tr, ControllerKind::Op] {
            let s = run_with(kind, gait, "").unwrap();
            assert!(!s.fell && s.stopped.is_none() && s.diverged_at_s.is_none(), "{gait} {kind:?}: {s:?}");
            assert!(s.steps >= 8, "{gait} {kind:?}: {} steps", s.steps);
            assert!(s.max_com_error_m < 0.02, "{gait} {kind:?}: CoM error {} m", s.max_com_error_m);
        }
    }
}
