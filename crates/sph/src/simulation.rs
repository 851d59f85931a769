//! The time step, stage by stage (cf. rapier's `PhysicsPipeline::step`).
//!
//! Integration is kick-drift-kick (velocity Verlet), second order, with one
//! rate evaluation per step:
//!
//! 1. `time_step`: dt from the current state (acoustic, force, viscous criteria);
//! 2. `integrate` (first half): rho += dt/2 drho/dt; x += dt v', with
//!    v' = v + dt/2 a (v itself is kicked only once the step is healthy),
//!    in one pass with the next stage's count (`integrate.rs`);
//! 3. `outflow`: fluid that left the domain or entered a sink is removed, its mass counted;
//! 4. `neighbour_grid`: fluid re-sorted by cell, block ranges rebuilt;
//! 5. `wall_density`: at the predicted state v' + dt/2 a, rho + dt/2 drho/dt,
//!    extrapolated and mDBC walls take their density from the fluid;
//!    pressures from eq. (5);
//! 6. `fluid_rates`: continuity (eq. 3, with optional density diffusion) and
//!    momentum (eq. 4) of the fluid at the same predicted state, and every
//!    active wall particle's continuity rate (eq. 3), in one pass over the
//!    fluid's pairs ([`crate::fluid_rates`]);
//! 7. `diagnostics`: the new rates checked for NaN, the energy's rates;
//! 8. `integrate` (second half): rho += dt/2 drho_new, the free-surface
//!    floor, and the end checked (finite, densities within the band) in
//!    one pass; only then the end's velocities v' + dt/2 a_new written. On
//!    failure the state goes back to the start of the step, without a copy
//!    of it (`StepStart`), its rates are evaluated afresh there, and the
//!    failing state is kept for output.

use crate::awake_pool::{self, with_pool_awake};
use crate::bed_friction::{BedFriction, add_bed_friction};
use crate::boundary_model::{
    BoundaryModel, extrapolated_boundary_density, modified_dynamic_boundary_density,
};
use crate::density_diffusion::DensityDiffusion;
use crate::domain::{Domain, Sink, Solid};
use crate::equation_of_state::Tait;
use crate::error::SphError;
use crate::fluid_rates::{BandPlan, FluidRate, FluidRatesOut, SurfaceSums, fluid_rates_planned};
use crate::interaction::{PairSets, SetView};
use crate::kernel::{CubicSpline, KernelKind, SmoothingKernel, WendlandC2};
use crate::momentum::{ForcePower, MomentumTerms, Tension};
use crate::neighbour_grid::{CellLattice, NeighbourGrid};
use crate::params::SchemeParams;
use crate::particles::{
    BoundaryParticles, FluidParticles, Vec3, gather_records_through, gather_through,
};
use crate::predicted_state::{
    Densities, Predicted, PredictedDensity, Vec3f, load_velocity, store_velocity,
};
use crate::reduce::{first_where, max_by, sum_by};
use crate::scatter::update_at;
use crate::simd::F64x4;
use crate::time_step::{Limiter, stable_dt};
use rayon::prelude::*;
use std::sync::Arc;
use std::time::{Duration, Instant};

mod integrate;
mod restart;
pub use restart::SimulationState;

/// Wall time spent in each stage since the start of the run.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StageTimes {
    pub neighbour_grid: Duration,
    /// The walls' density: their continuity rate, or mDBC / extrapolation from the fluid.
    pub wall_density: Duration,
    /// The fluid's continuity and momentum, one pass.
    pub fluid_rates: Duration,
    pub integrate: Duration,
    pub diagnostics: Duration,
}

impl StageTimes {
    /// The time spent in each stage since `earlier` (an earlier reading of the same run).
    pub fn since(&self, earlier: &StageTimes) -> StageTimes {
        StageTimes {
            neighbour_grid: self.neighbour_grid - earlier.neighbour_grid,
            wall_density: self.wall_density - earlier.wall_density,
            fluid_rates: self.fluid_rates - earlier.fluid_rates,
            integrate: self.integrate - earlier.integrate,
            diagnostics: self.diagnostics - earlier.diagnostics,
        }
    }

    pub fn total(&self) -> Duration {
        self.neighbour_grid
            + self.wall_density
            + self.fluid_rates
            + self.integrate
            + self.diagnostics
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug)]
pub struct StepReport {
    pub dt: f64,
    pub limiter: Limiter,
    /// Pairs within the support evaluated in the force loop.
    pub interactions: u64,
    /// Fluid particles removed this step (left the domain or entered a sink).
    pub removed: usize,
}

/// The energy a run has turned into something other than kinetic, potential
/// or elastic energy, integrated over its steps (trapezoidal rule over the rate
/// evaluations) [J]. See [`Simulation::energy_budget`].
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
struct EnergyLedger {
    /// -integral of sum m v . a_viscous dt (physical + artificial viscosity).
    dissipated: f64,
    /// -integral of the density diffusion's elastic power dt.
    diffusion: f64,
    /// Kinetic + potential + elastic energy of the fluid removed (outflow, sink).
    removed: f64,
    /// Minus the elastic energy that raising c_s added (the equation of state
    /// stiffens under the same densities; see [`crate::SoundSpeedRule`]).
    #[serde(default)]
    sound_speed_raise: f64,
    /// The elastic energy the free-surface floor took away (see
    /// [`crate::free_surface`]).
    #[serde(default)]
    free_surface_floor: f64,
    /// integral of sum_b m_b P_b/rho_b^2 (continuity rate of b) dt: the energy the
    /// walls took from the fluid. With dynamic walls it is their elastic energy
    /// (a state, so this stays unused); extrapolated walls hold none, and what
    /// they took is what that model does not conserve.
    wall_intake: f64,
    /// The viscous, diffusion and wall powers [W] at the last rate evaluation.
    viscous_power: f64,
    diffusion_power: f64,
    wall_power: f64,
}

/// The energy of the fluid and the walls at one instant \[J\]; `total` is
/// constant for the exact equations without density diffusion, and what it
/// does change by is the budget's drift (see [`Simulation::energy_budget`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnergyBudget {
    /// sum m v^2 / 2 of the fluid.
    pub kinetic: f64,
    /// sum -m g . x of the fluid (zero at the origin).
    pub potential: f64,
    /// sum m e(rho) of the fluid, e(rho) = integral from rho0 to rho of P / rho^2 (Tait, closed form).
    pub elastic_fluid: f64,
    /// The same for the boundary particles (their density is a state of its
    /// own) with dynamic walls; with extrapolated walls, the energy the walls
    /// took from the fluid since the start (see `EnergyLedger::wall_intake`).
    pub elastic_boundary: f64,
    /// Dissipated by the viscous term since the start (physical + artificial).
    pub dissipated: f64,
    /// The part of `dissipated` due to the artificial viscosity.
    pub dissipated_artificial: f64,
    /// Taken by density diffusion since the start (it changes densities, so
    /// elastic energy, with no work done; it can have either sign).
    pub density_diffusion: f64,
    /// Energy of the fluid that left through the domain box or a sink.
    pub removed: f64,
    /// Minus the elastic energy added by raising c_s to follow the flow
    /// (zero for a fixed c_s): the raise does no work on the particles.
    #[serde(default)]
    pub sound_speed_raise: f64,
    /// The elastic energy that the free-surface density floor took from the
    /// fluid (zero without it): raising a density to rho0 does no work.
    #[serde(default)]
    pub free_surface_floor: f64,
}

impl EnergyBudget {
    /// Kinetic + potential + elastic + dissipated + diffusion + removed +
    /// sound-speed raise.
    pub fn total(&self) -> f64 {
        self.kinetic
            + self.potential
            + self.elastic_fluid
            + self.elastic_boundary
            + self.dissipated
            + self.density_diffusion
            + self.removed
            + self.sound_speed_raise
            + self.free_surface_floor
    }
}

/// Elastic energy per unit mass e(rho) = integral from rho0 to rho of P / rho'^2
/// drho' for Tait's P = P0 ((rho/rho0)^gamma - 1): with r = rho / rho0,
/// e = P0/rho0 [(r^(gamma-1) - 1)/(gamma-1) + 1/r - 1] (gamma P0 / rho0 (r-1)^2 / 2
/// near rho0). Written with expm1/ln_1p so that |r - 1| ~ 1e-4 keeps its digits.
fn elastic_energy_per_mass(eos: &Tait, rho: f64) -> f64 {
    let x = (rho - eos.rho0) / eos.rho0;
    let g1 = (eos.gamma - 1) as f64;
    let power_part = if eos.gamma == 1 {
        x.ln_1p()
    } else {
        (g1 * x.ln_1p()).exp_m1() / g1
    };
    eos.p0 / eos.rho0 * (power_part - x / (1.0 + x))
}

/// The rates d v / dt and d rho / dt at the current state.
#[derive(Clone, Debug, Default)]
struct Rates {
    /// Per fluid particle, (d rho / dt, d v / dt) in one f32 record: the
    /// fluid pass sums into these records, so the rates need no array of
    /// their own (16 bytes per particle).
    fluid: Vec<FluidRate>,
    /// One entry per boundary particle, non-zero only for `rated_boundary`.
    drho_boundary: Vec<f64>,
    /// The boundary particles whose rate was evaluated last (the active
    /// boundary of that evaluation); all others have a zero rate.
    rated_boundary: Vec<u32>,
}

impl Rates {
    /// d v / dt of fluid particle `i`.
    #[inline]
    fn acc(&self, i: usize) -> Vec3 {
        self.fluid[i].acc()
    }

    /// d rho / dt of fluid particle `i`.
    #[inline]
    fn drho(&self, i: usize) -> f64 {
        self.fluid[i].drho()
    }

    /// The fluid's rates at rest: a state whose rates are still to be evaluated.
    fn zero_fluid(&mut self, n: usize) {
        self.fluid.clear();
        self.fluid.resize(n, FluidRate::default());
    }

    /// The boundary rates that may be non-zero, in `rated_boundary` order.
    fn rated_boundary_values(&self) -> Vec<f64> {
        self.rated_boundary
            .iter()
            .map(|&i| self.drho_boundary[i as usize])
            .collect()
    }

    /// Replaces the boundary rates by `values` on `rated` (zero elsewhere).
    fn set_boundary_rates(&mut self, rated: &[u32], values: &[f64]) {
        for &i in &self.rated_boundary {
            self.drho_boundary[i as usize] = 0.0;
        }
        for (&i, &v) in rated.iter().zip(values) {
            self.drho_boundary[i as usize] = v;
        }
        // Reuses the list's allocation: this runs every step.
        self.rated_boundary.clear();
        self.rated_boundary.extend_from_slice(rated);
    }
}

/// The fluid and boundary as the pair loops see them at the predicted state
/// `pred` (the state the rates are evaluated at: `Simulation::predict`),
/// whose densities are stored as deviations from `rho0`.
fn pair_sets<'a, K: SmoothingKernel>(
    kernel: K,
    grid: &'a NeighbourGrid,
    (fluid, boundary): (&'a FluidParticles, &'a BoundaryParticles),
    pred: &'a Predicted,
    rho0: f64,
) -> PairSets<'a, K> {
    PairSets {
        kernel,
        grid,
        fluid: SetView {
            pos: &fluid.pos,
            vel: &pred.vel,
            mass: &fluid.mass,
            density: Densities {
                stored: &pred.fluid,
                rho0,
            },
        },
        boundary: SetView {
            pos: &boundary.pos,
            vel: &[],
            mass: &boundary.mass,
            density: Densities {
                stored: &pred.boundary,
                rho0,
            },
        },
    }
}

/// What a step keeps to go back to its start when it goes unstable, short
/// of a copy of the fluid (48 bytes per particle).
///
/// The step leaves the start in what it holds anyway:
/// - the velocities v are not written until the step is found healthy
///   (the drift and the end are computed from v and the rates);
/// - the drift moved each particle by dt v', with v' the mean of v and the
///   stored prediction v_pred = v + dt a_start ([`drift_velocity`]), which
///   is recomputed bit for bit from what the step keeps: x_start = x - dt v'
///   to a unit or two in the last place of x;
/// - the density is kept as it was (4 bytes per particle, the fluid's own
///   f32 deviation): the step kicks it in place;
/// - the boundary densities a step changes are few (the active boundary):
///   an undo log in the simulation;
/// - the rates are not kept (32 bytes per particle): a restored state gets
///   them evaluated afresh, as a new run's first state does.
#[derive(Clone, Debug)]
struct StepStart {
    /// Each fluid particle's stored density deviation at the start of the
    /// step, in the fluid's current order (sorted and thinned with it).
    rho: Vec<f32>,
    /// The fluid this step's outflow removed, as it was at the step's start.
    removed: FluidParticles,
    totals: Totals,
}

/// The boundary densities a step changed, as they were at its start, for a
/// failed step to put back ([`StepStart`]): each wall once, the first time
/// the step changes it (12 bytes a wall: the half-kicks and the densities
/// set from the fluid change the active boundary, the same walls two or
/// three times), found by one bit per boundary particle.
#[derive(Clone, Debug, Default)]
struct BoundaryUndo {
    walls: Vec<u32>,
    rho: Vec<f64>,
    /// Bit `w % 64` of word `w / 64`: wall `w` is in `walls`. (A binary
    /// search in the earlier calls' lists cost 1.3 ms a step over
    /// Malpasset's 10^5 active walls at 10 m.)
    kept: Vec<u64>,
}

impl BoundaryUndo {
    fn clear(&mut self) {
        for &w in &self.walls {
            self.kept[w as usize / 64] &= !(1 << (w % 64));
        }
        self.walls.clear();
        self.rho.clear();
    }

    /// Keeps `rho` of each wall of `changing` not kept yet.
    fn keep(&mut self, changing: &[u32], rho: &[f64]) {
        let words = rho.len().div_ceil(64);
        if self.kept.len() < words {
            self.kept.resize(words, 0);
        }
        if self.walls.is_empty() {
            // The step's first call: none is kept yet, so no test (a list
            // with a wall twice would keep it twice, the same density).
            self.walls.extend_from_slice(changing);
            self.rho.extend(changing.iter().map(|&w| rho[w as usize]));
            for &w in changing {
                self.kept[w as usize / 64] |= 1 << (w % 64);
            }
            return;
        }
        for &w in changing {
            let (word, bit) = (&mut self.kept[w as usize / 64], 1 << (w % 64));
            if *word & bit == 0 {
                *word |= bit;
                self.walls.push(w);
                self.rho.push(rho[w as usize]);
            }
        }
    }

    /// Puts the kept densities back.
    fn restore(&self, rho: &mut [f64]) {
        for (&w, &r) in self.walls.iter().zip(&self.rho) {
            rho[w as usize] = r;
        }
    }
}

/// v_pred = v + dt a, stored: the velocity the rates are evaluated at
/// (`Simulation::predict`), and the drift's other half ([`drift_velocity`]).
#[inline(always)]
fn predicted_velocity(v: &Vec3f, rate: &FluidRate, dt: f64) -> Vec3f {
    store_velocity(&(load_velocity(v) + rate.acc() * dt))
}

/// The velocity a step drifts by, v' = v + dt/2 a, taken as the mean of v
/// and the stored v_pred = v + dt a: both are kept through the step, so a
/// failed step recomputes it exactly (`StepStart`).
#[inline(always)]
fn drift_velocity(v: &Vec3f, v_pred: &Vec3f) -> Vec3 {
    0.5 * (load_velocity(v) + load_velocity(v_pred))
}

/// The velocity at the end of a step, v' + dt/2 a_new, from the stored v
/// and v_pred ([`drift_velocity`]) and the rates at the end; `half` is dt/2.
#[inline(always)]
fn end_velocity(v: &Vec3f, v_pred: &Vec3f, rate: &FluidRate, half: f64) -> Vec3 {
    drift_velocity(v, v_pred) + rate.acc() * half
}

/// The simulated time and what the run has accumulated: a failed step
/// restores them as one, and a checkpoint saves them as one.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
struct Totals {
    time: f64,
    mass_outflow: f64,
    particles_outflow: u64,
    mass_sink: f64,
    particles_sink: u64,
    energy: EnergyLedger,
}

/// A running simulation: particles, their rates and the neighbour grid.
pub struct Simulation {
    params: SchemeParams,
    fluid: FluidParticles,
    boundary: BoundaryParticles,
    domain: Domain,
    solid: Option<Arc<dyn Solid>>,
    sink: Option<Arc<dyn Sink>>,
    grid: NeighbourGrid,
    /// The fluid pass's bands for the grid as it is, made by
    /// `neighbour_grid` and taken by the next evaluation of the rates.
    band_plan: Option<BandPlan>,
    /// The fluid's largest speed and acceleration as the last step left
    /// it, for the next step's time step (None when not known).
    extremes: Option<(f64, f64)>,
    rates: Rates,
    pred: Predicted,
    /// Power of the pressure and viscous forces on the fluid at the last evaluation.
    force_power: ForcePower,
    /// Each fluid particle's kernel sum of volumes at the last evaluation,
    /// for the free-surface floor (empty without it).
    volume_sums: Vec<f64>,
    /// The fluid pass's kernel sums ([`SurfaceSums`]) at the last
    /// evaluation, when the floor or the bed friction wants them (empty
    /// otherwise): scratch, used where they are made.
    surface_sums: Vec<F64x4>,
    /// Which fluid particles `clamp_surface_tension` found at the surface
    /// at this step's predicted state (empty without the floor).
    surface_clamped: Vec<bool>,
    /// The boundary densities this step changed, as they were at its start.
    boundary_undo: BoundaryUndo,
    /// What this step needs to go back to its start ([`StepStart`]).
    start: StepStart,
    totals: Totals,
    steps: u64,
    mass_initial: f64,
    interactions: u64,
    /// Sum over steps of the active boundary's size.
    active_boundary_steps: u64,
    times: StageTimes,
    failed: Option<FluidParticles>,
}

impl Simulation {
    /// Sets up a run. Boundary densities start from the fluid pressure
    /// extrapolated hydrostatically to each boundary particle, so that walls
    /// hold the initial water column from the first step.
    pub fn new(
        params: SchemeParams,
        fluid: FluidParticles,
        mut boundary: BoundaryParticles,
        domain: Domain,
        solid: Option<Arc<dyn Solid>>,
    ) -> Result<Self, SphError> {
        params.validate().map_err(SphError::InvalidSetup)?;
        if fluid.is_empty() {
            return Err(SphError::InvalidSetup(
                "there are no fluid particles".into(),
            ));
        }
        if params.boundary == BoundaryModel::ModifiedDynamic {
            if boundary.ghost.len() != boundary.len() {
                return Err(SphError::InvalidSetup(format!(
                    "{} ghost offsets for {} boundary particles",
                    boundary.ghost.len(),
                    boundary.len()
                )));
            }
            if !boundary.is_empty() && boundary.ghost.iter().all(|g| *g == Vec3::zeros()) {
                return Err(SphError::InvalidSetup(
                    "modified_dynamic walls need each boundary particle's mirror image across the wall, and this scene gives none".into(),
                ));
            }
        }
        if params.boundary != BoundaryModel::ModifiedDynamic {
            // Only mDBC reads the ghost offsets: 24 bytes per boundary particle.
            boundary.ghost = Vec::new();
        }
        if let Some(i) = fluid.pos.iter().position(|p| !domain.contains(p)) {
            return Err(SphError::InvalidSetup(format!(
                "fluid particle {} at {:?} starts outside the domain {:?} .. {:?}",
                fluid.id[i], fluid.pos[i], domain.min, domain.max
            )));
        }
        let lattice = CellLattice::new(domain.min, domain.max, 2.0 * params.h);
        let (grid, order) = NeighbourGrid::new(lattice, &boundary.pos);
        boundary.permute(&order);
        let mut fluid = fluid;
        // Deviations from the equation of state's rho0 are the finest.
        fluid.rebase(params.eos.rho0);
        fluid.shrink_to_fit();
        let n = fluid.len();
        let mass_initial = sum_by(n, |i| fluid.mass_at(i));
        let start = StepStart {
            rho: Vec::new(),
            removed: fluid.empty_like(),
            totals: Totals::default(),
        };
        let mut sim = Self {
            params,
            fluid,
            rates: Rates {
                fluid: vec![FluidRate::default(); n],
                drho_boundary: vec![0.0; boundary.len()],
                rated_boundary: Vec::new(),
            },
            boundary,
            domain,
            solid,
            sink: None,
            grid,
            band_plan: None,
            extremes: None,
            pred: Predicted::default(),
            force_power: ForcePower::default(),
            volume_sums: Vec::new(),
            surface_sums: Vec::new(),
            surface_clamped: Vec::new(),
            boundary_undo: BoundaryUndo::default(),
            start,
            totals: Totals::default(),
            steps: 0,
            mass_initial,
            interactions: 0,
            active_boundary_steps: 0,
            times: StageTimes::default(),
            failed: None,
        };
        sim.neighbour_grid();
        let rho0 = sim.params.eos.rho0;
        sim.pred.boundary = (sim.boundary.rho.iter())
            .map(|&r| PredictedDensity::new(r, rho0, 0.0))
            .collect();
        sim.predict(0.0);
        // Walls hold the initial water from the first step: dynamic walls
        // start from the extrapolated hydrostatic pressure and then evolve it
        // by continuity; the other models set it from the fluid every evaluation.
        sim.set_boundary_density_from_fluid();
        // From now on only walls that take their density from the fluid read
        // its blocks around them (built from the next grid on).
        let from_fluid = sim.params.boundary.sets_wall_density_from_fluid();
        sim.grid.set_boundary_blocks(from_fluid);
        sim.predict(0.0);
        sim.evaluate_rates();
        Ok(sim)
    }

    /// Advances one step, no further than `t_end`.
    pub fn step(&mut self, t_end: f64) -> Result<StepReport, SphError> {
        // The step's loops are short: the other threads wait for them
        // awake ([`crate::awake_pool`]).
        with_pool_awake(|| self.advance(t_end))
    }

    /// [`Simulation::step`]'s stages.
    fn advance(&mut self, t_end: f64) -> Result<StepReport, SphError> {
        self.boundary_undo.clear();
        let t = Instant::now();
        // Found by the last step's kick, unless something came between.
        let (v_max, a_max) =
            (self.extremes.take()).unwrap_or_else(|| self.largest_speed_and_acceleration());
        self.follow_flow(v_max);
        self.times.diagnostics += t.elapsed();
        let t = Instant::now();
        let (mut dt, mut limiter) = self.time_step(v_max, a_max);
        if self.totals.time + dt >= t_end {
            dt = (t_end - self.totals.time).max(0.0);
            limiter = Limiter::EndOfRun;
        }
        self.times.diagnostics += t.elapsed();
        if dt < self.params.time_step.min_dt_s && limiter != Limiter::EndOfRun {
            let a = (0..self.fluid.len())
                .max_by(|&i, &j| {
                    self.rates
                        .acc(i)
                        .norm()
                        .total_cmp(&self.rates.acc(j).norm())
                })
                .unwrap_or(0);
            return Err(SphError::Unstable {
                step: self.steps,
                time: self.totals.time,
                particle: self.fluid.id[a],
                position: self.fluid.pos[a],
                reason: format!(
                    "the largest acceleration {:.3e} m/s^2: the time step collapsed to {dt:.3e} s",
                    self.rates.acc(a).norm()
                ),
            });
        }

        let t = Instant::now();
        let leaving = self.first_half(dt);
        self.times.integrate += t.elapsed();
        let removed = self.remove_outflow(dt, leaving);
        self.neighbour_grid();

        let t = Instant::now();
        self.predict(dt);
        self.times.integrate += t.elapsed();
        if self.params.boundary.sets_wall_density_from_fluid() {
            self.set_boundary_density_from_fluid();
        }
        let e = &self.totals.energy;
        let power_before = (e.viscous_power, e.diffusion_power, e.wall_power);
        let interactions = self.evaluate_rates();

        let t = Instant::now();
        // Rates that are not finite would leave nothing to go back from
        // (v' is recovered from the second kick as v - dt/2 a).
        let rates_finite = self.non_finite_rate();
        self.times.diagnostics += t.elapsed();
        if let Some(i) = rates_finite {
            let e = self.non_finite_rate_error(i, dt);
            return Err(self.return_to_step_start(dt, e, false));
        }

        let t = Instant::now();
        self.integrate_energy(dt, power_before);
        let unhealthy = self.second_half(dt);
        self.totals.time += dt;
        self.steps += 1;
        self.interactions += interactions;
        self.active_boundary_steps += self.grid.active_boundary.len() as u64;
        self.times.integrate += t.elapsed();
        if let Some(i) = unhealthy {
            let e = self.health_error(i, dt);
            self.steps -= 1;
            return Err(self.return_to_step_start(dt, e, true));
        }
        let t = Instant::now();
        self.extremes = Some(self.kick_velocities(dt));
        self.times.integrate += t.elapsed();
        // Empty between steps (its allocation is kept for the next).
        self.start.rho.clear();
        self.start.removed = self.fluid.empty_like();
        Ok(StepReport {
            dt,
            limiter,
            interactions,
            removed,
        })
    }

    /// The first fluid particle whose rates are not all finite.
    fn non_finite_rate(&self) -> Option<usize> {
        let rates = &self.rates.fluid;
        first_where(rates.len(), |i| !rates[i].is_finite())
    }

    fn non_finite_rate_error(&self, i: usize, dt: f64) -> SphError {
        SphError::Unstable {
            step: self.steps,
            time: self.totals.time + dt,
            particle: self.fluid.id[i],
            position: self.fluid.pos[i],
            reason: format!(
                "a non-finite rate (d rho/dt = {}, d v/dt = {:?})",
                self.rates.drho(i),
                self.rates.acc(i).as_slice()
            ),
        }
    }

    /// Puts the fluid, the walls and the totals back at the start of a
    /// failed step ([`StepStart`]), keeps the failing state for output, and
    /// evaluates the rates at the start again so that the simulation is
    /// whole: it can be saved or stepped on. `kicked`: the second half-kick
    /// of the densities was applied.
    fn return_to_step_start(&mut self, dt: f64, error: SphError, kicked: bool) -> SphError {
        let half = 0.5 * dt;
        // The end the step would have reached, for output.
        let mut failed = self.fluid.clone();
        for i in 0..failed.len() {
            let end = self.end_velocity(i, dt);
            failed.set_vel(i, &end);
            if !kicked {
                let rho = failed.rho_at(i) + self.rates.drho(i) * half;
                failed.set_rho(i, rho);
            }
        }
        self.failed = Some(failed);
        let f = &mut self.fluid;
        (&mut f.pos, &mut f.rho_deviation)
            .into_par_iter()
            .zip((&f.vel, &self.pred.vel, &self.start.rho))
            .for_each(|((x, rho), (v, v_pred, rho_start))| {
                // The velocity is the start's still (`StepStart`).
                *x -= drift_velocity(v, v_pred) * dt;
                *rho = *rho_start;
            });
        let removed = std::mem::replace(&mut self.start.removed, self.fluid.empty_like());
        self.fluid.append(removed);
        self.start.rho.clear();
        self.boundary_undo.restore(&mut self.boundary.rho);
        self.totals = self.start.totals;
        // The fluid is in the failed step's cell order (and what left is at
        // the end): the re-sort puts it in its own. Its rates are then
        // evaluated at that state itself (a zero-length prediction).
        let n = self.fluid.len();
        self.rates.zero_fluid(n);
        // The failed step's surface (the evaluation below finds it anew).
        self.volume_sums.clear();
        self.neighbour_grid();
        self.predict(0.0);
        if self.params.boundary.sets_wall_density_from_fluid() {
            self.set_boundary_density_from_fluid();
        }
        self.evaluate_rates();
        error
    }

    /// With the free-surface floor: the particles at the surface in the
    /// last evaluation (floored at its step's end) carry no tension at the
    /// predicted state either, so that the floor and the pressure agree.
    fn clamp_surface_tension(&mut self) {
        let Some(beta) = self.params.free_surface_floor else {
            return;
        };
        let n = self.fluid.len();
        let rho0 = self.params.eos.rho0;
        let sums = &self.volume_sums;
        self.surface_clamped.clear();
        // The first evaluation has no sums yet: none clamped.
        self.surface_clamped
            .extend((0..n).map(|i| sums.get(i).is_some_and(|&s| s < beta)));
        let pred = &mut self.pred;
        for (i, _) in self.surface_clamped.iter().enumerate().filter(|(_, c)| **c) {
            if pred.fluid[i].deviation < 0.0 {
                // rho0, where P = 0.
                pred.fluid[i] = PredictedDensity::new(rho0, rho0, 0.0);
            }
        }
    }

    /// Raises c_s when the rule says the flow has outrun it (eq. 6 with V the
    /// largest speed so far). The raise changes no particle, only the
    /// equation of state: the elastic energy it adds is booked in the ledger.
    /// Before the step keeps its start (`StepStart`), so that a failed step keeps it.
    fn follow_flow(&mut self, v_max: f64) {
        let (old, rule) = (self.params.eos, self.params.sound_speed_rule);
        // The flow's speed is at most the largest: only when that one calls
        // for a raise is the flow's own looked for.
        if rule.raised(old.sound_speed, v_max).is_none() {
            return;
        }
        let ignored = rule.ignored(self.fluid.len());
        // The flow's speed calls for a raise exactly when more than the
        // ignored particles do: counted, so that the selection below runs
        // only for a raise (while a few drops outrun c_s / 10, every step
        // gets here).
        if ignored > 0 {
            let (c, vel) = (old.sound_speed, &self.fluid.vel);
            let calling = vel
                .par_iter()
                .filter(|v| rule.raised(c, load_velocity(v).norm()).is_some())
                .count();
            if calling <= ignored {
                return;
            }
        }
        let v_flow = self.flow_speed(ignored, v_max);
        let Some(c) = rule.raised(old.sound_speed, v_flow) else {
            return;
        };
        let elastic_before = self.elastic_energy_state();
        self.params.eos = Tait::new(old.rho0, c, old.gamma);
        // e(rho) is proportional to P0 for a given rho / rho0.
        let added = (self.params.eos.p0 / old.p0 - 1.0) * elastic_before;
        self.totals.energy.sound_speed_raise -= added;
        tracing::debug!(
            time = self.totals.time,
            v_max,
            v_flow,
            c_s_before = old.sound_speed,
            c_s = c,
            "raised the speed of sound to follow the flow"
        );
    }

    /// The elastic energy that is a function of the state: the fluid's, and
    /// the dynamic walls' (other walls' density is not a state) [J].
    fn elastic_energy_state(&self) -> f64 {
        let (fluid, boundary) = self.elastic_energies();
        match self.params.boundary {
            BoundaryModel::Dynamic => fluid + boundary,
            BoundaryModel::Extrapolated | BoundaryModel::ModifiedDynamic => fluid,
        }
    }

    /// sum m e(rho) of the fluid and of the boundary particles [J].
    fn elastic_energies(&self) -> (f64, f64) {
        let (f, b, eos) = (&self.fluid, &self.boundary, &self.params.eos);
        let elastic = |m: f64, rho: f64| m * elastic_energy_per_mass(eos, rho);
        (
            sum_by(f.len(), |i| elastic(f.mass_at(i), f.rho_at(i))),
            sum_by(b.len(), |i| elastic(b.mass[i] as f64, b.rho[i])),
        )
    }

    fn time_step(&self, v_max: f64, a_max: f64) -> (f64, Limiter) {
        let p = &self.params;
        stable_dt(
            &p.time_step,
            p.h,
            p.eos.sound_speed,
            v_max,
            a_max,
            p.effective_viscosity() / p.eos.rho0,
        )
    }

    /// The velocity at the end of the step, v' + dt/2 a_new, of fluid
    /// particle `i` (once the rates at the end are in).
    #[inline(always)]
    fn end_velocity(&self, i: usize, dt: f64) -> Vec3 {
        end_velocity(
            &self.fluid.vel[i],
            &self.pred.vel[i],
            &self.rates.fluid[i],
            0.5 * dt,
        )
    }

    /// Removes fluid outside the domain or inside the sink; returns how many
    /// (`leaving`, counted by the drift: nothing to do when none left).
    /// What it removes is kept as it was at the step's start (`StepStart`),
    /// from the drift `dt` and the half-kick's rates.
    fn remove_outflow(&mut self, dt: f64, leaving: usize) -> usize {
        if leaving == 0 {
            return 0;
        }
        // 0: stays, 1: left the domain, 2: absorbed by the sink.
        let fate: Vec<u8> = self
            .fluid
            .pos
            .par_iter()
            .map(|p| {
                if !self.domain.contains(p) {
                    1
                } else if self.sink.as_ref().is_some_and(|s| s.absorbs(p)) {
                    2
                } else {
                    0
                }
            })
            .collect();
        let removed = fate.iter().filter(|f| **f != 0).count();
        if removed > 0 {
            // Summed in index order: deterministic.
            for (i, f) in fate.iter().enumerate() {
                let m = self.fluid.mass_at(i);
                if *f != 0 {
                    // At the state it left in: x, v', rho'.
                    let v = self.drift_velocity_now(i, dt);
                    self.totals.energy.removed += self.particle_energy_at(i, &v);
                }
                match f {
                    1 => {
                        self.totals.mass_outflow += m;
                        self.totals.particles_outflow += 1;
                    }
                    2 => {
                        self.totals.mass_sink += m;
                        self.totals.particles_sink += 1;
                    }
                    _ => {}
                }
            }
            for i in (0..self.fluid.len()).filter(|&i| fate[i] != 0) {
                // As in `return_to_step_start`: v is still the start's.
                let x_start = self.fluid.pos[i] - self.drift_velocity_now(i, dt) * dt;
                let (f, removed) = (&self.fluid, &mut self.start.removed);
                removed.id.push(f.id[i]);
                removed.pos.push(x_start);
                removed.vel.push(f.vel[i]);
                removed.rho_deviation.push(self.start.rho[i]);
                removed.mass.push(f.mass[i]);
            }
            let keep: Vec<bool> = fate.iter().map(|f| *f == 0).collect();
            self.fluid.retain(&keep);
            let mut k = keep.iter();
            self.start.rho.retain(|_| *k.next().unwrap());
            let mut k = keep.iter();
            self.rates.fluid.retain(|_| *k.next().unwrap());
            if !self.volume_sums.is_empty() {
                let mut k = keep.iter();
                self.volume_sums.retain(|_| *k.next().unwrap());
            }
        }
        removed
    }

    fn neighbour_grid(&mut self) {
        let t = Instant::now();
        // The predicted state is free until `predict`: its densities' array
        // (8 bytes per particle) holds the sort's keys and carries the
        // reordering, and its velocities' the permutation, so that these
        // allocate nothing.
        let n = self.fluid.len();
        let (buffer, order, marks) = self.pred.scratch(n);
        self.grid.update_fluid_in(&self.fluid.pos, buffer, order);
        let grid = &self.grid;
        let (rates, start_rho) = (&mut self.rates.fluid, &mut self.start.rho);
        let volume_sums = &mut self.volume_sums;
        // The fluid pass's bands come from the grid alone: planned here,
        // beside the reordering, on whichever thread is free of it.
        let plan = self.fluid.permute(order, buffer, marks, |buffer| {
            let (plan, ()) = awake_pool::join(
                || BandPlan::new(grid),
                || {
                    gather_records_through(rates, order, buffer);
                    // Only within a step (`StepStart`); empty otherwise.
                    if !start_rho.is_empty() {
                        gather_through(start_rho, order, buffer);
                    }
                    if !volume_sums.is_empty() {
                        gather_through(volume_sums, order, buffer);
                    }
                },
            );
            plan
        });
        self.band_plan = Some(plan);
        self.times.neighbour_grid += t.elapsed();
    }

    /// The state the rates are evaluated at: v + dt a (v is still the
    /// step's start), rho + dt/2 drho/dt (rho already holds the half-kicked
    /// value), and P / rho^2 there;
    /// for walls whose density is a state (dynamic, and mDBC where it falls
    /// back to dynamic) also theirs, before
    /// [`Simulation::set_boundary_density_from_fluid`] sets the others.
    fn predict(&mut self, dt: f64) {
        let half = 0.5 * dt;
        let eos = self.params.eos;
        let n = self.fluid.len();
        // Written over last step's buffers: no second copy at the peak.
        let pred = &mut self.pred;
        pred.vel.resize(n, Default::default());
        pred.fluid.resize(n, PredictedDensity::default());
        let rho0 = self.fluid.rho0;
        (&mut pred.vel, &mut pred.fluid)
            .into_par_iter()
            .zip((
                &self.fluid.vel,
                &self.fluid.rho_deviation,
                &self.rates.fluid,
            ))
            .for_each(|((v_pred, stored), (v, deviation, rate))| {
                *v_pred = predicted_velocity(v, rate, dt);
                let r = rho0 + *deviation as f64 + rate.drho() * half;
                *stored = PredictedDensity::new(r, eos.rho0, eos.pressure(r) / (r * r));
            });
        self.clamp_surface_tension();
        if !self.params.boundary.integrates_wall_density() {
            // Set from the predicted fluid by the density-rate stage.
            return;
        }
        // Only the active boundary is read by the pair loops.
        let (rho, drho) = (&self.boundary.rho, &self.rates.drho_boundary);
        update_at(
            &self.grid.active_boundary,
            &mut self.pred.boundary,
            |i, _| {
                let r = (rho[i] + drho[i] * half).max(eos.rho0);
                PredictedDensity::new(r, eos.rho0, eos.pressure(r) / (r * r))
            },
        );
    }

    /// Sets the active boundary's density (and its predicted density and
    /// P / rho^2) from the predicted fluid state: by mDBC
    /// ([`modified_dynamic_boundary_density`]) for those walls, otherwise the
    /// pressure extrapolated hydrostatically ([`extrapolated_boundary_density`],
    /// also the dynamic walls' start). The rest of the boundary, out of the
    /// fluid's reach, stays as it is.
    fn set_boundary_density_from_fluid(&mut self) {
        let h = self.params.h;
        let t = Instant::now();
        let rho = match self.params.kernel {
            KernelKind::CubicSpline => self.boundary_density_from_fluid(CubicSpline::new(h)),
            KernelKind::WendlandC2 => self.boundary_density_from_fluid(WendlandC2::new(h)),
        };
        let eos = self.params.eos;
        // All the active boundary, of which those with fluid near change.
        (self.boundary_undo).keep(&self.grid.active_boundary, &self.boundary.rho);
        for (&i, r) in self.grid.active_boundary.iter().zip(rho) {
            let Some(r) = r else { continue };
            let i = i as usize;
            self.boundary.rho[i] = r;
            self.pred.boundary[i] = PredictedDensity::new(r, eos.rho0, eos.pressure(r) / (r * r));
        }
        self.times.wall_density += t.elapsed();
    }

    fn boundary_density_from_fluid<K: SmoothingKernel>(&self, kernel: K) -> Vec<Option<f64>> {
        let p = &self.params;
        let particles = (&self.fluid, &self.boundary);
        let sets = pair_sets(kernel, &self.grid, particles, &self.pred, p.eos.rho0);
        match p.boundary {
            BoundaryModel::ModifiedDynamic => {
                modified_dynamic_boundary_density(&sets, &self.boundary.ghost, p.eos.rho0)
            }
            BoundaryModel::Dynamic | BoundaryModel::Extrapolated => {
                extrapolated_boundary_density(&sets, &p.eos, p.gravity)
                    .into_iter()
                    .map(Some)
                    .collect()
            }
        }
    }

    /// Density rates and accelerations at the predicted state; returns the
    /// number of pair interactions in the force loop.
    fn evaluate_rates(&mut self) -> u64 {
        let h = self.params.h;
        match self.params.kernel {
            KernelKind::CubicSpline => self.evaluate_rates_with(CubicSpline::new(h)),
            KernelKind::WendlandC2 => self.evaluate_rates_with(WendlandC2::new(h)),
        }
    }

    fn evaluate_rates_with<K: SmoothingKernel>(&mut self, kernel: K) -> u64 {
        let p = &self.params;
        let particles = (&self.fluid, &self.boundary);
        let sets = pair_sets(kernel, &self.grid, particles, &self.pred, p.eos.rho0);
        // The walls' rates are summed by the fluid pass: the last rated
        // ones back to zero first (the rest are zero).
        let t = Instant::now();
        let rates = &mut self.rates;
        update_at(&rates.rated_boundary, &mut rates.drho_boundary, |_, _| 0.0);
        rates.rated_boundary.clear();
        rates
            .rated_boundary
            .extend_from_slice(&self.grid.active_boundary);
        self.times.wall_density += t.elapsed();

        let t = Instant::now();
        let diffusion = p
            .density_diffusion
            .map(|delta| DensityDiffusion::new(delta, p.h, &p.eos, p.gravity, p.eta2()));
        let mut terms = MomentumTerms::new(
            p.gravity,
            p.effective_viscosity(),
            p.xi,
            p.eta2(),
            p.wall_viscosity_factor,
        );
        terms.tension = p.tensile_correction.map(|t| Tension {
            epsilon: t.epsilon,
            inv_w_spacing: 1.0 / kernel.w(t.spacing),
        });
        let wants_sums = p.free_surface_floor.is_some() || p.bed_friction.is_some();
        let out = FluidRatesOut {
            rates: &mut rates.fluid,
            drho_boundary: &mut rates.drho_boundary,
            surface_sums: wants_sums.then_some(&mut self.surface_sums),
        };
        // Planned with the grid it was evaluated on (`neighbour_grid`
        // always comes first).
        let plan = (self.band_plan.take()).unwrap_or_else(|| BandPlan::new(&self.grid));
        let mut found = fluid_rates_planned(&plan, &sets, diffusion.as_ref(), &terms, out);
        if p.free_surface_floor.is_some() {
            let volumes = self.surface_sums.iter().map(|s| s.0[SurfaceSums::VOLUME]);
            self.volume_sums.clear();
            self.volume_sums.extend(volumes);
        }
        if let Some(manning_n) = p.bed_friction {
            let friction = BedFriction {
                manning_n,
                gravity: p.gravity.norm(),
            };
            let (vel, mass) = (&self.pred.vel, &self.fluid.mass);
            let sums = &self.surface_sums;
            // Dissipated, as the viscous forces' work is.
            found.power.viscous += add_bed_friction(&friction, &mut rates.fluid, vel, mass, sums);
        }
        self.force_power = found.power;
        self.times.fluid_rates += t.elapsed();
        let t = Instant::now();
        self.energy_rates();
        self.times.diagnostics += t.elapsed();
        found.interactions
    }

    /// The viscous and density-diffusion powers at the state the rates were
    /// just evaluated at. Without diffusion, the continuity equation (3) and
    /// the pressure part of (4) exchange energy exactly: for every pair,
    /// sum m P/rho^2 d rho/dt (fluid and boundary) + sum m v . a_pressure = 0
    /// (boundary particles at rest included). What the sum is not zero by is
    /// the diffusion term's elastic power, computed so without a pair loop of its own.
    fn energy_rates(&mut self) {
        let n = self.rates.fluid.len();
        let (f, fp) = (&self.fluid, &self.force_power);
        let viscous = fp.viscous;
        let fluid = fp.pressure
            + sum_by(n, |i| {
                f.mass_at(i) * self.pred.fluid[i].p_over_rho2 as f64 * self.rates.drho(i)
            });
        let active = &self.grid.active_boundary;
        let boundary = sum_by(active.len(), |k| {
            let i = active[k] as usize;
            let rate = self.rates.drho_boundary[i];
            self.boundary.mass[i] as f64 * self.pred.boundary[i].p_over_rho2 as f64 * rate
        });
        self.totals.energy.viscous_power = viscous;
        self.totals.energy.diffusion_power = fluid + boundary;
        self.totals.energy.wall_power = boundary;
    }

    /// Adds this step's dissipated, diffused and wall energy (trapezoidal rule
    /// over the powers at the step's start and end) once the rates at its end are in.
    fn integrate_energy(&mut self, dt: f64, (viscous, diffusion, wall): (f64, f64, f64)) {
        let e = &mut self.totals.energy;
        e.dissipated -= 0.5 * dt * (viscous + e.viscous_power);
        e.diffusion -= 0.5 * dt * (diffusion + e.diffusion_power);
        e.wall_intake += 0.5 * dt * (wall + e.wall_power);
    }

    /// Kinetic + potential + elastic energy of fluid particle i at
    /// velocity `v` [J].
    fn particle_energy_at(&self, i: usize, v: &Vec3) -> f64 {
        let (f, p) = (&self.fluid, &self.params);
        f.mass_at(i)
            * (0.5 * v.norm_squared() - p.gravity.dot(&f.pos[i])
                + elastic_energy_per_mass(&p.eos, f.rho_at(i)))
    }

    /// v' of fluid particle `i` during a step, before its rate evaluation
    /// ([`drift_velocity`]).
    fn drift_velocity_now(&self, i: usize, dt: f64) -> Vec3 {
        let v = &self.fluid.vel[i];
        drift_velocity(v, &predicted_velocity(v, &self.rates.fluid[i], dt))
    }

    // ---- read access for drivers and diagnostics ----

    pub fn params(&self) -> &SchemeParams {
        &self.params
    }
    pub fn fluid(&self) -> &FluidParticles {
        &self.fluid
    }
    pub fn boundary(&self) -> &BoundaryParticles {
        &self.boundary
    }
    pub fn domain(&self) -> &Domain {
        &self.domain
    }
    pub fn time(&self) -> f64 {
        self.totals.time
    }
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Pairs evaluated in the force loop since the start.
    pub fn interactions(&self) -> u64 {
        self.interactions
    }
    /// Boundary particles that took part in a step, on average: those with
    /// fluid within reach (the rest of the terrain costs nothing).
    pub fn active_boundary_mean(&self) -> f64 {
        self.active_boundary_steps as f64 / self.steps.max(1) as f64
    }
    /// Boundary particles with fluid in reach at the last step.
    pub fn active_boundary_last(&self) -> usize {
        self.grid.active_boundary.len()
    }
    pub fn stage_times(&self) -> StageTimes {
        self.times
    }
    /// The fluid state of the step that failed, once, after [`Simulation::step`] returned Unstable.
    pub fn take_failed_state(&mut self) -> Option<FluidParticles> {
        self.failed.take()
    }
    /// Pressure of each fluid particle, eq. (5).
    pub fn fluid_pressure(&self) -> Vec<f64> {
        let rho0 = self.fluid.rho0;
        self.fluid
            .rho_deviation
            .par_iter()
            .map(|&d| self.params.eos.pressure(rho0 + d as f64))
            .collect()
    }
    pub fn mass_initial(&self) -> f64 {
        self.mass_initial
    }
    pub fn mass_now(&self) -> f64 {
        sum_by(self.fluid.len(), |i| self.fluid.mass_at(i))
    }
    pub fn mass_outflow(&self) -> f64 {
        self.totals.mass_outflow
    }
    pub fn particles_outflow(&self) -> u64 {
        self.totals.particles_outflow
    }
    /// Mass absorbed by the sink \[kg\].
    pub fn mass_sink(&self) -> f64 {
        self.totals.mass_sink
    }
    pub fn particles_sink(&self) -> u64 {
        self.totals.particles_sink
    }
    /// Fluid entering `sink` is removed from now on and counted by
    /// [`Simulation::mass_sink`]; mass initial = now + outflow + sink.
    pub fn set_sink(&mut self, sink: Arc<dyn Sink>) {
        self.sink = Some(sink);
    }
    /// Fluid particles inside a wall or the ground (0 without a solid).
    pub fn particles_in_solid(&self) -> usize {
        match &self.solid {
            Some(s) => self.fluid.pos.par_iter().filter(|p| s.contains(p)).count(),
            None => 0,
        }
    }
    /// Kinetic energy sum m v^2 / 2 \[J\].
    pub fn kinetic_energy(&self) -> f64 {
        sum_by(self.fluid.len(), |i| {
            0.5 * self.fluid.mass_at(i) * self.fluid.vel_at(i).norm_squared()
        })
    }
    /// Potential energy sum -m g . x \[J\] (zero at the origin).
    pub fn potential_energy(&self) -> f64 {
        sum_by(self.fluid.len(), |i| {
            -self.fluid.mass_at(i) * self.params.gravity.dot(&self.fluid.pos[i])
        })
    }
    /// The energy budget now: kinetic + potential + elastic (fluid and
    /// boundary) energy, and what viscosity, density diffusion and the outflow
    /// took since the start. Its `total` changes only by what the scheme does
    /// not conserve: the time integration's error (second order in dt), the
    /// boundary density clamp at rho0 (which drops the walls' elastic energy
    /// below rho0), and rounding.
    pub fn energy_budget(&self) -> EnergyBudget {
        let p = &self.params;
        let (elastic_fluid, elastic_boundary) = self.elastic_energies();
        let mu = p.effective_viscosity();
        let artificial_share = if mu > 0.0 {
            1.0 - p.viscosity / mu
        } else {
            0.0
        };
        EnergyBudget {
            kinetic: self.kinetic_energy(),
            potential: self.potential_energy(),
            elastic_fluid,
            elastic_boundary: match p.boundary {
                BoundaryModel::Dynamic => elastic_boundary,
                BoundaryModel::Extrapolated | BoundaryModel::ModifiedDynamic => {
                    self.totals.energy.wall_intake
                }
            },
            dissipated: self.totals.energy.dissipated,
            dissipated_artificial: self.totals.energy.dissipated * artificial_share,
            density_diffusion: self.totals.energy.diffusion,
            removed: self.totals.energy.removed,
            sound_speed_raise: self.totals.energy.sound_speed_raise,
            free_surface_floor: self.totals.energy.free_surface_floor,
        }
    }
    /// Largest fluid speed [m/s].
    pub fn max_speed(&self) -> f64 {
        max_by(self.fluid.len(), |i| self.fluid.vel_at(i).norm())
    }

    /// The largest fluid speed once the `ignored` fastest particles are left
    /// out (`v_max` itself when none are).
    fn flow_speed(&self, ignored: usize, v_max: f64) -> f64 {
        let n = self.fluid.len();
        if ignored == 0 || ignored >= n {
            return v_max;
        }
        let mut speeds: Vec<f64> = (self.fluid.vel.par_iter())
            .map(|v| load_velocity(v).norm())
            .collect();
        // The (ignored + 1)-th largest: the same value whatever the order.
        let (_, v, _) = speeds.select_nth_unstable_by(ignored, |a, b| b.total_cmp(a));
        *v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup;

    struct Below(f64);
    impl Sink for Below {
        fn absorbs(&self, p: &Vec3) -> bool {
            p.z < self.0
        }
    }

    fn test_params(dx: f64) -> SchemeParams {
        SchemeParams::for_tests(dx)
    }

    const BLOCK_DX: f64 = 0.05;

    /// A 0.2 x 0.2 x 0.3 m block of water at rho0 (not hydrostatic) in the
    /// corner of a 0.4 x 0.2 x 0.4 m tank, spacing [`BLOCK_DX`].
    fn collapsing_block(params: SchemeParams) -> Simulation {
        let dx = BLOCK_DX;
        let (lo, hi) = (Vec3::zeros(), Vec3::new(0.4, 0.2, 0.4));
        let mut fluid = FluidParticles::new(1000.0);
        let block = setup::lattice_box(lo, Vec3::new(0.2, 0.2, 0.3), dx);
        fluid.push_lattice(&block, dx, |_| 1000.0);
        let mut boundary = BoundaryParticles::default();
        boundary.push_lattice(&setup::tank_walls(lo, hi, dx, 3), dx, 1000.0);
        let domain = Domain {
            min: Vec3::new(-0.5, -0.5, -0.5),
            max: Vec3::new(1.0, 0.7, 1.0),
        };
        Simulation::new(params, fluid, boundary, domain, None).unwrap()
    }

    /// A fluid particle sliding over a floor at rest: with the wall viscosity
    /// factor 1 the floor drags it (Cleary's term against a wall at rest),
    /// with 0 it does not (free slip), and the pressure force is the same.
    #[test]
    fn the_wall_viscosity_factor_scales_the_drag_of_walls_and_nothing_else() {
        let dx = 0.05;
        let accelerate = |factor: f64| {
            let mut fluid = FluidParticles::new(1000.0);
            // Slightly compressed, so that the floor pushes it up too.
            fluid.push_lattice(&[Vec3::new(0.5, 0.5, dx / 2.0)], dx, |_| 1010.0);
            fluid.set_vel(0, &Vec3::new(1.0, 0.0, 0.0));
            let mut floor = BoundaryParticles::default();
            let layers =
                setup::lattice_box(Vec3::new(0.0, 0.0, -3.0 * dx), Vec3::new(1.0, 1.0, 0.0), dx);
            floor.push_lattice(&layers, dx, 1000.0);
            let params = SchemeParams {
                gravity: Vec3::zeros(),
                artificial_viscosity: 0.01,
                wall_viscosity_factor: factor,
                ..test_params(dx)
            };
            let domain = Domain {
                min: Vec3::new(-0.5, -0.5, -0.5),
                max: Vec3::new(1.5, 1.5, 1.5),
            };
            let sim = Simulation::new(params, fluid, floor, domain, None).unwrap();
            (sim.rates.acc(0), sim.force_power)
        };
        let (no_slip, p1) = accelerate(1.0);
        let (free_slip, p0) = accelerate(0.0);
        let (half, _) = accelerate(0.5);
        assert!(no_slip.x < -0.1, "{no_slip:?}");
        assert!(free_slip.x.abs() < 1e-9, "{free_slip:?}");
        assert!((half.x - 0.5 * no_slip.x).abs() < 1e-9 * no_slip.x.abs());
        assert!(p1.viscous < 0.0 && p0.viscous == 0.0);
        assert!(
            (no_slip.z - free_slip.z).abs() < 1e-9,
            "{no_slip:?} {free_slip:?}"
        );
        assert_eq!(p1.pressure, p0.pressure);
    }

    /// `now` is `before`, particle by particle (by id, in any order):
    /// positions to rounding (1e-15 m in a 0.4 m tank), velocities,
    /// densities and masses exactly.
    fn assert_same_state(now: &FluidParticles, before: &FluidParticles) {
        assert_eq!(now.len(), before.len());
        assert_eq!(now.rho0, before.rho0);
        let index: std::collections::HashMap<u32, usize> =
            now.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        for (j, id) in before.id.iter().enumerate() {
            let i = index[id];
            assert!((now.pos[i] - before.pos[j]).norm() < 1e-15, "particle {id}");
            assert_eq!(now.vel[i], before.vel[j], "particle {id}");
            assert_eq!(
                now.rho_deviation[i], before.rho_deviation[j],
                "particle {id}"
            );
            assert_eq!(now.mass[i], before.mass[j], "particle {id}");
        }
    }

    /// A step that leaves the density band puts the state back as it was
    /// before the step (to rounding, without a copy), keeps the failing
    /// state for output, and leaves a simulation that steps on (here with
    /// the band widened).
    #[test]
    fn a_failed_step_restores_the_state_and_the_run_can_go_on() {
        // Uniform density: the column compresses at the bottom as it falls.
        let mut sim = collapsing_block(SchemeParams {
            density_band: (0.999, 1.001),
            ..test_params(BLOCK_DX)
        });
        let mut failed = None;
        for _ in 0..2000 {
            let (before, t, steps) = (sim.fluid.clone(), sim.time(), sim.steps());
            let walls = sim.boundary.rho.clone();
            if let Err(e) = sim.step(1.0) {
                failed = Some(e);
                assert_eq!((sim.time(), sim.steps()), (t, steps));
                assert_same_state(&sim.fluid, &before);
                assert_eq!(sim.boundary.rho, walls);
                break;
            }
        }
        let failed = failed.expect("the column leaves a 0.1 % density band");
        assert!(matches!(failed, SphError::Unstable { .. }), "{failed}");
        assert!(sim.take_failed_state().is_some());
        // The restored rates are the restored state's own: with the band
        // widened, the run goes on.
        sim.params.density_band = (0.8, 1.25);
        let steps = sim.steps();
        for _ in 0..50 {
            sim.step(1.0).unwrap();
        }
        assert_eq!(sim.steps(), steps + 50);
        assert!(sim.rates.fluid.iter().all(|r| r.is_finite()));
        assert!((sim.mass_now() - sim.mass_initial()).abs() < 1e-12 * sim.mass_initial());
    }

    /// Rates that are not finite fail the step before its second kick, and
    /// the state still goes back: here one particle's density is NaN, so
    /// its pressure and every neighbour's rates are.
    #[test]
    fn a_step_with_non_finite_rates_goes_back_before_its_second_kick() {
        let mut sim = collapsing_block(test_params(BLOCK_DX));
        for _ in 0..10 {
            sim.step(1.0).unwrap();
        }
        let poisoned = 40;
        sim.fluid.rho_deviation[poisoned] = f32::NAN;
        let before = sim.fluid.clone();
        let err = sim.step(1.0).unwrap_err();
        assert!(err.to_string().contains("non-finite rate"), "{err}");
        let mut now = sim.fluid.clone();
        let mut was = before.clone();
        let id = before.id[poisoned];
        for f in [&mut now, &mut was] {
            let i = f.id.iter().position(|&j| j == id).unwrap();
            f.rho_deviation[i] = 0.0;
        }
        assert_same_state(&now, &was);
        assert!(sim.take_failed_state().is_some());
    }

    /// A failed step gives back what its outflow took: the particles, and
    /// the sink's count and mass.
    #[test]
    fn a_failed_step_gives_back_what_its_outflow_removed() {
        // The bottom layer (z = dx/2) starts inside the sink, and the band
        // is so narrow that the first step fails.
        let mut sim = collapsing_block(SchemeParams {
            density_band: (1.0 - 1e-12, 1.0 + 1e-12),
            ..test_params(BLOCK_DX)
        });
        sim.set_sink(Arc::new(Below(0.5 * BLOCK_DX + 1e-6)));
        let before = sim.fluid.clone();
        let err = sim.step(1.0).unwrap_err();
        assert!(matches!(err, SphError::Unstable { .. }), "{err}");
        assert_eq!((sim.particles_sink(), sim.mass_sink()), (0, 0.0));
        assert_same_state(&sim.fluid, &before);
        let failed = sim.take_failed_state().unwrap();
        assert_eq!(
            failed.len() + 16,
            before.len(),
            "the failed state has what stayed"
        );
        // Stepped on with a sane band, the sink takes the layer again.
        sim.params.density_band = (0.8, 1.25);
        sim.step(1.0).unwrap();
        assert_eq!(sim.particles_sink(), 16);
    }

    /// Boundary out of the fluid's reach takes no part in a step: a run with
    /// a far-away wall patch gives bit for bit the run without it, the patch
    /// stays at rest at rho0, and the active boundary is the tank's only.
    #[test]
    fn boundary_out_of_reach_costs_nothing_and_changes_nothing() {
        let dx = 0.05;
        let (lo, hi) = (Vec3::zeros(), Vec3::new(0.4, 0.2, 0.4));
        let tank = setup::tank_walls(lo, hi, dx, 3);
        let far = setup::lattice_box(Vec3::new(3.0, 0.0, 0.0), Vec3::new(4.0, 0.2, 0.15), dx);
        let run = |with_far: bool| {
            let mut fluid = FluidParticles::new(1000.0);
            let block = setup::lattice_box(lo, Vec3::new(0.2, 0.2, 0.3), dx);
            fluid.push_lattice(&block, dx, |_| 1000.0);
            let mut boundary = BoundaryParticles::default();
            boundary.push_lattice(&tank, dx, 1000.0);
            if with_far {
                boundary.push_lattice(&far, dx, 1000.0);
            }
            let domain = Domain {
                min: Vec3::new(-0.5, -0.5, -0.5),
                max: Vec3::new(4.5, 0.7, 1.0),
            };
            let mut sim = Simulation::new(test_params(dx), fluid, boundary, domain, None).unwrap();
            for _ in 0..60 {
                sim.step(1.0).unwrap();
            }
            sim
        };
        let (with, without) = (run(true), run(false));
        assert_eq!(with.fluid().pos, without.fluid().pos);
        assert_eq!(with.fluid().rho_deviation, without.fluid().rho_deviation);
        assert!(with.active_boundary_mean() <= tank.len() as f64);
        let far_rho: Vec<f64> = with
            .boundary()
            .pos
            .iter()
            .zip(&with.boundary().rho)
            .filter(|(p, _)| p.x > 2.0)
            .map(|(_, r)| *r)
            .collect();
        assert_eq!(far_rho.len(), far.len());
        assert!(far_rho.iter().all(|&r| r == 1000.0));
    }

    /// A block collapsing in a tank (seed scheme, no diffusion), with either
    /// wall model: viscosity dissipates, the diffusion account stays at
    /// rounding, and the budget kinetic + potential + elastic + dissipated
    /// (+ what extrapolated walls took) stays put to the time integration's
    /// error (the dynamic wall clamp's share included).
    #[test]
    fn the_energy_budget_closes_for_a_collapsing_block() {
        for model in [BoundaryModel::Dynamic, BoundaryModel::Extrapolated] {
            let mut sim = collapsing_block(SchemeParams {
                boundary: model,
                ..test_params(BLOCK_DX)
            });
            let start = sim.energy_budget();
            while sim.time() < 0.2 {
                sim.step(0.2).unwrap();
            }
            let end = sim.energy_budget();
            let mgh = sim.mass_initial() * 9.81 * 0.3;
            assert!(
                end.kinetic > 1e-3 * mgh,
                "{model:?}: the block moves: {end:?}"
            );
            assert!(end.dissipated > 0.0 && end.dissipated_artificial == 0.0);
            assert!(
                end.density_diffusion.abs() < 1e-9 * mgh,
                "{model:?}: {end:?}"
            );
            let drift = (end.total() - start.total()) / mgh;
            assert!(
                drift.abs() < 1e-3,
                "{model:?}: drift {drift:e}: {start:?} -> {end:?}"
            );
        }
    }

    /// With Manning's bed friction, a sheet of water two spacings deep
    /// sliding over a floor (free slip, so that the friction is all that
    /// holds it) slows as the law's ordinary differential equation says:
    /// du/dt = -g n^2 u^2 / d^(4/3) with d its depth, so u = u0 / (1 +
    /// g n^2 u0 t / d^(4/3)), at the sheet's middle, where its spreading
    /// has not arrived; without the friction it keeps its speed. The
    /// friction's work is dissipated and the budget closes.
    #[test]
    fn a_sheet_on_a_rough_floor_slows_as_mannings_law_says() {
        let dx = BLOCK_DX;
        let (u0, n, t_end) = (1.0, 0.03, 0.2);
        // Both layers within the support of the floor: the whole column.
        const LAYERS: f64 = 2.0;
        let sheet = |friction: Option<f64>| {
            let (lo, hi) = (Vec3::zeros(), Vec3::new(2.0, 1.0, 0.3));
            let mut fluid = FluidParticles::new(1000.0);
            let lattice = setup::lattice_box(
                Vec3::new(0.2, 0.2, 0.0),
                Vec3::new(0.8, 0.8, LAYERS * dx),
                dx,
            );
            fluid.push_lattice(&lattice, dx, |_| 1000.0);
            fluid
                .vel
                .iter_mut()
                .for_each(|v| *v = store_velocity(&Vec3::new(u0, 0.0, 0.0)));
            let mut boundary = BoundaryParticles::default();
            boundary.push_lattice(&setup::tank_walls(lo, hi, dx, 3), dx, 1000.0);
            let domain = Domain {
                min: Vec3::new(-0.5, -0.5, -0.5),
                max: Vec3::new(2.5, 1.5, 1.0),
            };
            let params = SchemeParams {
                wall_viscosity_factor: 0.0,
                // Dynamic walls slow this sheet by themselves, free slip or
                // not: set moving from its start lattice, it keeps 0.82 of
                // its speed to 0.2 s (settling while it slides; an endless
                // sheet that accelerates from rest is not slowed, one
                // particle deep or more: `examples/thin_sheet.rs`).
                boundary: BoundaryModel::Extrapolated,
                bed_friction: friction,
                ..test_params(dx)
            };
            let mut sim = Simulation::new(params, fluid, boundary, domain, None).unwrap();
            let start = sim.energy_budget();
            while sim.time() < t_end {
                sim.step(t_end).unwrap();
            }
            // The middle: within 0.1 m of the sheet's centre line across x.
            let f = &sim.fluid;
            let middle: Vec<usize> = (0..f.len())
                .filter(|&i| {
                    (f.pos[i].y - 0.5).abs() < 0.1 && (f.pos[i].x - 0.5 - u0 * t_end).abs() < 0.15
                })
                .collect();
            assert!(middle.len() > 10, "{}", middle.len());
            let u = middle.iter().map(|&i| f.vel_at(i).x).sum::<f64>() / middle.len() as f64;
            (u, start, sim.energy_budget(), sim.mass_initial())
        };
        let (free, ..) = sheet(None);
        assert!((free - u0).abs() < 0.01 * u0, "free slip: {free}");
        let (u, start, end, mass) = sheet(Some(n));
        let k0 = 9.81 * n * n * u0 / (LAYERS * dx).powf(4.0 / 3.0);
        let manning = u0 / (1.0 + k0 * t_end);
        let (lost, expected) = (free - u, u0 - manning);
        assert!(
            (lost / expected - 1.0).abs() < 0.1,
            "slowed by {lost} against Manning's {expected} ({u} against {manning})"
        );
        assert!(
            end.dissipated > 0.5 * mass * (u0 * u0 - u * u) * 0.5,
            "{end:?}"
        );
        let drift = (end.total() - start.total()) / (0.5 * mass * u0 * u0);
        assert!(drift.abs() < 1e-3, "drift {drift:e}: {start:?} -> {end:?}");
    }

    /// c_s that follows the flow (eq. 6 with V the largest speed so far):
    /// starting from a c_s that is slow for the collapse, it is raised a few
    /// times and never lowered, every step starts with c_s at least ten times
    /// the largest speed, the budget closes as tightly as with a fixed c_s
    /// once the raises' elastic energy is booked (and not without it), and a
    /// state saved and restored keeps the raised c_s.
    /// With the free-surface floor, after every step no fluid particle at
    /// the surface (kernel sum below beta) is in tension, while some inside
    /// are; the floor takes elastic energy, and with it booked the budget
    /// closes as well as without the floor (and worse unbooked).
    #[test]
    fn the_free_surface_floor_leaves_no_tension_at_the_surface_and_books_its_energy() {
        let beta = 0.97;
        let mut sim = collapsing_block(SchemeParams {
            free_surface_floor: Some(beta),
            ..test_params(BLOCK_DX)
        });
        let start = sim.energy_budget();
        let rho0 = sim.params.eos.rho0;
        let mut tension_inside = 0;
        while sim.time() < 0.2 {
            sim.step(0.2).unwrap();
            let (rho, sums) = (&sim.fluid.densities(), &sim.volume_sums);
            assert_eq!(sums.len(), rho.len());
            for (r, s) in rho.iter().zip(sums) {
                assert!(*s >= beta || *r >= rho0, "sum {s}, rho {r}");
                tension_inside += usize::from(*s >= beta && *r < rho0);
            }
        }
        assert!(tension_inside > 0);
        let end = sim.energy_budget();
        let mgh = sim.mass_initial() * 9.81 * 0.3;
        assert!(end.free_surface_floor > 1e-6 * mgh, "{end:?}");
        let drift = (end.total() - start.total()) / mgh;
        let unbooked = drift - end.free_surface_floor / mgh;
        assert!(drift.abs() < 1e-3, "drift {drift:e}: {start:?} -> {end:?}");
        assert!(
            unbooked.abs() > drift.abs(),
            "{unbooked:e} against {drift:e}"
        );
        // A restored state steps on bit for bit (the surface it had is in it).
        let mut again = collapsing_block(SchemeParams {
            free_surface_floor: Some(beta),
            ..test_params(BLOCK_DX)
        });
        again.restore(sim.state()).unwrap();
        for _ in 0..20 {
            sim.step(1.0).unwrap();
            again.step(1.0).unwrap();
        }
        assert_eq!(sim.fluid.rho_deviation, again.fluid.rho_deviation);
        assert_eq!(sim.fluid.pos, again.fluid.pos);
    }

    #[test]
    fn a_sound_speed_that_follows_the_flow_stays_ten_times_ahead() {
        let slow = Tait::new(1000.0, 8.0, 7);
        let mut sim = collapsing_block(SchemeParams {
            eos: slow,
            sound_speed_rule: crate::SoundSpeedRule::SEED_FOLLOW_FLOW,
            ..test_params(BLOCK_DX)
        });
        let start = sim.energy_budget();
        let (mut raises, mut c_last) = (0, slow.sound_speed);
        while sim.time() < 0.2 {
            let v = sim.max_speed();
            sim.step(0.2).unwrap();
            let c = sim.params().eos.sound_speed;
            assert!(c >= 10.0 * v, "c_s {c} for |v|max {v}");
            assert!(c >= c_last);
            raises += usize::from(c > c_last);
            c_last = c;
        }
        assert!((2..50).contains(&raises), "{raises} raises");
        let end = sim.energy_budget();
        let mgh = sim.mass_initial() * 9.81 * 0.3;
        assert!(end.kinetic > 1e-3 * mgh);
        let drift = (end.total() - start.total()) / mgh;
        let unbooked = drift - end.sound_speed_raise / mgh;
        assert!(drift.abs() < 1e-3, "drift {drift:e}: {end:?}");
        assert!(
            unbooked.abs() > 2.0 * drift.abs(),
            "the raises' energy matters: {unbooked:e} against {drift:e}"
        );

        let mut again = collapsing_block(SchemeParams {
            eos: slow,
            sound_speed_rule: crate::SoundSpeedRule::SEED_FOLLOW_FLOW,
            ..test_params(BLOCK_DX)
        });
        again.restore(sim.state()).unwrap();
        assert_eq!(again.params().eos, sim.params().eos);
    }

    /// A layer of 400 particles at 1 m/s with three drops flung ahead at
    /// 5 m/s: following the largest speed, c_s goes to 11 x 5 m/s; leaving
    /// out the fastest 1 % (4 particles), to 11 x 1 m/s, the bulk's; leaving
    /// out 0.5 % (2), the third drop still sets it.
    #[test]
    fn a_sound_speed_that_follows_the_bulk_flow_leaves_out_its_fastest_drops() {
        let c_after = |rule: crate::SoundSpeedRule| {
            let dx = 0.05;
            let mut fluid = FluidParticles::new(1000.0);
            let layer = setup::lattice_box(Vec3::zeros(), Vec3::new(0.5, 0.5, 0.2), dx);
            fluid.push_lattice(&layer, dx, |_| 1000.0);
            assert_eq!(fluid.len(), 400);
            let domain = Domain {
                min: Vec3::new(-1.0, -1.0, -1.0),
                max: Vec3::new(2.0, 2.0, 2.0),
            };
            let params = SchemeParams {
                eos: Tait::new(1000.0, 8.0, 7),
                sound_speed_rule: rule,
                ..test_params(dx)
            };
            let mut sim =
                Simulation::new(params, fluid, BoundaryParticles::default(), domain, None).unwrap();
            for (i, v) in sim.fluid.vel.iter_mut().enumerate() {
                let speed = if [7, 150, 333].contains(&i) { 5.0 } else { 1.0 };
                *v = Vec3f::new(speed, 0.0, 0.0);
            }
            sim.step(1.0).unwrap();
            sim.params().eos.sound_speed
        };
        let close = |c: f64, expected: f64| (c - expected).abs() < 1e-12 * expected;
        let largest = c_after(crate::SoundSpeedRule::SEED_FOLLOW_FLOW);
        assert!(close(largest, 55.0), "{largest}");
        let bulk = c_after(crate::SoundSpeedRule::bulk_flow(0.01));
        assert!(close(bulk, 11.0), "{bulk}");
        let third_drop = c_after(crate::SoundSpeedRule::bulk_flow(0.005));
        assert!(close(third_drop, 55.0), "{third_drop}");
    }

    /// A falling block passes into a sink: its mass is counted there, not lost.
    #[test]
    fn a_sink_absorbs_and_counts_what_enters_it() {
        let dx = 0.05;
        let params = test_params(dx);
        let mut fluid = FluidParticles::new(1000.0);
        let block = setup::lattice_box(Vec3::zeros(), Vec3::new(0.3, 0.3, 0.3), dx);
        fluid.push_lattice(&block, dx, |_| 1000.0);
        let n = fluid.len() as u64;
        let domain = Domain {
            min: Vec3::new(-1.0, -1.0, -3.0),
            max: Vec3::new(1.0, 1.0, 1.0),
        };
        let mut sim =
            Simulation::new(params, fluid, BoundaryParticles::default(), domain, None).unwrap();
        sim.set_sink(Arc::new(Below(-0.2)));
        while sim.time() < 0.6 {
            sim.step(0.6).unwrap();
        }
        // Free fall of 0.2 m takes 0.2 s, 0.5 m (the block's top) 0.32 s.
        assert_eq!(sim.particles_sink(), n);
        assert_eq!(sim.particles_outflow(), 0);
        assert!((sim.mass_sink() - sim.mass_initial()).abs() < 1e-9 * sim.mass_initial());
        assert_eq!(sim.fluid().len(), 0);
    }
}
