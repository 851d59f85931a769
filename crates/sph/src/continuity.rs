//! Continuity equation, seed eq. (3): d rho_a / dt = sum_b m_b v_ab . grad_a W_ab.
//!
//! Fluid particles sum over fluid and boundary neighbours (boundary particles
//! are at rest, v_b = 0); boundary particles sum over fluid neighbours only,
//! which is what makes them push back (dynamic boundary condition).

use crate::density_diffusion::DensityDiffusion;
use crate::interaction::PairSets;
use crate::kernel::SmoothingKernel;
use crate::neighbour_grid::for_each_neighbour;
use rayon::prelude::*;

/// d rho / dt of every fluid particle, with density diffusion when given.
pub fn fluid_density_rate<K: SmoothingKernel>(
    sets: &PairSets<'_, K>,
    diffusion: Option<&DensityDiffusion>,
    out: &mut [f64],
) {
    let (f, b, grid, k) = (&sets.fluid, &sets.boundary, sets.grid, &sets.kernel);
    let s2 = sets.support2();
    out.par_iter_mut().enumerate().for_each(|(a, rate)| {
        let cell = grid.fluid_cell_of[a] as usize;
        let (pa, va, rho_a) = (&f.pos[a], &f.vel[a], f.rho[a]);
        let mut sum = 0.0;
        for_each_neighbour(&grid.fluid_fluid[cell], pa, f.pos, s2, |j, rab, r2| {
            let grad = k.grad_factor(r2.sqrt());
            sum += f.mass[j] * (va - f.vel[j]).dot(&rab) * grad;
            if let Some(d) = diffusion {
                sum += d.pair(rho_a, f.rho[j], f.mass[j], &rab, r2, grad);
            }
        });
        for_each_neighbour(&grid.fluid_boundary[cell], pa, b.pos, s2, |j, rab, r2| {
            sum += b.mass[j] * va.dot(&rab) * k.grad_factor(r2.sqrt());
        });
        *rate = sum;
    });
}

/// d rho / dt of each active boundary particle (`grid.active_boundary`, in
/// that order) from the fluid around it; the others have no fluid neighbour
/// and a rate of zero.
pub fn boundary_density_rate<K: SmoothingKernel>(sets: &PairSets<'_, K>) -> Vec<f64> {
    let (f, k) = (&sets.fluid, &sets.kernel);
    sets.fold_active_boundary(
        0.0,
        // v_ij = 0 - v_j
        |sum, j, rij, r2| *sum -= f.mass[j] * f.vel[j].dot(rij) * k.grad_factor(r2.sqrt()),
        |sum| sum,
    )
}
