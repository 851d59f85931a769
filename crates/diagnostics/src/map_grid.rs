//! The DEM's grid as the diagnostics see it: cell geometry, the bed, and the
//! cells a particle's water is spread over.

use dambreak_terrain::geotiff::{self, SampleType};
use dambreak_terrain::{Dem, TerrainError};
use std::path::Path;

/// The grid every map is computed on: the DEM's own cells, so that a map
/// lies exactly over the input raster in QGIS.
#[derive(Clone, Debug)]
pub struct MapGrid {
    dem: Dem,
    /// Per cell, whether it is the sea's (empty when the scene has none):
    /// water over the sea is not the flood.
    sea: Vec<bool>,
    /// Horizontal radius over which a particle's water is spread \[m\].
    pub radius: f64,
    /// How many cells away, in columns and rows, a cell can lie within
    /// `radius` of a point in the cell (0, 0).
    reach: (i64, i64),
}

impl MapGrid {
    /// A particle's water is spread over the cells whose centres lie within
    /// 1.5 particle spacings of it (at least 0.75 of a cell diagonal when cells
    /// are larger), so every particle reaches its own cell and a lattice of
    /// particles gives a smooth depth.
    pub fn new(dem: &Dem, spacing: f64) -> Self {
        let (cx, cy) = dem.cell_size();
        let radius = (1.5 * spacing).max(0.75 * (cx * cx + cy * cy).sqrt());
        // A point anywhere in cell (0, 0) reaches cells up to this many away.
        let reach = (
            (radius / cx).ceil() as i64 + 1,
            (radius / cy).ceil() as i64 + 1,
        );
        Self {
            dem: dem.clone(),
            sea: Vec::new(),
            radius,
            reach,
        }
    }

    /// Marks the sea's cells, one flag per DEM cell in row-major order (the
    /// terrain crate's sea fill): the front and the newly flooded area leave
    /// the water over them out.
    ///
    /// # Panics
    /// If the mask is not one flag per cell (a mask of another grid).
    pub fn with_sea(mut self, cells: Vec<bool>) -> Self {
        assert_eq!(
            cells.len(),
            self.len(),
            "the sea mask has {} cells, the map grid {}",
            cells.len(),
            self.len()
        );
        self.sea = cells;
        self
    }

    /// Whether cell `k` is the sea's.
    #[inline]
    pub fn is_sea(&self, k: usize) -> bool {
        self.sea.get(k).copied().unwrap_or(false)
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

    /// The weight of a cell whose centre is at squared distance `r2` from a
    /// particle: (1 - r / R)^2 inside the radius R, zero outside. Callers
    /// normalise it over the cells a particle covers, so the water is spread,
    /// never created or lost.
    #[inline]
    pub fn weight(&self, r2: f64) -> f64 {
        let q = 1.0 - r2.sqrt() / self.radius;
        if q > 0.0 { q * q } else { 0.0 }
    }

    /// Calls `f(k, r2)` for every valid (not NoData) cell whose centre is
    /// within `radius` of the map point (x, y), with the squared distance,
    /// including cells around the edge cell when the point is just off the
    /// raster.
    #[inline]
    pub fn for_each_covered(&self, x: f64, y: f64, mut f: impl FnMut(usize, f64)) {
        let (pc, pr) = self.dem.pixel_coords(x, y);
        let (cols, rows) = (self.dem.cols() as i64, self.dem.rows() as i64);
        let (c0, r0) = (pc.floor() as i64, pr.floor() as i64);
        if c0 < -1 || r0 < -1 || c0 > cols || r0 > rows {
            return;
        }
        let (cx, cy) = self.dem.cell_size();
        let r2 = self.radius * self.radius;
        let (nx, ny) = self.reach;
        // Row by row, then along a row only the columns around the circle's
        // chord (with a cell to spare each side); the exact test below
        // decides, in the same order as a sweep of the whole square, so the
        // cells and their order are those of the sweep. (The square's
        // corners and sides are most of it: a sweep tested some 14 cells per
        // covered cell on the valley.)
        for r in (r0 - ny).max(0)..=(r0 + ny).min(rows - 1) {
            // Distance from the point to that cell's centre, in metres.
            let dy = (r as f64 + 0.5 - pr) * cy;
            let dy2 = dy * dy;
            if dy2 >= r2 {
                continue; // every cell of the row is at least this far
            }
            let half_chord = (r2 - dy2).sqrt() / cx;
            let first = ((pc - 0.5 - half_chord).floor() as i64 - 1).max(c0 - nx);
            let last = ((pc - 0.5 + half_chord).ceil() as i64 + 1).min(c0 + nx);
            for c in first.max(0)..=last.min(cols - 1) {
                let dx = (c as f64 + 0.5 - pc) * cx;
                let d2 = dx * dx + dy * dy;
                if d2 >= r2 {
                    continue;
                }
                let k = (r * cols + c) as usize;
                if !self.bed(k).is_nan() {
                    f(k, d2);
                }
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
        assert_eq!(grid.radius, 3.0);
        let (x, y) = dem.centre(4, 4);
        let mut hit = Vec::new();
        grid.for_each_covered(x, y, |k, r2| hit.push((k, r2)));
        // The centre, its 4 edge and 4 diagonal neighbours (2.83 m < 3 m);
        // not the cells 4 m away.
        assert_eq!(hit.len(), 9);
        assert!(hit.iter().all(|h| h.1 < 9.0));
        assert_eq!(grid.weight(0.0), 1.0);
        assert_eq!(grid.weight(9.0), 0.0);
        // Off centre: the cells within the radius of the point itself.
        let mut n = 0;
        grid.for_each_covered(x + 0.9, y + 0.9, |_, r2| {
            assert!(r2 < 9.0);
            n += 1
        });
        assert!(n >= 4, "{n}");
        // A point far off the raster covers nothing.
        let mut none = 0;
        grid.for_each_covered(x + 1000.0, y, |_, _| none += 1);
        assert_eq!(none, 0);
    }

    /// The cells covered, and their order, are those of a sweep of every
    /// cell of the raster, for points on it, between cells and just off its
    /// edges, over NoData holes, at radii of one to several cells.
    #[test]
    fn the_covered_cells_are_those_of_a_sweep_of_the_whole_raster() {
        let plane = synthetic::plane(23, 17, 2.0, 0.0, 0.0, 0.0);
        let (cols, rows) = (plane.cols(), plane.rows());
        let values = (0..cols * rows)
            .map(|k| if k % 7 == 3 { f64::NAN } else { 1.0 })
            .collect();
        let dem = Dem::new(cols, rows, values, plane.transform(), plane.crs().clone()).unwrap();
        let (x0, y0) = dem.centre(0, 0);
        let (x1, y1) = dem.centre(cols - 1, rows - 1);
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut covered = 0;
        for spacing in [1.0, 2.0, 3.3, 7.0] {
            let grid = MapGrid::new(&dem, spacing);
            let r2 = grid.radius * grid.radius;
            for _ in 0..400 {
                // Up to three cells beyond each edge.
                let x = x0 - 6.0 + rnd() * (x1 - x0 + 12.0);
                let y = y0 + 6.0 + rnd() * (y1 - y0 - 12.0);
                let mut got = Vec::new();
                grid.for_each_covered(x, y, |k, d2| got.push((k, d2.to_bits())));
                let (pc, pr) = dem.pixel_coords(x, y);
                let (c0, r0) = (pc.floor() as i64, pr.floor() as i64);
                let off = c0 < -1 || r0 < -1 || c0 > cols as i64 || r0 > rows as i64;
                let mut swept = Vec::new();
                for r in 0..rows {
                    for c in 0..cols {
                        let dx = (c as f64 + 0.5 - pc) * 2.0;
                        let dy = (r as f64 + 0.5 - pr) * 2.0;
                        let d2 = dx * dx + dy * dy;
                        let k = r * cols + c;
                        if !off && d2 < r2 && !dem.values()[k].is_nan() {
                            swept.push((k, d2.to_bits()));
                        }
                    }
                }
                assert_eq!(got, swept, "spacing {spacing}, point ({x}, {y})");
                covered += got.len();
            }
        }
        assert!(covered > 10_000, "{covered}");
    }
}
