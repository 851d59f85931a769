//! Whether the simple cubic lattice the cases start from is stable under
//! pressure, for a kernel and h/dx (a linear stability analysis; no run).
//!
//! Why it matters: density diffusion relaxes the density perturbation of any
//! slow displacement of the particles within milliseconds, so over a long run
//! the only force left to resist such a displacement is geometric. At a
//! pressure P every pair pushes along r_ab with eq. (4)'s pressure term,
//! 2 m P / rho^2 |dW/dr|, and whether a displaced particle is pushed back or
//! further out depends only on the kernel's shape at the lattice distances.
//! Where it is pushed out, the tank at rest does not stay at rest: with the
//! cubic spline at h/dx = 1.3 a displacement wave near k = (0.7, 1, 1) pi/dx
//! (neighbours moving in opposite directions) grows slowly, and in the
//! hydrostatic tank its kinetic energy went from 2e-5 J to 1.7e-2 J over
//! 17 s (the stability section of the README). With diffusion off the
//! density perturbation stays and holds the lattice, which is why the seed's
//! own scheme does not show it.
//!
//! For a displacement u e^{i k . x} of every particle, the force on one of
//! them is A(k) u times the positive factor 2 m P / rho^2, with
//!
//!   A(k) = sum_b (1 - cos k . R_b) [ -W''(R) n n^T + (|W'(R)| / R) (I - n n^T) ],
//!
//! summed over the lattice vectors R_b within the support (n = R_b / R). The
//! first term is the pair's stiffness along its line, the second the pressure
//! pushing a pair apart sideways. The lattice is stable if no A(k) has a
//! positive eigenvalue.

use crate::kernel::{CubicSpline, KernelKind, SmoothingKernel, WendlandC2};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use std::f64::consts::PI;

/// Wave vectors per axis over 0..pi/dx (the analysis is even in each component).
const WAVE_VECTORS_PER_AXIS: usize = 21;

/// The result of the analysis for one kernel and h/dx.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatticeStability {
    /// The largest eigenvalue of A(k) over the wave vectors, as a share of the
    /// largest restoring one: 0 when the lattice is stable, positive when a
    /// displacement wave grows under pressure.
    pub growth: f64,
    /// The wave vector of the fastest-growing wave, in units of pi/dx.
    pub wave_vector: Vector3<f64>,
}

impl LatticeStability {
    /// Whether no displacement wave grows (to the analysis' rounding).
    pub fn is_stable(&self) -> bool {
        self.growth <= 1e-9
    }
}

/// Analyses the simple cubic lattice of spacing dx for `kernel` at
/// h = `h_over_dx` dx.
pub fn simple_cubic_lattice(kernel: KernelKind, h_over_dx: f64) -> LatticeStability {
    // Lengths in units of dx: h = h_over_dx.
    match kernel {
        KernelKind::CubicSpline => analyse(CubicSpline::new(h_over_dx)),
        KernelKind::WendlandC2 => analyse(WendlandC2::new(h_over_dx)),
    }
}

fn analyse<K: SmoothingKernel>(kernel: K) -> LatticeStability {
    let pairs = pair_stiffnesses(kernel);
    let n = WAVE_VECTORS_PER_AXIS;
    let step = PI / (n - 1) as f64;
    let (mut largest, mut most_restoring) = (f64::NEG_INFINITY, 0.0f64);
    let mut wave_vector = Vector3::zeros();
    for i in 0..n {
        for j in 0..n {
            for l in 0..n {
                let k = Vector3::new(i as f64, j as f64, l as f64) * step;
                let a: Matrix3<f64> = pairs.iter().map(|(r, m)| m * (1.0 - k.dot(r).cos())).sum();
                let eigen = SymmetricEigen::new(a).eigenvalues;
                let (lo, hi) = (eigen.min(), eigen.max());
                most_restoring = most_restoring.min(lo);
                if hi > largest {
                    largest = hi;
                    wave_vector = k / PI;
                }
            }
        }
    }
    LatticeStability {
        growth: largest.max(0.0) / most_restoring.abs(),
        wave_vector,
    }
}

/// Each lattice vector within the support with its pair matrix
/// -W'' n n^T + |W'| / R (I - n n^T).
fn pair_stiffnesses<K: SmoothingKernel>(kernel: K) -> Vec<(Vector3<f64>, Matrix3<f64>)> {
    let support = kernel.support();
    let reach = support.ceil() as i32;
    // dW/dr = r F(r); W'' by a central difference of it (both kernels are C2).
    let slope = |r: f64| r * kernel.grad_factor(r);
    let e = 1e-6 * kernel.h();
    let mut pairs = Vec::new();
    for i in -reach..=reach {
        for j in -reach..=reach {
            for l in -reach..=reach {
                let r = Vector3::new(i as f64, j as f64, l as f64);
                let d = r.norm();
                if d == 0.0 || d >= support {
                    continue;
                }
                let n = r / d;
                let along = n * n.transpose();
                let curvature = (slope(d + e) - slope(d - e)) / (2.0 * e);
                let m = along * -curvature + (Matrix3::identity() - along) * (slope(d).abs() / d);
                pairs.push((r, m));
            }
        }
    }
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The seed's cubic spline at its h/dx = 1.3 is (weakly) unstable, the
    /// Wendland kernel is stable from about 1.39 to 1.46 and unstable on
    /// either side: the window the shipped `delta` preset's h/dx sits in.
    #[test]
    fn the_stable_window_of_each_kernel() {
        let cubic = simple_cubic_lattice(KernelKind::CubicSpline, 1.3);
        assert!(!cubic.is_stable(), "{cubic:?}");
        assert!((0.003..0.01).contains(&cubic.growth), "{cubic:?}");
        // Neighbours in opposite directions along two axes, nearly along the third.
        let mut k: Vec<f64> = cubic.wave_vector.iter().copied().collect();
        k.sort_by(f64::total_cmp);
        assert!(k[0] > 0.5 && k[1] > 0.9, "{cubic:?}");
        for h in [1.2, 1.5, 1.73, 2.0] {
            let s = simple_cubic_lattice(KernelKind::CubicSpline, h);
            assert!(!s.is_stable(), "cubic spline, h/dx {h}: {s:?}");
        }
        for h in [1.3, 1.36, 1.38, 1.48, 1.5, 1.73] {
            let s = simple_cubic_lattice(KernelKind::WendlandC2, h);
            assert!(!s.is_stable(), "Wendland, h/dx {h}: {s:?}");
        }
        for h in [1.40, 1.42, 1.44, 1.46] {
            let s = simple_cubic_lattice(KernelKind::WendlandC2, h);
            assert!(s.is_stable(), "Wendland, h/dx {h}: {s:?}");
        }
    }

    /// A(k) at k = (pi, pi, pi)/dx for a displacement along x, summed by hand:
    /// only the neighbours with an odd i + j + l move against the particle,
    /// each by twice its displacement.
    #[test]
    fn the_checkerboard_wave_agrees_with_a_direct_sum() {
        let kernel = CubicSpline::new(1.3);
        let pairs = pair_stiffnesses(kernel);
        let k = Vector3::new(PI, PI, PI);
        let a: Matrix3<f64> = pairs.iter().map(|(r, m)| m * (1.0 - k.dot(r).cos())).sum();
        let slope = |r: f64| r * kernel.grad_factor(r);
        let mut direct = 0.0;
        for (r, _) in &pairs {
            let parity = (r.x + r.y + r.z).round() as i64;
            if parity % 2 == 0 {
                continue;
            }
            let d = r.norm();
            let cos2 = (r.x / d).powi(2);
            let curvature = (slope(d + 1e-7) - slope(d - 1e-7)) / 2e-7;
            direct += 2.0 * (-curvature * cos2 + slope(d).abs() / d * (1.0 - cos2));
        }
        assert!(
            (a[(0, 0)] - direct).abs() < 1e-6 * direct.abs().max(1.0),
            "{} {direct}",
            a[(0, 0)]
        );
    }
}
