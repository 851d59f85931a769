//! The time integration's passes over the fluid (kick-drift-kick, see the
//! parent module): each pass does all a stage does to one particle before
//! the next, so that a step hands the threads a few loops, not one per
//! operation. Every parallel loop wakes the second worker and waits for it
//! at its end; at 10,000 particles a loop is tens of microseconds of work,
//! about what the hand-over costs.
//!
//! Each pass gives bit for bit what the separate loops it replaces gave: the
//! operations on a particle are the same and in the same order, and the
//! sums are taken over the same fixed chunks ([`crate::reduce`]).

use super::{
    Simulation, drift_velocity, elastic_energy_per_mass, end_velocity, predicted_velocity,
};
use crate::error::SphError;
use crate::fluid_rates::FluidRate;
use crate::free_surface::floor_raises;
use crate::particles::Vec3;
use crate::predicted_state::{Vec3f, load_velocity, store_velocity};
use crate::reduce::CHUNK;
use crate::scatter::update_at;
use rayon::prelude::*;

/// The second half-step's parts: a quarter of the reductions' chunk, so
/// that 10,000 particles are ten parts, not three.
const PART: usize = CHUNK / 4;

impl Simulation {
    /// The largest fluid speed and the largest acceleration at the current
    /// state, in one pass (the time step wants both; max is order
    /// independent).
    pub(super) fn largest_speed_and_acceleration(&self) -> (f64, f64) {
        let (vel, rates) = (&self.fluid.vel, &self.rates.fluid);
        (vel, rates)
            .into_par_iter()
            .map(|(v, rate)| speed_and_acceleration(v, rate))
            .reduce(|| (0.0, 0.0), larger)
    }

    /// The step's first half, one pass over the fluid: each density kept
    /// for a failed step (`StepStart`) and half-kicked, rho += dt/2
    /// drho/dt, and each particle drifted, x += dt v' ([`drift_velocity`]).
    /// Returns how many particles the drift took out of the domain or
    /// into the sink, for [`Simulation::remove_outflow`]. Then the walls'
    /// half-kick, where their density is a state.
    pub(super) fn first_half(&mut self, dt: f64) -> usize {
        let half = 0.5 * dt;
        let start = &mut self.start;
        start.removed = self.fluid.empty_like();
        start.totals = self.totals;
        start.rho.clear();
        start.rho.resize(self.fluid.len(), 0.0);
        let (domain, sink) = (&self.domain, self.sink.as_deref());
        let f = &mut self.fluid;
        let leaving = (&mut f.pos, &mut f.rho_deviation, &mut start.rho)
            .into_par_iter()
            .zip((&f.vel, &self.rates.fluid))
            .map(|((x, d, kept), (v, rate))| {
                *kept = *d;
                *d = (*d as f64 + rate.drho() * half) as f32;
                *x += drift_velocity(v, &predicted_velocity(v, rate, dt)) * dt;
                usize::from(!domain.contains(x) || sink.is_some_and(|s| s.absorbs(x)))
            })
            .sum();
        self.half_kick_wall_densities(dt);
        leaving
    }

    /// The walls' half-kick, rho += dt/2 drho/dt, for the dynamic walls
    /// (the others' density is set from the fluid, not integrated).
    fn half_kick_wall_densities(&mut self, dt: f64) {
        if !self.params.boundary.integrates_wall_density() {
            return;
        }
        let (half, rho0) = (0.5 * dt, self.params.eos.rho0);
        // Boundary densities below rho0 would pull fluid onto the wall; clamp
        // them as DualSPHysics does for its dynamic boundaries. Only the rated
        // boundary has a rate; every other density stays as it is.
        let (rated, drho) = (&self.rates.rated_boundary, &self.rates.drho_boundary);
        let rho = &mut self.boundary.rho;
        self.boundary_undo.keep(rated, rho);
        update_at(rated, rho, |i, r| (r + drho[i] * half).max(rho0));
    }

    /// The step's second half once the rates at its end are in, one pass
    /// over the fluid: each density half-kicked with the new rate, floored
    /// at the free surface where the scheme has the floor
    /// ([`crate::free_surface`]), and the particle's end checked (position
    /// and the velocity it would store finite, density within the band);
    /// then the walls' half-kick. Returns the first particle that fails
    /// the check; the velocities are not written here
    /// ([`Simulation::kick_velocities`], once all are healthy).
    ///
    /// The elastic energy the floor takes is booked only for particles
    /// that were not at the surface in the step's evaluation: those that
    /// were had no tension there (`clamp_surface_tension`), so no work was
    /// done on their way below rho0 and there is nothing to book.
    pub(super) fn second_half(&mut self, dt: f64) -> Option<usize> {
        let half = 0.5 * dt;
        let (lo, hi) = self.params.density_band;
        let (eos, floor) = (self.params.eos, self.params.free_surface_floor);
        let (sums, clamped) = (&self.volume_sums, &self.surface_clamped);
        let (rates, pred_vel) = (&self.rates.fluid, &self.pred.vel);
        let f = &mut self.fluid;
        let rho0 = f.rho0;
        let (pos, vel, mass) = (&f.pos, &f.vel, &f.mass);
        // Per part: the energies the floor took (those not zero, in order),
        // the particles it raised, and the first particle that fails the
        // check.
        let parts: Vec<(Vec<f64>, usize, Option<usize>)> = (f.rho_deviation)
            .par_chunks_mut(PART)
            .enumerate()
            .map(|(c, deviations)| {
                let (mut taken, mut raised, mut bad) = (Vec::new(), 0, None);
                for (k, d) in deviations.iter_mut().enumerate() {
                    let i = c * PART + k;
                    *d = (*d as f64 + rates[i].drho() * half) as f32;
                    if let Some(beta) = floor
                        && floor_raises(*d, sums[i], beta)
                    {
                        if !clamped[i] {
                            let rho = rho0 + *d as f64;
                            let energy = mass[i] as f64 * elastic_energy_per_mass(&eos, rho);
                            if energy != 0.0 {
                                taken.push(energy);
                            }
                        }
                        *d = 0.0;
                        raised += 1;
                    }
                    if bad.is_none() {
                        let end = end_velocity(&vel[i], &pred_vel[i], &rates[i], half);
                        let r = (rho0 + *d as f64) / eos.rho0;
                        if !(finite_end(&pos[i], &end, *d) && r >= lo && r <= hi) {
                            bad = Some(i);
                        }
                    }
                }
                (taken, raised, bad)
            })
            .collect();
        if floor.is_some() {
            // Summed chunk by chunk ([`crate::reduce`]): zeros left out
            // change no sum.
            let taken: f64 = (parts.chunks(CHUNK / PART))
                .map(|chunk| chunk.iter().flat_map(|p| &p.0).sum::<f64>())
                .sum();
            let raised: usize = parts.iter().map(|p| p.1).sum();
            self.totals.energy.free_surface_floor += taken;
            tracing::trace!(raised, taken, "free-surface density floor");
        }
        self.half_kick_wall_densities(dt);
        parts.iter().find_map(|p| p.2)
    }

    /// Why fluid particle `i` failed the check of [`Simulation::second_half`].
    pub(super) fn health_error(&self, i: usize, dt: f64) -> SphError {
        let (lo, hi) = self.params.density_band;
        let (f, rho0) = (&self.fluid, self.params.eos.rho0);
        let end = self.end_velocity(i, dt);
        let reason = if !finite_end(&f.pos[i], &end, f.rho_deviation[i]) {
            format!(
                "a non-finite state (velocity {:?}, density {})",
                end.as_slice(),
                f.rho_at(i)
            )
        } else {
            format!(
                "density {:.2} kg/m^3 = {:.3} rho0, outside the band [{lo}, {hi}] rho0",
                f.rho_at(i),
                f.rho_at(i) / rho0
            )
        };
        SphError::Unstable {
            step: self.steps,
            time: self.totals.time,
            particle: f.id[i],
            position: f.pos[i],
            reason,
        }
    }

    /// The step's end: every velocity to v' + dt/2 a_new, once the step has
    /// been found healthy. Returns the next step's
    /// [`Simulation::largest_speed_and_acceleration`], found in the same pass
    /// (the state does not change between the two).
    pub(super) fn kick_velocities(&mut self, dt: f64) -> (f64, f64) {
        let half = 0.5 * dt;
        (&mut self.fluid.vel)
            .into_par_iter()
            .zip((&self.pred.vel, &self.rates.fluid))
            .map(|(v, (v_pred, rate))| {
                *v = store_velocity(&end_velocity(v, v_pred, rate, half));
                speed_and_acceleration(v, rate)
            })
            .reduce(|| (0.0, 0.0), larger)
    }
}

/// A particle's speed and acceleration, for the time step.
#[inline(always)]
fn speed_and_acceleration(v: &Vec3f, rate: &FluidRate) -> (f64, f64) {
    (load_velocity(v).norm(), rate.acc().norm())
}

/// The larger of each (max does not depend on the order it is taken in).
fn larger(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0.max(b.0), a.1.max(b.1))
}

/// A particle's end is finite: its position, the velocity `end` as it
/// would be stored, and its density (deviation).
#[inline(always)]
fn finite_end(pos: &Vec3, end: &Vec3, deviation: f32) -> bool {
    pos.iter().all(|x| x.is_finite())
        && store_velocity(end).iter().all(|x| x.is_finite())
        && deviation.is_finite()
}
