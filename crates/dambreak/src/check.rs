//! `dambreak check CASE`: builds the scene without running it and prints
//! what the run would be, as JSON: particle counts, volumes, the domain, the
//! time step and estimates of memory and run time.

use crate::scene;
use dambreak_io::case::Case;
use dambreak_sph::time_step::stable_dt;
use serde::Serialize;
use std::path::Path;

/// Measured per thread on the 2-core reference machine (release build):
/// fluid particle-steps per second, and boundary particles per second of the
/// per-step boundary work, fitted to three runs (2026-12-17, third session,
/// b8c7628, two threads; step wall time over steps): cases/valley.ron to
/// 8 s, 3.32 ms per step with 4,982 fluid and 111,124 boundary particles;
/// dambreak-box.ron, 3.10 ms with 4,800 and 37,416; malpasset.ron at 10 m
/// to 5 s, 26.7 ms with 47,904 and 2,198,334. These give 3.84, 3.52 and
/// 40 ms, rounded to the safe side: the machine ran faster that session
/// than the one before (the same binary 1.2 times), and the boundary's cost
/// is that of its active part, which the total only roughly stands for, so
/// Malpasset's is over-estimated. (Before: 4.4e5 and 1.0e8, fitted to
/// e224c49, which gave 5.97, 5.40 and 63 ms against 6.06, 5.72 and 53.0.)
pub const FLUID_STEPS_PER_S_PER_THREAD: f64 = 7.0e5;
pub const BOUNDARY_STEPS_PER_S_PER_THREAD: f64 = 2.0e8;

#[derive(Serialize)]
struct Domain {
    min: [f64; 3],
    max: [f64; 3],
}

#[derive(Serialize)]
struct Check {
    case: String,
    fluid_particles: usize,
    boundary_particles: usize,
    spacing_m: f64,
    h_m: f64,
    sound_speed_m_s: f64,
    reservoir_volume_m3: Option<f64>,
    reservoir_particle_volume_m3: Option<f64>,
    sea_volume_m3: Option<f64>,
    sea: Option<&'static str>,
    /// Solver frame; map = solver + local_origin.
    domain: Domain,
    local_origin: [f64; 3],
    /// The first step, at rest (acoustic, force and viscous criteria).
    dt_estimate_s: f64,
    end_time_s: f64,
    steps_estimate: f64,
    /// Peak resident set of building the scene plus the solver's arrays.
    memory_estimate_bytes: f64,
    /// What this process may have (see `dambreak::memory::available_bytes`);
    /// `run` refuses an estimate above it unless `--force`.
    memory_available_bytes: Option<u64>,
    /// From the measured throughput of the reference machine (2 cores).
    run_time_estimate_s: f64,
    threads: usize,
    /// Things a user should know before running.
    warnings: Vec<String>,
    terrain: Option<crate::terrain_scene::TerrainReport>,
    /// What the case's `diagnostics` will track (None without the section).
    diagnostics: Option<DiagnosticsPlan>,
}

#[derive(Serialize)]
struct DiagnosticsPlan {
    /// The front's path (e.g. down the valley from the dam) \[m\].
    front_path_length_m: Option<f64>,
    front_path_start: Option<(f64, f64)>,
    front_path_end: Option<(f64, f64)>,
    gauges: usize,
    gauges_off_grid: Vec<String>,
}

pub fn run(case: &Case, case_file: &Path) -> Result<String, String> {
    // A tank too big for the memory is not built here either.
    if let Some((fluid, boundary)) = scene::counts_before_build(case)? {
        crate::memory::check_fits(fluid, boundary, false)?;
    }
    let built = scene::build(case, case_file)?;
    let diagnostics = crate::flood::build(case, built.ground.as_ref(), built.spacing, case_file)?
        .map(|(d, _)| {
            let path = d.front_path();
            DiagnosticsPlan {
                front_path_length_m: path.map(|p| p.length()),
                front_path_start: path.map(|p| p.points()[0]),
                front_path_end: path.map(|p| p.points()[p.points().len() - 1]),
                gauges: d.gauges().points().len(),
                gauges_off_grid: d
                    .gauges()
                    .off_grid()
                    .iter()
                    .map(|s| s.to_string())
                    .collect(),
            }
        });
    let p = &built.params;
    let g = p.gravity.norm();
    let (dt, _) = stable_dt(
        &p.time_step,
        p.h,
        p.eos.sound_speed,
        0.0,
        g,
        p.effective_viscosity() / p.eos.rho0,
    );
    // In the flow |v| reaches about c_s / 10 (eq. 6), which shortens the acoustic step.
    let dt_flow = dt / 1.1;
    // A step limit (`run.max_steps`) ends the run first where it is lower.
    let steps = (case.run.end_time_s / dt_flow).ceil();
    let steps = case.run.max_steps.map_or(steps, |m| steps.min(m as f64));
    let (nf, nb) = (built.fluid.len() as f64, built.boundary.len() as f64);
    let threads = rayon::current_num_threads() as f64;
    let per_step =
        (nf / FLUID_STEPS_PER_S_PER_THREAD + nb / BOUNDARY_STEPS_PER_S_PER_THREAD) / threads;
    let t = built.terrain.as_ref();
    let (o, d) = (built.offset, built.domain);
    let memory = crate::memory::estimate_bytes(
        built.fluid.len(),
        built.boundary.len(),
        crate::run::peak_rss_bytes().unwrap_or(0),
    );
    let available = crate::memory::available_bytes()?;
    let mut warnings = built
        .terrain
        .as_ref()
        .map(|t| t.warnings())
        .unwrap_or_default();
    warnings.extend(scene::scheme_warnings(case));
    if let Some((have, source)) = available.filter(|a| memory > a.0 as f64) {
        warnings.push(format!(
            "the run needs about {:.2} GB, more than the {:.2} GB available ({source}): `run` will refuse it unless --force",
            memory / 1e9,
            have as f64 / 1e9
        ));
    }
    let report = Check {
        case: case.name.clone(),
        fluid_particles: built.fluid.len(),
        boundary_particles: built.boundary.len(),
        spacing_m: built.spacing,
        h_m: p.h,
        sound_speed_m_s: p.eos.sound_speed,
        reservoir_volume_m3: t.and_then(|t| t.reservoir_volume_m3.or(t.initial_depth_volume_m3)),
        reservoir_particle_volume_m3: t.and_then(|t| t.reservoir_particle_volume_m3),
        sea_volume_m3: t.and_then(|t| t.sea_volume_m3),
        sea: t.and_then(|t| t.sea_mode),
        domain: Domain {
            min: [d.min.x, d.min.y, d.min.z],
            max: [d.max.x, d.max.y, d.max.z],
        },
        local_origin: [o.x, o.y, o.z],
        dt_estimate_s: dt,
        end_time_s: case.run.end_time_s,
        steps_estimate: steps,
        memory_estimate_bytes: memory,
        memory_available_bytes: available.map(|a| a.0),
        run_time_estimate_s: steps * per_step,
        threads: threads as usize,
        warnings,
        terrain: built.terrain.clone(),
        diagnostics,
    };
    Ok(serde_json::to_string_pretty(&report).expect("the report serialises"))
}
