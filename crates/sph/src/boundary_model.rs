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

use crate::equation_of_state::Tait;
use crate::interaction::PairSets;
use crate::kernel::SmoothingKernel;
use crate::particles::Vec3;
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
            let (w, rho) = (k.w(r2.sqrt()), f.rho[j]);
            *pressure += (f.p_over_rho2[j] * rho * rho + rho * gravity.dot(r_wf)) * w;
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

    /// Water at rest, 0.4 m deep, on the equation of state's hydrostatic
    /// profile: every floor particle under the water with fluid in reach
    /// takes the pressure of its own depth, rho0 g (H - z), the first layer
    /// to within 1e-3, the second, whose support reaches only the bottom two
    /// fluid layers, to 1 %. (The third, 3 dx below the bottom fluid layer,
    /// is out of the 2.6 dx support: it never meets fluid at rest.)
    #[test]
    fn walls_under_water_at_rest_take_the_hydrostatic_pressure_of_their_depth() {
        let (dx, depth, g) = (0.05, 0.4, 9.81f64);
        let eos = Tait::new(1000.0, 10.0 * (2.0 * g * depth).sqrt(), 7);
        let (lo, hi) = (Vec3::zeros(), Vec3::new(0.6, 0.6, 0.6));
        let mut fluid = FluidParticles::default();
        let block = setup::lattice_box(lo, Vec3::new(0.6, 0.6, depth), dx);
        fluid.push_lattice(&block, dx, |p| {
            setup::hydrostatic_density(&eos, g, depth - p.z)
        });
        let mut walls = BoundaryParticles::default();
        walls.push_lattice(&setup::tank_walls(lo, hi, dx, 3), dx, 1000.0);
        let domain = Domain {
            min: Vec3::new(-1.0, -1.0, -1.0),
            max: Vec3::new(2.0, 2.0, 2.0),
        };
        let sim = Simulation::new(params(dx, eos), fluid, walls, domain, None).unwrap();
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

    /// Walls push, they never pull: under fluid in tension (below rho0) and
    /// with no fluid in reach, a wall sits at rho0 (zero pressure).
    #[test]
    fn walls_under_fluid_in_tension_or_without_fluid_sit_at_rho0() {
        let dx = 0.05;
        let eos = Tait::new(1000.0, 20.0, 7);
        let mut fluid = FluidParticles::default();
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
