//! Flood maps on the DEM grid: maximum depth, maximum speed and the time of
//! first arrival, updated from the particles at every sample (every step by
//! default), so no frame interval hides a peak.
//!
//! A sample finds, for each cell the particles cover, the highest particle
//! and the fastest one. The water surface there is the top particle plus
//! half a spacing (a particle stands for a cube of water), and the depth is
//! that surface minus the bed. Only touched cells are visited: the cost is
//! proportional to the particles, not to the DEM.

use crate::map_grid::MapGrid;
use nalgebra::Vector3;

/// The water at one cell in the latest sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellWater {
    /// Water surface elevation [m].
    pub level: f64,
    /// Depth above the bed [m].
    pub depth: f64,
    /// Fastest particle over the cell [m/s].
    pub speed: f64,
}

/// Running maxima and first-arrival times on the map grid.
pub struct FloodMaps {
    half_spacing: f64,
    min_particles: u32,
    arrival_depth: f64,
    /// Per cell, NaN where the water never came.
    max_depth: Vec<f32>,
    max_speed: Vec<f32>,
    arrival: Vec<f32>,
    // The latest sample: valid where `stamp == sample_id`.
    sample_id: u32,
    stamp: Vec<u32>,
    top: Vec<f32>,
    count: Vec<u32>,
    speed: Vec<f32>,
    touched: Vec<u32>,
    samples: u64,
}

impl FloodMaps {
    /// `min_particles` over a cell make it wet; a cell has *arrived* once its
    /// depth reaches `arrival_depth` [m].
    pub fn new(grid: &MapGrid, spacing: f64, min_particles: u32, arrival_depth: f64) -> Self {
        let n = grid.len();
        Self {
            half_spacing: 0.5 * spacing,
            min_particles: min_particles.max(1),
            arrival_depth,
            max_depth: vec![f32::NAN; n],
            max_speed: vec![f32::NAN; n],
            arrival: vec![f32::NAN; n],
            sample_id: 0,
            stamp: vec![0; n],
            top: vec![0.0; n],
            count: vec![0; n],
            speed: vec![0.0; n],
            touched: Vec::new(),
            samples: 0,
        }
    }

    /// Takes one sample of the fluid at `time`; positions are in the solver
    /// frame, `offset` takes them to map coordinates.
    pub fn sample(
        &mut self,
        grid: &MapGrid,
        time: f64,
        pos: &[Vector3<f64>],
        vel: &[Vector3<f64>],
        offset: &Vector3<f64>,
    ) {
        self.sample_id = self.sample_id.wrapping_add(1);
        if self.sample_id == 0 {
            // After 2^32 samples: clear the stamps once rather than alias.
            self.stamp.fill(0);
            self.sample_id = 1;
        }
        self.touched.clear();
        let id = self.sample_id;
        for (p, v) in pos.iter().zip(vel) {
            let (x, y, z) = (p.x + offset.x, p.y + offset.y, (p.z + offset.z) as f32);
            let speed = v.norm() as f32;
            grid.for_each_covered(x, y, |k| {
                if self.stamp[k] != id {
                    self.stamp[k] = id;
                    self.top[k] = z;
                    self.count[k] = 1;
                    self.speed[k] = speed;
                    self.touched.push(k as u32);
                } else {
                    self.top[k] = self.top[k].max(z);
                    self.count[k] += 1;
                    self.speed[k] = self.speed[k].max(speed);
                }
            });
        }
        let t = time as f32;
        for &k in &self.touched {
            let k = k as usize;
            if self.count[k] < self.min_particles {
                continue;
            }
            let depth = (self.top[k] as f64 + self.half_spacing - grid.bed(k)) as f32;
            if depth <= 0.0 {
                continue;
            }
            // f32::max ignores the NaN of a cell that was dry so far.
            self.max_depth[k] = self.max_depth[k].max(depth);
            self.max_speed[k] = self.max_speed[k].max(self.speed[k]);
            if self.arrival[k].is_nan() && depth as f64 >= self.arrival_depth {
                self.arrival[k] = t;
            }
        }
        self.samples += 1;
    }

    /// The water over cell `k` in the latest sample, if it is wet.
    pub fn water_at(&self, grid: &MapGrid, k: usize) -> Option<CellWater> {
        if self.stamp[k] != self.sample_id || self.count[k] < self.min_particles {
            return None;
        }
        let level = self.top[k] as f64 + self.half_spacing;
        let depth = level - grid.bed(k);
        (depth > 0.0).then_some(CellWater {
            level,
            depth,
            speed: self.speed[k] as f64,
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

    /// Area ever flooded [m^2] and the largest depth and speed anywhere.
    pub fn extent(&self, grid: &MapGrid) -> MapExtent {
        let cell = grid.dem().cell_area();
        let wet = self.max_depth.iter().filter(|v| !v.is_nan()).count();
        let fold = |v: &[f32]| {
            v.iter()
                .filter(|x| !x.is_nan())
                .fold(None, |m: Option<f64>, &x| {
                    Some(m.map_or(x as f64, |m| m.max(x as f64)))
                })
        };
        MapExtent {
            flooded_area_m2: wet as f64 * cell,
            max_depth_m: fold(&self.max_depth),
            max_speed_m_s: fold(&self.max_speed),
            samples: self.samples,
        }
    }
}

/// What the maps add to the run's summary.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct MapExtent {
    pub flooded_area_m2: f64,
    pub max_depth_m: Option<f64>,
    pub max_speed_m_s: Option<f64>,
    pub samples: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use dambreak_terrain::synthetic;

    #[test]
    fn a_column_of_particles_gives_its_depth_and_the_peak_is_kept() {
        // Flat bed at z = 0, 1 m cells, particles 1 m apart.
        let dem = synthetic::plane(20, 20, 1.0, 0.0, 0.0, 0.0);
        let grid = MapGrid::new(&dem, 1.0);
        let mut maps = FloodMaps::new(&grid, 1.0, 1, 0.5);
        let (x, y) = dem.centre(10, 10);
        let column = |n: usize| -> Vec<Vector3<f64>> {
            (0..n).map(|k| Vector3::new(x, y, 0.5 + k as f64)).collect()
        };
        let vel = vec![Vector3::new(3.0, 4.0, 0.0); 3];
        let zero = Vector3::zeros();
        // Three particles: the surface is 3 m up.
        maps.sample(&grid, 1.0, &column(3), &vel, &zero);
        let k = grid.index_of(x, y).unwrap();
        let w = maps.water_at(&grid, k).unwrap();
        assert!((w.depth - 3.0).abs() < 1e-6 && (w.speed - 5.0).abs() < 1e-6);
        // Then one particle: the current depth drops, the maximum stays.
        maps.sample(&grid, 2.0, &column(1), &vel[..1], &zero);
        assert!((maps.water_at(&grid, k).unwrap().depth - 1.0).abs() < 1e-6);
        assert!((maps.max_depth_at(k).unwrap() - 3.0).abs() < 1e-6);
        assert_eq!(maps.arrival_time()[k], 1.0);
        // A dry cell far away has no value.
        assert!(maps.max_depth()[0].is_nan());
        // Then nothing: the cell is dry now.
        maps.sample(&grid, 3.0, &[], &[], &zero);
        assert!(maps.water_at(&grid, k).is_none());
        let e = maps.extent(&grid);
        assert_eq!(e.max_depth_m.map(|d| d.round()), Some(3.0));
        assert!(e.flooded_area_m2 >= 1.0);
    }

    #[test]
    fn arrival_waits_for_the_threshold_depth() {
        let dem = synthetic::plane(10, 10, 1.0, 0.0, 0.0, 0.0);
        let grid = MapGrid::new(&dem, 1.0);
        let mut maps = FloodMaps::new(&grid, 1.0, 1, 1.5);
        let (x, y) = dem.centre(5, 5);
        let k = grid.index_of(x, y).unwrap();
        let v = [Vector3::zeros(), Vector3::zeros()];
        let zero = Vector3::zeros();
        maps.sample(&grid, 1.0, &[Vector3::new(x, y, 0.5)], &v[..1], &zero);
        assert!(
            maps.arrival_time()[k].is_nan(),
            "1 m is below the 1.5 m threshold"
        );
        let two = [Vector3::new(x, y, 0.5), Vector3::new(x, y, 1.5)];
        maps.sample(&grid, 2.0, &two, &v, &zero);
        assert_eq!(maps.arrival_time()[k], 2.0);
    }
}
