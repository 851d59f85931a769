//! `dambreak`: a thin command line over the `dambreak-sph` solver and the
//! `dambreak-io` case files and outputs.

mod bench;
mod check;
mod flood;
mod front;
mod memory;
mod probes;
mod run;
mod scene;
mod terrain_cmd;
mod terrain_scene;

use clap::{Parser, Subcommand};
use dambreak_io::case::Case;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dambreak",
    version,
    about = "3D SPH dam-break floods (Prakash, Debroux & Cleary's scheme)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case file.
    Run {
        /// The case file (RON).
        case: PathBuf,
        /// Output directory. Default: runs/<case name>/.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Simulated time to stop at [s], instead of the case's run.end_time_s.
        #[arg(long)]
        until: Option<f64>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Override a case field: --set output.interval_s=0.05 (repeatable).
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
        /// No progress bar or final report.
        #[arg(long)]
        quiet: bool,
        /// Replace the outputs of an earlier run in the output directory.
        #[arg(long)]
        overwrite: bool,
        /// Run even if the memory estimate exceeds what the machine has.
        #[arg(long)]
        force: bool,
    },
    /// Continue a run from the newest checkpoint in its output directory
    /// (bit-identical to the run that was not stopped).
    Resume {
        /// The run's output directory (it holds checkpoints/).
        dir: PathBuf,
        /// Simulated time to stop at [s] (default: the stopped run's end).
        #[arg(long)]
        until: Option<f64>,
        /// Worker threads (default: all cores; any count gives the same result).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar or final report.
        #[arg(long)]
        quiet: bool,
        /// Run even if the memory estimate exceeds what the machine has.
        #[arg(long)]
        force: bool,
    },
    /// Load a case and print what it would run (particles, volumes, dt,
    /// memory and time estimates) as JSON, without running it.
    Check {
        /// The case file (RON).
        case: PathBuf,
        /// Override a case field (repeatable), as for `run`.
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
    /// Turn a DEM into boundary particles and print a summary of it.
    Terrain(terrain_cmd::TerrainArgs),
    /// Time the solver on a standard 3D dam break (no outputs): particle-steps/s,
    /// interactions/s, bytes per particle, threads and h/dx.
    Bench {
        /// Fluid particles in the water column (about; the lattice is fitted).
        #[arg(long, default_value_t = 100_000)]
        particles: usize,
        /// Steps timed, after the warm-up.
        #[arg(long, default_value_t = 50)]
        steps: u64,
        /// Untimed steps first (the first steps touch every page once).
        #[arg(long, default_value_t = 5)]
        warmup_steps: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// h / dx.
        #[arg(long, default_value_t = 1.3)]
        h_over_dx: f64,
        /// Print one JSON object on stdout instead of the text report.
        #[arg(long)]
        json: bool,
        /// Compare one thread with --threads (default all cores): two copies
        /// of the scene in their own pools, timed in alternating blocks of
        /// steps, so that the shared machine's changes of speed hit both
        /// alike. Reports the parallel efficiency and checks that the two
        /// copies end bit for bit the same (exit 1 if not).
        #[arg(long)]
        scaling: bool,
        /// With --scaling: steps per block.
        #[arg(long, default_value_t = 20, requires = "scaling")]
        block_steps: u64,
    },
}

/// `dambreak bench --scaling`: prints the report; exit 1 if the two
/// copies' states differ.
fn bench_scaling(
    opts: &bench::BenchOptions,
    threads: Option<usize>,
    block_steps: u64,
    json: bool,
) -> ExitCode {
    let threads = threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(2, std::num::NonZeroUsize::get)
    });
    match bench::scaling(opts, threads, block_steps) {
        Ok(report) => {
            if json {
                println!(
                    "{}",
                    serde_json::to_string(&report).expect("the report serialises")
                );
            } else {
                println!("{}", report.text());
            }
            if report.identical {
                ExitCode::SUCCESS
            } else {
                eprintln!(
                    "error: dambreak bench --scaling: the one-thread and the {threads}-thread copies ended in different states"
                );
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("error: dambreak bench --scaling: {e}");
            ExitCode::from(2)
        }
    }
}

/// Sizes the global thread pool; `None` leaves rayon's default (all cores).
fn set_threads(threads: Option<usize>) -> Result<(), ExitCode> {
    if let Some(n) = threads {
        if n == 0 {
            eprintln!("error: --threads 0: expected at least 1");
            return Err(ExitCode::from(2));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .expect("the pool is built once");
    }
    Ok(())
}

/// Runs `work` on a thread of the pool: the solver's parallel loops, some
/// thirty a step, are then started from inside the pool (the caller takes
/// part in them) instead of each being handed over to the pool and waited
/// for by a thread outside it, which cost two context switches per loop.
fn on_pool<R: Send>(work: impl FnOnce() -> R + Send) -> R {
    rayon::scope(|_| work())
}

/// Reads a case, applies `--set` overrides and checks it; prints the error.
/// Returns the case and the file's text.
fn load_case(case: &std::path::Path, set: &[String]) -> Result<(Case, String), ExitCode> {
    let fail = |e: dambreak_io::case::CaseError| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    };
    let text = std::fs::read_to_string(case).map_err(|source| {
        fail(dambreak_io::case::CaseError::Io {
            file: case.into(),
            source,
        })
    })?;
    Case::from_ron(&text, case)
        .and_then(|c| dambreak_io::overrides::apply(&c, set))
        .and_then(|c| c.validate(case).map(|_| c))
        .map(|c| (c, text))
        .map_err(fail)
}

/// `--until`: a simulated time > 0.
fn check_until(until: Option<f64>) -> Result<(), ExitCode> {
    match until {
        Some(u) if !(u.is_finite() && u > 0.0) => {
            eprintln!("error: --until {u}: expected a simulated time > 0 s");
            Err(ExitCode::from(2))
        }
        _ => Ok(()),
    }
}

/// The exit code for a run's outcome: 2 for bad input, 130 when a signal
/// stopped it, 1 for any other failure. `what` names the case or directory.
fn run_exit(result: Result<(), run::RunError>, what: &std::path::Path) -> ExitCode {
    use run::RunError;
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e @ RunError::Interrupted { .. }) => {
            eprintln!("{}: {e}", what.display());
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {}: {e}", what.display());
            // Reading a checkpoint to resume is input; failing to write one is not.
            let input = match &e {
                RunError::Input(_) => true,
                RunError::Checkpoint(c) => {
                    !matches!(c, dambreak_io::checkpoint::CheckpointError::Write(_))
                }
                _ => false,
            };
            ExitCode::from(if input { 2 } else { 1 })
        }
    }
}

fn main() -> ExitCode {
    memory::return_freed_memory();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            case,
            out,
            until,
            threads,
            set,
            quiet,
            overwrite,
            force,
        } => {
            if let Err(code) = set_threads(threads).and_then(|_| check_until(until)) {
                return code;
            }
            let (parsed, case_text) = match load_case(&case, &set) {
                Ok(c) => c,
                Err(code) => return code,
            };
            let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&parsed.name));
            let opts = run::RunOptions {
                case_file: case.clone(),
                case_text,
                set,
                out,
                until,
                quiet,
                overwrite,
                force,
            };
            run_exit(on_pool(|| run::run(&parsed, &opts)), &case)
        }
        Command::Resume {
            dir,
            until,
            threads,
            quiet,
            force,
        } => {
            if let Err(code) = set_threads(threads).and_then(|_| check_until(until)) {
                return code;
            }
            run_exit(on_pool(|| run::resume(&dir, until, quiet, force)), &dir)
        }
        Command::Check { case, set } => {
            let parsed = match load_case(&case, &set) {
                Ok((c, _)) => c,
                Err(code) => return code,
            };
            match check::run(&parsed, &case) {
                Ok(json) => {
                    println!("{json}");
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {}: {e}", case.display());
                    ExitCode::from(2)
                }
            }
        }
        Command::Terrain(args) => match terrain_cmd::run(&args) {
            Ok(()) => ExitCode::SUCCESS,
            Err((code, e)) => {
                eprintln!("error: {e}");
                ExitCode::from(code)
            }
        },
        Command::Bench {
            particles,
            steps,
            warmup_steps,
            threads,
            h_over_dx,
            json,
            scaling,
            block_steps,
        } => {
            let opts = bench::BenchOptions {
                particles,
                steps,
                warmup_steps,
                h_over_dx,
            };
            if scaling {
                return bench_scaling(&opts, threads, block_steps, json);
            }
            if let Err(code) = set_threads(threads) {
                return code;
            }
            match on_pool(|| bench::bench(&opts)) {
                Ok(report) if json => {
                    println!(
                        "{}",
                        serde_json::to_string(&report).expect("the report serialises")
                    );
                    ExitCode::SUCCESS
                }
                Ok(report) => {
                    println!("{}", report.text());
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: dambreak bench: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}
