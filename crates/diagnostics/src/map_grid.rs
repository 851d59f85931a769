//! The DEM's grid as the diagnostics see it: cell geometry, the bed, and the
//! cells a particle covers.

use dambreak_terrain::geotiff::{self, SampleType};
use dambreak_terrain::{Dem, TerrainError};
use std::path::Path;

/// The grid every map is computed on: the DEM's own cells, so that a map
/// lies exactly over the input raster in QGIS.
#[derive(Clone, Debug)]
pub struct MapGrid {
    dem: Dem,
    /// Horizontal radius within which a particle covers a cell centre [m].
    pub radius: f64,
    /// Cell offsets (dc, dr) within `radius` of a cell centre, nearest first
    /// would not matter: every covered cell is updated.
    offsets: Vec<(i64, i64)>,
}

impl MapGrid {
    /// A particle covers the cells whose centres lie within one particle
    /// spacing of it, or half a cell diagonal when cells are larger, so every
    /// particle reaches at least the cell it is in and a particle lattice
    /// leaves no holes in the maps.
    pub fn new(dem: &Dem, spacing: f64) -> Self {
        let (cx, cy) = dem.cell_size();
        let radius = spacing.max(0.5 * (cx * cx + cy * cy).sqrt());
        let (nx, ny) = ((radius / cx).ceil() as i64, (radius / cy).ceil() as i64);
        let mut offsets = Vec::new();
        for dr in -ny..=ny {
            for dc in -nx..=nx {
                let (dx, dy) = (dc as f64 * cx, dr as f64 * cy);
                if dx * dx + dy * dy <= radius * radius * (1.0 + 1e-9) {
                    offsets.push((dc, dr));
                }
            }
        }
        Self {
            dem: dem.clone(),
            radius,
            offsets,
        }
    }

    pub fn dem(&self) -> &Dem {
        &self.dem
    }
    pub fn len(&self) -> usize {
        self.dem.cols() * self.dem.rows()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Bed elevation of cell `k` (NaN for NoData).
    #[inline]
    pub fn bed(&self, k: usize) -> f64 {
        self.dem.values()[k]
    }
    /// The cell index holding a map point.
    pub fn index_of(&self, x: f64, y: f64) -> Option<usize> {
        self.dem.cell_of(x, y).map(|(c, r)| r * self.dem.cols() + c)
    }

    /// Calls `f(k)` for every valid (not NoData) cell whose centre is within
    /// `radius` of the map point (x, y), including cells around the edge
    /// cell when the point is just off the raster.
    #[inline]
    pub fn for_each_covered(&self, x: f64, y: f64, mut f: impl FnMut(usize)) {
        let (pc, pr) = self.dem.pixel_coords(x, y);
        let (cols, rows) = (self.dem.cols() as i64, self.dem.rows() as i64);
        let (c0, r0) = (pc.floor() as i64, pr.floor() as i64);
        if c0 < -1 || r0 < -1 || c0 > cols || r0 > rows {
            return;
        }
        let (cx, cy) = self.dem.cell_size();
        let r2 = self.radius * self.radius;
        for &(dc, dr) in &self.offsets {
            let (c, r) = (c0 + dc, r0 + dr);
            if c < 0 || r < 0 || c >= cols || r >= rows {
                continue;
            }
            // Distance from the point to that cell's centre, in metres.
            let dx = (c as f64 + 0.5 - pc) * cx;
            let dy = (r as f64 + 0.5 - pr) * cy;
            if dx * dx + dy * dy > r2 {
                continue;
            }
            let k = (r * cols + c) as usize;
            if !self.bed(k).is_nan() {
                f(k);
            }
        }
    }

    /// Writes `values` (one per cell, NaN = no data) as a Float32 GeoTIFF
    /// with the DEM's georeference, atomically.
    pub fn write_geotiff(&self, path: &Path, values: &[f64]) -> Result<(), TerrainError> {
        let mut raster = Dem::new(
            self.dem.cols(),
            self.dem.rows(),
            values
                .iter()
                .map(|v| if v.is_finite() { *v } else { f64::NAN })
                .collect(),
            self.dem.transform(),
            self.dem.crs().clone(),
        )?;
        raster.source = None;
        geotiff::write(path, &raster, SampleType::F32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dambreak_terrain::synthetic;

    #[test]
    fn a_particle_covers_the_cells_within_its_radius() {
        let dem = synthetic::plane(10, 10, 2.0, 0.0, 0.0, 0.0);
        let grid = MapGrid::new(&dem, 2.0);
        let (x, y) = dem.centre(4, 4);
        let mut hit = Vec::new();
        grid.for_each_covered(x, y, |k| hit.push(k));
        hit.sort();
        // The centre and its 4 edge neighbours (diagonals are 2.83 m away).
        let idx = |c: usize, r: usize| r * 10 + c;
        assert_eq!(
            hit,
            vec![idx(4, 3), idx(3, 4), idx(4, 4), idx(5, 4), idx(4, 5)]
        );
        // A point far off the raster covers nothing.
        let mut none = 0;
        grid.for_each_covered(x + 1000.0, y, |_| none += 1);
        assert_eq!(none, 0);
    }
}
