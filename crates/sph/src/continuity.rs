//! Continuity equation, seed eq. (3): d rho_a / dt = sum_b m_b v_ab . grad_a W_ab.
//!
//! Fluid particles sum over fluid and boundary neighbours (boundary particles
//! are at rest, v_b = 0); boundary particles sum over fluid neighbours only,
//! which is what makes them push back (dynamic boundary condition).

use crate::interaction::PairSets;
use crate::kernel::SmoothingKernel;
use crate::simd::Real;
use nalgebra::Vector3;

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
/// and a rate of zero.
pub fn boundary_density_rate<K: SmoothingKernel>(sets: &PairSets<'_, K>) -> Vec<f64> {
    let (f, k) = (&sets.fluid, &sets.kernel);
    sets.fold_active_boundary(
        0.0,
        // v_ij = 0 - v_j
        |sum, j, rij, r2| *sum -= pair_rate(f.mass[j], &f.vel[j], rij, k.grad_factor(r2.sqrt())),
        |sum| sum,
    )
}
