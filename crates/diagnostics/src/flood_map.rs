//! Flood maps on the DEM grid: maximum depth, maximum speed and the time of
//! first arrival, updated from the particles at every sample (every step by
//! default), so no frame interval hides a peak.
//!
//! The depth is the particles' water volume per area: each particle spreads
//! its volume (its mass over rho0) over the cells within `MapGrid::radius`
//! with weights that sum to one, so the map holds exactly the particles'
//! volume, and a thin sheet of particles gives a thin depth rather than a
//! whole spacing. The speed of a cell is the volume-weighted mean speed of
//! the water over it. Only touched cells are visited: the cost is
//! proportional to the particles, not to the DEM.
//!
//! Two areas: the area ever wet, and the *newly flooded* area, the land the
//! flood reached: cells wet at the first sample (the reservoir, a sea of
//! particles) and the sea's cells are left out, so the sea as particles or
//! as a sink gives the same answer (but for the coast's fringe, a spread
//! radius wide, that a sea of particles wets from the start).

use crate::FluidSample;
use crate::map_grid::MapGrid;
use rayon::prelude::*;

/// The water at one cell in the latest sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellWater {
    /// Water surface elevation: bed + depth \[m\].
    pub level: f64,
    /// Water volume per area \[m\].
    pub depth: f64,
    /// Volume-weighted mean speed of the water over the cell [m/s].
    pub speed: f64,
}

/// Running maxima and first-arrival times on the map grid (serialised whole
/// for checkpoints, the latest sample included: a frame may map it later).
#[derive(serde::Serialize, serde::Deserialize)]
pub struct FloodMaps {
    min_particles: u32,
    arrival_depth: f64,
    /// Per cell, NaN where the water never came.
    max_depth: Vec<f32>,
    max_speed: Vec<f32>,
    arrival: Vec<f32>,
    /// Per cell, whether the first sample found it wet: the water already
    /// there (a reservoir, a lake, a sea of particles) is not a flood of it.
    /// Empty until the first sample.
    wet_at_start: Vec<bool>,
    // The latest sample: valid where `stamp == sample_id`.
    sample_id: u32,
    stamp: Vec<u32>,
    depth: Vec<f64>,
    /// Sum of depth x speed (the speed's volume weighting).
    flux: Vec<f64>,
    count: Vec<u32>,
    touched: Vec<u32>,
    /// Scratch, per chunk of particles: (cell, depth, depth x speed) of each
    /// particle's share of each cell it covers, in particle order.
    #[serde(skip)]
    spread: Vec<Vec<(u32, f64, f64)>>,
    samples: u64,
}

/// Particles per chunk of the parallel spreading.
const CHUNK: usize = 1024;

impl FloodMaps {
    /// A cell is wet when at least `min_particles` spread water onto it, and
    /// the wave has arrived once its depth reaches `arrival_depth` \[m\].
    pub fn new(grid: &MapGrid, min_particles: u32, arrival_depth: f64) -> Self {
        let n = grid.len();
        Self {
            min_particles: min_particles.max(1),
            arrival_depth,
            max_depth: vec![f32::NAN; n],
            max_speed: vec![f32::NAN; n],
            arrival: vec![f32::NAN; n],
            wet_at_start: Vec::new(),
            sample_id: 0,
            stamp: vec![0; n],
            depth: vec![0.0; n],
            flux: vec![0.0; n],
            count: vec![0; n],
            touched: Vec::new(),
            spread: Vec::new(),
            samples: 0,
        }
    }

    /// Whether these maps are of `grid` (a checkpoint's check).
    pub fn fits(&self, grid: &MapGrid) -> bool {
        [&self.max_depth, &self.max_speed, &self.arrival]
            .iter()
            .all(|v| v.len() == grid.len())
    }

    /// Takes one sample of the fluid (positions in the solver frame,
    /// `fluid.offset` takes them to map coordinates).
    pub fn sample(&mut self, grid: &MapGrid, fluid: &FluidSample<'_>) {
        self.sample_id = self.sample_id.wrapping_add(1);
        if self.sample_id == 0 {
            // After 2^32 samples: clear the stamps once rather than alias.
            self.stamp.fill(0);
            self.sample_id = 1;
        }
        self.touched.clear();
        let id = self.sample_id;
        let (time, offset) = (fluid.time, &fluid.offset);
        let per_area = 1.0 / (fluid.rho0 * grid.dem().cell_area());
        // Each particle's shares are computed in parallel, chunk by chunk,
        // and added to the cells in particle order, as one loop would: the
        // same sums, bit for bit, on any number of threads.
        let n = fluid.pos.len();
        self.spread.resize_with(n.div_ceil(CHUNK), Vec::new);
        self.spread
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, shares)| {
                shares.clear();
                let mut covered: Vec<(u32, f64)> = Vec::new();
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    let (p, v, mass) = (
                        &fluid.pos[i],
                        fluid.vel[i].cast::<f64>(),
                        fluid.mass[i] as f64,
                    );
                    covered.clear();
                    let mut total = 0.0;
                    grid.for_each_covered(p.x + offset.x, p.y + offset.y, |k, r2| {
                        let w = grid.weight(r2);
                        if w > 0.0 {
                            covered.push((k as u32, w));
                            total += w;
                        }
                    });
                    if total <= 0.0 {
                        continue; // over NoData only (an edge wall): not on the map
                    }
                    let speed = v.norm();
                    for &(k, w) in &covered {
                        let d = mass * per_area * w / total;
                        shares.push((k, d, d * speed));
                    }
                }
            });
        for &(k, d, flux) in self.spread.iter().flatten() {
            let k = k as usize;
            if self.stamp[k] != id {
                self.stamp[k] = id;
                self.depth[k] = 0.0;
                self.flux[k] = 0.0;
                self.count[k] = 0;
                self.touched.push(k as u32);
            }
            self.depth[k] += d;
            self.flux[k] += flux;
            self.count[k] += 1;
        }
        let t = time as f32;
        for &k in &self.touched {
            let k = k as usize;
            if self.count[k] < self.min_particles {
                continue;
            }
            let depth = self.depth[k];
            let speed = (self.flux[k] / depth) as f32;
            let depth32 = depth as f32;
            // f32::max ignores the NaN of a cell that was dry so far.
            self.max_depth[k] = self.max_depth[k].max(depth32);
            self.max_speed[k] = self.max_speed[k].max(speed);
            if self.arrival[k].is_nan() && depth >= self.arrival_depth {
                self.arrival[k] = t;
            }
        }
        if self.samples == 0 {
            self.wet_at_start = self.max_depth.iter().map(|d| !d.is_nan()).collect();
        }
        self.samples += 1;
    }

    /// The water over cell `k` in the latest sample, if it is wet.
    pub fn water_at(&self, grid: &MapGrid, k: usize) -> Option<CellWater> {
        if self.stamp[k] != self.sample_id || self.count[k] < self.min_particles {
            return None;
        }
        let depth = self.depth[k];
        (depth > 0.0).then_some(CellWater {
            level: grid.bed(k) + depth,
            depth,
            speed: self.flux[k] / depth,
        })
    }

    /// The speed field of the latest sample on the grid (NaN where dry).
    pub fn current_speed(&self, grid: &MapGrid) -> Vec<f64> {
        (0..grid.len())
            .map(|k| self.water_at(grid, k).map_or(f64::NAN, |w| w.speed))
            .collect()
    }

    pub fn max_depth(&self) -> Vec<f64> {
        self.max_depth.iter().map(|&v| v as f64).collect()
    }
    pub fn max_speed(&self) -> Vec<f64> {
        self.max_speed.iter().map(|&v| v as f64).collect()
    }
    pub fn arrival_time(&self) -> Vec<f64> {
        self.arrival.iter().map(|&v| v as f64).collect()
    }
    /// Maximum depth of cell `k` so far (None if never wet).
    pub fn max_depth_at(&self, k: usize) -> Option<f64> {
        let v = self.max_depth[k];
        (!v.is_nan()).then_some(v as f64)
    }
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Area ever wet and area newly flooded [m^2], and the largest depth and
    /// speed anywhere.
    pub fn extent(&self, grid: &MapGrid) -> MapExtent {
        let cell = grid.dem().cell_area();
        let wet = self.max_depth.iter().filter(|v| !v.is_nan()).count();
        let newly = (0..self.max_depth.len())
            .filter(|&k| {
                !self.max_depth[k].is_nan()
                    && !self.wet_at_start.get(k).copied().unwrap_or(false)
                    && !grid.is_sea(k)
            })
            .count();
        let fold = |v: &[f32]| {
            v.iter()
                .filter(|x| !x.is_nan())
                .fold(None, |m: Option<f64>, &x| {
                    Some(m.map_or(x as f64, |m| m.max(x as f64)))
                })
        };
        MapExtent {
            flooded_area_m2: wet as f64 * cell,
            newly_flooded_area_m2: newly as f64 * cell,
            max_depth_m: fold(&self.max_depth),
            max_speed_m_s: fold(&self.max_speed),
            samples: self.samples,
        }
    }
}

/// What the maps add to the run's summary.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct MapExtent {
    /// Every cell the water ever covered, the water of the start (reservoir,
    /// sea) included.
    pub flooded_area_m2: f64,
    /// The land the flood reached: cells dry at the first sample and not
    /// the sea's.
    pub newly_flooded_area_m2: f64,
    pub max_depth_m: Option<f64>,
    pub max_speed_m_s: Option<f64>,
    pub samples: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use dambreak_terrain::synthetic;
    use nalgebra::Vector3;

    /// A flat sheet of `layers` particle layers over [x0, x1] x [y0, y1]
    /// (1 m spacing, cell centres), moving at `v`.
    fn sheet(
        dem: &dambreak_terrain::Dem,
        cols: std::ops::Range<usize>,
        layers: usize,
        v: Vector3<f32>,
    ) -> (Vec<Vector3<f64>>, Vec<Vector3<f32>>) {
        let mut pos = Vec::new();
        for r in 0..dem.rows() {
            for c in cols.clone() {
                let (x, y) = dem.centre(c, r);
                for k in 0..layers {
                    pos.push(Vector3::new(x, y, 0.5 + k as f64));
                }
            }
        }
        let vel = vec![v; pos.len()];
        (pos, vel)
    }

    #[test]
    fn a_sheet_of_particles_gives_its_depth_and_the_peak_is_kept() {
        // Flat bed at z = 0, 1 m cells, particles 1 m apart.
        let dem = synthetic::plane(30, 20, 1.0, 0.0, 0.0, 0.0);
        let grid = MapGrid::new(&dem, 1.0);
        let mut maps = FloodMaps::new(&grid, 1, 0.5);
        let (pos, vel) = sheet(&dem, 0..20, 3, Vector3::new(3.0, 4.0, 0.0));
        let ones = vec![1.0; pos.len()];
        maps.sample(&grid, &FluidSample::new(1.0, &pos, &vel, &ones, 1.0));
        // Inside the sheet: three layers of 1 m^3 per m^2 are 3 m of water.
        let (x, y) = dem.centre(10, 10);
        let k = grid.index_of(x, y).unwrap();
        let w = maps.water_at(&grid, k).unwrap();
        assert!((w.depth - 3.0).abs() < 1e-9, "{w:?}");
        assert!((w.speed - 5.0).abs() < 1e-9 && (w.level - 3.0).abs() < 1e-9);
        // Every particle's volume is on the map, spread beyond the sheet's edge.
        let total: f64 = (0..grid.len())
            .filter_map(|k| maps.water_at(&grid, k))
            .map(|w| w.depth)
            .sum();
        assert!((total - pos.len() as f64).abs() < 1e-6, "{total}");
        // Then one layer: the current depth drops, the maximum stays.
        let (one, v1) = sheet(&dem, 0..20, 1, Vector3::zeros());
        maps.sample(&grid, &FluidSample::new(2.0, &one, &v1, &ones, 1.0));
        assert!((maps.water_at(&grid, k).unwrap().depth - 1.0).abs() < 1e-9);
        assert!((maps.max_depth_at(k).unwrap() - 3.0).abs() < 1e-6);
        assert!((maps.max_speed()[k] - 5.0).abs() < 1e-6);
        assert_eq!(maps.arrival_time()[k], 1.0);
        // A cell far from the sheet stays dry.
        let far = grid
            .index_of(dem.centre(28, 10).0, dem.centre(28, 10).1)
            .unwrap();
        assert!(maps.max_depth()[far].is_nan());
        // Then nothing: the cell is dry now.
        maps.sample(&grid, &FluidSample::new(3.0, &[], &[], &[], 1.0));
        assert!(maps.water_at(&grid, k).is_none());
        let e = maps.extent(&grid);
        // (At the raster's border a particle's water stays on the raster, so
        // the border cells are a little deeper.)
        assert!(e.max_depth_m.unwrap() >= 3.0 - 1e-6);
        assert!(e.flooded_area_m2 >= 20.0 * 20.0);
    }

    #[test]
    fn the_water_of_the_start_and_the_sea_are_not_newly_flooded() {
        // 1 m cells, 30 x 20; the sea is columns 25-29. A particle's water
        // reaches the cells within 1.5 m: one cell beyond a sheet's edge.
        let dem = synthetic::plane(30, 20, 1.0, 0.0, 0.0, 0.0);
        let sea = (0..30 * 20).map(|k| k % 30 >= 25).collect();
        let grid = MapGrid::new(&dem, 1.0).with_sea(sea);
        let mut maps = FloodMaps::new(&grid, 1, 0.1);
        let both = |a: std::ops::Range<usize>, b: std::ops::Range<usize>| {
            let (mut p, mut v) = sheet(&dem, a, 1, Vector3::zeros());
            let (p2, v2) = sheet(&dem, b, 1, Vector3::zeros());
            p.extend(p2);
            v.extend(v2);
            (p, v)
        };
        let ones = vec![1.0; 30 * 20];
        // At the start: a reservoir over columns 0-4 (wet 0-5) and a sea of
        // particles over 25-29 (wet 24-29).
        let (pos, vel) = both(0..5, 25..30);
        maps.sample(&grid, &FluidSample::new(0.0, &pos, &vel, &ones, 1.0));
        let e = maps.extent(&grid);
        assert_eq!(e.flooded_area_m2, 12.0 * 20.0);
        assert_eq!(e.newly_flooded_area_m2, 0.0);
        // The flood reaches column 14 (wet to 15): columns 6-15 are new.
        let (pos, vel) = both(0..15, 25..30);
        maps.sample(&grid, &FluidSample::new(1.0, &pos, &vel, &ones, 1.0));
        let e = maps.extent(&grid);
        assert_eq!(e.flooded_area_m2, 22.0 * 20.0);
        assert_eq!(e.newly_flooded_area_m2, 10.0 * 20.0);
        // Then it runs over everything, the sea included: the land up to
        // the coast is new (6-23), the sea's cells never are.
        let (pos, vel) = sheet(&dem, 0..30, 1, Vector3::zeros());
        maps.sample(&grid, &FluidSample::new(2.0, &pos, &vel, &ones, 1.0));
        let e = maps.extent(&grid);
        assert_eq!(e.flooded_area_m2, 30.0 * 20.0);
        assert_eq!(e.newly_flooded_area_m2, 18.0 * 20.0);
        // The same flood with the sea as a sink (no water over it at the
        // start): the same newly flooded area but for the coast's column,
        // which the sea of particles had wet from the start by spreading
        // its water a cell inland.
        let mut sink = FloodMaps::new(&grid, 1, 0.1);
        for (t, cols) in [(0.0, 0..5), (1.0, 0..15), (2.0, 0..30)] {
            let (pos, vel) = sheet(&dem, cols, 1, Vector3::zeros());
            sink.sample(&grid, &FluidSample::new(t, &pos, &vel, &ones, 1.0));
        }
        assert_eq!(sink.extent(&grid).newly_flooded_area_m2, 19.0 * 20.0);
    }

    #[test]
    fn a_lone_particle_is_a_thin_layer_and_arrival_waits_for_the_threshold() {
        let dem = synthetic::plane(10, 10, 1.0, 0.0, 0.0, 0.0);
        let grid = MapGrid::new(&dem, 1.0);
        let mut maps = FloodMaps::new(&grid, 1, 0.8);
        let (x, y) = dem.centre(5, 5);
        let k = grid.index_of(x, y).unwrap();
        let v = [Vector3::zeros(); 4];
        let ones = [1.0; 4];
        // One 1 m^3 particle spread over its cell and the neighbours: less
        // than 1 m deep (0.69 m at its own cell).
        maps.sample(
            &grid,
            &FluidSample::new(1.0, &[Vector3::new(x, y, 0.5)], &v[..1], &ones[..1], 1.0),
        );
        let d = maps.water_at(&grid, k).unwrap().depth;
        assert!(d > 0.5 && d < 0.8, "{d}");
        assert!(maps.arrival_time()[k].is_nan(), "below the 0.8 m threshold");
        let column: Vec<_> = (0..4).map(|i| Vector3::new(x, y, 0.5 + i as f64)).collect();
        maps.sample(&grid, &FluidSample::new(2.0, &column, &v, &ones, 1.0));
        assert_eq!(maps.arrival_time()[k], 2.0);
        // A particle standing for half the water (500 kg at rho0 = 1000) gives half the depth.
        maps.sample(
            &grid,
            &FluidSample::new(3.0, &[Vector3::new(x, y, 0.5)], &v[..1], &[500.0], 1000.0),
        );
        assert!((maps.water_at(&grid, k).unwrap().depth - 0.5 * d).abs() < 1e-12);
    }
}
