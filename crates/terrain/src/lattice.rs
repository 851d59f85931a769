//! The horizontal lattice of particle columns shared by the boundary and the
//! fluid, and the local frame the solver works in.

use crate::dem::{Bounds, Dem};
use nalgebra::Vector3;

/// Columns at `x0 + (i + 0.5) s`, `y0 + (j + 0.5) s` for i < nx, j < ny.
/// Boundary and fluid use the same lattice, so fluid columns stand exactly
/// above terrain columns.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ColumnLattice {
    pub x0: f64,
    pub y0: f64,
    pub spacing: f64,
    pub nx: usize,
    pub ny: usize,
}

impl ColumnLattice {
    /// Columns covering the DEM's extent, plus `pad` columns on every side
    /// (for walls beyond the last valid data).
    pub fn over(dem: &Dem, spacing: f64, pad: usize) -> Self {
        let b = dem.bounds();
        let nx = (b.width() / spacing).floor().max(1.0) as usize;
        let ny = (b.height() / spacing).floor().max(1.0) as usize;
        // Centre the lattice in the extent so both edges lose the same sliver.
        let x0 = b.xmin + 0.5 * (b.width() - nx as f64 * spacing) - pad as f64 * spacing;
        let y0 = b.ymin + 0.5 * (b.height() - ny as f64 * spacing) - pad as f64 * spacing;
        Self {
            x0,
            y0,
            spacing,
            nx: nx + 2 * pad,
            ny: ny + 2 * pad,
        }
    }

    #[inline]
    pub fn centre(&self, i: usize, j: usize) -> (f64, f64) {
        (
            self.x0 + (i as f64 + 0.5) * self.spacing,
            self.y0 + (j as f64 + 0.5) * self.spacing,
        )
    }

    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn bounds(&self) -> Bounds {
        Bounds {
            xmin: self.x0,
            ymin: self.y0,
            xmax: self.x0 + self.nx as f64 * self.spacing,
            ymax: self.y0 + self.ny as f64 * self.spacing,
        }
    }
}

/// Map coordinates = local coordinates + `offset`. The solver works in local
/// coordinates near the origin; outputs add the offset back so that they lie
/// on the map in the DEM's CRS.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct LocalFrame {
    pub offset: [f64; 3],
}

impl LocalFrame {
    /// Origin at the DEM's lower-left corner, elevations unchanged.
    pub fn at_corner_of(dem: &Dem) -> Self {
        let b = dem.bounds();
        Self {
            offset: [b.xmin, b.ymin, 0.0],
        }
    }
    pub fn identity() -> Self {
        Self { offset: [0.0; 3] }
    }
    pub fn to_local(&self, p: &Vector3<f64>) -> Vector3<f64> {
        p - Vector3::from(self.offset)
    }
    pub fn to_map(&self, p: &Vector3<f64>) -> Vector3<f64> {
        p + Vector3::from(self.offset)
    }
}
