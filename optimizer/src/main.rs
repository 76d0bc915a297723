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
    /// Solve a walking problem from scratch and write its artifact.
    Generate {
        /// Problem description (TOML).
        problem: PathBuf,
        /// Output artifact (default generated/<problem name>.bin).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Start from the knots of an artifact of the same transcription.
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
        Command::Generate { problem, output, warm_start } => {
            let pb = exo_opt::problem::Problem::load(&problem)?;
            let start = match &warm_start {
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
            let output = output.unwrap_or_else(|| PathBuf::from("generated").join(format!("{}.bin", pb.spec.name)));
            if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
            }
            exo_opt::generate::build_artifact(&nlp, &g.solution.x, &g).write(&output)?;
            println!("wrote {}", output.display());
            Ok(())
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

fn main() -> ExitCode {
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
