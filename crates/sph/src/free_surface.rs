//! The free surface carries no tension: an optional density floor for the
//! fluid particles at a free surface.
//!
//! Continuity (eq. 3) lowers the density of water that spreads, and Tait's
//! equation (eq. 5) turns a density below rho0 into a negative pressure, so
//! eq. (4) pulls spreading particles together. Inside a body of water that
//! tension is what holds it together; at a free surface the pressure is the
//! atmosphere's (zero), and water has no tensile strength there. Where a
//! flood is one or two particles deep every particle is at the surface, and
//! the tension pulls them into clumps (the tensile instability; README,
//! Malpasset).
//!
//! A particle is at the free surface when its kernel sum of volumes,
//! sum_b V_b W_ab over the fluid and the walls (V = m / rho), is below a
//! fraction beta of a full support's (one): the number-density test of
//! MPS's free-surface condition (Koshizuka & Oka 1996 set P = 0 where the
//! number density is below beta = 0.97 of the interior's). Here only the
//! tension is taken away: such a particle's density is raised to rho0 if it
//! is below, so its pressure is never negative; compression is left alone
//! (setting P = 0 there too would let particles run into each other). The
//! elastic energy the raise takes away is booked in the energy budget.

#[cfg(test)]
use crate::kernel::SmoothingKernel;
#[cfg(test)]
use crate::neighbour_grid::{NeighbourGrid, for_each_neighbour};
#[cfg(test)]
use crate::particles::Vec3;
use rayon::prelude::*;

/// sum_b V_b W_ab for every fluid particle a, over the fluid (a itself
/// included) and the walls within the support: about 1 inside the water,
/// about 3/4 for the top layer of a lattice under a flat free surface
/// (Wendland C2, h = 1.42 dx), less on a thin sheet or a drop.
/// The fluid must be in the grid's order. The plain sum over each
/// particle's whole block; a run gets the same sums from its fluid pass
/// (`FluidRatesOut::surface_sums`), which the tests check against this,
/// with the pass's other two sums: those of
/// [`crate::fluid_rates::SurfaceSums`], in its order, for a vertical along
/// `down`.
#[cfg(test)]
pub(crate) fn plain_surface_sums<K: SmoothingKernel>(
    kernel: &K,
    grid: &NeighbourGrid,
    fluid_pos: &[Vec3],
    fluid_volume: &[f64],
    wall_pos: &[Vec3],
    wall_volume: impl Fn(usize) -> f64 + Sync,
    down: &Vec3,
) -> Vec<[f64; 3]> {
    let s = kernel.support();
    let s2 = s * s;
    let cells = &grid.fluid_cells;
    let plane = kernel.plane_over_space();
    let per_cell: Vec<Vec<[f64; 3]>> = (0..cells.cell_count())
        .into_par_iter()
        .map(|u| {
            let block = cells.block(&grid.lattice, cells.coords(&grid.lattice, u));
            cells
                .particles(u)
                .map(|a| {
                    let pa = &fluid_pos[a];
                    let mut sum = [0.0; 3];
                    for_each_neighbour(block.list(), pa, fluid_pos, s2, |b, _, r2| {
                        sum[0] += fluid_volume[b] * kernel.w(r2.sqrt());
                        let across = (pa - fluid_pos[b]).cross(down).norm();
                        sum[1] += fluid_volume[b] * plane * kernel.w(across);
                    });
                    for_each_neighbour(grid.fluid_boundary(u), pa, wall_pos, s2, |w, _, r2| {
                        let share = wall_volume(w) * kernel.w(r2.sqrt());
                        sum[0] += share;
                        sum[2] += share;
                    });
                    sum
                })
                .collect()
        })
        .collect();
    per_cell.concat()
}

/// A slab of water `layers` deep and `columns` x `columns` across on a
/// floor of three wall layers, both lattices of spacing `dx` from the
/// origin (the floor's top at z = 0): the fluid in the grid's order and
/// its [`plain_surface_sums`] for a vertical along -z.
#[cfg(test)]
pub(crate) fn slab_on_a_floor<K: SmoothingKernel>(
    kernel: &K,
    dx: f64,
    columns: i32,
    layers: i32,
) -> (Vec<Vec3>, Vec<[f64; 3]>) {
    use crate::neighbour_grid::CellLattice;
    let lattice_of = |nz: std::ops::Range<i32>| {
        let at = |i: i32| (i as f64 + 0.5) * dx;
        let mut p = Vec::new();
        for i in 0..columns {
            for j in 0..columns {
                p.extend(nz.clone().map(|k| Vec3::new(at(i), at(j), at(k))));
            }
        }
        p
    };
    let (walls, fluid) = (lattice_of(-3..0), lattice_of(0..layers));
    let far = Vec3::repeat((columns + 4) as f64 * dx);
    let lattice = CellLattice::new(Vec3::repeat(-5.0 * dx), far, kernel.support());
    let (mut grid, order) = NeighbourGrid::new(lattice, &walls);
    let walls: Vec<Vec3> = order.iter().map(|&i| walls[i as usize]).collect();
    let order = grid.update_fluid(&fluid);
    let fluid: Vec<Vec3> = order.iter().map(|&i| fluid[i as usize]).collect();
    let v = dx * dx * dx;
    let volumes = vec![v; fluid.len()];
    let down = -Vec3::z();
    let sums = plain_surface_sums(kernel, &grid, &fluid, &volumes, &walls, |_| v, &down);
    (fluid, sums)
}

/// Whether the floor raises a particle to `rho0`: its kernel sum `sum` is
/// below `beta` and its density below `rho0` (`deviation` from it < 0).
#[inline(always)]
pub fn floor_raises(deviation: f32, sum: f64, beta: f64) -> bool {
    sum < beta && deviation < 0.0
}

/// Raises to `rho0` the density of every particle whose kernel sum is below
/// `beta` and whose density is below `rho0`; returns how many it raised.
/// The densities are the fluid's stored deviations from rho0
/// ([`crate::particles::FluidParticles::rho_deviation`]). The form for a
/// whole array; a step floors inside its second half-kick, particle by
/// particle through [`floor_raises`], with the same result.
pub fn floor_surface_density(deviation: &mut [f32], sums: &[f64], beta: f64) -> usize {
    deviation
        .par_iter_mut()
        .zip(sums)
        .map(|(d, &s)| {
            if floor_raises(*d, s, beta) {
                *d = 0.0;
                1
            } else {
                0
            }
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::WendlandC2;

    /// A slab of water 6 spacings deep on a wall of 3 layers: the sum is
    /// about 1 in the interior and next to the wall, about 3/4 at the top,
    /// and the floor raises the top's densities and leaves the interior's.
    #[test]
    fn the_floor_takes_the_tension_from_the_surface_only() {
        let (dx, h) = (0.1, 0.142);
        let kernel = WendlandC2::new(h);
        let (fluid, sums) = slab_on_a_floor(&kernel, dx, 12, 6);
        let sums: Vec<f64> = sums.iter().map(|s| s[0]).collect();
        // Away from the side edges, by height.
        let at = |k: i32| {
            let z = (k as f64 + 0.5) * dx;
            let i = fluid
                .iter()
                .position(|p| (p - Vec3::new(0.65, 0.65, z)).norm() < 1e-9)
                .unwrap();
            sums[i]
        };
        for k in 0..4 {
            assert!((at(k) - 1.0).abs() < 0.03, "layer {k}: {}", at(k));
        }
        assert!(at(5) > 0.7 && at(5) < 0.85, "top layer: {}", at(5));
        // One spacing further down the support is as good as whole.
        assert!(at(4) > 0.97, "second layer: {}", at(4));
        // Deviations from rho0: 1 kg/m^3 below it.
        let mut rho = vec![-1.0; fluid.len()];
        let raised = floor_surface_density(&mut rho, &sums, 0.97);
        assert!(raised > 0);
        for (i, p) in fluid.iter().enumerate() {
            let inner = (0.3..1.0).contains(&p.x) && (0.3..1.0).contains(&p.y) && p.z < 0.35;
            if inner {
                assert_eq!(rho[i], -1.0, "interior particle at {p:?}");
            }
            if p.z > 0.5 {
                assert_eq!(rho[i], 0.0, "top particle at {p:?}");
            }
        }
        // Compression is left alone.
        let mut rho = vec![1.0; fluid.len()];
        assert_eq!(floor_surface_density(&mut rho, &sums, 0.97), 0);
        assert!(rho.iter().all(|&r| r == 1.0));
    }
}
