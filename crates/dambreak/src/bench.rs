//! `dambreak bench`: throughput of the solver on a standard 3D dam break.
//!
//! The scene is the usual CPU benchmark of WCSPH codes (DualSPHysics'
//! `CaseDambreak` proportions without its obstacle): a 1.6 x 0.67 x 0.4 m
//! tank with a 0.4 x 0.67 x 0.3 m water column against one end, the
//! shipped `delta` scheme, and the spacing chosen so that the column holds
//! about `--particles` fluid particles. It is built through the same case
//! path as `dambreak run` and stepped without outputs: what is timed is the
//! step pipeline alone (`Simulation::step`), after a few warm-up steps.
//!
//! Reported: particle-steps/s (fluid particles x steps / wall time),
//! interactions/s (pairs within the support evaluated in the force loop,
//! as `summary.json` counts them), bytes per particle (the process's peak
//! resident set over the fluid particles, so the boundary's memory counts
//! against it), the thread count and h/dx.
//!
//! `--scaling` ([`scaling`]) times one thread against several on two copies
//! of the scene, block by block in alternation, for the parallel efficiency.

use crate::run::{StageSeconds, peak_rss_bytes};
use crate::scene;
use dambreak_io::case::Case;
use dambreak_sph::Simulation;
use serde::Serialize;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Tank interior and water column \[m\].
const TANK: (f64, f64, f64) = (1.6, 0.67, 0.4);
const COLUMN: (f64, f64, f64) = (0.4, 0.67, 0.3);

/// What `dambreak bench` was asked for.
pub struct BenchOptions {
    pub particles: usize,
    pub steps: u64,
    pub warmup_steps: u64,
    pub h_over_dx: f64,
}

/// One benchmark's result (`--json` prints it as one object).
#[derive(Debug, Serialize)]
pub struct BenchReport {
    /// Fluid particles.
    pub particles: usize,
    pub boundary_particles: usize,
    /// Boundary particles with fluid in reach, on average over the timed steps.
    pub active_boundary_particles: f64,
    /// Timed steps (after the warm-up).
    pub steps: u64,
    pub warmup_steps: u64,
    pub threads: usize,
    pub h_over_dx: f64,
    pub spacing_m: f64,
    pub wall_s: f64,
    pub particle_steps_per_s: f64,
    pub interactions_per_s: f64,
    pub interactions_per_particle_step: f64,
    /// Peak resident set / fluid particles (null where the OS does not say).
    pub bytes_per_particle: Option<f64>,
    pub peak_rss_bytes: Option<u64>,
    /// Wall time of each stage over the timed steps \[s\] (`output` is 0: none is written).
    pub stage_seconds: StageSeconds,
}

/// The spacing at which the column holds about `particles` particles.
pub fn spacing_for(particles: usize) -> f64 {
    (COLUMN.0 * COLUMN.1 * COLUMN.2 / particles as f64).cbrt()
}

/// The benchmark scene as a case file's text. The kernel is pinned to the
/// cubic spline (the `delta` preset's is Wendland C2 at h/dx 1.42) so that the
/// throughput at a given h/dx stays comparable from release to release; the
/// performance targets are quoted at h/dx = 1.3.
fn case_text(dx: f64, h_over_dx: f64) -> String {
    format!(
        "Case(
    name: \"bench\",
    description: \"dambreak bench: 3D dam break, {t0} x {t1} x {t2} m tank, {c0} x {c1} x {c2} m column\",
    preset: delta,
    scheme: (kernel: CubicSpline, h_over_dx: {h_over_dx}),
    scene: tank((
        spacing_m: {dx},
        interior_min: (0.0, 0.0, 0.0),
        interior_max: ({t0}, {t1}, {t2}),
        water: [(min: (0.0, 0.0, 0.0), max: ({c0}, {c1}, {c2}))],
        headroom_m: 0.0,
    )),
    run: (end_time_s: 1e9),
    output: (format: [csv], interval_s: 1e9),
)",
        t0 = TANK.0,
        t1 = TANK.1,
        t2 = TANK.2,
        c0 = COLUMN.0,
        c1 = COLUMN.1,
        c2 = COLUMN.2,
    )
}

/// The benchmark's scene, checked and built, ready to step.
struct Scene {
    sim: Simulation,
    particles: usize,
    boundary_particles: usize,
    dx: f64,
}

impl Scene {
    fn build(opts: &BenchOptions) -> Result<Self, String> {
        if opts.particles < 100 {
            return Err(format!(
                "--particles {}: expected at least 100",
                opts.particles
            ));
        }
        if opts.steps == 0 {
            return Err("--steps 0: expected at least 1".into());
        }
        let dx = spacing_for(opts.particles);
        let name = Path::new("<bench>");
        let case =
            Case::from_ron(&case_text(dx, opts.h_over_dx), name).map_err(|e| e.to_string())?;
        case.validate(name).map_err(|e| e.to_string())?;
        let built = scene::build(&case, name)?;
        let (particles, boundary_particles) = (built.fluid.len(), built.boundary.len());
        let sim = built.into_simulation().map_err(|e| e.to_string())?;
        Ok(Self {
            sim,
            particles,
            boundary_particles,
            dx,
        })
    }
}

fn step(sim: &mut Simulation) -> Result<(), String> {
    sim.step(f64::INFINITY)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// Builds the scene and times `opts.steps` steps after `opts.warmup_steps`.
pub fn bench(opts: &BenchOptions) -> Result<BenchReport, String> {
    let Scene {
        mut sim,
        particles,
        boundary_particles,
        dx,
    } = Scene::build(opts)?;
    for _ in 0..opts.warmup_steps {
        step(&mut sim)?;
    }
    let (times_before, interactions_before) = (sim.stage_times(), sim.interactions());
    let mut particle_steps = 0u64;
    let mut active = 0.0;
    let started = Instant::now();
    for _ in 0..opts.steps {
        particle_steps += sim.fluid().len() as u64;
        step(&mut sim)?;
        active += sim.active_boundary_last() as f64;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let interactions = sim.interactions() - interactions_before;
    let peak = peak_rss_bytes();
    Ok(BenchReport {
        particles,
        boundary_particles,
        active_boundary_particles: active / opts.steps as f64,
        steps: opts.steps,
        warmup_steps: opts.warmup_steps,
        threads: rayon::current_num_threads(),
        h_over_dx: opts.h_over_dx,
        spacing_m: dx,
        wall_s,
        particle_steps_per_s: particle_steps as f64 / wall_s,
        interactions_per_s: interactions as f64 / wall_s,
        interactions_per_particle_step: interactions as f64 / particle_steps as f64,
        bytes_per_particle: peak.map(|b| b as f64 / particles as f64),
        peak_rss_bytes: peak,
        stage_seconds: StageSeconds::new(
            &sim.stage_times().since(&times_before),
            Duration::ZERO,
            Duration::ZERO,
        ),
    })
}

/// One side of `dambreak bench --scaling`.
#[derive(Debug, Serialize)]
pub struct SideRates {
    pub threads: usize,
    /// Wall time of this side's timed blocks, summed \[s\].
    pub wall_s: f64,
    pub particle_steps_per_s: f64,
    pub interactions_per_s: f64,
    /// Wall time of each stage over this side's timed steps \[s\].
    pub stage_seconds: StageSeconds,
}

/// `dambreak bench --scaling`: one thread against `threads` on the same
/// scene, timed block by block in alternation (`--json` prints it as one
/// object).
#[derive(Debug, Serialize)]
pub struct ScalingReport {
    pub particles: usize,
    /// Timed steps on each side.
    pub steps: u64,
    pub warmup_steps: u64,
    pub block_steps: u64,
    pub h_over_dx: f64,
    pub one_thread: SideRates,
    pub threaded: SideRates,
    /// The threaded rate over `threads` x the one-thread rate, from the
    /// summed wall times.
    pub efficiency: f64,
    /// The same ratio for each pair of neighbouring blocks: median, lowest
    /// and highest.
    pub efficiency_median: f64,
    pub efficiency_min: f64,
    pub efficiency_max: f64,
    /// The machine's own efficiency beside each pair of blocks (median):
    /// `threads` threads each doing a fixed piece of arithmetic (no memory
    /// traffic, nothing shared) against one thread doing one piece, right
    /// after the pair. Below 1 where the host does not give this guest
    /// `threads` whole cores at the time: then no code can reach 1.
    pub host_efficiency_median: f64,
    /// A cache line's round trip between two threads of the threaded pool
    /// beside each pair of blocks (median) \[ns\]: the host moves this
    /// guest's cores about, and the trip runs from about 50 ns (two cores
    /// sharing a cache) to several times that.
    pub round_trip_ns_median: f64,
    /// Each pair of blocks in time order: its efficiency, the machine's
    /// arithmetic efficiency and the round trip beside it.
    pub pairs: Vec<PairTiming>,
    /// Whether the two copies ended in the same state bit for bit (the
    /// solver's results do not depend on the thread count).
    pub identical: bool,
}

/// One pair of blocks of [`scaling`].
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PairTiming {
    pub efficiency: f64,
    pub host_efficiency: f64,
    pub round_trip_ns: f64,
}

/// Times the scene on one thread and on `threads`, on two copies of it in
/// their own pools, alternating blocks of `block_steps` steps (one side
/// first in even pairs, the other in odd ones).
///
/// Why not two runs one after the other: this machine is shared, and its
/// speed moves by tens of percent from one minute to the next (another
/// guest on the host), so two separate runs measure the host as much as
/// the threads. Blocks a fraction of a second apart see the same host.
pub fn scaling(
    opts: &BenchOptions,
    threads: usize,
    block_steps: u64,
) -> Result<ScalingReport, String> {
    if threads < 2 {
        return Err(format!(
            "--threads {threads}: --scaling compares one thread with at least 2"
        ));
    }
    if block_steps == 0 {
        return Err("--block-steps 0: expected at least 1".into());
    }
    let pool = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| format!("a pool of {n} threads: {e}"))
    };
    let pools = [pool(1)?, pool(threads)?];
    let mut sides = [Scene::build(opts)?, Scene::build(opts)?];
    for (pool, side) in pools.iter().zip(&mut sides) {
        pool.install(|| (0..opts.warmup_steps).try_for_each(|_| step(&mut side.sim)))?;
    }
    let interactions_before = sides.each_ref().map(|s| s.sim.interactions());
    let times_before = sides.each_ref().map(|s| s.sim.stage_times());
    let mut wall = [0.0f64; 2];
    let mut particle_steps = [0u64; 2];
    let mut pairs = Vec::new();
    let mut done = 0;
    while done < opts.steps {
        let n = block_steps.min(opts.steps - done);
        let mut block = [0.0f64; 2];
        let order = if (done / block_steps) % 2 == 0 {
            [0, 1]
        } else {
            [1, 0]
        };
        for k in order {
            let sim = &mut sides[k].sim;
            let (seconds, count) = pools[k].install(|| {
                let started = Instant::now();
                let mut count = 0u64;
                for _ in 0..n {
                    count += sim.fluid().len() as u64;
                    step(sim)?;
                }
                Ok::<_, String>((started.elapsed().as_secs_f64(), count))
            })?;
            block[k] = seconds;
            wall[k] += seconds;
            particle_steps[k] += count;
        }
        pairs.push(PairTiming {
            efficiency: block[0] / (threads as f64 * block[1]),
            host_efficiency: host_efficiency(&pools, order),
            round_trip_ns: round_trip_ns(&pools[1]),
        });
        done += n;
    }
    let sorted = |f: fn(&PairTiming) -> f64| {
        let mut v: Vec<f64> = pairs.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let pair_efficiency = sorted(|p| p.efficiency);
    let median = |f: fn(&PairTiming) -> f64| sorted(f)[pairs.len() / 2];
    let side = |k: usize, threads: usize| {
        let interactions = sides[k].sim.interactions() - interactions_before[k];
        SideRates {
            threads,
            wall_s: wall[k],
            particle_steps_per_s: particle_steps[k] as f64 / wall[k],
            interactions_per_s: interactions as f64 / wall[k],
            stage_seconds: StageSeconds::new(
                &sides[k].sim.stage_times().since(&times_before[k]),
                Duration::ZERO,
                Duration::ZERO,
            ),
        }
    };
    let (a, b) = (sides[0].sim.fluid(), sides[1].sim.fluid());
    let identical =
        a.id == b.id && a.pos == b.pos && a.vel == b.vel && a.rho_deviation == b.rho_deviation;
    Ok(ScalingReport {
        particles: sides[0].particles,
        steps: opts.steps,
        warmup_steps: opts.warmup_steps,
        block_steps,
        h_over_dx: opts.h_over_dx,
        one_thread: side(0, 1),
        threaded: side(1, threads),
        efficiency: wall[0] / (threads as f64 * wall[1]),
        efficiency_median: median(|p| p.efficiency),
        efficiency_min: pair_efficiency[0],
        efficiency_max: pair_efficiency[pair_efficiency.len() - 1],
        host_efficiency_median: median(|p| p.host_efficiency),
        round_trip_ns_median: median(|p| p.round_trip_ns),
        pairs,
        identical,
    })
}

/// Rounds of [`arithmetic`] per thread in [`host_efficiency`]: about 4 ms
/// here, long beside a sleeping worker's wake-up, short beside a block.
const HOST_ROUNDS: u64 = 750_000;

/// The machine's efficiency now: one piece of [`arithmetic`] on each
/// thread of the second pool at once, against one on the first pool's
/// thread (in `order`, as the blocks).
fn host_efficiency(pools: &[rayon::ThreadPool; 2], order: [usize; 2]) -> f64 {
    let mut seconds = [0.0; 2];
    for k in order {
        let started = Instant::now();
        pools[k].broadcast(|_| std::hint::black_box(arithmetic(HOST_ROUNDS)));
        seconds[k] = started.elapsed().as_secs_f64();
    }
    seconds[0] / seconds[1]
}

/// Round trips of one cache line between the first two threads of `pool`
/// \[ns each\], after one untimed trip (the other thread may be waking).
fn round_trip_ns(pool: &rayon::ThreadPool) -> f64 {
    const TRIPS: u64 = 20_000;
    let line = AtomicU64::new(0);
    let trip = |i: u64, mine: u64| {
        while line.load(Ordering::Acquire) != 2 * i + mine {
            std::hint::spin_loop();
        }
    };
    let timed = pool.broadcast(|ctx| {
        let mut started = Instant::now();
        for i in 0..=TRIPS {
            match ctx.index() {
                0 => {
                    if i == 1 {
                        started = Instant::now();
                    }
                    line.store(2 * i + 1, Ordering::Release);
                    trip(i, 2);
                }
                1 => {
                    trip(i, 1);
                    line.store(2 * i + 2, Ordering::Release);
                }
                _ => break,
            }
        }
        started.elapsed().as_secs_f64()
    });
    timed[0] * 1e9 / TRIPS as f64
}

/// Independent multiply-adds in registers: a core's arithmetic alone, with
/// no memory traffic and nothing shared between threads.
fn arithmetic(rounds: u64) -> f64 {
    let mut acc = [1.0f64; 32];
    let (a, b) = (std::hint::black_box(0.999_999), std::hint::black_box(1e-7));
    for _ in 0..rounds {
        for x in &mut acc {
            *x = x.mul_add(a, b);
        }
    }
    acc.iter().sum()
}

impl ScalingReport {
    /// The human-readable report.
    pub fn text(&self) -> String {
        let (one, many) = (&self.one_thread, &self.threaded);
        format!(
            "dambreak bench --scaling: 3D dam break, {} fluid particles, h/dx = {}, 1 thread against {}, {} steps each (after {} warm-up) in alternating blocks of {}\n\
             1 thread: {:.3e} particle-steps/s, {:.3e} interactions/s ({:.2} s)\n\
             {} threads: {:.3e} particle-steps/s, {:.3e} interactions/s ({:.2} s)\n\
             parallel efficiency {:.3} (per pair of blocks: median {:.3}, {:.3} to {:.3}); the two copies' states {}\n\
             the machine beside each pair of blocks: {} threads of arithmetic at {:.3} of one, a cache line's round trip between two threads {:.0} ns (medians)",
            self.particles,
            self.h_over_dx,
            many.threads,
            self.steps,
            self.warmup_steps,
            self.block_steps,
            one.particle_steps_per_s,
            one.interactions_per_s,
            one.wall_s,
            many.threads,
            many.particle_steps_per_s,
            many.interactions_per_s,
            many.wall_s,
            self.efficiency,
            self.efficiency_median,
            self.efficiency_min,
            self.efficiency_max,
            if self.identical {
                "bit for bit the same"
            } else {
                "DIFFER"
            },
            many.threads,
            self.host_efficiency_median,
            self.round_trip_ns_median,
        )
    }
}

impl BenchReport {
    /// The human-readable report.
    pub fn text(&self) -> String {
        let s = &self.stage_seconds;
        let total = s.neighbour_grid + s.wall_density + s.fluid_rates + s.integrate + s.diagnostics;
        let share = |x: f64| 100.0 * x / total.max(1e-300);
        format!(
            "dambreak bench: 3D dam break, {} fluid + {} boundary particles ({:.0} active), dx = {:.4} m, h/dx = {}, {} threads\n\
             {} steps (after {} warm-up) in {:.2} s: {:.3e} particle-steps/s, {:.3e} interactions/s ({:.3e} per thread), {:.1} interactions per particle-step\n\
             peak resident set {}\n\
             stages: neighbour grid {:.0} %, wall density {:.0} %, fluid rates {:.0} %, integrate {:.0} %, diagnostics {:.0} %",
            self.particles,
            self.boundary_particles,
            self.active_boundary_particles,
            self.spacing_m,
            self.h_over_dx,
            self.threads,
            self.steps,
            self.warmup_steps,
            self.wall_s,
            self.particle_steps_per_s,
            self.interactions_per_s,
            self.interactions_per_s / self.threads as f64,
            self.interactions_per_particle_step,
            match (self.peak_rss_bytes, self.bytes_per_particle) {
                (Some(b), Some(per)) => format!(
                    "{:.1} MiB = {per:.0} bytes per fluid particle",
                    b as f64 / 1048576.0
                ),
                _ => "unknown on this OS".into(),
            },
            share(s.neighbour_grid),
            share(s.wall_density),
            share(s.fluid_rates),
            share(s.integrate),
            share(s.diagnostics),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The column holds about the particles asked for, and the scene is a
    /// valid case at the spacings the benchmark covers.
    #[test]
    fn the_scene_holds_the_particles_asked_for() {
        for n in [2_000usize, 20_000] {
            let dx = spacing_for(n);
            let name = Path::new("<bench>");
            let case = Case::from_ron(&case_text(dx, 1.3), name).unwrap();
            case.validate(name).unwrap();
            let built = scene::build(&case, name).unwrap();
            let got = built.fluid.len() as f64;
            assert!((got / n as f64 - 1.0).abs() < 0.15, "{n}: {got}");
        }
    }
}
