//! Campaigns (thesis §3.3.2, §4.2.3): the shipped files, bad input, determinism whatever the
//! workers or the sharding, resuming a killed campaign, runs that fail, the q^TR check against
//! an independent fact (the nominal trajectory respects its contacts), the report and the Slurm
//! scripts.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use exo_run::campaign::{
    Axis, Campaign, Job, Manifest, Outcome, Run, RunRow, RunSettings, Shard, Summary, emit_slurm, merge, report,
    run_campaign, run_file,
};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("exo-campaign-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn quiet(_: exo_run::campaign::Progress) {}

fn smoke() -> Campaign {
    Campaign::load(&root().join("problems/campaigns/smoke.toml")).unwrap()
}

/// The summary without its two timing fields (the only ones that differ between runs).
fn timeless(mut s: Summary) -> Summary {
    s.wall_s = 0.0;
    s.runs_per_s = 0.0;
    s
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn shipped_campaigns_parse_and_plan_as_documented() {
    for (file, walks, profiles) in [("figure_4_7", 2, 1404), ("figure_3_16", 1, 1404), ("smoke", 2, 4)] {
        let c = Campaign::load(&root().join(format!("problems/campaigns/{file}.toml"))).unwrap();
        let plan = exo_run::campaign::plan_file(&c).unwrap();
        assert_eq!(plan.feasible.len(), profiles, "{file}");
        let count = |j: Job| plan.runs.iter().filter(|r| r.job == j).count();
        assert_eq!(count(Job::Tr) + count(Job::Op), walks * profiles, "{file}");
        assert_eq!(count(Job::QTr), profiles, "{file}");
        assert_eq!(plan.feasible.len() + plan.infeasible.len(), c.cells().len());
        // Indices are the plan's order.
        assert!(plan.runs.iter().enumerate().all(|(i, r)| r.index == i));
    }
    // About 2900 walks for Fig. 4.7, as in the thesis (2917).
    let c = Campaign::load(&root().join("problems/campaigns/figure_4_7.toml")).unwrap();
    assert_eq!((c.eta_bar.len(), c.delta_tau.len(), c.t_eta.len()), (19, 10, 19));
    assert_eq!(c.eta_bar[8], 1.0);
}

#[test]
fn infeasible_cells_are_exactly_the_profiles_that_cannot_reach_l_max() {
    // An independent count: a profile fits a 1 s flat-foot step iff its phase at the end of the
    // (smoothed) change is still short of the step's nominal duration, for every single-support
    // step (the start step included).
    let c = Campaign::load(&root().join("problems/campaigns/figure_3_16.toml")).unwrap();
    let plan = exo_run::campaign::plan_file(&c).unwrap();
    let art = exo_run::play::read_artifact(&c.artifact, None).unwrap();
    let pb = exo_run::playback::Playback::new(art, c.duration, "flatfoot").unwrap();
    let steps: Vec<f64> = pb
        .segments()
        .iter()
        .filter(|s| pb.artifact().domains[s.domain].contacts.len() == 1)
        .map(|s| s.duration)
        .collect();
    assert!(steps.len() >= 9);
    for cell in c.cells() {
        let exo_run::simulated_patient::SimulatedPatient::Velocity(v) = c.patient(&cell) else { unreachable!() };
        let over = cell.t_eta + cell.delta_tau + 3.0 * v.smoothing;
        let fits = steps.iter().all(|&d| v.phase(over)[0] < d);
        assert_eq!(plan.feasible.contains(&cell), fits, "{cell:?}");
        assert_eq!(plan.infeasible.contains(&cell), !fits, "{cell:?}");
    }
}

#[test]
fn bad_campaign_files_are_refused_naming_the_field() {
    let base = "name = \"x\"\nartifact = \"a.bin\"\ncontrollers = [\"tr\"]\n[profile]\neta_bar = [0.5]\ndelta_tau = [0.3]\nt_eta = [0.1]\n";
    let path = Path::new("/somewhere/c.toml");
    let c = Campaign::from_toml_str(base, path).unwrap();
    assert_eq!(c.artifact, Path::new("/somewhere/a.bin"));
    assert_eq!(c.duration, 10.0);
    for (text, needle) in [
        (base.replace("controllers = [\"tr\"]", "controllers = [\"mpc\"]"), "controllers"),
        (base.replace("controllers = [\"tr\"]", "controllers = []"), "controllers"),
        (base.replace("controllers = [\"tr\"]", "controllers = [\"tr\", \"tr\"]"), "twice"),
        (base.replace("eta_bar = [0.5]", "eta_bar = []"), "profile.eta_bar"),
        (base.replace("eta_bar = [0.5]", "eta_bar = [0.5, 0.4]"), "increase"),
        (base.replace("eta_bar = [0.5]", "eta_bar = [-0.5]"), "≥ 0"),
        (base.replace("t_eta = [0.1]", "t_eta = { from = 0.0, to = 1.0, step = 0.0 }"), "profile.t_eta"),
        (base.replace("t_eta = [0.1]", "t_eta = { from = 0.0, to = 1e9, step = 1e-3 }"), "more than"),
        (base.replace("t_eta = [0.1]", "t_eta = { from = 0.0, to = 1.0, count = 0 }"), "profile.t_eta"),
        (base.replace("name = \"x\"", "name = \"x\"\nduration = -1.0"), "duration"),
        (base.replace("name = \"x\"", "name = \"x\"\ncolour = 3"), "colour"),
        (format!("{base}smoothing_typo = 1\n"), "smoothing_typo"),
        (format!("{base}[perturbations]\npatient.mass_scale = -2.0\n"), "mass_scale"),
        (format!("{base}[perturbations]\nnoise.wind = 1.0\n"), "wind"),
        ("name = ".to_string(), "c.toml"),
    ] {
        let e = Campaign::from_toml_str(&text, path).unwrap_err().to_string();
        assert!(e.contains(needle) && e.contains("c.toml"), "`{needle}` not in: {e}");
    }
    // Ranges: by step (no accumulated round-off) and by count.
    let v = Axis::Step { from: 0.2, to: 2.0, step: 0.1 }.values("a").unwrap();
    assert_eq!(v.len(), 19);
    assert_eq!((v[0], v[8], v[18]), (0.2, 1.0, 2.0));
    assert_eq!(Axis::Count { from: 0.0, to: 1.0, count: 5 }.values("a").unwrap(), vec![0.0, 0.25, 0.5, 0.75, 1.0]);
    assert!("3/2".parse::<Shard>().is_err() && "x".parse::<Shard>().is_err() && "0/0".parse::<Shard>().is_err());
    assert_eq!("1/4".parse::<Shard>().unwrap(), Shard { index: 1, count: 4 });
}

fn fake_manifest(runs: usize) -> (Manifest, Vec<Run>) {
    let cell = exo_run::campaign::Cell { eta_bar: 0.5, delta_tau: 0.3, t_eta: 0.1 };
    let plan: Vec<Run> = (0..runs).map(|index| Run { index, job: Job::Tr, cell: Some(cell) }).collect();
    let manifest = Manifest {
        name: "fake".into(),
        campaign: "fake".into(),
        artifact_fnv64: "0".into(),
        robot_description_fnv64: None,
        controllers: vec![Job::Tr],
        eta_bar: vec![0.5],
        delta_tau: vec![0.3],
        t_eta: vec![0.1],
        runs,
        infeasible: vec![],
        shard: None,
    };
    (manifest, plan)
}

fn fake_row(run: &Run) -> RunRow {
    RunRow {
        run: run.index,
        job: run.job,
        eta_bar: run.cell.map(|c| c.eta_bar),
        delta_tau: run.cell.map(|c| c.delta_tau),
        t_eta: run.cell.map(|c| c.t_eta),
        outcome: if run.index.is_multiple_of(3) { Outcome::Fell } else { Outcome::Walked },
        fell_at_s: None,
        diverged_at_s: None,
        steps: Some(run.index),
        max_com_error_m: None,
        min_normal_force_n: None,
        cop_outside_sole_m: None,
        stopped: None,
        error: None,
    }
}

#[test]
fn a_run_that_panics_or_errors_is_recorded_and_the_campaign_goes_on() {
    let (manifest, plan) = fake_manifest(20);
    let dir = scratch("panics");
    let runner = |r: &Run| -> RunRow {
        match r.index {
            4 => panic!("the plant exploded at run 4"),
            7 => RunRow { outcome: Outcome::Error, error: Some("setup failed".into()), ..fake_row(r) },
            _ => fake_row(r),
        }
    };
    let settings = RunSettings { jobs: 3, shard: None, resume: false };
    let s = run_campaign(&dir, &manifest, &plan, &settings, &runner, &quiet, None).unwrap();
    assert!(s.complete && s.done_runs == 20);
    let tr = &s.controllers["tr"];
    assert_eq!((tr.runs, tr.errors, tr.fell), (20, 2, 7), "{tr:?}");
    let text = read(&dir.join("runs.jsonl"));
    let rows: Vec<RunRow> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert!(rows.iter().enumerate().all(|(i, r)| r.run == i), "sorted when complete");
    assert!(rows[4].error.as_deref().unwrap().contains("the plant exploded at run 4"), "{:?}", rows[4]);
    assert_eq!(rows[7].error.as_deref(), Some("setup failed"));
    // The directory is not reused without --resume, nor for another campaign.
    let e = run_campaign(&dir, &manifest, &plan, &settings, &runner, &quiet, None).unwrap_err().to_string();
    assert!(e.contains("--resume"), "{e}");
    let other = Manifest { campaign: "another".into(), ..manifest.clone() };
    let resume = RunSettings { resume: true, ..settings.clone() };
    let e = run_campaign(&dir, &other, &plan, &resume, &runner, &quiet, None).unwrap_err().to_string();
    assert!(e.contains("another campaign file"), "{e}");
    // Nor with another robot description (the same campaign file, its gains file edited).
    let other = Manifest { robot_description_fnv64: Some("1".into()), ..manifest.clone() };
    let e = run_campaign(&dir, &other, &plan, &resume, &runner, &quiet, None).unwrap_err().to_string();
    assert!(e.contains("another robot description"), "{e}");
    // Resuming a complete directory runs nothing and gives the same summary.
    let count = std::sync::atomic::AtomicUsize::new(0);
    let counting = |r: &Run| {
        count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        runner(r)
    };
    let again = run_campaign(&dir, &manifest, &plan, &resume, &counting, &quiet, None).unwrap();
    assert_eq!(count.into_inner(), 0);
    assert_eq!(timeless(again), timeless(s));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_campaign_resumes_to_the_same_results() {
    let (manifest, plan) = fake_manifest(30);
    let settings = RunSettings { jobs: 2, shard: None, resume: false };
    let whole = scratch("whole");
    let s = run_campaign(&whole, &manifest, &plan, &settings, &|r| fake_row(r), &quiet, None).unwrap();
    // A campaign stopped after some runs (the stop flag, as Ctrl-C), then killed while writing
    // a line: its file ends with a partial row.
    let killed = scratch("killed");
    let stop = AtomicBool::new(false);
    let stopping = |r: &Run| {
        if r.index == 11 {
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
        }
        fake_row(r)
    };
    let part = run_campaign(&killed, &manifest, &plan, &settings, &stopping, &quiet, Some(&stop)).unwrap();
    assert!(!part.complete && part.done_runs < 30, "{part:?}");
    let mut f = std::fs::OpenOptions::new().append(true).open(killed.join("runs.jsonl")).unwrap();
    std::io::Write::write_all(&mut f, b"{\"run\":29,\"job\":\"tr\",\"eta_b").unwrap();
    drop(f);
    let ran = std::sync::atomic::AtomicUsize::new(0);
    let counting = |r: &Run| {
        ran.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        fake_row(r)
    };
    let resumed =
        run_campaign(&killed, &manifest, &plan, &RunSettings { resume: true, ..settings }, &counting, &quiet, None)
            .unwrap();
    assert_eq!(ran.into_inner(), 30 - part.done_runs, "only the missing runs ran again");
    assert_eq!(timeless(resumed), timeless(s));
    assert_eq!(read(&killed.join("runs.jsonl")), read(&whole.join("runs.jsonl")));
    for d in [whole, killed] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn the_smoke_campaign_is_the_same_whatever_the_workers_or_the_shards() {
    // On the plant: one worker, two workers, and two shards merged give the same rows byte for
    // byte and the same summary; a shard killed half-way and resumed too.
    let c = smoke();
    let one = scratch("one");
    let s1 = run_file(&c, &one, &RunSettings { jobs: 1, shard: None, resume: false }, &quiet, None).unwrap();
    assert!(s1.complete && s1.done_runs == 13, "{s1:?}");
    assert_eq!(s1.infeasible_cells, 2);
    assert!(s1.controllers.values().all(|c| c.errors == 0), "{s1:?}");
    // The nominal-like profiles of the smoke file all walk 4 s with both strategies.
    assert_eq!(s1.controllers["tr"].fell + s1.controllers["op"].fell, 0, "{s1:?}");
    let two = scratch("two");
    let s2 = run_file(&c, &two, &RunSettings { jobs: 2, shard: None, resume: false }, &quiet, None).unwrap();
    assert_eq!(timeless(s2.clone()), timeless(s1.clone()));
    assert_eq!(read(&one.join("runs.jsonl")), read(&two.join("runs.jsonl")));
    let shards: Vec<PathBuf> = (0..2).map(|i| scratch(&format!("shard{i}"))).collect();
    for (i, d) in shards.iter().enumerate() {
        let shard = Some(Shard { index: i, count: 2 });
        let s = run_file(&c, d, &RunSettings { jobs: 1, shard, resume: false }, &quiet, None).unwrap();
        assert!(s.complete && s.planned_runs == if i == 0 { 7 } else { 6 }, "{s:?}");
    }
    // Merging one shard alone is incomplete; both make the whole campaign.
    let half = scratch("half");
    assert!(!merge(&shards[..1], &half).unwrap().complete);
    let merged = scratch("merged");
    let sm = merge(&shards, &merged).unwrap();
    assert_eq!(timeless(sm), timeless(s1.clone()));
    assert_eq!(read(&merged.join("runs.jsonl")), read(&one.join("runs.jsonl")));
    for f in ["report.md", "success_binned.png", "success_continuous.png", "q_tr_unilateral.png", "falls_t_eta.png"] {
        assert!(std::fs::metadata(merged.join(f)).unwrap().len() > 100, "{f}");
    }
    let md = read(&merged.join("report.md"));
    assert!(md.contains("**TR**: 0 of 4") && md.contains("**OP**: 0 of 4") && md.contains("2 infeasible"), "{md}");
    // The report is redrawn from the directory alone.
    std::fs::remove_file(merged.join("report.md")).unwrap();
    report(&merged).unwrap();
    assert_eq!(read(&merged.join("report.md")), md);
    // Shards of another campaign are not merged with these.
    let other = scratch("other");
    let mut c2 = smoke();
    c2.text.push_str("\n# changed\n");
    run_file(
        &c2,
        &other,
        &RunSettings { jobs: 2, shard: Some(Shard { index: 0, count: 4 }), resume: false },
        &quiet,
        None,
    )
    .unwrap();
    let e = merge(&[shards[0].clone(), other.clone()], &scratch("bad")).unwrap_err().to_string();
    assert!(e.contains("another campaign"), "{e}");
    for d in [one, two, half, merged, other].into_iter().chain(shards) {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn q_tr_respects_the_contact_at_the_nominal_pace_and_not_at_extreme_ones() {
    // Fig. 3.17's check against an independent fact: the artifact's own motion (η̄ = 1, whatever
    // Δτ and t_η) meets its contact constraints; a 5× speed-up or a crawl at 0.2 of the pace
    // early in the step needs a CoP outside the sole.
    let text = read(&root().join("problems/campaigns/smoke.toml"))
        .replace("controllers = [\"passive\", \"tr\", \"op\"]", "controllers = [\"passive\"]")
        .replace("eta_bar = [0.6, 1.4]", "eta_bar = [0.2, 1.0, 2.0]")
        .replace("t_eta = [0.1, 0.4, 0.9]", "t_eta = [0.0, 0.1]")
        .replace("delta_tau = [0.3]", "delta_tau = [0.1]");
    let c = Campaign::from_toml_str(&text, &root().join("problems/campaigns/q_tr.toml")).unwrap();
    let dir = scratch("qtr");
    let s = run_file(&c, &dir, &RunSettings { jobs: 2, shard: None, resume: false }, &quiet, None).unwrap();
    assert_eq!(s.q_tr_profiles, 6);
    let rows: Vec<RunRow> = read(&dir.join("runs.jsonl")).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    for r in rows.iter().filter(|r| r.job == Job::QTr) {
        if r.eta_bar == Some(1.0) {
            assert_eq!(r.outcome, Outcome::Walked, "{r:?}");
            assert!(r.min_normal_force_n.unwrap() > 100.0 && r.cop_outside_sole_m.unwrap() == 0.0, "{r:?}");
        }
    }
    assert!(
        rows.iter().any(|r| r.job == Job::QTr && r.eta_bar != Some(1.0) && r.outcome == Outcome::CopOutsideSole),
        "{rows:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn slurm_scripts_run_one_shard_per_array_task_then_merge() {
    let dir = scratch("slurm");
    let files =
        emit_slurm(&root().join("problems/campaigns/smoke.toml"), &dir, 3, Path::new(env!("CARGO_BIN_EXE_exo-run")), 2)
            .unwrap();
    assert_eq!(files.len(), 3);
    let array = read(&dir.join("array.sbatch"));
    assert!(array.contains("#SBATCH --array=0-2") && array.contains("--shard $SLURM_ARRAY_TASK_ID/3"), "{array}");
    assert!(array.contains("--jobs 2") && array.contains("#SBATCH --cpus-per-task=2") && array.contains("--resume"));
    let merge_job = read(&dir.join("merge.sbatch"));
    assert!(merge_job.contains("campaign merge") && merge_job.contains("shard-2") && !merge_job.contains("shard-3"));
    let submit = read(&dir.join("submit.sh"));
    assert!(submit.contains("--dependency=afterok:"), "{submit}");
    assert!(emit_slurm(&root().join("problems/campaigns/smoke.toml"), &dir, 0, Path::new("/bin/sh"), 1).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_command_line_runs_resumes_and_refuses() {
    let exe = env!("CARGO_BIN_EXE_exo-run");
    let dir = scratch("cli");
    let run = |args: &[&str]| std::process::Command::new(exe).args(args).current_dir(root()).output().unwrap();
    let o = run(&["campaign", "problems/campaigns/smoke.toml", "--dry-run"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("4 feasible, 2 infeasible"));
    let d = dir.to_str().unwrap();
    let o = run(&["campaign", "problems/campaigns/smoke.toml", "-o", d, "--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
    for k in ["controllers", "infeasible_cells", "wall_s", "runs_per_s"] {
        assert!(summary.get(k).is_some(), "{k}");
    }
    assert_eq!(summary["controllers"]["tr"]["runs"], 4);
    // Plain progress lines when not on a terminal.
    assert!(String::from_utf8_lossy(&o.stderr).contains("campaign: 13/13 runs"));
    let o = run(&["campaign", "problems/campaigns/smoke.toml", "-o", d]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--resume"));
    let o = run(&["campaign", "problems/campaigns/smoke.toml", "-o", d, "--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&["campaign", "report", d]);
    assert!(o.status.success());
    let o = run(&["campaign", "no/such.toml", "-o", d]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("no/such.toml"));
    let _ = std::fs::remove_dir_all(&dir);
}
