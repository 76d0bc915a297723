//! `exo-opt`: builds patient-tailored models and generates gaits offline.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};

use exo_model::{BaseKind, load_urdf, patient};
use exo_opt::model_info::ModelInfo;

#[derive(Parser)]
#[command(
    name = "exo-opt",
    version,
    about = "Offline gait generation for self-balanced lower-limb exoskeletons (direct collocation + Ipopt)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build the patient-tailored model (`model PATIENT.toml -o DIR`) or
    /// inspect a URDF (`model info URDF`).
    Model(ModelArgs),
    /// Solve a walking problem and write its artifact.
    Generate {
        /// Problem description (TOML).
        problem: PathBuf,
        /// Output artifact (default generated/<problem name>.bin, or
        /// generated/<problem name>-<patient name>.bin with --patient).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Start from an artifact: its knots when it has the same transcription,
        /// else its domains resampled by name (e.g. the flat-foot gait for the
        /// foot-rolling problem). With --patient it may be another patient's gait.
        #[arg(long)]
        warm_start: Option<PathBuf>,
        /// Solve for this patient (e.g. problems/atalante/patient_short.toml):
        /// the patient-tailored model is built as `exo-opt model` builds it,
        /// replaces the problem's model, and is embedded in the artifact.
        #[arg(long)]
        patient: Option<PathBuf>,
    },
    /// Solve a walking problem RUNS times (from scratch, or from
    /// --warm-start), without writing an artifact, and print the solve time,
    /// the iteration count and where the time goes per iteration (Ipopt
    /// itself, our evaluations); --json also gives the median run's
    /// `median_s`, `status`, `iterations`, `ipopt_s_per_iter`,
    /// `eval_s_per_iter` and `eval_share` at the top level.
    Bench {
        /// Problem description (TOML).
        problem: PathBuf,
        /// Number of solves from scratch (the figures of each, then the median).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Solve for this patient, as `generate --patient`.
        #[arg(long)]
        patient: Option<PathBuf>,
        /// Start every run from this artifact, as `generate --warm-start`.
        #[arg(long)]
        warm_start: Option<PathBuf>,
    },
    /// Re-verify an artifact without the solver.
    Check {
        artifact: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Export an artifact as CSV tables.
    Export {
        artifact: PathBuf,
        #[arg(long)]
        csv: PathBuf,
    },
    /// Plot an artifact as PNG figures.
    Plot {
        artifact: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
    },
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct ModelArgs {
    #[command(subcommand)]
    info: Option<ModelCommand>,
    /// Patient description (TOML), e.g. problems/atalante/patient.toml.
    #[arg(required = true)]
    patient: Option<PathBuf>,
    /// Directory the two URDFs are written to.
    #[arg(short, long, required = true)]
    output: Option<PathBuf>,
}

#[derive(Subcommand)]
enum ModelCommand {
    /// Degrees of freedom, joints, bodies, mass, CoM and foot frames of a URDF.
    Info {
        /// URDF with a floating base.
        urdf: PathBuf,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Model(ModelArgs { info: Some(ModelCommand::Info { urdf, json }), .. }) => {
            let model = load_urdf(&urdf, BaseKind::Floating)?;
            let info = ModelInfo::new(&model, &urdf.display().to_string());
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print!("{}", info.to_text());
            }
            Ok(())
        }
        Command::Model(ModelArgs { info: None, patient, output }) => {
            let (patient, output) = (patient.context("missing PATIENT")?, output.context("missing -o DIR")?);
            let (spec, exo) = patient::load_patient(&patient)?;
            let built = patient::build_urdfs(&spec, &exo)?;
            std::fs::create_dir_all(&output).with_context(|| format!("cannot create {}", output.display()))?;
            for path in patient::write_urdfs(&built, &output)? {
                println!("wrote {}", path.display());
            }
            Ok(())
        }
        Command::Generate { problem, output, warm_start, patient } => {
            let (pb, patient_name) = match &patient {
                None => (exo_opt::problem::Problem::load(&problem)?, None),
                Some(file) => {
                    let (pb, name) = exo_opt::problem::Problem::for_patient(&problem, file)?;
                    eprintln!(
                        "exo-opt: solving for patient {name} ({:.1} kg with the exoskeleton), built from {}",
                        pb.model.mass,
                        file.display()
                    );
                    (pb, Some(name))
                }
            };
            // Another patient's gait is a valid start for this one: only its own model is checked.
            let start = match &warm_start {
                Some(path) if patient.is_some() => Some(exo_model::artifact::Artifact::read(path)?),
                Some(path) => Some(exo_model::artifact::Artifact::read_for_model(path, pb.urdf_text.as_bytes())?),
                None => None,
            };
            let (g, nlp) = exo_opt::generate::solve(&pb, start.as_ref(), false).with_context(|| {
                warm_start.as_ref().map_or(String::new(), |p| format!("warm start {}", p.display()))
            })?;
            eprintln!(
                "exo-opt: {} after {} iterations in {:.1} s (Ipopt {:.1} s), objective {:.6e}, max violation {:.2e}",
                g.solution.status,
                g.solution.info.iterations,
                g.wall_time_s,
                g.solution.info.ipopt_time().as_secs_f64(),
                g.solution.objective,
                g.max_violation
            );
            let ev = &g.solution.info.evals;
            eprintln!(
                "  time in evaluations: f {:.2} s, grad {:.2} s, g {:.2} s ({} calls), jac {:.2} s ({} calls), \
                 hess {:.2} s ({} calls)",
                ev.f.time.as_secs_f64(),
                ev.grad.time.as_secs_f64(),
                ev.g.time.as_secs_f64(),
                ev.g.calls,
                ev.jac.time.as_secs_f64(),
                ev.jac.calls,
                ev.hess.time.as_secs_f64(),
                ev.hess.calls
            );
            let iters = g.solution.info.iterations.max(1) as f64;
            eprintln!(
                "  per iteration: {:.1} ms in Ipopt, {:.1} ms in our evaluations",
                1e3 * g.solution.info.ipopt_time().as_secs_f64() / iters,
                1e3 * ev.eval_time().as_secs_f64() / iters
            );
            for (f, v) in &g.violations {
                eprintln!("  {:<28} {:.2e}", f.name(), v);
            }
            anyhow::ensure!(
                g.solution.status.is_success(),
                "{}: Ipopt did not converge ({}); no artifact written",
                problem.display(),
                g.solution.status
            );
            let output = output.unwrap_or_else(|| {
                let name = match &patient_name {
                    Some(p) => format!("{}-{p}.bin", pb.spec.name),
                    None => format!("{}.bin", pb.spec.name),
                };
                PathBuf::from("generated").join(name)
            });
            if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
            }
            exo_opt::generate::build_artifact(&nlp, &g.solution.x, &g).write(&output)?;
            println!("wrote {}", output.display());
            Ok(())
        }
        Command::Bench { problem, runs, json, patient, warm_start } => {
            bench(&problem, runs.max(1), json, patient.as_deref(), warm_start.as_deref())
        }
        Command::Check { artifact, json } => {
            let feasible = exo_opt::check::run_check(&artifact, json)?;
            anyhow::ensure!(feasible, "{}: constraint violations above tolerance", artifact.display());
            Ok(())
        }
        Command::Export { artifact, csv } => {
            let art = exo_model::artifact::Artifact::read(&artifact)?;
            for path in exo_opt::export::export_csv(&art, &csv)? {
                println!("wrote {}", path.display());
            }
            Ok(())
        }
        Command::Plot { artifact, output } => {
            let art = exo_model::artifact::Artifact::read(&artifact)?;
            for path in exo_opt::plot::plot_artifact(&art, &output)? {
                println!("wrote {}", path.display());
            }
            Ok(())
        }
    }
}

/// `exo-opt bench`: solves from scratch, quietly, and reports.
fn bench(
    problem: &std::path::Path,
    runs: usize,
    json: bool,
    patient: Option<&std::path::Path>,
    warm_start: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let pb = match patient {
        Some(file) => exo_opt::problem::Problem::for_patient(problem, file)?.0,
        None => exo_opt::problem::Problem::load(problem)?,
    };
    let start = match warm_start {
        Some(path) => Some(exo_model::artifact::Artifact::read(path)?),
        None => None,
    };
    let mut rows = Vec::new();
    let mut size = None;
    for run in 0..runs {
        let (g, _) = exo_opt::generate::solve(&pb, start.as_ref(), true)?;
        anyhow::ensure!(
            g.solution.status.is_success(),
            "{}: run {}: Ipopt did not converge ({})",
            problem.display(),
            run + 1,
            g.solution.status
        );
        let info = &g.solution.info;
        let ev = &info.evals;
        let it = info.iterations.max(1) as f64;
        let row = serde_json::json!({
            "status": g.solution.status.ipopt_name(),
            "wall_s": g.wall_time_s,
            "iterations": info.iterations,
            "objective": g.solution.objective,
            "ipopt_s": info.ipopt_time().as_secs_f64(),
            "eval_s": ev.eval_time().as_secs_f64(),
            "per_iteration_ms": {
                "ipopt": 1e3 * info.ipopt_time().as_secs_f64() / it,
                "evaluations": 1e3 * ev.eval_time().as_secs_f64() / it,
                "constraints": 1e3 * ev.g.time.as_secs_f64() / it,
                "jacobian": 1e3 * ev.jac.time.as_secs_f64() / it,
                "hessian": 1e3 * ev.hess.time.as_secs_f64() / it,
            },
        });
        if !json {
            println!(
                "run {}: {:.1} s, {} iterations, per iteration {:.1} ms in Ipopt and {:.1} ms in our evaluations \
                 (constraints {:.1}, Jacobian {:.1}, Hessian {:.1})",
                run + 1,
                g.wall_time_s,
                info.iterations,
                row["per_iteration_ms"]["ipopt"].as_f64().unwrap_or(0.0),
                row["per_iteration_ms"]["evaluations"].as_f64().unwrap_or(0.0),
                row["per_iteration_ms"]["constraints"].as_f64().unwrap_or(0.0),
                row["per_iteration_ms"]["jacobian"].as_f64().unwrap_or(0.0),
                row["per_iteration_ms"]["hessian"].as_f64().unwrap_or(0.0),
            );
        }
        size = Some(g.size);
        rows.push(row);
    }
    let size = size.expect("at least one run");
    let mut walls: Vec<f64> = rows.iter().filter_map(|r| r["wall_s"].as_f64()).collect();
    walls.sort_by(f64::total_cmp);
    let median = walls[walls.len() / 2];
    if json {
        // The run of the median wall time, its figures at the top level.
        let mid = rows.iter().find(|r| r["wall_s"].as_f64() == Some(median)).expect("the median is a run's");
        let per_it = |key: &str| mid["per_iteration_ms"][key].as_f64().unwrap_or(0.0) / 1e3;
        let out = serde_json::json!({
            "problem": pb.spec.name,
            "model": pb.model.name,
            "warm_start": warm_start.map(|p| p.display().to_string()),
            "median_s": median,
            "status": mid["status"],
            "iterations": mid["iterations"],
            "ipopt_s_per_iter": per_it("ipopt"),
            "eval_s_per_iter": per_it("evaluations"),
            "eval_share": mid["eval_s"].as_f64().unwrap_or(0.0) / median.max(1e-12),
            "variables": size.variables,
            "constraints": size.constraints,
            "jacobian_nnz": size.jacobian_nnz,
            "hessian_nnz": size.hessian_nnz,
            "points": size.points,
            "threads": std::thread::available_parallelism().map_or(1, |n| n.get()),
            "median_wall_s": median,
            "runs": rows,
        });
        println!("{out}");
    } else {
        println!(
            "{}: {} variables, {} constraints, {} Jacobian and {} Hessian nonzeros, {} points",
            pb.spec.name,
            size.variables,
            size.constraints,
            size.jacobian_nnz,
            size.hessian_nnz.map_or("no (limited-memory)".to_owned(), |n| n.to_string()),
            size.points
        );
        println!(
            "solve from scratch: median {median:.1} s over {runs} runs (min {:.1} s, max {:.1} s)",
            walls[0],
            walls[walls.len() - 1]
        );
    }
    Ok(())
}

/// Keeps the memory Ipopt and MUMPS free for the next iteration instead of returning it to the
/// system. MUMPS allocates its factorization workspace (tens of MB on the committed gaits) at
/// every iteration; glibc serves blocks that large with fresh `mmap` pages by default, which the
/// kernel faults in and zeroes again each time: 269 000 page faults in a flat-foot solve, against
/// 13 000 with these settings, and 7 % less time in Ipopt per iteration (docs/ipopt.md, "Memory").
/// Process-wide, so set here, in the binary, and not by the library.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        use std::ffi::c_int;
        unsafe extern "C" {
            fn mallopt(param: c_int, value: c_int) -> c_int;
        }
        // glibc's malloc.h: M_TRIM_THRESHOLD and M_MMAP_MAX. No block is served by `mmap` (MUMPS's
        // are larger than the 32 MiB glibc accepts as an mmap threshold), and the heap's freed
        // top is kept.
        const M_TRIM_THRESHOLD: c_int = -1;
        const M_MMAP_MAX: c_int = -4;
        // SAFETY: mallopt only changes the allocator's parameters; called before any thread.
        unsafe {
            mallopt(M_MMAP_MAX, 0);
            mallopt(M_TRIM_THRESHOLD, c_int::MAX);
        }
    }
}

fn main() -> ExitCode {
    keep_freed_memory();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("exo-opt: error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, skipping a cause its parent already quotes.
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !out.contains(&c) {
            out = format!("{out}: {c}");
        }
    }
    out
}
