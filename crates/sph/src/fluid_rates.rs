//! The fluid's rates in one pass over its neighbours: for every fluid
//! particle a, d rho_a / dt by continuity (eq. 3, with density diffusion when
//! the scheme has it) and d v_a / dt by momentum (eq. 4), both at the
//! predicted state.
//!
//! The two equations visit the same pairs with the same kernel gradient, so
//! one traversal evaluates both: the neighbour search, r_ab, |r_ab| and
//! grad_a W_ab are paid once per pair instead of twice. The per-pair terms
//! live in their own modules ([`continuity::pair_rate`],
//! [`MomentumTerms::pair_factors`], [`DensityDiffusion::pair`]), written once
//! over [`Real`]; this module walks the pairs: a particle's neighbours are
//! collected into batches ([`crate::neighbour_batch`]) and the terms
//! evaluated four pairs at a time ([`F64x4`]), each lane summing its own
//! pairs, the four lanes added at the end. Every pair's terms are bit for bit
//! what one pair at a time computes; only the order of the sum differs from
//! a pair-by-pair loop (rounding: positions 1e-14 m apart after 1 s of the
//! box dam break, README, Performance).

use crate::continuity;
use crate::density_diffusion::DensityDiffusion;
use crate::interaction::{PairSets, SetView};
use crate::kernel::SmoothingKernel;
use crate::momentum::{ForcePower, MomentumSums, MomentumTerms, Neighbour, Particle};
use crate::neighbour_batch::{NeighbourBatch, for_each_batch};
use crate::particles::Vec3;
use crate::simd::{F64x4, LANES, Real, splat3};
use nalgebra::Vector3;
use rayon::prelude::*;

/// Where the pass writes: one entry per fluid particle in each.
pub struct FluidRatesOut<'a> {
    /// d rho / dt (eq. 3, with diffusion).
    pub drho: &'a mut [f64],
    /// d v / dt (eq. 4, with gravity).
    pub acc: &'a mut [Vec3],
    /// Power of the pressure and viscous forces (the energy budget's rates).
    pub power: &'a mut [ForcePower],
}

/// Evaluates continuity and momentum for every fluid particle; returns the
/// number of pairs within the support that the momentum equation evaluated
/// (the "interactions" of the run report: fluid-fluid pairs without the
/// particle itself, and fluid-boundary pairs).
pub fn fluid_rates<K: SmoothingKernel>(
    sets: &PairSets<'_, K>,
    diffusion: Option<&DensityDiffusion>,
    terms: &MomentumTerms,
    out: FluidRatesOut<'_>,
) -> u64 {
    // Dispatched once per pass, so that the pair loop has no branch on it.
    match diffusion {
        Some(d) => fluid_rates_with(sets, Some(d), terms, out),
        None => fluid_rates_with(sets, None, terms, out),
    }
}

#[inline(always)]
fn fluid_rates_with<K: SmoothingKernel>(
    sets: &PairSets<'_, K>,
    diffusion: Option<&DensityDiffusion>,
    terms: &MomentumTerms,
    out: FluidRatesOut<'_>,
) -> u64 {
    let (f, b, grid, k) = (&sets.fluid, &sets.boundary, sets.grid, &sets.kernel);
    let s2 = sets.support2();
    out.drho
        .par_iter_mut()
        .zip(out.acc.par_iter_mut())
        .zip(out.power.par_iter_mut())
        .enumerate()
        .map_init(NeighbourBatch::boxed, |batch, (a, ((rate, acc), work))| {
            let cell = grid.fluid_cell_of[a] as usize;
            let me = ParticleA {
                kernel: k,
                terms,
                pos: &f.pos[a],
                vel: &f.vel[a],
                state: Particle {
                    rho: f.rho[a],
                    p_over_rho2: f.p_over_rho2[a],
                },
            };
            let mut sums = RateLanes::default();
            let (pa, va) = (me.pos, me.vel);
            // The particle finds itself: r_ab = 0, v_ab = 0, no share in
            // either equation, and not an interaction.
            let fluid_neighbours = &grid.fluid_fluid[cell];
            let mut pairs =
                for_each_batch(fluid_neighbours, pa, f.coords, s2, batch, |batch, n| {
                    me.fluid_pairs(batch, n, f, diffusion, &mut sums)
                });
            pairs -= 1;
            let wall_neighbours = &grid.fluid_boundary[cell];
            pairs += for_each_batch(wall_neighbours, pa, b.coords, s2, batch, |batch, n| {
                me.wall_pairs(batch, n, b, &mut sums)
            });
            *rate = sums.drho.sum();
            (*acc, *work) = terms.finish(&sums.momentum(), f.mass[a], va);
            pairs
        })
        .sum()
}

/// The fluid particle a whose rates are summed, and the run's constants.
struct ParticleA<'a, K> {
    kernel: &'a K,
    terms: &'a MomentumTerms,
    pos: &'a Vec3,
    vel: &'a Vec3,
    state: Particle,
}

/// One particle's rates summed lane by lane (see [`crate::neighbour_batch`]).
struct RateLanes {
    drho: F64x4,
    pressure: Vector3<F64x4>,
    viscous: Vector3<F64x4>,
}

impl Default for RateLanes {
    fn default() -> Self {
        Self {
            drho: F64x4::default(),
            pressure: Vector3::zeros(),
            viscous: Vector3::zeros(),
        }
    }
}

impl RateLanes {
    /// Adds four pairs' shares: their d rho_a / dt and the factors of r_ab
    /// of their pressure and viscous accelerations (`MomentumTerms::pair_factors`).
    #[inline(always)]
    fn add(&mut self, drho: F64x4, rab: &Vector3<F64x4>, (pressure, viscous): (F64x4, F64x4)) {
        self.drho += drho;
        self.pressure -= rab * pressure;
        self.viscous += rab * viscous;
    }

    fn momentum(&self) -> MomentumSums {
        let sum = |v: &Vector3<F64x4>| Vec3::new(v.x.sum(), v.y.sum(), v.z.sum());
        MomentumSums {
            pressure: sum(&self.pressure),
            viscous: sum(&self.viscous),
        }
    }
}

/// r_ab and |r_ab|^2 of the batch's entries `c..c + LANES`.
#[inline(always)]
fn separation(batch: &NeighbourBatch, c: usize) -> (Vector3<F64x4>, F64x4) {
    let rab = Vector3::new(
        F64x4::load(&batch.rx, c),
        F64x4::load(&batch.ry, c),
        F64x4::load(&batch.rz, c),
    );
    (rab, F64x4::load(&batch.r2, c))
}

/// The mass, density and P/rho^2 of the batch's entries `c..c + LANES`.
#[inline(always)]
fn neighbour(batch: &NeighbourBatch, c: usize) -> Neighbour<F64x4> {
    Neighbour {
        mass: F64x4::load(&batch.mass, c),
        rho: F64x4::load(&batch.rho, c),
        p_over_rho2: F64x4::load(&batch.p_over_rho2, c),
    }
}

impl<K: SmoothingKernel> ParticleA<'_, K> {
    /// The batch's fluid neighbours' shares of a's continuity (with
    /// diffusion) and momentum, the batch's entries `0..len`.
    #[inline(always)]
    fn fluid_pairs(
        &self,
        batch: &mut NeighbourBatch,
        len: usize,
        f: &SetView<'_>,
        diffusion: Option<&DensityDiffusion>,
        sums: &mut RateLanes,
    ) {
        let n = batch.gather(len, self.pos, f.pos, |b, k, j| {
            (b.vx[k], b.vy[k], b.vz[k]) = (f.vel[j].x, f.vel[j].y, f.vel[j].z);
            (b.rho[k], b.mass[k], b.p_over_rho2[k]) = (f.rho[j], f.mass[j], f.p_over_rho2[j]);
        });
        let b = &*batch;
        let (a, va) = (self.state.splat(), splat3(self.vel));
        let mu = F64x4::splat(self.terms.viscous_coefficient);
        for c in (0..n).step_by(LANES) {
            let (rab, r2) = separation(b, c);
            let vb = Vector3::new(
                F64x4::load(&b.vx, c),
                F64x4::load(&b.vy, c),
                F64x4::load(&b.vz, c),
            );
            let vab = va - vb;
            let grad = self.kernel.grad_factor(r2.sqrt());
            let other = neighbour(b, c);
            let mut drho = continuity::pair_rate(other.mass, &vab, &rab, grad);
            if let Some(d) = diffusion {
                drho += d.pair(a.rho, other.rho, other.mass, &rab, r2, grad);
            }
            let factors = self
                .terms
                .pair_factors(a, other, r2, grad, vab.dot(&rab), mu);
            sums.add(drho, &rab, factors);
        }
    }

    /// The batch's boundary neighbours' shares of a's continuity and
    /// momentum, entries `0..len` (boundary particles are at rest:
    /// v_ab = v_a; no diffusion).
    #[inline(always)]
    fn wall_pairs(
        &self,
        batch: &mut NeighbourBatch,
        len: usize,
        w: &SetView<'_>,
        sums: &mut RateLanes,
    ) {
        let n = batch.gather(len, self.pos, w.pos, |b, k, j| {
            (b.rho[k], b.mass[k], b.p_over_rho2[k]) = (w.rho[j], w.mass[j], w.p_over_rho2[j]);
        });
        let b = &*batch;
        let (a, va) = (self.state.splat(), splat3(self.vel));
        let mu = F64x4::splat(self.terms.wall_viscous_coefficient);
        for c in (0..n).step_by(LANES) {
            let (rab, r2) = separation(b, c);
            let grad = self.kernel.grad_factor(r2.sqrt());
            let wall = neighbour(b, c);
            let drho = continuity::pair_rate(wall.mass, &va, &rab, grad);
            let factors = self.terms.pair_factors(a, wall, r2, grad, va.dot(&rab), mu);
            sums.add(drho, &rab, factors);
        }
    }
}
