//! `dambreak run`: the driver loop around
//! [`Simulation::step`](dambreak_sph::Simulation::step), with frames, the
//! front probe, progress, and the summary.

use crate::front::FrontTracker;
use crate::scene;
use dambreak_diagnostics::FluidSample;
use dambreak_diagnostics::probes::Probes;
use dambreak_io::atomic::{OutputError, write_text};
use dambreak_io::case::{Case, Format};
use dambreak_io::checkpoint::{self, CheckpointError};
use dambreak_io::frames::{self, Frame, FrameIndex};
use dambreak_sph::{EnergyBudget, FluidParticles, SimulationState, SphError, StageTimes, Vec3};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of one run from the command line.
pub struct RunOptions {
    /// The case file (locates the data bundle).
    pub case_file: PathBuf,
    /// The case file's text and the `--set` overrides, as read: a checkpoint
    /// keeps them, so that `resume` rebuilds the same case even if the file
    /// has changed since.
    pub case_text: String,
    pub set: Vec<String>,
    pub out: PathBuf,
    pub until: Option<f64>,
    pub quiet: bool,
    pub overwrite: bool,
    /// Run even if the memory estimate exceeds what the machine has.
    pub force: bool,
}

/// Why a run did not finish normally.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad input (case, scene, output directory): exit code 2.
    #[error("{0}")]
    Input(String),
    /// Writing outputs failed: exit code 1.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// Writing the H5Part file failed: exit code 1.
    #[cfg(feature = "hdf5")]
    #[error(transparent)]
    H5Part(dambreak_io::h5part::H5PartError),
    /// Writing the flood diagnostics failed: exit code 1.
    #[error(transparent)]
    Diagnostics(dambreak_diagnostics::DiagnosticsError),
    /// The solver went unstable: exit code 1 (summary and frames are written).
    #[error("{0}")]
    Unstable(SphError),
    /// SIGINT or SIGTERM stopped the run between two steps: exit code 130
    /// (the outputs so far, a frame of the state reached and the summary,
    /// with status "interrupted", are written).
    #[error(
        "interrupted at t = {time:.6} s after step {step}: the outputs so far, summary.json and a checkpoint are written; `dambreak resume {}` continues the run", out.display()
    )]
    Interrupted { time: f64, step: u64, out: PathBuf },
    /// Writing or reading a checkpoint failed: exit code 1 when writing, 2 when
    /// the checkpoint to resume is missing or damaged.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
}

/// How to rebuild the run a checkpoint belongs to.
#[derive(Serialize, Deserialize)]
struct Recipe {
    dambreak_version: String,
    /// Absolute, so that the data bundle is found from anywhere.
    case_file: PathBuf,
    case_text: String,
    set: Vec<String>,
    until: Option<f64>,
}

/// The driver loop's own state, saved in checkpoints.
#[derive(Clone, Serialize, Deserialize)]
struct Progress {
    frame_no: usize,
    next_frame: f64,
    next_checkpoint: f64,
    inside_walls_max: usize,
    max_rho: f64,
    energy_initial: f64,
    budget_initial: EnergyBudget,
}

/// A checkpoint as written: borrowed from the running driver. Its fields
/// and their order are those of [`SavedRun`].
#[derive(Serialize)]
struct CheckpointOut<'a> {
    recipe: &'a Recipe,
    progress: &'a Progress,
    sim: SimulationState<'a>,
    front: Option<&'a FrontTracker>,
    probes: Option<&'a Probes>,
    flood: Option<&'a dambreak_diagnostics::Record>,
    frames: &'a FrameIndex,
    h5part_steps: usize,
}

/// A checkpoint as read back.
#[derive(Deserialize)]
struct SavedRun {
    recipe: Recipe,
    progress: Progress,
    sim: SimulationState<'static>,
    front: Option<FrontTracker>,
    probes: Option<Probes>,
    flood: Option<dambreak_diagnostics::Record>,
    frames: FrameIndex,
    h5part_steps: usize,
}

/// Where a resumed run started.
#[derive(Serialize)]
struct ResumedFrom {
    checkpoint: PathBuf,
    step: u64,
    time_s: f64,
}

/// Set by SIGINT or SIGTERM; the run loop stops at the next step boundary.
/// A second signal while the first is pending ends the process at once.
fn stop_on_signals() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // Order matters: the conditional shutdown checks the flag before it is set.
        let registered =
            signal_hook::flag::register_conditional_shutdown(signal, 130, flag.clone())
                .and_then(|_| signal_hook::flag::register(signal, flag.clone()));
        if let Err(e) = registered {
            tracing::warn!(
                "cannot handle signal {signal}: {e}; an interrupt will lose the summary"
            );
        }
    }
    flag
}

/// Wall time per stage \[s\], as `summary.json` and `dambreak bench` report it.
#[derive(Debug, Serialize)]
pub struct StageSeconds {
    pub neighbour_grid: f64,
    pub wall_density: f64,
    pub fluid_rates: f64,
    pub integrate: f64,
    pub diagnostics: f64,
    pub output: f64,
}

impl StageSeconds {
    /// The solver's stage times, with the driver's own diagnostics and output time.
    pub fn new(
        t: &StageTimes,
        driver_diagnostics: std::time::Duration,
        output: std::time::Duration,
    ) -> Self {
        Self {
            neighbour_grid: t.neighbour_grid.as_secs_f64(),
            wall_density: t.wall_density.as_secs_f64(),
            fluid_rates: t.fluid_rates.as_secs_f64(),
            integrate: t.integrate.as_secs_f64(),
            diagnostics: (t.diagnostics + driver_diagnostics).as_secs_f64(),
            output: output.as_secs_f64(),
        }
    }
}

#[derive(Serialize)]
struct Summary<'a> {
    case: &'a str,
    description: &'a str,
    status: String,
    preset: dambreak_io::case::Preset,
    scheme: &'a dambreak_sph::SchemeParams,
    spacing_m: f64,
    h_over_dx: f64,
    /// c_s at the end (raised during the run where it follows the flow).
    sound_speed_m_s: f64,
    /// c_s as the case set it.
    sound_speed_initial_m_s: f64,
    drop_height_m: f64,
    fluid_particles: usize,
    fluid_particles_final: usize,
    boundary_particles: usize,
    /// Boundary particles with fluid within reach, on average per step.
    boundary_particles_active_mean: f64,
    threads: usize,
    steps: u64,
    sim_time_s: f64,
    wall_time_s: f64,
    step_wall_time_s: f64,
    particle_steps_per_s: f64,
    interactions: u64,
    interactions_per_s: f64,
    interactions_per_particle_step: f64,
    stage_seconds: StageSeconds,
    mass_initial_kg: f64,
    mass_final_kg: f64,
    mass_outflow_kg: f64,
    mass_sink_kg: f64,
    /// (now + outflow + sink - initial) / initial.
    mass_balance_relative_error: f64,
    particles_outflow: u64,
    particles_sink: u64,
    particles_inside_walls_max: usize,
    /// Fluid particles at the end with another within a quarter spacing:
    /// clumps of the tensile instability (`dambreak_diagnostics::clumps`).
    fluid_particles_clumped_final: usize,
    max_speed_final_m_s: f64,
    /// Kinetic + potential energy of the fluid in the domain \[J\] (potential
    /// from the solver frame's origin); the drop from initial to final is
    /// what viscosity, the walls and the outflow took.
    energy_initial_j: f64,
    energy_final_j: f64,
    kinetic_energy_final_j: f64,
    /// Elastic (compressional) energy sum m e(rho) of fluid and walls \[J\].
    energy_elastic_initial_j: f64,
    energy_elastic_final_j: f64,
    /// Dissipated by the viscous term over the run (physical + artificial) \[J\].
    energy_dissipated_j: f64,
    /// The artificial viscosity's part of it \[J\].
    energy_dissipated_artificial_j: f64,
    /// Taken by density diffusion over the run (either sign) \[J\].
    energy_density_diffusion_j: f64,
    /// Kinetic + potential + elastic energy of the fluid that left (outflow, sink) \[J\].
    energy_removed_j: f64,
    /// Kinetic + potential + elastic + dissipated + diffusion + removed \[J\].
    energy_budget_initial_j: f64,
    energy_budget_final_j: f64,
    /// (budget final - initial) / (m g H), H the drop height.
    energy_budget_drift: f64,
    /// Largest fluid pressure at the end of any step \[Pa\].
    max_pressure_pa: f64,
    frames: usize,
    front_final_m: Option<f64>,
    /// Each probe's largest value over the run (Pa or m), by name.
    #[serde(skip_serializing_if = "Option::is_none")]
    probe_maxima: Option<Vec<(String, f64)>>,
    /// Peak resident memory of the process \[bytes\] (Linux; null elsewhere).
    peak_rss_bytes: Option<u64>,
    /// Map coordinates = solver coordinates + this; frames are written in map coordinates.
    local_origin: [f64; 3],
    terrain: Option<crate::terrain_scene::TerrainReport>,
    /// Flood maps, front, gauges and the comparison with observations.
    diagnostics: Option<dambreak_diagnostics::DiagnosticsSummary>,
    /// Why the run ended: "end_time", "max_steps", "front_reached_path_end", "unstable" or "interrupted".
    stopped_by: &'static str,
    /// The newest checkpoint written, if any.
    checkpoint_last: Option<PathBuf>,
    /// Set when this process resumed the run from a checkpoint; then the
    /// wall times and rates cover only what it ran.
    resumed_from: Option<ResumedFrom>,
}

/// VmHWM from /proc/self/status.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuses to mix two runs in one directory unless `overwrite`.
fn prepare_output_dir(out: &Path, overwrite: bool) -> Result<(), RunError> {
    let previous = out.join("summary.json").exists() || out.join("frames").exists();
    if previous && !overwrite {
        let resumable = !checkpoint::list(&out.join("checkpoints")).is_empty();
        return Err(RunError::Input(format!(
            "{}: holds the output of another run; pass --overwrite to replace it{} or --out for another directory",
            out.display(),
            if resumable {
                format!(
                    ", `dambreak resume {}` to continue it from its checkpoint,",
                    out.display()
                )
            } else {
                String::new()
            }
        )));
    }
    if previous {
        for stale in [
            "frames",
            "summary.json",
            "front.csv",
            "maps",
            "plots",
            "gauges.csv",
            "gauges_summary.csv",
            "comparison.csv",
            "particles.h5part",
            "probes.csv",
        ] {
            let p = out.join(stale);
            let r = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
            if let Err(e) = r {
                if e.kind() != std::io::ErrorKind::NotFound {
                    return Err(RunError::Input(format!(
                        "{}: cannot remove: {e}",
                        p.display()
                    )));
                }
            }
        }
    }
    std::fs::create_dir_all(out.join("frames")).map_err(|e| {
        RunError::Input(format!(
            "{}: cannot create the output directory: {e}",
            out.display()
        ))
    })?;
    // A read-only or full file system is found now, not after hours of run.
    let probe = out.join(".dambreak-write-check");
    let written = std::fs::File::create(&probe).and_then(|mut f| {
        use std::io::Write;
        f.write_all(&[0u8; 4096])?;
        f.sync_all()
    });
    let _ = std::fs::remove_file(&probe);
    written.map_err(|e| {
        RunError::Input(format!(
            "{}: cannot write into the output directory: {e}",
            out.display()
        ))
    })
}

/// Positions in map coordinates.
fn on_map(pos: &[Vec3], offset: &Vec3) -> Vec<Vec3> {
    pos.iter().map(|p| p + offset).collect()
}

/// Where frames go: one file per frame (vtu, csv), the run's one H5Part
/// file, and `frames/index.csv`.
struct FrameWriter {
    dir: PathBuf,
    formats: Vec<Format>,
    index: FrameIndex,
    #[cfg(feature = "hdf5")]
    h5part: Option<dambreak_io::h5part::H5PartWriter>,
}

impl FrameWriter {
    /// Refuses, before anything is written, a format this build lacks.
    fn check(formats: &[Format]) -> Result<(), RunError> {
        if cfg!(not(feature = "hdf5")) && formats.contains(&Format::H5part) {
            return Err(RunError::Input(
                "output.format = [h5part]: this build has no HDF5 output; rebuild with `--features hdf5` (needs libhdf5, e.g. apt-get install libhdf5-dev), or use vtu/csv".into(),
            ));
        }
        Ok(())
    }

    fn new(out: &Path, formats: &[Format]) -> Result<Self, RunError> {
        Self::check(formats)?;
        #[cfg(feature = "hdf5")]
        let wants_h5 = formats.contains(&Format::H5part);
        Ok(Self {
            dir: out.join("frames"),
            formats: formats.to_vec(),
            index: FrameIndex::default(),
            #[cfg(feature = "hdf5")]
            h5part: if wants_h5 {
                Some(
                    dambreak_io::h5part::H5PartWriter::create(&out.join("particles.h5part"))
                        .map_err(RunError::H5Part)?,
                )
            } else {
                None
            },
        })
    }

    /// Continues the frames of a checkpointed run: `index` as saved, and the
    /// H5Part file cut back to its first `h5part_steps` steps.
    fn resume(
        out: &Path,
        formats: &[Format],
        index: FrameIndex,
        h5part_steps: usize,
    ) -> Result<Self, RunError> {
        Self::check(formats)?;
        let _ = h5part_steps;
        Ok(Self {
            dir: out.join("frames"),
            formats: formats.to_vec(),
            index,
            #[cfg(feature = "hdf5")]
            h5part: if formats.contains(&Format::H5part) {
                Some(
                    dambreak_io::h5part::H5PartWriter::reopen(
                        &out.join("particles.h5part"),
                        h5part_steps,
                    )
                    .map_err(RunError::H5Part)?,
                )
            } else {
                None
            },
        })
    }

    /// Steps in the H5Part file so far (0 without one).
    fn h5part_steps(&self) -> usize {
        #[cfg(feature = "hdf5")]
        if let Some(h) = &self.h5part {
            return h.steps();
        }
        0
    }

    fn write(&mut self, n: usize, frame: &Frame<'_>) -> Result<(), RunError> {
        for f in &self.formats {
            let path = match f {
                Format::Vtu => frames::frame_path(&self.dir, n, "vtu"),
                Format::Csv => frames::frame_path(&self.dir, n, "csv"),
                Format::H5part => {
                    #[cfg(feature = "hdf5")]
                    if let Some(h) = self.h5part.as_mut() {
                        h.write_step(frame).map_err(RunError::H5Part)?;
                    }
                    continue;
                }
            };
            match f {
                Format::Vtu => frames::write_vtu(&path, frame)?,
                _ => frames::write_csv(&path, frame)?,
            }
            self.index.push(n, frame.time, &path);
        }
        Ok(self.index.write(&self.dir.join("index.csv"))?)
    }

    /// Closes the H5Part file (renamed into place only now).
    fn finish(self) -> Result<(), RunError> {
        #[cfg(feature = "hdf5")]
        if let Some(h) = self.h5part {
            h.finish().map_err(RunError::H5Part)?;
        }
        Ok(())
    }
}

fn write_frame(
    out: &mut FrameWriter,
    n: usize,
    time: f64,
    fluid: &FluidParticles,
    pressure: &[f64],
    offset: &Vec3,
) -> Result<(), RunError> {
    let (pos, rho) = (on_map(&fluid.pos, offset), fluid.densities());
    let frame = Frame {
        time,
        id: &fluid.id,
        pos: &pos,
        vel: &fluid.vel,
        rho: &rho,
        pressure,
    };
    out.write(n, &frame)
}

/// Runs `case` from its start.
pub fn run(case: &Case, opts: &RunOptions) -> Result<(), RunError> {
    drive(case, opts, None)
}

/// Continues the run in `dir` from its newest whole checkpoint, to `until`
/// (default: where that run was going). The frames, front, probes and maps
/// are bit for bit those of the uninterrupted run.
pub fn resume(dir: &Path, until: Option<f64>, quiet: bool, force: bool) -> Result<(), RunError> {
    let latest = checkpoint::read_latest::<SavedRun>(&dir.join("checkpoints"))?;
    for e in &latest.skipped {
        tracing::warn!("{e}; using an older checkpoint");
    }
    let recipe = &latest.value.recipe;
    let case = Case::from_ron(&recipe.case_text, &recipe.case_file)
        .and_then(|c| dambreak_io::overrides::apply(&c, &recipe.set))
        .and_then(|c| c.validate(&recipe.case_file).map(|_| c))
        .map_err(|e| RunError::Input(format!("{}: {e}", latest.path.display())))?;
    if recipe.dambreak_version != env!("CARGO_PKG_VERSION") {
        tracing::warn!(
            "{}: written by dambreak {}, resumed by {}",
            latest.path.display(),
            recipe.dambreak_version,
            env!("CARGO_PKG_VERSION")
        );
    }
    let opts = RunOptions {
        case_file: recipe.case_file.clone(),
        case_text: recipe.case_text.clone(),
        set: recipe.set.clone(),
        out: dir.to_path_buf(),
        until: until.or(recipe.until),
        quiet,
        overwrite: false,
        force,
    };
    if !quiet {
        eprintln!(
            "{}: resuming from {} (step {}, t = {} s)",
            case.name,
            latest.path.display(),
            latest.value.sim.steps(),
            latest.value.sim.time()
        );
    }
    drive(&case, &opts, Some((latest.path, latest.value)))
}

/// Deletes the frames numbered `first` and later (written after the
/// checkpoint a run resumes from; it writes them again).
fn remove_frames_from(dir: &Path, first: usize) {
    let later = |name: &str| {
        let number = name
            .strip_prefix("frame_")
            .or_else(|| name.strip_prefix("speed_"))
            .and_then(|rest| rest.split('.').next())
            .and_then(|n| n.parse::<usize>().ok());
        number.is_some_and(|n| n >= first) || name == "failed_step.vtu"
    };
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        if entry.file_name().to_str().is_some_and(later) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

fn drive(
    case: &Case,
    opts: &RunOptions,
    resume: Option<(PathBuf, SavedRun)>,
) -> Result<(), RunError> {
    let started = Instant::now();
    FrameWriter::check(&case.output.format)?;
    // Refused before anything is allocated where the counts are known up
    // front (tanks), else once the scene is built, before the solver's arrays.
    let fits = |(fluid, boundary)| {
        crate::memory::check_fits(fluid, boundary, opts.force).map_err(RunError::Input)
    };
    if let Some(counts) = scene::counts_before_build(case).map_err(RunError::Input)? {
        fits(counts)?;
    }
    let built = scene::build(case, &opts.case_file).map_err(RunError::Input)?;
    fits((built.fluid.len(), built.boundary.len()))?;
    let (spacing, drop_height, front_origin, offset) = (
        built.spacing,
        built.drop_height,
        built.front_origin_x,
        built.offset,
    );
    let terrain_report = built.terrain.clone();
    let flood = crate::flood::build(case, built.ground.as_ref(), spacing, &opts.case_file)
        .map_err(RunError::Input)?;
    let (mut flood, stop_at_path_end) = match flood {
        Some((d, stop)) => (Some(d), stop),
        None => (None, false),
    };
    // Shown by the default log filter (warn) unless RUST_LOG silences it.
    for w in terrain_report.iter().flat_map(|t| t.warnings()) {
        tracing::warn!("{w}");
    }
    for w in crate::scene::scheme_warnings(case) {
        tracing::warn!("{w}");
    }
    let fluid_particles = built.fluid.len();
    let boundary_particles = built.boundary.len();
    let mut sim = built
        .into_simulation()
        .map_err(|e| RunError::Input(e.to_string()))?;
    let sound_speed_initial = sim.params().eos.sound_speed;
    let frames_dir = opts.out.join("frames");
    let end = opts.until.unwrap_or(case.run.end_time_s);
    let mut probes = crate::probes::build(case, spacing, sim.params().h, &offset);
    let mut front = case.front.as_ref().map(|p| {
        FrontTracker::new(
            front_origin,
            p.bin_m.unwrap_or(spacing),
            p.min_particles,
            p.interval_s,
        )
    });
    let checkpoint_dir = opts.out.join("checkpoints");
    let checkpoint_interval = case.checkpoint.as_ref().map(|c| c.interval_s);
    let recipe = Recipe {
        dambreak_version: env!("CARGO_PKG_VERSION").into(),
        case_file: std::path::absolute(&opts.case_file).unwrap_or(opts.case_file.clone()),
        case_text: opts.case_text.clone(),
        set: opts.set.clone(),
        until: opts.until,
    };
    let (mut progress, mut frames_out, resumed_from) = match resume {
        None => {
            prepare_output_dir(&opts.out, opts.overwrite)?;
            let _ = std::fs::remove_dir_all(&checkpoint_dir);
            let progress = Progress {
                frame_no: 0,
                next_frame: 0.0,
                next_checkpoint: checkpoint_interval.unwrap_or(f64::INFINITY),
                inside_walls_max: 0,
                max_rho: dambreak_sph::reduce::max_by(sim.fluid().len(), |i| sim.fluid().rho_at(i)),
                energy_initial: sim.kinetic_energy() + sim.potential_energy(),
                budget_initial: sim.energy_budget(),
            };
            if case.output.writes_boundary() {
                frames::write_boundary_vtu(
                    &frames_dir.join("boundary.vtu"),
                    &on_map(&sim.boundary().pos, &offset),
                    &sim.boundary().rho,
                )?;
            }
            let frames_out = FrameWriter::new(&opts.out, &case.output.format)?;
            (progress, frames_out, None)
        }
        Some((path, saved)) => {
            let refuse = |what: String| RunError::Input(format!("{}: {what}", path.display()));
            let resumed_from = ResumedFrom {
                checkpoint: path.clone(),
                step: saved.sim.steps(),
                time_s: saved.sim.time(),
            };
            sim.restore(saved.sim).map_err(|e| refuse(e.to_string()))?;
            if front.is_some() != saved.front.is_some()
                || probes.is_some() != saved.probes.is_some()
            {
                return Err(refuse("its front or probes are not the case's".into()));
            }
            front = saved.front;
            probes = saved.probes;
            match (flood.as_mut(), saved.flood) {
                (Some(d), Some(r)) => d.restore(r).map_err(|e| refuse(e.to_string()))?,
                (None, None) => {}
                _ => return Err(refuse("its flood diagnostics are not the case's".into())),
            }
            std::fs::create_dir_all(&frames_dir)
                .map_err(|e| RunError::Input(format!("{}: {e}", frames_dir.display())))?;
            remove_frames_from(&frames_dir, saved.progress.frame_no);
            let frames_out = FrameWriter::resume(
                &opts.out,
                &case.output.format,
                saved.frames,
                saved.h5part_steps,
            )?;
            (saved.progress, frames_out, Some(resumed_from))
        }
    };
    let interactions_before = sim.interactions();
    let max_steps = case.run.max_steps.unwrap_or(u64::MAX);
    tracing::info!(
        case = %case.name, fluid = fluid_particles, boundary = boundary_particles,
        h = sim.params().h, c_s = sim.params().eos.sound_speed, end_time_s = end, "starting run"
    );

    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(1000)
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed_precise} [{bar:30}] {msg} ETA {eta}")
            .expect("a valid template")
            .progress_chars("=> "),
    );

    let mut output_time = std::time::Duration::ZERO;
    let mut particle_steps = 0f64;
    let mut checkpoint_last = None;
    let mut status = "ok".to_string();
    let mut failure = None;
    let step_clock = Instant::now();
    let mut last_draw = Instant::now();
    let mut stopped_by = "end_time";
    let mut diagnostics_time = std::time::Duration::ZERO;
    let stop_requested = stop_on_signals();
    let mut interrupted = false;
    loop {
        let t = sim.time();
        let stop = stop_requested.load(std::sync::atomic::Ordering::Relaxed);
        // Before this step boundary's samples and frame: a resumed run takes
        // them again, as the uninterrupted one does. None at the end (its
        // last step was cut to `end`, which a longer run does not do).
        let periodic = t + 1e-12 >= progress.next_checkpoint && t < end;
        if periodic || stop {
            let o = Instant::now();
            while progress.next_checkpoint <= t + 1e-12 {
                progress.next_checkpoint += checkpoint_interval.unwrap_or(f64::INFINITY);
            }
            let saved = CheckpointOut {
                recipe: &recipe,
                progress: &progress,
                sim: sim.state(),
                front: front.as_ref(),
                probes: probes.as_ref(),
                flood: flood.as_ref().map(|d| d.record()),
                frames: &frames_out.index,
                h5part_steps: frames_out.h5part_steps(),
            };
            let path = checkpoint::write(&checkpoint_dir, sim.steps(), &saved)?;
            tracing::info!(time_s = t, step = sim.steps(), path = %path.display(), "checkpoint");
            checkpoint_last = Some(path);
            output_time += o.elapsed();
        }
        if let Some(fr) = front.as_mut() {
            fr.sample(t, &sim.fluid().pos);
        }
        if let Some(pr) = probes.as_mut() {
            let o = Instant::now();
            crate::probes::sample(pr, &sim);
            diagnostics_time += o.elapsed();
        }
        if let Some(d) = flood.as_mut() {
            let o = Instant::now();
            let (f, rho0) = (sim.fluid(), sim.params().eos.rho0);
            d.sample(&FluidSample {
                time: t,
                pos: &f.pos,
                vel: &f.vel,
                mass: &f.mass,
                rho0,
                removed_m3: (sim.mass_outflow() + sim.mass_sink()) / rho0,
                offset,
            });
            diagnostics_time += o.elapsed();
        }
        let front_done = stop_at_path_end
            && flood
                .as_ref()
                .is_some_and(|d| d.front_reached_path_end().is_some());
        if t + 1e-12 >= progress.next_frame || t >= end || front_done || stop {
            let o = Instant::now();
            progress.inside_walls_max = progress.inside_walls_max.max(sim.particles_in_solid());
            let pressure = sim.fluid_pressure();
            write_frame(
                &mut frames_out,
                progress.frame_no,
                t,
                sim.fluid(),
                &pressure,
                &offset,
            )?;
            if let Some(d) = flood.as_ref().filter(|d| d.speed_frames()) {
                let name = format!("speed_{:06}.tif", progress.frame_no);
                d.write_speed_field(&frames_dir.join(name))
                    .map_err(RunError::Diagnostics)?;
            }
            progress.frame_no += 1;
            while progress.next_frame <= t + 1e-12 {
                progress.next_frame += case.output.interval_s;
            }
            output_time += o.elapsed();
        }
        if stop {
            tracing::warn!(time_s = t, step = sim.steps(), "interrupted by a signal");
            status = "interrupted".into();
            stopped_by = "interrupted";
            interrupted = true;
            break;
        }
        if front_done {
            stopped_by = "front_reached_path_end";
            tracing::info!(time_s = t, "the front reached the end of its path");
            break;
        }
        if t >= end || sim.steps() >= max_steps {
            if t < end {
                stopped_by = "max_steps";
            }
            break;
        }
        let n = sim.fluid().len();
        match sim.step(end) {
            Ok(_) => {
                particle_steps += n as f64;
                // Pressure is monotonic in density (eq. 5): track the densest particle.
                let f = sim.fluid();
                progress.max_rho = progress
                    .max_rho
                    .max(dambreak_sph::reduce::max_by(f.len(), |i| f.rho_at(i)));
            }
            Err(e) => {
                tracing::error!("{e}");
                // The solver is back at the last good step: write it and the failing state.
                let failed = sim.take_failed_state();
                write_frame(
                    &mut frames_out,
                    progress.frame_no,
                    sim.time(),
                    sim.fluid(),
                    &sim.fluid_pressure(),
                    &offset,
                )?;
                if let Some(f) = failed {
                    let rho = f.densities();
                    let p: Vec<f64> = rho.iter().map(|&r| sim.params().eos.pressure(r)).collect();
                    let pos = on_map(&f.pos, &offset);
                    let frame = Frame {
                        time: sim.time(),
                        id: &f.id,
                        pos: &pos,
                        vel: &f.vel,
                        rho: &rho,
                        pressure: &p,
                    };
                    frames::write_vtu(&frames_dir.join("failed_step.vtu"), &frame)?;
                }
                status = format!("unstable: {e}");
                stopped_by = "unstable";
                failure = Some(e);
                break;
            }
        }
        if last_draw.elapsed().as_millis() >= 200 {
            last_draw = Instant::now();
            let rate = particle_steps / step_clock.elapsed().as_secs_f64();
            bar.set_position((1000.0 * sim.time() / end) as u64);
            bar.set_message(format!(
                "t = {:.4}/{end} s, step {}, {:.3e} particle-steps/s",
                sim.time(),
                sim.steps(),
                rate
            ));
        }
    }
    bar.finish_and_clear();
    let step_wall = step_clock.elapsed().as_secs_f64()
        - output_time.as_secs_f64()
        - diagnostics_time.as_secs_f64();
    progress.inside_walls_max = progress.inside_walls_max.max(sim.particles_in_solid());

    let o = Instant::now();
    frames_out.finish()?;
    if let Some(fr) = &front {
        write_text(&opts.out.join("front.csv"), &fr.csv())?;
    }
    if let Some(pr) = &probes {
        write_text(&opts.out.join("probes.csv"), &pr.csv())?;
    }
    let diagnostics = match &flood {
        Some(d) => Some(d.finish(&opts.out).map_err(RunError::Diagnostics)?),
        None => None,
    };
    output_time += o.elapsed();
    let st = sim.stage_times();
    let (m0, m1, mout, msink) = (
        sim.mass_initial(),
        sim.mass_now(),
        sim.mass_outflow(),
        sim.mass_sink(),
    );
    let budget_final = sim.energy_budget();
    let summary = Summary {
        case: &case.name,
        description: &case.description,
        status,
        preset: case.preset,
        scheme: sim.params(),
        spacing_m: spacing,
        h_over_dx: sim.params().h / spacing,
        sound_speed_m_s: sim.params().eos.sound_speed,
        sound_speed_initial_m_s: sound_speed_initial,
        drop_height_m: drop_height,
        fluid_particles,
        fluid_particles_final: sim.fluid().len(),
        boundary_particles,
        boundary_particles_active_mean: sim.active_boundary_mean(),
        threads: rayon::current_num_threads(),
        steps: sim.steps(),
        sim_time_s: sim.time(),
        wall_time_s: started.elapsed().as_secs_f64(),
        step_wall_time_s: step_wall,
        particle_steps_per_s: particle_steps / step_wall,
        interactions: sim.interactions(),
        interactions_per_s: (sim.interactions() - interactions_before) as f64 / step_wall,
        interactions_per_particle_step: (sim.interactions() - interactions_before) as f64
            / particle_steps.max(1.0),
        stage_seconds: StageSeconds::new(&st, diagnostics_time, output_time),
        mass_initial_kg: m0,
        mass_final_kg: m1,
        mass_outflow_kg: mout,
        mass_sink_kg: msink,
        mass_balance_relative_error: (m1 + mout + msink - m0) / m0,
        particles_outflow: sim.particles_outflow(),
        particles_sink: sim.particles_sink(),
        particles_inside_walls_max: progress.inside_walls_max,
        fluid_particles_clumped_final: dambreak_diagnostics::clumps::clumped(
            &sim.fluid().pos,
            0.25 * spacing,
        ),
        max_speed_final_m_s: sim.max_speed(),
        energy_initial_j: progress.energy_initial,
        energy_final_j: sim.kinetic_energy() + sim.potential_energy(),
        kinetic_energy_final_j: sim.kinetic_energy(),
        energy_elastic_initial_j: progress.budget_initial.elastic_fluid
            + progress.budget_initial.elastic_boundary,
        energy_elastic_final_j: budget_final.elastic_fluid + budget_final.elastic_boundary,
        energy_dissipated_j: budget_final.dissipated,
        energy_dissipated_artificial_j: budget_final.dissipated_artificial,
        energy_density_diffusion_j: budget_final.density_diffusion,
        energy_removed_j: budget_final.removed,
        energy_budget_initial_j: progress.budget_initial.total(),
        energy_budget_final_j: budget_final.total(),
        energy_budget_drift: (budget_final.total() - progress.budget_initial.total())
            / (m0 * sim.params().gravity.norm() * drop_height),
        max_pressure_pa: sim.params().eos.pressure(progress.max_rho),
        frames: progress.frame_no,
        front_final_m: front.as_ref().and_then(|f| f.samples.last().map(|s| s.1)),
        probe_maxima: probes.as_ref().map(|p| p.maxima()),
        peak_rss_bytes: peak_rss_bytes(),
        local_origin: [offset.x, offset.y, offset.z],
        terrain: terrain_report,
        diagnostics,
        stopped_by,
        checkpoint_last,
        resumed_from,
    };
    let json = serde_json::to_string_pretty(&summary).expect("the summary serialises");
    write_text(&opts.out.join("summary.json"), &(json + "\n"))?;
    tracing::info!(
        steps = sim.steps(),
        wall_s = summary.wall_time_s,
        particle_steps_per_s = summary.particle_steps_per_s,
        interactions_per_s = summary.interactions_per_s,
        "run finished"
    );
    if !opts.quiet {
        eprintln!(
            "{}: {} steps to t = {:.4} s in {:.1} s ({:.3e} particle-steps/s, {:.3e} interactions/s, {} fluid + {} boundary particles); mass in {:.6e} = now {:.6e} + out {:.6e} + sink {:.6e} kg; outputs in {}",
            case.name,
            sim.steps(),
            sim.time(),
            summary.wall_time_s,
            summary.particle_steps_per_s,
            summary.interactions_per_s,
            sim.fluid().len(),
            boundary_particles,
            m0,
            m1,
            mout,
            msink,
            opts.out.display()
        );
    }
    match failure {
        Some(e) => Err(RunError::Unstable(e)),
        None if interrupted => Err(RunError::Interrupted {
            time: sim.time(),
            step: sim.steps(),
            out: opts.out.clone(),
        }),
        None => Ok(()),
    }
}
