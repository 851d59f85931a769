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
//! a pair-by-pair loop (rounding, which the flow then amplifies: in the box
//! dam break positions 9e-15 m apart at 0.5 s, 4e-12 m at 1 s, 9e-9 m at
//! 2 s; README, Performance).

use crate::continuity;
use crate::density_diffusion::DensityDiffusion;
use crate::interaction::{PairSets, SetView};
use crate::kernel::SmoothingKernel;
use crate::momentum::{ForcePower, MomentumSums, MomentumTerms, Neighbour, Particle};
use crate::neighbour_batch::{
    Candidates, NeighbourBatch, Scratch, bounding_box, for_each_batch, lanes_of, lanes_of3,
};
use crate::particles::Vec3;
use crate::simd::{F64x4, Real, splat3};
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
        .map_init(Scratch::<2>::new, |scratch, (a, ((rate, acc), work))| {
            let cell = grid.fluid_cell_of[a] as usize;
            scratch.enter(
                cell,
                || bounding_box(&f.pos[grid.fluid_cells.particles(cell)]),
                [
                    (&grid.fluid_fluid[cell], f.pos),
                    (&grid.fluid_boundary[cell], b.pos),
                ],
                s2,
            );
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
            let Scratch {
                batch,
                candidates: [fluid, walls],
                ..
            } = scratch;
            // The particle finds itself: r_ab = 0, v_ab = 0, no share in
            // either equation, and not an interaction.
            let mut pairs = for_each_batch(me.pos, fluid, s2, batch, |batch, n| {
                me.fluid_pairs(batch, n, fluid, f, diffusion, &mut sums)
            });
            pairs -= 1;
            pairs += for_each_batch(me.pos, walls, s2, batch, |batch, n| {
                me.wall_pairs(batch, n, walls, b, &mut sums)
            });
            *rate = sums.drho.sum();
            (*acc, *work) = terms.finish(&sums.momentum(), f.mass[a], me.vel);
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

impl<K: SmoothingKernel> ParticleA<'_, K> {
    /// The batch's fluid neighbours' shares of a's continuity (with
    /// diffusion) and momentum, the batch's entries `0..len`.
    #[inline(always)]
    fn fluid_pairs(
        &self,
        batch: &NeighbourBatch,
        len: usize,
        candidates: &Candidates,
        f: &SetView<'_>,
        diffusion: Option<&DensityDiffusion>,
        sums: &mut RateLanes,
    ) {
        let (a, pa, va) = (self.state.splat(), splat3(self.pos), splat3(self.vel));
        let mu = F64x4::splat(self.terms.viscous_coefficient);
        batch.for_each_group(len, candidates, f, &pa, |f, g| {
            let (rab, r2, j) = (g.rab, g.r2, g.j);
            let vab = va - lanes_of3(f.vel, j);
            let grad = self.kernel.grad_factor(r2.sqrt());
            let other = Neighbour {
                mass: lanes_of(f.mass, j) * g.present,
                rho: lanes_of(f.rho, j),
                p_over_rho2: lanes_of(f.p_over_rho2, j),
            };
            let mut drho = continuity::pair_rate(other.mass, &vab, &rab, grad);
            if let Some(d) = diffusion {
                drho += d.pair(a.rho, other.rho, other.mass, &rab, r2, grad);
            }
            let factors = self
                .terms
                .pair_factors(a, other, r2, grad, vab.dot(&rab), mu);
            sums.add(drho, &rab, factors);
        });
    }

    /// The batch's boundary neighbours' shares of a's continuity and
    /// momentum, entries `0..len` (boundary particles are at rest:
    /// v_ab = v_a; no diffusion).
    #[inline(always)]
    fn wall_pairs(
        &self,
        batch: &NeighbourBatch,
        len: usize,
        candidates: &Candidates,
        w: &SetView<'_>,
        sums: &mut RateLanes,
    ) {
        let (a, pa, va) = (self.state.splat(), splat3(self.pos), splat3(self.vel));
        let mu = F64x4::splat(self.terms.wall_viscous_coefficient);
        batch.for_each_group(len, candidates, w, &pa, |w, g| {
            let (rab, r2, j) = (g.rab, g.r2, g.j);
            let grad = self.kernel.grad_factor(r2.sqrt());
            let wall = Neighbour {
                mass: lanes_of(w.mass, j) * g.present,
                rho: lanes_of(w.rho, j),
                p_over_rho2: lanes_of(w.p_over_rho2, j),
            };
            let drho = continuity::pair_rate(wall.mass, &va, &rab, grad);
            let factors = self.terms.pair_factors(a, wall, r2, grad, va.dot(&rab), mu);
            sums.add(drho, &rab, factors);
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::equation_of_state::Tait;
    use crate::kernel::{CubicSpline, WendlandC2};
    use crate::momentum::CLEARY_XI_3D;
    use crate::neighbour_grid::tests::pseudo_random_points;
    use crate::neighbour_grid::{CellLattice, NeighbourGrid, for_each_neighbour};

    /// The batched, four-lane pass gives the rates of a plain pair-by-pair
    /// sum (to the rounding of a different order of summation), and counts
    /// the same pairs, for both kernels, with and without diffusion, for a
    /// disordered block of moving fluid against a slab of wall particles.
    #[test]
    fn the_batched_pass_is_the_pair_by_pair_sum() {
        let (dx, h) = (0.02, 0.026);
        let extent = Vec3::new(0.3, 0.2, 0.2);
        let fluid_pos = pseudo_random_points(6000, 5, extent);
        let walls: Vec<Vec3> = pseudo_random_points(3000, 6, Vec3::new(0.3, 0.2, 0.03))
            .into_iter()
            .map(|p| p - Vec3::new(0.0, 0.0, 0.03))
            .collect();
        let lattice = CellLattice::new(Vec3::repeat(-0.1), Vec3::repeat(0.4), 2.0 * h);
        let (mut grid, wall_order) = NeighbourGrid::new(lattice, &walls);
        let walls: Vec<Vec3> = wall_order.iter().map(|&i| walls[i as usize]).collect();
        let order = grid.update_fluid(&fluid_pos);
        let pos: Vec<Vec3> = order.iter().map(|&i| fluid_pos[i as usize]).collect();
        let wave = |p: &Vec3, k: f64| (k * p.x).sin() + (0.7 * k * p.y + p.z).cos();
        let vel: Vec<Vec3> = pos
            .iter()
            .map(|p| Vec3::new(wave(p, 20.0), wave(p, 13.0), 0.5 * wave(p, 31.0)))
            .collect();
        let rho: Vec<f64> = pos.iter().map(|p| 1000.0 + 5.0 * wave(p, 17.0)).collect();
        let eos = Tait::new(1000.0, 20.0, 7);
        let p_over_rho2: Vec<f64> = rho.iter().map(|&r| eos.pressure(r) / (r * r)).collect();
        let mass = vec![1000.0 * dx * dx * dx; pos.len()];
        let wall_rho: Vec<f64> = walls.iter().map(|p| 1001.0 + wave(p, 11.0)).collect();
        let wall_p: Vec<f64> = wall_rho
            .iter()
            .map(|&r| eos.pressure(r) / (r * r))
            .collect();
        let wall_mass = vec![1000.0 * dx * dx * dx; walls.len()];
        let view = |pos, vel, rho, mass, p_over_rho2| SetView {
            pos,
            vel,
            rho,
            mass,
            p_over_rho2,
        };
        let fluid = view(&pos, &vel, &rho, &mass, &p_over_rho2);
        let boundary = view(&walls, &[], &wall_rho, &wall_mass, &wall_p);
        let gravity = Vec3::new(0.0, 0.0, -9.81);
        let terms = MomentumTerms::new(gravity, 1e-3, CLEARY_XI_3D, 0.01 * h * h, 0.5);
        let diffusion = DensityDiffusion::new(0.1, h, &eos, gravity, terms.eta2);
        for with_diffusion in [false, true] {
            let d = with_diffusion.then_some(&diffusion);
            let grid = &grid;
            let cubic = PairSets {
                kernel: CubicSpline::new(h),
                grid,
                fluid,
                boundary,
            };
            compare(&cubic, d, &terms);
            let wendland = PairSets {
                kernel: WendlandC2::new(h),
                grid,
                fluid,
                boundary,
            };
            compare(&wendland, d, &terms);
        }
    }

    fn compare<K: SmoothingKernel>(
        sets: &PairSets<'_, K>,
        diffusion: Option<&DensityDiffusion>,
        terms: &MomentumTerms,
    ) {
        let n = sets.fluid.pos.len();
        let (mut drho, mut acc) = (vec![0.0; n], vec![Vec3::zeros(); n]);
        let mut power = vec![ForcePower::default(); n];
        let out = FluidRatesOut {
            drho: &mut drho,
            acc: &mut acc,
            power: &mut power,
        };
        let pairs = fluid_rates(sets, diffusion, terms, out);
        let (f, b, k, s2) = (&sets.fluid, &sets.boundary, &sets.kernel, sets.support2());
        let (mut expected_pairs, mut worst) = (0, [0.0f64; 2]);
        for a in 0..n {
            let cell = sets.grid.fluid_cell_of[a] as usize;
            let (pa, va) = (&f.pos[a], &f.vel[a]);
            let (mut rate, mut force) = (0.0, Vec3::zeros());
            // The sums' scales: what rounding is relative to.
            let (mut rate_scale, mut force_scale) = (0.0, 0.0);
            let me = Particle {
                rho: f.rho[a],
                p_over_rho2: f.p_over_rho2[a],
            };
            let mut pair = |j: usize, set: &SetView<'_>, rab: Vec3, r2: f64, wall: bool| {
                let grad = k.grad_factor(r2.sqrt());
                let vab = if wall { *va } else { va - set.vel[j] };
                let mut term = continuity::pair_rate(set.mass[j], &vab, &rab, grad);
                if let (Some(d), false) = (diffusion, wall) {
                    term += d.pair(me.rho, set.rho[j], set.mass[j], &rab, r2, grad);
                }
                rate += term;
                rate_scale += term.abs();
                let other = Neighbour {
                    mass: set.mass[j],
                    rho: set.rho[j],
                    p_over_rho2: set.p_over_rho2[j],
                };
                let mu = if wall {
                    terms.wall_viscous_coefficient
                } else {
                    terms.viscous_coefficient
                };
                let (p, v) = terms.pair_factors(me, other, r2, grad, vab.dot(&rab), mu);
                force += rab * (v - p);
                force_scale += (rab * (v - p)).norm();
            };
            for_each_neighbour(&sets.grid.fluid_fluid[cell], pa, f.pos, s2, |j, rab, r2| {
                if j != a {
                    pair(j, f, rab, r2, false);
                    expected_pairs += 1;
                }
            });
            for_each_neighbour(
                &sets.grid.fluid_boundary[cell],
                pa,
                b.pos,
                s2,
                |j, rab, r2| {
                    pair(j, b, rab, r2, true);
                    expected_pairs += 1;
                },
            );
            let force = force + terms.gravity;
            worst[0] = worst[0].max((drho[a] - rate).abs() / rate_scale);
            worst[1] = worst[1].max((acc[a] - force).norm() / force_scale);
        }
        assert_eq!(pairs, expected_pairs);
        assert!(expected_pairs > 100 * n as u64, "{expected_pairs} pairs");
        // Measured 1.7e-15 and 1.2e-15: rounding of a hundred-odd terms.
        assert!(worst[0] < 1e-14 && worst[1] < 1e-14, "{worst:?}");
    }
}
