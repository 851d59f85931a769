//! Continuity equation, seed eq. (3): d rho_a / dt = sum_b m_b v_ab . grad_a W_ab.
//!
//! Fluid particles sum over fluid and boundary neighbours (boundary particles
//! are at rest, v_b = 0); boundary particles sum over fluid neighbours only,
//! which is what makes them push back (dynamic boundary condition).

use crate::interaction::PairSets;
use crate::kernel::SmoothingKernel;
use crate::neighbour_batch::{Scratch, bounding_box, for_each_batch, lanes_of, lanes_of3};
use crate::simd::{F64x4, Real, splat3};
use nalgebra::Vector3;
use rayon::prelude::*;

/// Neighbour b's share of d rho_a / dt: m_b v_ab . grad_a W_ab, with
/// `grad` the kernel's F(|r_ab|) (grad_a W_ab = r_ab F). The fluid's sum over
/// its neighbours is taken in [`crate::fluid_rates`], together with momentum,
/// four pairs at a time.
#[inline(always)]
pub fn pair_rate<R: Real>(mass_b: R, vab: &Vector3<R>, rab: &Vector3<R>, grad: R) -> R {
    mass_b * vab.dot(rab) * grad
}

/// d rho / dt of each active boundary particle (`grid.active_boundary`, in
/// that order) from the fluid around it; the others have no fluid neighbour
/// and a rate of zero. (A step sums these in the fluid pass instead, from
/// the same fluid-wall pairs, [`crate::fluid_rates`]; this pass of the
/// walls' own is its reference in the tests, and needs the grid's
/// `boundary_fluid` blocks.) Batched as the fluid's rates are
/// ([`crate::neighbour_batch`]): per active boundary cell the fluid
/// candidates, per boundary particle its neighbours four at a time.
pub fn boundary_density_rate<K: SmoothingKernel>(sets: &PairSets<'_, K>) -> Vec<f64> {
    let (f, w, grid, kernel) = (&sets.fluid, &sets.boundary, sets.grid, &sets.kernel);
    let s2 = sets.support2();
    let active = &grid.active_boundary;
    (0..active.len())
        .into_par_iter()
        .map_init(Scratch::<1>::new, |scratch, n| {
            let (i, cell) = (active[n] as usize, grid.active_boundary_cell[n] as usize);
            let own = || {
                let u = grid.active_boundary_cells[cell] as usize;
                bounding_box(&w.pos[grid.boundary_cells.particles(u)])
            };
            scratch.enter(cell, own, [(grid.boundary_fluid[cell].list(), f.pos)], s2);
            let Scratch {
                batch,
                candidates: [fluid],
                ..
            } = scratch;
            let pos = &w.pos[i];
            let mut sum = F64x4::default();
            let pi = splat3(pos);
            for_each_batch(pos, fluid, 0, s2, batch, |batch, len| {
                batch.for_each_group(len, fluid, f, &pi, |f, g| {
                    let grad = kernel.grad_factor(g.r2.sqrt());
                    let mass = lanes_of(f.mass, g.j) * g.present;
                    // v_ij = 0 - v_j
                    sum -= pair_rate(mass, &lanes_of3(f.vel, g.j), &g.rab, grad);
                });
            });
            sum.sum()
        })
        .collect()
}
