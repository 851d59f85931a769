//! Building simple scenes from boxes: regular lattices of fluid and the layered
//! walls of a tank. (Terrain scenes are built by the terrain crate.)

use crate::equation_of_state::Tait;
use crate::particles::Vec3;

/// Number of lattice cells of size `dx` along `length`, or `None` when the
/// length is not a whole number of spacings (to 1e-6 relative).
pub fn cells_along(length: f64, dx: f64) -> Option<usize> {
    let n = (length / dx).round();
    ((n * dx - length).abs() <= 1e-6 * length.abs().max(dx) && n >= 1.0).then_some(n as usize)
}

/// Particle centres filling [min, max] on a cubic lattice of spacing `dx`, the
/// first centre half a spacing inside `min` (so a wall surface at `min` is dx/2
/// from the first particle, the same as the wall particles on the other side).
pub fn lattice_box(min: Vec3, max: Vec3, dx: f64) -> Vec<Vec3> {
    FittedLattice::cubic(min, max, dx).points()
}

/// Boundary particles of an open-topped tank with interior [inner_min,
/// inner_max] (inner_max.z is the wall top): `layers` lattice layers under the
/// floor and outside each side wall, corners included.
pub fn tank_walls(inner_min: Vec3, inner_max: Vec3, dx: f64, layers: usize) -> Vec<Vec3> {
    FittedLattice::cubic(inner_min, inner_max, dx).tank_walls(layers)
}

/// From a point outside the box [lo, hi] (a wall particle of a tank whose
/// interior is the box) to its mirror image across the nearest point of the
/// box's surface: 2 (clamp(p) - p). A particle beyond an edge or a corner
/// mirrors diagonally, through the edge or corner itself.
pub fn mirror_into_box(p: &Vec3, lo: &Vec3, hi: &Vec3) -> Vec3 {
    let nearest = Vec3::from_fn(|a, _| p[a].clamp(lo[a], hi[a]));
    2.0 * (nearest - p)
}

/// From a point inside the solid box [lo, hi] (a particle of an obstacle)
/// to its mirror image across the nearest of the faces that fluid can reach
/// (`exposed[axis]` = [the face at lo, the face at hi]): twice its depth
/// along that face's outward normal. Where faces tie (a particle on an edge's
/// or a corner's diagonal) it mirrors across each of them, diagonally out of
/// the edge or corner. Zero when no face is exposed.
pub fn mirror_out_of_box(p: &Vec3, lo: &Vec3, hi: &Vec3, exposed: [[bool; 2]; 3]) -> Vec3 {
    let mut faces = Vec::with_capacity(6);
    for a in 0..3 {
        for (side, depth, outward) in [(0, p[a] - lo[a], -1.0), (1, hi[a] - p[a], 1.0)] {
            if exposed[a][side] {
                faces.push((depth.max(0.0), a, outward));
            }
        }
    }
    let Some(nearest) = faces.iter().map(|f| f.0).reduce(f64::min) else {
        return Vec3::zeros();
    };
    let tie = 1e-9 * (hi - lo).norm();
    let mut out = Vec3::zeros();
    for (depth, a, outward) in faces {
        if depth <= nearest + tie {
            out[a] = 2.0 * depth * outward;
        }
    }
    out
}

/// How far a fitted lattice may stretch or squeeze the requested spacing to
/// fit a length exactly: half a cell over four cells. Beyond that the scene
/// is too coarse for the geometry and should use a finer spacing.
pub const MAX_STRETCH: f64 = 0.125;

/// The spacing closest to `dx` that divides `length` into whole cells, with
/// the cell count, or `None` when that differs from `dx` by more than
/// [`MAX_STRETCH`]. A length that is already whole keeps `dx` exactly.
pub fn fitted_spacing(length: f64, dx: f64) -> Option<(f64, usize)> {
    if let Some(n) = cells_along(length, dx) {
        return Some((dx, n));
    }
    let n = (length / dx).round().max(1.0);
    let s = length / n;
    ((s / dx - 1.0).abs() <= MAX_STRETCH).then_some((s, n as usize))
}

/// A lattice fitted to a box: the cell size along each axis and the cells.
#[derive(Clone, Debug, PartialEq)]
pub struct FittedLattice {
    pub min: Vec3,
    pub spacing: Vec3,
    pub cells: [usize; 3],
}

impl FittedLattice {
    /// Fits [min, max] with cells as close to `dx` as whole counts allow
    /// (real tanks and obstacles are rarely whole multiples of a spacing).
    /// `None` when an axis would need more than [`MAX_STRETCH`].
    pub fn new(min: Vec3, max: Vec3, dx: f64) -> Option<Self> {
        let mut spacing = Vec3::zeros();
        let mut cells = [0; 3];
        for a in 0..3 {
            let (s, n) = fitted_spacing(max[a] - min[a], dx)?;
            spacing[a] = s;
            cells[a] = n;
        }
        Some(Self {
            min,
            spacing,
            cells,
        })
    }

    /// Cubic cells of exactly `dx`, as many as round to fit [min, max] (the
    /// whole-spacing lattices, where the length is a multiple of dx).
    fn cubic(min: Vec3, max: Vec3, dx: f64) -> Self {
        let n = |i: usize| ((max[i] - min[i]) / dx).round().max(0.0) as usize;
        Self {
            min,
            spacing: Vec3::new(dx, dx, dx),
            cells: [n(0), n(1), n(2)],
        }
    }

    /// How many points [`points`](Self::points) gives.
    pub fn count(&self) -> usize {
        self.cells.iter().product()
    }

    /// How many points [`tank_walls`](Self::tank_walls) gives, without making them.
    pub fn tank_walls_count(&self, layers: usize) -> usize {
        let [nx, ny, nz] = self.cells;
        (nx + 2 * layers) * (ny + 2 * layers) * (nz + layers) - nx * ny * nz
    }

    /// How many points [`shell`](Self::shell) gives, without making them.
    pub fn shell_count(&self, layers: usize) -> usize {
        let core: usize = self
            .cells
            .iter()
            .map(|n| n.saturating_sub(2 * layers))
            .product();
        self.count() - core
    }

    /// The volume one particle stands for.
    pub fn cell_volume(&self) -> f64 {
        self.spacing.x * self.spacing.y * self.spacing.z
    }

    /// Cell centres, the first half a cell inside `min` on each axis.
    pub fn points(&self) -> Vec<Vec3> {
        let [nx, ny, nz] = self.cells;
        let mut out = Vec::with_capacity(nx * ny * nz);
        out.extend(self.points_iter());
        out
    }

    /// The cell centres one by one, x fastest, in the order of [`Self::points`]:
    /// for filtering a lattice without holding all of it (a tank's walls are
    /// a thin shell of a box mostly inside it).
    fn points_iter(&self) -> impl Iterator<Item = Vec3> + '_ {
        let [nx, ny, nz] = self.cells;
        (0..nz).flat_map(move |k| {
            (0..ny).flat_map(move |j| {
                (0..nx).map(move |i| {
                    let c = Vec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5);
                    self.min + c.component_mul(&self.spacing)
                })
            })
        })
    }

    /// The same cells grown by `layers` on every side except the top: the
    /// walls and floor of an open tank whose interior is this lattice.
    pub fn tank_walls(&self, layers: usize) -> Vec<Vec3> {
        let l = layers as f64;
        let grown = Self {
            min: self.min - self.spacing * l,
            spacing: self.spacing,
            cells: [
                self.cells[0] + 2 * layers,
                self.cells[1] + 2 * layers,
                self.cells[2] + layers,
            ],
        };
        let max = self.min
            + self.spacing.component_mul(&Vec3::new(
                self.cells[0] as f64,
                self.cells[1] as f64,
                self.cells[2] as f64,
            ));
        let mut walls = Vec::with_capacity(self.tank_walls_count(layers));
        walls.extend(grown.points_iter().filter(|p| {
            !(p.x > self.min.x
                && p.x < max.x
                && p.y > self.min.y
                && p.y < max.y
                && p.z > self.min.z)
        }));
        walls
    }

    /// The outer `layers` cells of the box: the boundary particles of a solid
    /// obstacle (its core is never within reach of the fluid).
    pub fn shell(&self, layers: usize) -> Vec<Vec3> {
        let [nx, ny, nz] = self.cells;
        let outer = |i: usize, n: usize| i < layers || i + layers >= n;
        let mut out = Vec::with_capacity(self.shell_count(layers));
        out.extend(self.points_iter().enumerate().filter_map(|(n, p)| {
            let (i, j, k) = (n % nx, (n / nx) % ny, n / (nx * ny));
            (outer(i, nx) || outer(j, ny) || outer(k, nz)).then_some(p)
        }));
        out
    }
}

/// Density of fluid at rest `depth` below a free surface: the inverse of the
/// equation of state at the hydrostatic pressure rho0 g depth.
pub fn hydrostatic_density(eos: &Tait, g: f64, depth: f64) -> f64 {
    eos.density(eos.rho0 * g * depth.max(0.0))
}

/// Boundary layers the kernel needs: every layer within the support of a
/// fluid particle resting one spacing above the wall's outer layer, which is
/// where the scenes place the fluid (half a spacing off the wall's surface,
/// whose outer layer is half a spacing inside) and where dynamic walls hold
/// it. Layer k (0 the outer one) is (k + 1) dx from that particle, so the
/// layers are those with (k + 1) dx < support: ceil(support / dx) - 1.
///
/// One more layer (ceil(support / dx), the default before 2026-12-17) is
/// only reached by fluid pressed closer than support - layers dx to the
/// outer layer (0.84 dx at h/dx = 1.42), where its kernel weight is about
/// 1e-3 of the nearest layer's; on a terrain it was a quarter of the active
/// boundary and 5-20 % of the step (README, Performance).
pub fn layers_for_support(support: f64, dx: f64) -> usize {
    // A support of exactly n spacings reaches layer n - 1 at its edge, where
    // the kernel is zero, whichever way the division rounds.
    ((support / dx - 1e-9).ceil() as usize)
        .saturating_sub(1)
        .max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The layers closer than the support to fluid one spacing above the
    /// outer layer: Wendland C2 at h/dx = 1.42 and the cubic spline at 1.3
    /// need two (the third is 3 dx away), h/dx = 1.5 two (the third on the
    /// support's edge, where the kernel is zero), h/dx = 2 three.
    #[test]
    fn the_walls_hold_the_layers_within_reach_of_resting_fluid() {
        let dx = 0.05;
        for (h_over_dx, layers) in [(1.42, 2), (1.3, 2), (1.5, 2), (2.0, 3), (0.5, 1)] {
            let support = 2.0 * h_over_dx * dx;
            assert_eq!(layers_for_support(support, dx), layers, "h/dx {h_over_dx}");
            // Every layer it keeps is within the support, the next is not.
            assert!(layers as f64 * dx < support || layers == 1);
            assert!((layers + 1) as f64 * dx >= support * (1.0 - 1e-12));
        }
    }

    #[test]
    fn wall_particles_mirror_across_the_nearest_wall_surface() {
        let (lo, hi) = (Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0));
        let dx = 0.1;
        // Under the floor, 1.5 spacings deep: 3 spacings up, into the water.
        let floor = mirror_into_box(&Vec3::new(0.45, 0.55, -0.15), &lo, &hi);
        assert!((floor - Vec3::new(0.0, 0.0, 0.3)).norm() < 1e-12);
        // Beyond a side wall at mid height.
        let side = mirror_into_box(&Vec3::new(1.05, 0.5, 0.5), &lo, &hi);
        assert!((side - Vec3::new(-0.1, 0.0, 0.0)).norm() < 1e-12);
        // Below the bottom edge: diagonally through the edge.
        let edge = mirror_into_box(&Vec3::new(-0.05, 0.5, -0.15), &lo, &hi);
        assert!((edge - Vec3::new(0.1, 0.0, 0.3)).norm() < 1e-12);
        // Every wall particle's mirror lands inside the tank.
        let lattice = FittedLattice::cubic(lo, hi, dx);
        for p in lattice.tank_walls(3) {
            let m = p + mirror_into_box(&p, &lo, &hi);
            assert!((0..3).all(|a| m[a] >= lo[a] - 1e-12 && m[a] <= hi[a] + 1e-12));
        }
    }

    #[test]
    fn obstacle_particles_mirror_out_of_the_faces_the_fluid_reaches() {
        let (lo, hi) = (Vec3::zeros(), Vec3::new(0.4, 0.4, 0.2));
        // The bottom face stands on the tank floor: no fluid under it.
        let exposed = [[true, true], [true, true], [false, true]];
        // Near the top, half a spacing deep: out through the top.
        let top = mirror_out_of_box(&Vec3::new(0.2, 0.2, 0.15), &lo, &hi, exposed);
        assert!((top - Vec3::new(0.0, 0.0, 0.1)).norm() < 1e-12);
        // Near the floor, the bottom face is not a way out: out of the side.
        let low = mirror_out_of_box(&Vec3::new(0.05, 0.2, 0.01), &lo, &hi, exposed);
        assert!((low - Vec3::new(-0.1, 0.0, 0.0)).norm() < 1e-12);
        // On a vertical edge's diagonal: out of both faces.
        let edge = mirror_out_of_box(&Vec3::new(0.35, 0.35, 0.05), &lo, &hi, exposed);
        assert!((edge - Vec3::new(0.1, 0.1, 0.0)).norm() < 1e-12);
        assert_eq!(
            mirror_out_of_box(&Vec3::new(0.1, 0.1, 0.1), &lo, &hi, [[false; 2]; 3]),
            Vec3::zeros()
        );
    }

    #[test]
    fn counts_without_points_match_the_points() {
        let l = FittedLattice::new(Vec3::zeros(), Vec3::new(0.61, 0.1, 0.33), 0.02).unwrap();
        assert_eq!(l.count(), l.points().len());
        for layers in [1, 3, 7] {
            assert_eq!(l.tank_walls_count(layers), l.tank_walls(layers).len());
            assert_eq!(l.shell_count(layers), l.shell(layers).len());
        }
    }

    #[test]
    fn tank_walls_surround_the_interior() {
        let dx = 0.1;
        let walls = tank_walls(Vec3::zeros(), Vec3::new(1.0, 0.5, 0.5), dx, 2);
        let fluid = lattice_box(Vec3::zeros(), Vec3::new(1.0, 0.5, 0.5), dx);
        // Outer box 1.4 x 0.9 x 0.7 cells (14 x 9 x 7) minus the interior 10 x 5 x 5.
        assert_eq!(walls.len(), 14 * 9 * 7 - 10 * 5 * 5);
        assert_eq!(fluid.len(), 250);
        let min_gap = walls
            .iter()
            .flat_map(|w| fluid.iter().map(move |f| (w - f).norm()))
            .fold(f64::INFINITY, f64::min);
        assert!((min_gap - dx).abs() < 1e-12);
    }

    #[test]
    fn a_fitted_lattice_fills_its_box_exactly() {
        // SPHERIC test 2's water column, 1.228 x 1 x 0.55 m, at dx = 0.04.
        let l = FittedLattice::new(Vec3::zeros(), Vec3::new(1.228, 1.0, 0.55), 0.04).unwrap();
        assert_eq!(l.cells, [31, 25, 14]);
        let volume = l.cell_volume() * l.points().len() as f64;
        assert!((volume - 1.228 * 0.55).abs() < 1e-12);
        // The last centre is half a cell inside the far side.
        let last = *l.points().last().unwrap();
        assert!((last.z + 0.5 * l.spacing.z - 0.55).abs() < 1e-12);
        // A whole length keeps the spacing bit for bit.
        assert_eq!(fitted_spacing(1.0, 0.04), Some((0.04, 25)));
        // Too coarse for the length: 0.161 m at 0.1 m would stretch by 61 %.
        assert_eq!(fitted_spacing(0.161, 0.1), None);
    }

    #[test]
    fn fitted_tank_walls_match_the_whole_spacing_walls() {
        let dx = 0.1;
        let l = FittedLattice::new(Vec3::zeros(), Vec3::new(1.0, 0.5, 0.5), dx).unwrap();
        let a = l.tank_walls(2);
        let b = tank_walls(Vec3::zeros(), Vec3::new(1.0, 0.5, 0.5), dx, 2);
        assert_eq!(a.len(), b.len());
        assert!(a.iter().zip(&b).all(|(p, q)| (p - q).norm() < 1e-12));
    }

    #[test]
    fn an_obstacle_shell_leaves_out_the_core() {
        let l = FittedLattice::new(Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0), 0.1).unwrap();
        // 10^3 cells, a core of 6^3 left out with two layers.
        assert_eq!(l.shell(2).len(), 1000 - 216);
        // A box thinner than two layers on each side is all shell.
        assert_eq!(l.shell(5).len(), 1000);
    }

    #[test]
    fn lengths_must_be_whole_spacings() {
        assert_eq!(cells_along(1.0, 0.05), Some(20));
        assert_eq!(cells_along(1.02, 0.05), None);
    }
}
