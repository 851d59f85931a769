//! The simulation's state between two steps, for checkpoints: everything a
//! step reads that is not rebuilt from the case (the boundary's positions and
//! masses are). Restoring it and stepping on gives bit for bit the steps the
//! uninterrupted run takes: the fluid is kept in its cell order, so the
//! neighbour grid rebuilt for it is the one the run had.

use super::{Simulation, Totals};
use crate::equation_of_state::Tait;
use crate::error::SphError;
use crate::fluid_rates::FluidRate;
use crate::particles::{FluidParticles, Vec3};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// A simulation's state at a step boundary. Borrowed from the simulation by
/// [`Simulation::state`] (only the rates are copied to write it), owned
/// once read back.
#[derive(Debug, Serialize, Deserialize)]
pub struct SimulationState<'a> {
    fluid: Cow<'a, FluidParticles>,
    /// Checks that the boundary rebuilt from the case is the one saved.
    boundary_fingerprint: u64,
    boundary_rho: Cow<'a, [f64]>,
    acc: Cow<'a, [Vec3]>,
    drho: Cow<'a, [f64]>,
    rated_boundary: Cow<'a, [u32]>,
    drho_rated_boundary: Vec<f64>,
    totals: Totals,
    steps: u64,
    mass_initial: f64,
    interactions: u64,
    active_boundary_steps: u64,
    /// c_s now, which a run whose c_s follows the flow has raised since its
    /// case set it (`None` from checkpoints written before this existed).
    #[serde(default)]
    sound_speed: Option<f64>,
    /// The fluid's kernel sums of volumes at the last evaluation, with the
    /// free-surface floor (which particles the next step treats as at the
    /// surface); empty without it.
    #[serde(default)]
    volume_sums: Cow<'a, [f64]>,
}

impl SimulationState<'_> {
    pub fn time(&self) -> f64 {
        self.totals.time
    }
    pub fn steps(&self) -> u64 {
        self.steps
    }
}

/// FNV-1a over the bits of every boundary position and mass, in order.
fn fingerprint(sim: &Simulation) -> u64 {
    let b = &sim.boundary;
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |x: f64| {
        for byte in x.to_bits().to_le_bytes() {
            h = (h ^ byte as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for (p, m) in b.pos.iter().zip(&b.mass) {
        p.iter().for_each(|&x| eat(x));
        eat(*m as f64);
    }
    h
}

impl Simulation {
    /// The state to checkpoint, at the boundary between two steps.
    pub fn state(&self) -> SimulationState<'_> {
        SimulationState {
            fluid: Cow::Borrowed(&self.fluid),
            boundary_fingerprint: fingerprint(self),
            boundary_rho: Cow::Borrowed(&self.boundary.rho),
            // The rates are records in the simulation; saved as two arrays
            // (the checkpoint format from before), copied here.
            acc: Cow::Owned(
                (0..self.rates.fluid.len())
                    .map(|i| self.rates.acc(i))
                    .collect(),
            ),
            drho: Cow::Owned(
                (0..self.rates.fluid.len())
                    .map(|i| self.rates.drho(i))
                    .collect(),
            ),
            rated_boundary: Cow::Borrowed(&self.rates.rated_boundary),
            drho_rated_boundary: self.rates.rated_boundary_values(),
            totals: self.totals,
            steps: self.steps,
            mass_initial: self.mass_initial,
            interactions: self.interactions,
            active_boundary_steps: self.active_boundary_steps,
            sound_speed: Some(self.params.eos.sound_speed),
            volume_sums: Cow::Borrowed(&self.volume_sums),
        }
    }

    /// Puts this simulation (built from the same case) in `state`. Refuses a
    /// state whose boundary or array lengths are not this simulation's.
    pub fn restore(&mut self, state: SimulationState<'_>) -> Result<(), SphError> {
        let refuse = |what: String| {
            Err(SphError::InvalidSetup(format!(
                "the checkpoint does not fit this case: {what}; was the case, the DEM or the program changed since?"
            )))
        };
        let n = state.fluid.len();
        if state.boundary_rho.len() != self.boundary.len() {
            return refuse(format!(
                "{} boundary particles saved, {} built",
                state.boundary_rho.len(),
                self.boundary.len()
            ));
        }
        if state.boundary_fingerprint != fingerprint(self) {
            return refuse("the boundary particles are not where they were".into());
        }
        let f = &state.fluid;
        let lengths = [f.id.len(), f.vel.len(), f.rho_deviation.len(), f.mass.len()];
        let volumes = state.volume_sums.len();
        if lengths.iter().any(|&l| l != n)
            || state.acc.len() != n
            || state.drho.len() != n
            || (volumes != 0 && volumes != n)
        {
            return refuse("the fluid arrays differ in length".into());
        }
        let b = self.boundary.len();
        if state.rated_boundary.len() != state.drho_rated_boundary.len()
            || state.rated_boundary.iter().any(|&i| i as usize >= b)
        {
            return refuse("the rated boundary is out of range".into());
        }
        if f.rho0 != self.params.eos.rho0 {
            return refuse(format!(
                "its densities are kept from rho0 = {} kg/m^3, the case's rho0 is {} kg/m^3",
                f.rho0, self.params.eos.rho0
            ));
        }
        let case_c = self.params.eos.sound_speed;
        if let Some(c) = state
            .sound_speed
            .filter(|c| !(c.is_finite() && *c >= case_c))
        {
            return refuse(format!(
                "its speed of sound {c} m/s is below the case's {case_c} m/s"
            ));
        }
        self.fluid = state.fluid.into_owned();
        self.boundary.rho = state.boundary_rho.into_owned();
        self.rates.fluid = (state.acc.iter().zip(state.drho.iter()))
            .map(|(a, &d)| FluidRate::new(d, a))
            .collect();
        self.volume_sums = state.volume_sums.into_owned();
        let rated = state.rated_boundary.into_owned();
        self.rates
            .set_boundary_rates(&rated, &state.drho_rated_boundary);
        self.totals = state.totals;
        self.steps = state.steps;
        self.mass_initial = state.mass_initial;
        self.interactions = state.interactions;
        self.active_boundary_steps = state.active_boundary_steps;
        if let Some(c) = state.sound_speed {
            let eos = self.params.eos;
            self.params.eos = Tait::new(eos.rho0, c, eos.gamma);
        }
        self.failed = None;
        self.extremes = None;
        // The fluid was saved in cell order for its positions: this re-sort
        // is the identity and only rebuilds the grid (and the active boundary).
        self.neighbour_grid();
        Ok(())
    }
}
