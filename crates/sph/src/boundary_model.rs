//! How the fixed boundary particles get their density (so their pressure,
//! eq. 5, which pushes the fluid back through the momentum equation 4).
//!
//! - [`BoundaryModel::Dynamic`] (DBC, Crespo et al. 2007, Comput. Mater.
//!   Contin. 5:173): the density of each boundary particle is a state of its
//!   own, integrated by the continuity equation (3) over its fluid neighbours.
//!   Cheap and robust, but a wall's density only rises once fluid has moved
//!   towards it, so fluid rests on a cushion about 1.5 spacings thick and
//!   wall densities carry their own noise.
//! - [`BoundaryModel::Extrapolated`] (Adami, Hu & Adams 2012, J. Comput.
//!   Phys. 231:7057, eq. 27, for walls at rest): at every rate evaluation each
//!   boundary particle takes the pressure the fluid around it implies there,
//!
//!     P_w = sum_f [P_f + rho_f g . (r_w - r_f)] W_wf / sum_f W_wf,
//!
//!   the Shepard average of the fluid pressure carried hydrostatically to the
//!   wall particle, and its density from eq. (5). A wall with no fluid in
//!   reach, or whose average is below zero, is at P = 0 (rho0): walls push,
//!   they never pull. The walls then carry no state and no noise of their own.
//! - [`BoundaryModel::ModifiedDynamic`] (mDBC, English et al. 2022, Comput.
//!   Part. Mech. 9:1-15): each boundary particle b has a ghost node
//!   g, its mirror image across the wall surface into the fluid
//!   ([`BoundaryParticles::ghost`](crate::BoundaryParticles::ghost)). At
//!   every rate evaluation the fluid density and its gradient at g come from
//!   a first-order consistent interpolation (the 4x4 system below), and b
//!   takes the density they give at its own position,
//!
//!     rho_b = rho_g + (r_b - r_g) . grad rho_g,
//!
//!   at least rho0. The fluid next to a wall then sees a wall whose density
//!   continues its own field (hydrostatics included), with no cushion and no
//!   wall noise, where dynamic walls lag the fluid by a state of their own.
//!   Where the system is ill-conditioned (the ghost node above a free
//!   surface, in a thin jet or film) the particle is a dynamic one: its
//!   density is a state integrated by continuity, as DBC's, which is what
//!   pushes back on fast thin water. (A Shepard average at g, the other
//!   fallback in use, gives a wall particle just above the water the surface
//!   layer's pressure: measured, that pushes the contact line down and sets
//!   a tank at rest sloshing, and lets an impact's jet through the wall.)

use crate::equation_of_state::Tait;
use crate::interaction::PairSets;
use crate::kernel::SmoothingKernel;
use crate::neighbour_grid::for_each_neighbour;
use crate::particles::Vec3;
use nalgebra::{Matrix4, Vector3, Vector4};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The wall model; see the module docs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryModel {
    /// Dynamic boundary particles: wall density by continuity (eq. 3).
    #[default]
    Dynamic,
    /// Wall pressure extrapolated from the fluid (Adami et al. 2012).
    Extrapolated,
    /// Wall density from a corrected interpolation at each particle's ghost
    /// node (mDBC, English et al. 2022).
    ModifiedDynamic,
}

impl BoundaryModel {
    /// Whether a boundary particle's density is a state of its own,
    /// integrated by continuity (mDBC: where its ghost node's interpolation
    /// is ill-conditioned).
    pub fn integrates_wall_density(self) -> bool {
        matches!(
            self,
            BoundaryModel::Dynamic | BoundaryModel::ModifiedDynamic
        )
    }

    /// Whether the wall densities are set from the fluid at every rate evaluation.
    pub fn sets_wall_density_from_fluid(self) -> bool {
        matches!(
            self,
            BoundaryModel::Extrapolated | BoundaryModel::ModifiedDynamic
        )
    }
}

/// The density of each active boundary particle (`grid.active_boundary`, in
/// that order) from the fluid around it, at the fluid state in `sets`:
/// Adami et al.'s extrapolated pressure, at least zero, through eq. (5). The
/// fluid pressures are read as `p_over_rho2 * rho^2`, so they are eq. (5)'s
/// at the same state.
pub fn extrapolated_boundary_density<K: SmoothingKernel>(
    sets: &PairSets<'_, K>,
    eos: &Tait,
    gravity: Vec3,
) -> Vec<f64> {
    let (f, k) = (&sets.fluid, &sets.kernel);
    sets.fold_active_boundary(
        (0.0, 0.0),
        |(pressure, weight), j, r_wf, r2| {
            let (w, rho) = (k.w(r2.sqrt()), f.rho(j));
            *pressure += (f.p_over_rho2(j) * rho * rho + rho * gravity.dot(r_wf)) * w;
            *weight += w;
        },
        |(pressure, weight)| {
            if weight > 0.0 && pressure > 0.0 {
                eos.density(pressure / weight)
            } else {
                eos.rho0
            }
        },
    )
}

/// Below this |det A| of mDBC's interpolation matrix (about 1 in the bulk,
/// where A is the identity) the gradient is not trusted; 1e-3 is the limit
/// DualSPHysics' first-order mDBC uses.
const MDBC_DETERMINANT_LIMIT: f64 = 1e-3;

/// The density of each active boundary particle (`grid.active_boundary`, in
/// that order) by mDBC (module docs): the corrected density and gradient of
/// the fluid at the particle's ghost node `pos + ghost`, carried back to the
/// particle, at least rho0.
///
/// `None` where the interpolation is ill-conditioned (a ghost node above a
/// free surface, in a thin jet or a film): that particle keeps its dynamic
/// density, integrated by continuity, so that fast thin water running at a
/// wall still meets a wall that pushes back, and a wall above the water
/// stays at rho0.
pub fn modified_dynamic_boundary_density<K: SmoothingKernel>(
    sets: &PairSets<'_, K>,
    ghost: &[Vec3],
    rho0: f64,
) -> Vec<Option<f64>> {
    let (f, k, grid) = (&sets.fluid, &sets.kernel, sets.grid);
    let s2 = sets.support2();
    grid.active_boundary
        .par_iter()
        .map(|&i| {
            let i = i as usize;
            let g = sets.boundary.pos[i] + ghost[i];
            let ranges = grid
                .fluid_cells
                .block(&grid.lattice, grid.lattice.coords(&g));
            // A [rho_g, grad rho_g] = b: the Taylor expansion
            // rho_j = rho_g + grad rho_g . (r_j - r_g) tested with V_j W_gj
            // and with V_j grad_g W_gj.
            let mut a = Matrix4::<f64>::zeros();
            let mut rhs = Vector4::<f64>::zeros();
            for_each_neighbour(ranges.list(), &g, f.pos, s2, |j, r_gj, r2| {
                let r = r2.sqrt();
                let (w, rho) = (k.w(r), f.rho(j));
                let volume = f.mass(j) / rho;
                let test = Vector4::new(w, 0.0, 0.0, 0.0)
                    + Vector4::new(0.0, r_gj.x, r_gj.y, r_gj.z) * k.grad_factor(r);
                let d = Vector4::new(1.0, -r_gj.x, -r_gj.y, -r_gj.z);
                a += (test * volume) * d.transpose();
                rhs += test * (volume * rho);
            });
            if a.determinant().abs() < MDBC_DETERMINANT_LIMIT {
                return None;
            }
            let s = a.try_inverse()? * rhs;
            Some((s[0] - Vector3::new(s[1], s[2], s[3]).dot(&ghost[i])).max(rho0))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BoundaryParticles, Domain, FluidParticles, SchemeParams, Simulation, setup};

    fn params(dx: f64, eos: Tait) -> SchemeParams {
        SchemeParams {
            eos,
            boundary: BoundaryModel::Extrapolated,
            ..SchemeParams::for_tests(dx)
        }
    }

    /// A 0.6 m tank with water 0.4 m deep at rest on the equation of
    /// state's hydrostatic profile (dx = 0.05 m, three wall layers with their
    /// mirror images), under the wall `model`: the solver as set up.
    fn tank_at_rest(model: BoundaryModel) -> (Simulation, Tait) {
        let (dx, depth, g) = (0.05, DEPTH, 9.81f64);
        let eos = Tait::new(1000.0, 10.0 * (2.0 * g * depth).sqrt(), 7);
        let (lo, hi) = (Vec3::zeros(), Vec3::new(0.6, 0.6, 0.6));
        let mut fluid = FluidParticles::new(1000.0);
        let block = setup::lattice_box(lo, Vec3::new(0.6, 0.6, depth), dx);
        fluid.push_lattice(&block, dx, |p| {
            setup::hydrostatic_density(&eos, g, depth - p.z)
        });
        let mut walls = BoundaryParticles::default();
        let tank = setup::tank_walls(lo, hi, dx, 3);
        walls.push_mirrored(
            tank.iter()
                .map(|p| (*p, setup::mirror_into_box(p, &lo, &hi))),
            dx * dx * dx,
            1000.0,
        );
        let domain = Domain {
            min: Vec3::new(-1.0, -1.0, -1.0),
            max: Vec3::new(2.0, 2.0, 2.0),
        };
        let p = SchemeParams {
            boundary: model,
            ..params(dx, eos)
        };
        (Simulation::new(p, fluid, walls, domain, None).unwrap(), eos)
    }

    const DEPTH: f64 = 0.4;

    /// Water at rest, 0.4 m deep, on the equation of state's hydrostatic
    /// profile: every floor particle under the water with fluid in reach
    /// takes the pressure of its own depth, rho0 g (H - z), the first layer
    /// to within 1e-3, the second, whose support reaches only the bottom two
    /// fluid layers, to 1 %. (The third, 3 dx below the bottom fluid layer,
    /// is out of the 2.6 dx support: it never meets fluid at rest.)
    #[test]
    fn walls_under_water_at_rest_take_the_hydrostatic_pressure_of_their_depth() {
        let (dx, depth, g) = (0.05, DEPTH, 9.81);
        let (sim, eos) = tank_at_rest(BoundaryModel::Extrapolated);
        let b = sim.boundary();
        let mut checked = 0;
        for (p, &rho) in b.pos.iter().zip(&b.rho) {
            // Floor particles away from the side walls' corners.
            let inside = (0.15..0.45).contains(&p.x) && (0.15..0.45).contains(&p.y);
            if !(inside && p.z < 0.0 && p.z > -2.0 * dx) {
                continue;
            }
            let expected = 1000.0 * g * (depth - p.z);
            let error = (eos.pressure(rho) - expected) / expected;
            let tolerance = if p.z > -dx { 1e-3 } else { 1e-2 };
            assert!(
                error.abs() < tolerance,
                "wall at z = {:.3}: {:.1} Pa against {expected:.1} Pa",
                p.z,
                eos.pressure(rho)
            );
            checked += 1;
        }
        assert_eq!(checked, 6 * 6 * 2);
    }

    /// mDBC on water at rest, 0.4 m deep, on the hydrostatic profile: every
    /// wall particle of the tank (floor, side walls, edges and corners, all
    /// three layers) whose ghost node is below the top fluid layer's reach
    /// takes the pressure of its own depth, rho0 g (H - z), to 0.5 %; the
    /// first-order correction carries the gradient through the truncated
    /// support next to walls and corners, where a Shepard average would not.
    #[test]
    fn mdbc_walls_at_rest_take_the_hydrostatic_pressure_of_their_depth() {
        let (dx, depth, g) = (0.05, DEPTH, 9.81);
        let (sim, eos) = tank_at_rest(BoundaryModel::ModifiedDynamic);
        let b = sim.boundary();
        let (mut checked, mut worst) = (0, 0.0f64);
        let reach = 2.0 * 1.3 * dx;
        for ((x, ghost), &rho) in b.pos.iter().zip(&b.ghost).zip(&b.rho) {
            if (x + ghost).z > depth - dx / 2.0 - reach {
                continue;
            }
            let expected = 1000.0 * g * (depth - x.z);
            let error = (eos.pressure(rho) - expected) / expected;
            worst = worst.max(error.abs());
            assert!(
                error.abs() < 5e-3,
                "wall at {x:?}: {:.1} Pa against {expected:.1} Pa",
                eos.pressure(rho)
            );
            checked += 1;
        }
        // Floor: 12 x 12 columns x 3 layers; side walls and their edges below
        // the cut-off height.
        assert!(checked > 12 * 12 * 3 + 500, "{checked}");
        eprintln!("{checked} wall particles, worst pressure error {worst:.2e}");
    }

    /// A wall particle above the water has nothing to push: mDBC leaves it
    /// at rho0 (its ghost node sees too little fluid for the gradient, and
    /// its dynamic density has had no fluid coming at it).
    #[test]
    fn mdbc_walls_above_the_water_push_nothing() {
        let (sim, _) = tank_at_rest(BoundaryModel::ModifiedDynamic);
        let b = sim.boundary();
        let above: Vec<f64> = (0..b.len())
            .filter(|&i| b.pos[i].z > DEPTH)
            .map(|i| b.rho[i])
            .collect();
        assert!(above.len() > 100);
        assert!(above.iter().all(|&r| r == 1000.0), "{above:?}");
    }

    /// Without ghost offsets mDBC has nothing to interpolate at: refused.
    #[test]
    fn mdbc_without_ghost_nodes_is_refused() {
        let dx = 0.05;
        let eos = Tait::new(1000.0, 20.0, 7);
        let mut fluid = FluidParticles::new(1000.0);
        fluid.push_lattice(
            &setup::lattice_box(Vec3::zeros(), Vec3::new(0.2, 0.2, 0.2), dx),
            dx,
            |_| 1000.0,
        );
        let mut walls = BoundaryParticles::default();
        walls.push_lattice(
            &setup::tank_walls(Vec3::zeros(), Vec3::new(0.2, 0.2, 0.2), dx, 3),
            dx,
            1000.0,
        );
        let domain = Domain {
            min: Vec3::new(-1.0, -1.0, -1.0),
            max: Vec3::new(2.0, 2.0, 2.0),
        };
        let p = SchemeParams {
            boundary: BoundaryModel::ModifiedDynamic,
            ..params(dx, eos)
        };
        let err = Simulation::new(p, fluid, walls, domain, None)
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("mirror image"), "{err}");
    }

    /// Walls push, they never pull: under fluid in tension (below rho0) and
    /// with no fluid in reach, a wall sits at rho0 (zero pressure).
    #[test]
    fn walls_under_fluid_in_tension_or_without_fluid_sit_at_rho0() {
        let dx = 0.05;
        let eos = Tait::new(1000.0, 20.0, 7);
        let mut fluid = FluidParticles::new(1000.0);
        let layer = setup::lattice_box(Vec3::zeros(), Vec3::new(0.3, 0.3, dx), dx);
        fluid.push_lattice(&layer, dx, |_| 990.0);
        let mut walls = BoundaryParticles::default();
        let floor = setup::lattice_box(
            Vec3::new(-0.3, -0.3, -3.0 * dx),
            Vec3::new(0.6, 0.6, 0.0),
            dx,
        );
        walls.push_lattice(&floor, dx, 1000.0);
        let domain = Domain {
            min: Vec3::new(-1.0, -1.0, -1.0),
            max: Vec3::new(2.0, 2.0, 2.0),
        };
        let mut p = params(dx, eos);
        p.gravity = Vec3::zeros();
        let sim = Simulation::new(p, fluid, walls, domain, None).unwrap();
        assert!(sim.boundary().rho.iter().all(|&r| r == 1000.0));
    }
}
