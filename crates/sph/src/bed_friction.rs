//! Bed friction: an optional Manning law for water running over the ground.
//!
//! The walls' viscous drag (eq. 4's viscous term with the wall factor) is
//! laminar: it grows with v / r and barely slows water one or two particles
//! deep on a slope, where a real flood is held back by the roughness of its
//! bed. Flood models carry that as Manning's law: the bed shear stress is
//! tau_b = rho g n^2 |u| u / d^(1/3) for a flow of depth d and speed u, so
//! that per unit mass of the water column
//!
//!   d v / dt = -g n^2 |v| v / d^(4/3),
//!
//! with n the Manning coefficient [s m^(-1/3)] (0.033 for the Malpasset
//! valley: Strickler's K = 30 m^(1/3)/s of Hervouet & Petitjean 1999,
//! used by the TELEMAC-2D reference; 0.01 for glass or perspex).
//!
//! The depth d is what SPH itself says the water's depth is: the kernel sum
//! of the fluid's volumes in the plane, sum_b V_b W_2D(r_ab horizontal), a
//! itself included ([`SurfaceSums::DEPTH`], from the fluid pass). On a sheet
//! of water one particle deep it is the spacing; a particle alone is a blob
//! a fraction of the spacing deep (0.27 dx for the cubic spline at h = 1.3
//! dx), so a particle that leaves the front slows like the thin sheet it
//! stands for instead of sliding on. The sum reaches only the neighbours
//! within the support, so it reads at most about the support's height L.
//!
//! A particle takes the friction when its support reaches the ground (its
//! sum of the walls' volumes, [`SurfaceSums::WALL`], is positive): in a
//! flow up to the support's height deep that is the whole column, as the
//! law means. In water of depth D deeper than L the particles above are
//! left out, and those below read d = L: the layer that takes the friction,
//! about L deep, is held back by rho L g n^2 u^2 / L^(4/3) per unit area,
//! against the law's rho g n^2 u^2 / D^(1/3) for the whole column. So the
//! bed stress of deep water comes out (D / L)^(1/3) too large: 1.2-1.4 for
//! Malpasset's gorge, about 50 m deep, at 10 m spacing (L about 20-28 m),
//! and not at all at 20 m, where the flow is within the support.
//!
//! The friction's power, sum m_a v_a . a_a (never positive), is booked with
//! the viscous dissipation in the energy budget.
//!
//! Stability needs no criterion of its own. The friction is a decay at the
//! rate k = g n^2 |v| / d^(4/3), and the step's kick-drift-kick multiplies
//! v by 1 - k dt + (k dt)^2 / 2 per step, which is stable for k dt <= 2.
//! The force criterion (`time_step`) already keeps dt <= f sqrt(h / |a|)
//! with |a| >= k |v|, so k dt <= f sqrt(g n^2 h / d^(4/3)). The depth is
//! never below a lone particle's own 0.27 dx, so at h = 1.42 dx this is
//! k dt <= 9 f n / dx^(1/6): at most 2 for the shipped f = 0.25 with any
//! n the case accepts (<= 0.2) down to dx = 0.13 mm. Only a force factor
//! raised well above its default could let a very rough bed at laboratory
//! scale outrun it.

use crate::fluid_rates::{FluidRate, SurfaceSums};
use crate::particles::Vec3;
use crate::predicted_state::{Vec3f, load_velocity};
use crate::simd::F64x4;

/// Manning's law with coefficient `manning_n` [s m^(-1/3)] under gravity
/// `gravity` [m/s^2].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BedFriction {
    pub manning_n: f64,
    pub gravity: f64,
}

impl BedFriction {
    /// The friction's acceleration of a particle at velocity `vel` with
    /// the kernel sums `sums` (a [`SurfaceSums`] record): zero when its
    /// support does not reach the ground.
    pub fn acceleration(&self, vel: &Vec3, sums: &F64x4) -> Vec3 {
        let (depth, wall) = (sums.0[SurfaceSums::DEPTH], sums.0[SurfaceSums::WALL]);
        if wall <= 0.0 || depth <= 0.0 {
            return Vec3::zeros();
        }
        let n2 = self.manning_n * self.manning_n;
        -self.gravity * n2 * vel.norm() / depth.powf(4.0 / 3.0) * vel
    }
}

/// Adds the friction to every fluid particle's rates record (d rho / dt,
/// d v / dt) from its (stored, predicted) velocity and sums; returns the
/// friction's power, sum m v . a \[W\].
pub fn add_bed_friction(
    friction: &BedFriction,
    rates: &mut [FluidRate],
    vel: &[Vec3f],
    mass: &[f32],
    sums: &[F64x4],
) -> f64 {
    use rayon::prelude::*;
    rates
        .par_iter_mut()
        .zip(vel.par_iter().zip(mass).zip(sums))
        .map(|(rate, ((v, &m), s))| {
            let v = load_velocity(v);
            let a = friction.acceleration(&v, s);
            rate.add(&F64x4([0.0, a.x, a.y, a.z]));
            m as f64 * a.dot(&v)
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::free_surface::slab_on_a_floor;
    use crate::kernel::{CubicSpline, SmoothingKernel, WendlandC2};

    /// A sheet `layers` particles deep on a wall of three layers, both
    /// lattices of spacing dx: the kernel sums at the sheet's middle, by
    /// layer from the bottom.
    fn sheet_sums<K: SmoothingKernel>(kernel: &K, dx: f64, layers: i32) -> Vec<[f64; 3]> {
        let (fluid, sums) = slab_on_a_floor(kernel, dx, 14, layers);
        (0..layers)
            .map(|k| {
                let middle = Vec3::new(7.5 * dx, 7.5 * dx, (k as f64 + 0.5) * dx);
                let i = fluid.iter().position(|p| (p - middle).norm() < 1e-9);
                sums[i.unwrap()]
            })
            .collect()
    }

    /// The depth the kernel reads is the sheet's: one spacing for a sheet
    /// one particle deep, two for two (to the lattice's few per cent), for
    /// both kernels at the case presets' h / dx; and every layer within the
    /// support of the ground takes the friction.
    #[test]
    fn the_kernel_reads_a_sheets_depth() {
        let dx = 0.1;
        let check = |sums: Vec<[f64; 3]>, layers: f64, what: &str| {
            for s in &sums {
                let depth = s[SurfaceSums::DEPTH];
                assert!(
                    (depth / (layers * dx) - 1.0).abs() < 0.05,
                    "{what}: depth {depth} for {layers} layers"
                );
                assert!(s[SurfaceSums::WALL] > 0.0, "{what}: off the ground");
            }
        };
        check(sheet_sums(&CubicSpline::new(1.3 * dx), dx, 1), 1.0, "cubic");
        check(
            sheet_sums(&WendlandC2::new(1.3 * dx), dx, 1),
            1.0,
            "Wendland",
        );
        check(sheet_sums(&CubicSpline::new(1.3 * dx), dx, 2), 2.0, "cubic");
        check(
            sheet_sums(&WendlandC2::new(1.3 * dx), dx, 2),
            2.0,
            "Wendland",
        );
    }

    /// Manning's law itself: for a sheet one spacing deep the friction is
    /// g n^2 |v| v / d^(4/3) with d the spacing, against the motion; a
    /// particle off the ground feels none.
    #[test]
    fn the_friction_is_mannings_law_against_the_motion() {
        let dx = 0.5;
        let sums = sheet_sums(&CubicSpline::new(1.3 * dx), dx, 1)[0];
        let record = F64x4([sums[0], sums[1], sums[2], 0.0]);
        let friction = BedFriction {
            manning_n: 0.033,
            gravity: 9.81,
        };
        let v = Vec3::new(3.0, 4.0, 0.0);
        let a = friction.acceleration(&v, &record);
        let manning = 9.81 * 0.033 * 0.033 * v.norm_squared() / dx.powf(4.0 / 3.0);
        assert!(
            (a.norm() / manning - 1.0).abs() < 0.07,
            "{} against {manning}",
            a.norm()
        );
        assert!((a.normalize() + v.normalize()).norm() < 1e-12);
        let aloft = F64x4([0.3, 0.3, 0.0, 0.0]);
        assert_eq!(friction.acceleration(&v, &aloft), Vec3::zeros());
        // Its power is m v . a, and it is added to the rates.
        let mut rates = vec![FluidRate::new(1.0, &Vec3::new(0.0, 0.0, -9.81))];
        let stored = [crate::predicted_state::store_velocity(&v)];
        let power = add_bed_friction(&friction, &mut rates, &stored, &[2.0], &[record]);
        assert!((power - 2.0 * a.dot(&v)).abs() < 1e-12 && power < 0.0);
        // Added in f64 to the stored f32 rates, and rounded once.
        let z = (-9.81f32 as f64 + a.z) as f32;
        assert_eq!(rates[0].drho, 1.0);
        assert_eq!(rates[0].acc, [a.x as f32, a.y as f32, z]);
    }
}
