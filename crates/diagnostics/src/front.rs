//! The flood front along a path down the valley (the seed's figure 4).
//!
//! The path is resampled every `bin` metres. Each cell of the map grid
//! knows its nearest path vertex (a vector distance transform, computed
//! once), so a particle's distance along the path is one lookup. The front
//! is the furthest particle of the furthest bin that holds at least
//! `min_particles` particles, so one splashing particle does not count.
//! Water still behind the dam line is not the flood: a reservoir arm that
//! lies beside the path downstream would otherwise count as the front at
//! t = 0, so particles on the reservoir's side of the dam line are left out.

use crate::map_grid::MapGrid;
use dambreak_terrain::polyline::Polyline;
use nalgebra::Vector3;

/// One front sample.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FrontSample {
    pub time_s: f64,
    /// Distance along the path from its start [m].
    pub along_path_m: f64,
    /// Straight horizontal distance from the path's start (the dam) [m].
    pub horizontal_m: f64,
    /// d(along) / dt between this sample and the previous one [m/s].
    pub speed_m_s: f64,
}

/// The dam line and a point on its reservoir side: particles on that side
/// (of the nearest segment, extended) are not the flood.
#[derive(Clone, Debug)]
pub struct DamSide {
    pub line: Polyline,
    pub upstream_point: (f64, f64),
}

impl DamSide {
    /// Which side of the line's nearest segment (x, y) is on: +1 or -1.
    fn side(&self, x: f64, y: f64) -> f64 {
        let pts = self.line.points();
        let mut best = (f64::INFINITY, 1.0);
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (ux, uy) = (b.0 - a.0, b.1 - a.1);
            let len2 = (ux * ux + uy * uy).max(1e-300);
            let t = (((x - a.0) * ux + (y - a.1) * uy) / len2).clamp(0.0, 1.0);
            let (qx, qy) = (a.0 + t * ux, a.1 + t * uy);
            let d2 = (x - qx).powi(2) + (y - qy).powi(2);
            if d2 < best.0 {
                let cross = ux * (y - a.1) - uy * (x - a.0);
                best = (d2, if cross >= 0.0 { 1.0 } else { -1.0 });
            }
        }
        best.1
    }

    /// Whether (x, y) is on the reservoir's side.
    pub fn is_upstream(&self, x: f64, y: f64) -> bool {
        self.side(x, y) == self.side(self.upstream_point.0, self.upstream_point.1)
    }
}

/// Tracks the front along a path during a run.
pub struct FrontAlongPath {
    vertices: Vec<(f64, f64)>,
    along: Vec<f64>,
    /// Per map-grid cell: its nearest vertex.
    nearest: Vec<u32>,
    bin: f64,
    min_particles: usize,
    interval: f64,
    next: f64,
    dam: Option<DamSide>,
    pub samples: Vec<FrontSample>,
}

impl FrontAlongPath {
    pub fn new(
        grid: &MapGrid,
        path: &Polyline,
        bin: f64,
        min_particles: usize,
        interval: f64,
    ) -> Self {
        let (vertices, along) = resample(path.points(), bin);
        let nearest = nearest_vertex(grid, &vertices);
        Self {
            vertices,
            along,
            nearest,
            bin,
            min_particles: min_particles.max(1),
            interval,
            next: 0.0,
            dam: None,
            samples: Vec::new(),
        }
    }

    /// Leaves out the water on the reservoir's side of the dam line.
    pub fn with_dam(mut self, dam: Option<DamSide>) -> Self {
        self.dam = dam;
        self
    }

    /// The path as resampled (map coordinates) with the distance along it.
    pub fn vertices(&self) -> impl Iterator<Item = ((f64, f64), f64)> + '_ {
        self.vertices
            .iter()
            .copied()
            .zip(self.along.iter().copied())
    }
    pub fn length(&self) -> f64 {
        *self.along.last().unwrap_or(&0.0)
    }

    /// Whether a sample is due at `time`.
    pub fn due(&self, time: f64) -> bool {
        time + 1e-12 >= self.next
    }

    /// Records the front (positions in the solver frame, `offset` to map
    /// coordinates) if a sample is due; returns it.
    pub fn sample(
        &mut self,
        grid: &MapGrid,
        time: f64,
        pos: &[Vector3<f64>],
        offset: &Vector3<f64>,
    ) -> Option<FrontSample> {
        if !self.due(time) {
            return None;
        }
        self.next += self.interval * ((time - self.next) / self.interval + 1.0).floor().max(1.0);
        let along = self.front(grid, pos, offset)?;
        let v = self.vertex_at(along);
        let start = self.vertices[0];
        let horizontal = ((v.0 - start.0).powi(2) + (v.1 - start.1).powi(2)).sqrt();
        let speed = match self.samples.last() {
            Some(prev) if time > prev.time_s => (along - prev.along_path_m) / (time - prev.time_s),
            _ => 0.0,
        };
        let s = FrontSample {
            time_s: time,
            along_path_m: along,
            horizontal_m: horizontal,
            speed_m_s: speed,
        };
        self.samples.push(s);
        Some(s)
    }

    /// Distance along the path of the front now, if any bin qualifies.
    pub fn front(
        &self,
        grid: &MapGrid,
        pos: &[Vector3<f64>],
        offset: &Vector3<f64>,
    ) -> Option<f64> {
        let bins = self.along.len();
        let mut count = vec![0usize; bins];
        let mut furthest = vec![f64::NEG_INFINITY; bins];
        for p in pos {
            let (x, y) = (p.x + offset.x, p.y + offset.y);
            if self.dam.as_ref().is_some_and(|d| d.is_upstream(x, y)) {
                continue;
            }
            let Some(k) = grid.index_of(x, y) else {
                continue;
            };
            let v = self.nearest[k];
            if v == u32::MAX {
                continue;
            }
            let (i, a) = (v as usize, self.along[v as usize]);
            count[i] += 1;
            furthest[i] = furthest[i].max(a);
        }
        (0..bins)
            .rev()
            .find(|&i| count[i] >= self.min_particles)
            .map(|i| furthest[i])
    }

    /// The resampled vertex nearest to a distance along the path.
    fn vertex_at(&self, along: f64) -> (f64, f64) {
        let i = ((along / self.bin).round() as usize).min(self.vertices.len() - 1);
        self.vertices[i]
    }

    /// `front.csv`: time_s,front_along_path_m,front_horizontal_m,front_speed_m_s.
    pub fn csv(&self) -> String {
        let mut s = String::from("time_s,front_along_path_m,front_horizontal_m,front_speed_m_s\n");
        for f in &self.samples {
            s.push_str(&format!(
                "{},{},{},{}\n",
                f.time_s, f.along_path_m, f.horizontal_m, f.speed_m_s
            ));
        }
        s
    }
}

/// The path's points every `step` metres (always including both ends), with
/// the distance along the path of each.
fn resample(points: &[(f64, f64)], step: f64) -> (Vec<(f64, f64)>, Vec<f64>) {
    let mut out = vec![points[0]];
    let mut along = vec![0.0];
    let mut travelled = 0.0;
    let mut next = step;
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        while next <= travelled + len {
            let f = (next - travelled) / len;
            out.push((a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1)));
            along.push(next);
            next += step;
        }
        travelled += len;
    }
    if travelled > along[along.len() - 1] + 1e-9 {
        out.push(points[points.len() - 1]);
        along.push(travelled);
    }
    (out, along)
}

/// For every cell of the grid, the index of the nearest vertex (an 8SSEDT-
/// style vector propagation: two raster sweeps carrying each neighbour's
/// nearest vertex and keeping the closer one by true distance).
fn nearest_vertex(grid: &MapGrid, vertices: &[(f64, f64)]) -> Vec<u32> {
    let dem = grid.dem();
    let (cols, rows) = (dem.cols() as i64, dem.rows() as i64);
    let n = grid.len();
    let mut nearest = vec![u32::MAX; n];
    let mut d2 = vec![f64::INFINITY; n];
    let dist2 = |k: usize, v: u32| {
        let (x, y) = dem.centre(k % cols as usize, k / cols as usize);
        let p = vertices[v as usize];
        (x - p.0).powi(2) + (y - p.1).powi(2)
    };
    for (i, &(x, y)) in vertices.iter().enumerate() {
        if let Some(k) = grid.index_of(x, y) {
            let d = dist2(k, i as u32);
            if d < d2[k] {
                d2[k] = d;
                nearest[k] = i as u32;
            }
        }
    }
    let relax = |c: i64, r: i64, nbrs: &[(i64, i64)], nearest: &mut [u32], d2: &mut [f64]| {
        let k = (r * cols + c) as usize;
        for &(dc, dr) in nbrs {
            let (cc, rr) = (c + dc, r + dr);
            if cc < 0 || rr < 0 || cc >= cols || rr >= rows {
                continue;
            }
            let v = nearest[(rr * cols + cc) as usize];
            if v == u32::MAX {
                continue;
            }
            let d = dist2(k, v);
            if d < d2[k] {
                d2[k] = d;
                nearest[k] = v;
            }
        }
    };
    for r in 0..rows {
        for c in 0..cols {
            relax(
                c,
                r,
                &[(-1, 0), (-1, -1), (0, -1), (1, -1)],
                &mut nearest,
                &mut d2,
            );
        }
        for c in (0..cols).rev() {
            relax(c, r, &[(1, 0)], &mut nearest, &mut d2);
        }
    }
    for r in (0..rows).rev() {
        for c in (0..cols).rev() {
            relax(
                c,
                r,
                &[(1, 0), (1, 1), (0, 1), (-1, 1)],
                &mut nearest,
                &mut d2,
            );
        }
        for c in 0..cols {
            relax(c, r, &[(-1, 0)], &mut nearest, &mut d2);
        }
    }
    nearest
}

#[cfg(test)]
mod tests {
    use super::*;
    use dambreak_terrain::synthetic;

    fn setup() -> (dambreak_terrain::Dem, MapGrid, Polyline) {
        let dem = synthetic::plane(200, 100, 1.0, 0.0, 0.0, 0.0);
        let grid = MapGrid::new(&dem, 1.0);
        let b = dem.bounds();
        let yc = 0.5 * (b.ymin + b.ymax);
        // An L-shaped path: 100 m east, then 40 m north.
        let path = Polyline::new(vec![
            (b.xmin + 50.0, yc - 20.0),
            (b.xmin + 150.0, yc - 20.0),
            (b.xmin + 150.0, yc + 20.0),
        ])
        .unwrap();
        (dem, grid, path)
    }

    #[test]
    fn water_behind_the_dam_is_not_the_front() {
        let (dem, grid, path) = setup();
        let b = dem.bounds();
        let yc = 0.5 * (b.ymin + b.ymax);
        // A dam across the path's start; a reservoir arm west of it but
        // beside the path's downstream part (south of it, still west of the
        // dam's extension).
        let dam = DamSide {
            line: Polyline::new(vec![(b.xmin + 50.0, yc - 30.0), (b.xmin + 50.0, yc - 10.0)])
                .unwrap(),
            upstream_point: (b.xmin + 20.0, yc - 20.0),
        };
        let arm: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new(b.xmin + 45.0 - i as f64, yc - 40.0, 0.5))
            .collect();
        let plain = FrontAlongPath::new(&grid, &path, 2.0, 3, 1.0);
        let fenced = FrontAlongPath::new(&grid, &path, 2.0, 3, 1.0).with_dam(Some(dam));
        assert!(plain.front(&grid, &arm, &Vector3::zeros()).is_some());
        assert_eq!(fenced.front(&grid, &arm, &Vector3::zeros()), None);
        // Water past the dam counts.
        let flood: Vec<Vector3<f64>> = (0..30)
            .map(|i| {
                Vector3::new(
                    b.xmin + 60.0 + (i / 3) as f64,
                    yc - 21.0 + (i % 3) as f64,
                    0.5,
                )
            })
            .collect();
        let f = fenced.front(&grid, &flood, &Vector3::zeros()).unwrap();
        assert!((f - 19.0).abs() <= 2.0, "{f}");
    }

    #[test]
    fn nearest_vertices_match_brute_force() {
        let (dem, grid, path) = setup();
        let front = FrontAlongPath::new(&grid, &path, 2.0, 1, 1.0);
        for k in (0..grid.len()).step_by(37) {
            let (x, y) = dem.centre(k % dem.cols(), k / dem.cols());
            let d = |v: (f64, f64)| (x - v.0).powi(2) + (y - v.1).powi(2);
            let best = front
                .vertices
                .iter()
                .map(|&v| d(v))
                .fold(f64::INFINITY, f64::min);
            let got = d(front.vertices[front.nearest[k] as usize]);
            assert!(got <= best + 1e-6, "cell {k}: {got} vs {best}");
        }
        assert!((front.length() - 140.0).abs() < 1e-9);
    }

    #[test]
    fn the_front_ignores_a_lone_splash_and_measures_both_distances() {
        let (dem, grid, path) = setup();
        let b = dem.bounds();
        let yc = 0.5 * (b.ymin + b.ymax);
        let mut front = FrontAlongPath::new(&grid, &path, 2.0, 3, 1.0);
        // A body of water reaching 120 m along the path (past the corner: 100 m
        // east then 20 m north), and one particle far ahead.
        let mut pos: Vec<Vector3<f64>> = (0..=100)
            .map(|i| Vector3::new(b.xmin + 50.0 + i as f64, yc - 20.0, 0.5))
            .collect();
        for j in 0..=20 {
            for dx in [-1.0, 0.0, 1.0] {
                pos.push(Vector3::new(b.xmin + 150.0 + dx, yc - 20.0 + j as f64, 0.5));
            }
        }
        pos.push(Vector3::new(b.xmin + 150.0, yc + 19.0, 0.5));
        let s = front.sample(&grid, 0.0, &pos, &Vector3::zeros()).unwrap();
        assert!((s.along_path_m - 120.0).abs() <= 2.0, "{s:?}");
        let straight = (100.0f64.powi(2) + 20.0f64.powi(2)).sqrt();
        assert!((s.horizontal_m - straight).abs() <= 2.5, "{s:?}");
        // Not due again before the interval; then the speed is the difference.
        assert!(front.sample(&grid, 0.5, &pos, &Vector3::zeros()).is_none());
        for j in 21..=30 {
            for dx in [-1.0, 0.0, 1.0] {
                pos.push(Vector3::new(b.xmin + 150.0 + dx, yc - 20.0 + j as f64, 0.5));
            }
        }
        let s2 = front.sample(&grid, 1.0, &pos, &Vector3::zeros()).unwrap();
        assert!((s2.speed_m_s - 10.0).abs() <= 2.5, "{s2:?}");
        assert!(
            front
                .csv()
                .starts_with("time_s,front_along_path_m,front_horizontal_m,front_speed_m_s\n")
        );
    }
}
