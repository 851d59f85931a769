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
//! Nor is the sea (the map grid's sea cells): a sea of particles would put
//! the front at the path's end from t = 0, so particles over the sea are left
//! out of the bins, and the water the sea has gained since the first sample
//! counts as beyond the path's end, as the water a sea sink absorbs does.
//!
//! A second front needs no threshold per bin: the *leading-volume* front is
//! the distance along the path beyond which a given volume of water lies
//! (water that has left the scene counts as beyond the path's end),
//! interpolated within its bin. It is an integral of the water, so a thin
//! tongue that holds fewer particles per bin than `min_particles`, or a clump
//! that lands a bend further down, moves it by its own volume only. That makes
//! it the one to compare between resolutions, where a particle-count
//! threshold means a different depth at each spacing.

use crate::FluidSample;
use crate::map_grid::MapGrid;
use dambreak_terrain::polyline::Polyline;
use nalgebra::Vector3;

/// One front sample.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrontSample {
    pub time_s: f64,
    /// Distance along the path from its start \[m\].
    pub along_path_m: f64,
    /// Straight horizontal distance from the path's start (the dam) \[m\].
    pub horizontal_m: f64,
    /// d(along) / dt between this sample and the previous one [m/s].
    pub speed_m_s: f64,
    /// The leading-volume front along the path \[m\], if that much water has
    /// passed the dam.
    pub leading_along_path_m: Option<f64>,
}

/// The dam line and a point on its reservoir side: particles on that side
/// (of the nearest segment, extended) are not the flood.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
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

/// Tracks the front along a path during a run (serialised whole for checkpoints).
#[derive(serde::Serialize, serde::Deserialize)]
pub struct FrontAlongPath {
    vertices: Vec<(f64, f64)>,
    along: Vec<f64>,
    /// Per map-grid cell: its nearest vertex.
    nearest: Vec<u32>,
    bin: f64,
    min_particles: usize,
    /// Volume beyond the leading-volume front [m^3].
    leading_volume: f64,
    interval: f64,
    next: f64,
    dam: Option<DamSide>,
    /// The water over the sea at the first sample [m^3] (None before it).
    sea_volume_at_start: Option<f64>,
    pub samples: Vec<FrontSample>,
}

/// The water along the path in one sample.
struct Bins {
    count: Vec<usize>,
    /// The furthest distance along the path in each bin [m].
    furthest: Vec<f64>,
    volume: Vec<f64>,
    /// The water over the sea's cells, in no bin [m^3].
    over_sea: f64,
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
            leading_volume: f64::INFINITY,
            interval,
            next: 0.0,
            dam: None,
            sea_volume_at_start: None,
            samples: Vec::new(),
        }
    }

    /// Tracks the leading-volume front too, with `volume` beyond it [m^3].
    pub fn with_leading_volume(mut self, volume: f64) -> Self {
        self.leading_volume = volume;
        self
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

    /// Records the front if a sample is due; returns it.
    pub fn sample(&mut self, grid: &MapGrid, fluid: &FluidSample<'_>) -> Option<FrontSample> {
        let time = fluid.time;
        if !self.due(time) {
            return None;
        }
        self.next += self.interval * ((time - self.next) / self.interval + 1.0).floor().max(1.0);
        let bins = self.bins(
            grid,
            fluid.pos,
            Some((fluid.mass, fluid.rho0)),
            &fluid.offset,
        );
        let sea_at_start = *self.sea_volume_at_start.get_or_insert(bins.over_sea);
        let along = self.threshold_front(&bins)?;
        // What the sea gained, as a sink would have absorbed it.
        let into_sea = bins.over_sea - sea_at_start;
        let leading = self.leading_front(&bins, fluid.removed_m3 + into_sea);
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
            leading_along_path_m: leading,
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
        self.threshold_front(&self.bins(grid, pos, None, offset))
    }

    /// The furthest particle of the furthest bin holding `min_particles`.
    fn threshold_front(&self, bins: &Bins) -> Option<f64> {
        (0..bins.count.len())
            .rev()
            .find(|&i| bins.count[i] >= self.min_particles)
            .map(|i| bins.furthest[i])
    }

    /// Where `leading_volume` lies beyond, counting `removed` beyond the end;
    /// linear within the bin (which spans half a bin either side of its vertex).
    fn leading_front(&self, bins: &Bins, removed: f64) -> Option<f64> {
        let mut beyond = removed;
        if beyond >= self.leading_volume {
            return Some(self.length());
        }
        for i in (0..bins.volume.len()).rev() {
            let v = bins.volume[i];
            if beyond + v >= self.leading_volume {
                let end = (self.along[i] + 0.5 * self.bin).min(self.length());
                let start = (self.along[i] - 0.5 * self.bin).max(0.0);
                let share = (self.leading_volume - beyond) / v;
                return Some(end - share * (end - start));
            }
            beyond += v;
        }
        None
    }

    /// Counts, furthest distances and (given the masses and rho0) water
    /// volumes per bin; positions in the solver frame plus `offset` = map
    /// coordinates.
    fn bins(
        &self,
        grid: &MapGrid,
        pos: &[Vector3<f64>],
        mass: Option<(&[f32], f64)>,
        offset: &Vector3<f64>,
    ) -> Bins {
        let n = self.along.len();
        let mut bins = Bins {
            count: vec![0; n],
            furthest: vec![f64::NEG_INFINITY; n],
            volume: vec![0.0; n],
            over_sea: 0.0,
        };
        for (n, p) in pos.iter().enumerate() {
            let (x, y) = (p.x + offset.x, p.y + offset.y);
            if self.dam.as_ref().is_some_and(|d| d.is_upstream(x, y)) {
                continue;
            }
            let Some(k) = grid.index_of(x, y) else {
                continue;
            };
            let volume = mass.map_or(0.0, |(m, rho0)| m[n] as f64 / rho0);
            if grid.is_sea(k) {
                bins.over_sea += volume;
                continue;
            }
            let v = self.nearest[k];
            if v == u32::MAX {
                continue;
            }
            let i = v as usize;
            bins.count[i] += 1;
            bins.furthest[i] = bins.furthest[i].max(self.along[i]);
            bins.volume[i] += volume;
        }
        bins
    }

    /// The resampled vertex nearest to a distance along the path.
    fn vertex_at(&self, along: f64) -> (f64, f64) {
        let i = ((along / self.bin).round() as usize).min(self.vertices.len() - 1);
        self.vertices[i]
    }

    /// `front.csv`: time_s,front_along_path_m,front_horizontal_m,front_speed_m_s,leading_volume_along_path_m
    /// (the last empty until that much water has passed the dam).
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "time_s,front_along_path_m,front_horizontal_m,front_speed_m_s,leading_volume_along_path_m\n",
        );
        for f in &self.samples {
            let leading = f
                .leading_along_path_m
                .map_or(String::new(), |v| v.to_string());
            s.push_str(&format!(
                "{},{},{},{},{leading}\n",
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
    fn a_sea_of_particles_is_not_the_front_and_what_it_gains_is_beyond_the_end() {
        let (dem, grid, path) = setup();
        let b = dem.bounds();
        let yc = 0.5 * (b.ymin + b.ymax);
        // The sea: every cell east of 140 m and north of yc + 10 m; the
        // path's last 10 m run into it.
        let cols = dem.cols();
        let sea: Vec<bool> = (0..grid.len())
            .map(|k| {
                let (x, y) = dem.centre(k % cols, k / cols);
                x > b.xmin + 140.0 && y > yc + 10.0
            })
            .collect();
        let sea_grid = grid.clone().with_sea(sea);
        // 400 m^3 of sea around the path's end, and a flood three particles
        // wide down the first 40 m of the path.
        let mut pos = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pos.push(Vector3::new(
                    b.xmin + 140.5 + i as f64,
                    yc + 10.5 + j as f64,
                    0.5,
                ));
            }
        }
        for i in 0..=40 {
            for j in [-1.0, 0.0, 1.0] {
                pos.push(Vector3::new(b.xmin + 50.0 + i as f64, yc - 20.0 + j, 0.5));
            }
        }
        let vel = vec![Vector3::zeros(); pos.len() + 10];
        let ones = vec![1.0; pos.len() + 10];
        let n = pos.len();
        let first = |front: &mut FrontAlongPath, grid: &MapGrid| {
            let sample = FluidSample::new(0.0, &pos, &vel[..n], &ones[..n], 1.0);
            front.sample(grid, &sample).unwrap()
        };
        // Without the sea marked, the sea's water is the front at t = 0.
        let mut plain = FrontAlongPath::new(&grid, &path, 2.0, 3, 1.0).with_leading_volume(5.0);
        let s = first(&mut plain, &grid);
        assert!(s.along_path_m >= 138.0, "{s:?}");
        // With it: the flood's own front, and its leading volume just behind.
        let mut front = FrontAlongPath::new(&sea_grid, &path, 2.0, 3, 1.0).with_leading_volume(5.0);
        let s = first(&mut front, &sea_grid);
        assert!((s.along_path_m - 40.0).abs() <= 2.0, "{s:?}");
        let lead = s.leading_along_path_m.unwrap();
        assert!(lead > 34.0 && lead < 41.0, "{lead}");
        // Then 10 m^3 of the flood reaches the sea: the count front stays on
        // land, the leading volume is beyond the path's end, as a sink's
        // absorbed water would be.
        for i in 0..10 {
            pos.push(Vector3::new(b.xmin + 141.5 + i as f64, yc + 35.5, 0.5));
        }
        let s = front
            .sample(&sea_grid, &FluidSample::new(1.0, &pos, &vel, &ones, 1.0))
            .unwrap();
        assert!((s.along_path_m - 40.0).abs() <= 2.0, "{s:?}");
        assert_eq!(s.leading_along_path_m, Some(front.length()), "{s:?}");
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
        let (vel, ones) = (vec![Vector3::zeros(); 200], vec![1.0; 200]);
        fn at<'a>(
            t: f64,
            pos: &'a [Vector3<f64>],
            vel: &'a [Vector3<f32>],
            ones: &'a [f32],
        ) -> FluidSample<'a> {
            FluidSample::new(t, pos, &vel[..pos.len()], &ones[..pos.len()], 1.0)
        }
        let s = front.sample(&grid, &at(0.0, &pos, &vel, &ones)).unwrap();
        assert!((s.along_path_m - 120.0).abs() <= 2.0, "{s:?}");
        let straight = (100.0f64.powi(2) + 20.0f64.powi(2)).sqrt();
        assert!((s.horizontal_m - straight).abs() <= 2.5, "{s:?}");
        // Not due again before the interval; then the speed is the difference.
        assert!(front.sample(&grid, &at(0.5, &pos, &vel, &ones)).is_none());
        for j in 21..=30 {
            for dx in [-1.0, 0.0, 1.0] {
                pos.push(Vector3::new(b.xmin + 150.0 + dx, yc - 20.0 + j as f64, 0.5));
            }
        }
        let s2 = front.sample(&grid, &at(1.0, &pos, &vel, &ones)).unwrap();
        assert!((s2.speed_m_s - 10.0).abs() <= 2.5, "{s2:?}");
        assert!(
            front
                .csv()
                .starts_with("time_s,front_along_path_m,front_horizontal_m,front_speed_m_s,leading_volume_along_path_m\n")
        );
        // No leading volume was asked for: that column stays empty.
        assert!(s2.leading_along_path_m.is_none());
    }

    #[test]
    fn the_leading_volume_front_integrates_the_water_ahead() {
        let (dem, grid, path) = setup();
        let b = dem.bounds();
        let yc = 0.5 * (b.ymin + b.ymax);
        // Two particles of 0.5 m^3 per metre along the first 60 m of the
        // path, then a thin tongue of one 0.1 m^3 particle per metre to 80 m:
        // the count front (3 per 2 m bin) stops at 60 m; 1 m^3 ahead of the leading front
        // puts it 10 m into the tongue; 2.5 m^3 with 0.5 m^3 already gone
        // into a sink is 20 m in.
        let mut pos = Vec::new();
        let mut volume = Vec::new();
        for i in 0..80 {
            pos.push(Vector3::new(b.xmin + 50.5 + i as f64, yc - 20.0, 0.5));
            volume.push(if i < 60 { 0.5 } else { 0.1 });
            if i < 60 {
                pos.push(Vector3::new(b.xmin + 50.5 + i as f64, yc - 20.5, 0.5));
                volume.push(0.5);
            }
        }
        let vel = vec![Vector3::zeros(); pos.len()];
        let mut sample = FluidSample::new(0.0, &pos, &vel, &volume, 1.0);
        let mut front = FrontAlongPath::new(&grid, &path, 2.0, 3, 1.0).with_leading_volume(1.0);
        let s = front.sample(&grid, &sample).unwrap();
        assert!((s.along_path_m - 60.0).abs() <= 1.0, "{s:?}");
        let lead = s.leading_along_path_m.unwrap();
        assert!((lead - 70.0).abs() <= 1.0, "{lead}");
        sample.removed_m3 = 0.5;
        sample.time = 1.0;
        let mut front = FrontAlongPath::new(&grid, &path, 2.0, 3, 1.0).with_leading_volume(1.5);
        let lead = front
            .sample(&grid, &sample)
            .unwrap()
            .leading_along_path_m
            .unwrap();
        assert!((lead - 70.0).abs() <= 1.0, "{lead}");
        // More water ahead than there is: none yet.
        let mut front = FrontAlongPath::new(&grid, &path, 2.0, 3, 1.0).with_leading_volume(100.0);
        assert!(
            front
                .sample(&grid, &sample)
                .unwrap()
                .leading_along_path_m
                .is_none()
        );
    }
}
