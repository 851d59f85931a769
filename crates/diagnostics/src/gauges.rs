//! Gauges: named points where the water level, depth and speed are recorded
//! in time, with each gauge's maximum level and arrival time.
//!
//! A gauge reads the map cell it stands in from the latest flood-map sample,
//! so its maximum and arrival are updated at every sample, and its series is
//! written every `interval`.

use crate::flood_map::FloodMaps;
use crate::map_grid::MapGrid;

/// A named point in DEM coordinates.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaugePoint {
    pub name: String,
    pub x: f64,
    pub y: f64,
}

/// What one gauge saw over the run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaugeSummary {
    pub name: String,
    pub x: f64,
    pub y: f64,
    /// Bed elevation of the cell (None off the DEM or on NoData).
    pub bed_m: Option<f64>,
    /// Highest water surface (None if it stayed dry).
    pub max_level_m: Option<f64>,
    pub max_depth_m: Option<f64>,
    pub max_speed_m_s: Option<f64>,
    /// First time the depth reached the arrival threshold.
    pub arrival_s: Option<f64>,
}

/// One row of `gauges.csv`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaugeRow {
    pub time_s: f64,
    pub gauge: usize,
    /// NaN while dry.
    pub level_m: f64,
    pub depth_m: f64,
    pub speed_m_s: f64,
}

/// Serialised whole for checkpoints (its set-up is small).
#[derive(serde::Serialize, serde::Deserialize)]
pub struct Gauges {
    points: Vec<GaugePoint>,
    cells: Vec<Option<usize>>,
    arrival_depth: f64,
    interval: f64,
    next: f64,
    summaries: Vec<GaugeSummary>,
    pub rows: Vec<GaugeRow>,
}

impl Gauges {
    pub fn new(grid: &MapGrid, points: Vec<GaugePoint>, arrival_depth: f64, interval: f64) -> Self {
        let cells: Vec<Option<usize>> = points
            .iter()
            .map(|p| grid.index_of(p.x, p.y).filter(|&k| !grid.bed(k).is_nan()))
            .collect();
        let summaries = points
            .iter()
            .zip(&cells)
            .map(|(p, c)| GaugeSummary {
                name: p.name.clone(),
                x: p.x,
                y: p.y,
                bed_m: c.map(|k| grid.bed(k)),
                max_level_m: None,
                max_depth_m: None,
                max_speed_m_s: None,
                arrival_s: None,
            })
            .collect();
        Self {
            points,
            cells,
            arrival_depth,
            interval,
            next: 0.0,
            summaries,
            rows: Vec::new(),
        }
    }

    pub fn points(&self) -> &[GaugePoint] {
        &self.points
    }
    /// Gauges that are off the DEM or on NoData (they never record).
    pub fn off_grid(&self) -> Vec<&str> {
        self.points
            .iter()
            .zip(&self.cells)
            .filter(|(_, c)| c.is_none())
            .map(|(p, _)| p.name.as_str())
            .collect()
    }

    /// Reads every gauge from the latest flood-map sample.
    pub fn sample(&mut self, grid: &MapGrid, maps: &FloodMaps, time: f64) {
        let due = time + 1e-12 >= self.next;
        if due {
            self.next +=
                self.interval * ((time - self.next) / self.interval + 1.0).floor().max(1.0);
        }
        for (g, (cell, s)) in self.cells.iter().zip(self.summaries.iter_mut()).enumerate() {
            let water = cell.and_then(|k| maps.water_at(grid, k));
            if let Some(w) = water {
                let up = |m: &mut Option<f64>, v: f64| *m = Some(m.map_or(v, |m: f64| m.max(v)));
                up(&mut s.max_level_m, w.level);
                up(&mut s.max_depth_m, w.depth);
                up(&mut s.max_speed_m_s, w.speed);
                if s.arrival_s.is_none() && w.depth >= self.arrival_depth {
                    s.arrival_s = Some(time);
                }
            }
            if due && cell.is_some() {
                self.rows.push(GaugeRow {
                    time_s: time,
                    gauge: g,
                    level_m: water.map_or(f64::NAN, |w| w.level),
                    depth_m: water.map_or(0.0, |w| w.depth),
                    speed_m_s: water.map_or(0.0, |w| w.speed),
                });
            }
        }
    }

    pub fn summaries(&self) -> &[GaugeSummary] {
        &self.summaries
    }

    /// `gauges.csv`: time_s,gauge,level_m,depth_m,speed_m_s (level empty while dry).
    pub fn csv(&self) -> String {
        let mut s = String::from("time_s,gauge,level_m,depth_m,speed_m_s\n");
        for r in &self.rows {
            let level = if r.level_m.is_nan() {
                String::new()
            } else {
                format!("{:.3}", r.level_m)
            };
            s.push_str(&format!(
                "{},{},{},{:.3},{:.3}\n",
                r.time_s, self.points[r.gauge].name, level, r.depth_m, r.speed_m_s
            ));
        }
        s
    }

    /// `gauges_summary.csv`: gauge,max_level_m,arrival_s (empty if never).
    pub fn summary_csv(&self) -> String {
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.3}"));
        let mut s = String::from("gauge,max_level_m,arrival_s\n");
        for g in &self.summaries {
            s.push_str(&format!(
                "{},{},{}\n",
                g.name,
                opt(g.max_level_m),
                opt(g.arrival_s)
            ));
        }
        s
    }

    /// The level series of gauge `g` (time, level), wet samples only.
    pub fn level_series(&self, g: usize) -> Vec<(f64, f64)> {
        self.rows
            .iter()
            .filter(|r| r.gauge == g && !r.level_m.is_nan())
            .map(|r| (r.time_s, r.level_m))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dambreak_terrain::synthetic;
    use nalgebra::Vector3;

    #[test]
    fn a_gauge_records_its_series_maximum_and_arrival() {
        let dem = synthetic::plane(20, 20, 1.0, 0.0, 0.0, 2.0);
        let grid = MapGrid::new(&dem, 1.0);
        let mut maps = FloodMaps::new(&grid, 1, 0.5);
        let (x, y) = dem.centre(10, 10);
        let points = vec![
            GaugePoint {
                name: "G1".into(),
                x,
                y,
            },
            GaugePoint {
                name: "far".into(),
                x: x + 1e4,
                y,
            },
        ];
        let mut g = Gauges::new(&grid, points, 0.5, 1.0);
        assert_eq!(g.off_grid(), vec!["far"]);
        // Dry at t = 0, then a sheet of water over the whole DEM one, two and
        // one layers deep (1 m^3 particles on the 1 m cell centres).
        for (t, n) in [(0.0, 0usize), (0.5, 1), (1.0, 2), (2.0, 1)] {
            let mut pos = Vec::new();
            for r in 0..dem.rows() {
                for c in 0..dem.cols() {
                    let (px, py) = dem.centre(c, r);
                    pos.extend((0..n).map(|k| Vector3::new(px, py, 2.5 + k as f64)));
                }
            }
            let v = vec![Vector3::new(1.0, 0.0, 0.0); pos.len()];
            let ones = vec![1.0; pos.len()];
            maps.sample(&grid, &crate::FluidSample::new(t, &pos, &v, &ones, 1.0));
            g.sample(&grid, &maps, t);
        }
        let s = &g.summaries()[0];
        assert_eq!(s.arrival_s, Some(0.5));
        assert!((s.max_level_m.unwrap() - 4.0).abs() < 1e-6);
        assert!((s.max_depth_m.unwrap() - 2.0).abs() < 1e-6);
        assert_eq!(g.summaries()[1].max_level_m, None);
        // Series every 1 s: t = 0 (dry), 1, 2; the off-grid gauge has none.
        let csv = g.csv();
        assert_eq!(csv.lines().count(), 4, "{csv}");
        assert!(csv.contains("0,G1,,0.000,0.000"), "{csv}");
        assert!(g.summary_csv().contains("G1,4.000,0.500"));
        assert!(g.summary_csv().contains("far,,\n"));
    }
}
