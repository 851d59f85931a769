//! The read-only view of both particle sets that the pair loops (the fluid's
//! rates, the walls' continuity and the wall models) share during one rate
//! evaluation.

use crate::kernel::SmoothingKernel;
use crate::neighbour_grid::{NeighbourGrid, for_each_neighbour};
use crate::particles::Vec3;
use crate::predicted_state::{Densities, Vec3f, load_velocity};
use rayon::prelude::*;

/// One particle set as the pair loops see it (velocities and densities are the
/// predicted ones the rates are evaluated at, stored in f32:
/// [`crate::predicted_state`]).
#[derive(Clone, Copy)]
pub struct SetView<'a> {
    pub pos: &'a [Vec3],
    /// Empty for walls, which do not move.
    pub vel: &'a [Vec3f],
    /// Stored in f32 ([`crate::particles`]).
    pub mass: &'a [f32],
    /// Densities and P / rho^2 (the latter for momentum only).
    pub density: Densities<'a>,
}

impl SetView<'_> {
    /// Velocity of particle `j`.
    #[inline(always)]
    pub fn vel(&self, j: usize) -> Vec3 {
        load_velocity(&self.vel[j])
    }
    /// Mass of particle `j`.
    #[inline(always)]
    pub fn mass(&self, j: usize) -> f64 {
        self.mass[j] as f64
    }
    /// Density of particle `j`.
    #[inline(always)]
    pub fn rho(&self, j: usize) -> f64 {
        self.density.rho(j)
    }
    /// P / rho^2 of particle `j`.
    #[inline(always)]
    pub fn p_over_rho2(&self, j: usize) -> f64 {
        self.density.p_over_rho2(j)
    }
}

/// Fluid, boundary, their neighbour grid and the kernel.
pub struct PairSets<'a, K: SmoothingKernel> {
    pub kernel: K,
    pub grid: &'a NeighbourGrid,
    pub fluid: SetView<'a>,
    pub boundary: SetView<'a>,
}

impl<K: SmoothingKernel> PairSets<'_, K> {
    pub fn support2(&self) -> f64 {
        let s = self.kernel.support();
        s * s
    }
}

impl<K: SmoothingKernel> PairSets<'_, K> {
    /// One value per active boundary particle (`grid.active_boundary`, in
    /// that order): `pair(acc, j, r_ij, r_ij^2)` folded over its fluid
    /// neighbours j within the support, starting from `init`, then `finish`.
    pub fn fold_active_boundary<A: Copy + Send + Sync, T: Send>(
        &self,
        init: A,
        pair: impl Fn(&mut A, usize, &Vec3, f64) + Sync,
        finish: impl Fn(A) -> T + Sync,
    ) -> Vec<T> {
        let grid = self.grid;
        let s2 = self.support2();
        let active = (&grid.active_boundary, &grid.active_boundary_cell);
        (0..active.0.len())
            .into_par_iter()
            .map(|n| {
                let (i, cell) = (active.0[n] as usize, active.1[n] as usize);
                let mut acc = init;
                for_each_neighbour(
                    grid.boundary_fluid[cell].list(),
                    &self.boundary.pos[i],
                    self.fluid.pos,
                    s2,
                    |j, rij, r2| pair(&mut acc, j, &rij, r2),
                );
                finish(acc)
            })
            .collect()
    }
}
