//! Flood diagnostics of a dam-break run, computed *during* the run from the
//! particles (not from frames afterwards, so no frame interval hides a peak),
//! on the DEM's own grid so that every map lies over the input in QGIS.
//!
//! - [`front`]: the flood front along a path down the valley (`front.csv`,
//!   the seed's figure 4);
//! - [`flood_map`]: maximum depth, maximum speed and first arrival
//!   (`maps/*.tif` with the DEM's georeference, and `.png` beside each);
//! - [`gauges`]: level, depth and speed at named points (`gauges.csv`,
//!   `gauges_summary.csv`);
//! - [`comparison`]: gauges against observations (`comparison.csv`);
//! - [`plot`]: PNG plots, with an embedded font (no system libraries);
//! - [`probes`]: pressure sensors and wave gauges at points (`probes.csv`),
//!   for laboratory cases such as SPHERIC test 2; tank or terrain alike;
//! - [`clumps`]: how many particles sit closer than a distance to another
//!   (the tensile instability's clumps; `summary.json`).
//!
//! It knows nothing of the solver: a sample ([`FluidSample`]) is the fluid's
//! positions, velocities and masses (each stands for mass / rho0 of water),
//! in the solver frame plus an offset to map coordinates.
//!
//! ```no_run
//! # use dambreak_diagnostics::{Diagnostics, DiagnosticsConfig, FluidSample};
//! # fn demo(dem: &dambreak_terrain::Dem, pos: &[nalgebra::Vector3<f64>], vel: &[nalgebra::Vector3<f32>], mass: &[f32]) {
//! let mut d = Diagnostics::new(dem, DiagnosticsConfig::new(20.0));
//! d.sample(&FluidSample::new(0.0, pos, vel, mass, 1000.0));
//! let summary = d.finish(std::path::Path::new("out")).unwrap();
//! # }
//! ```

pub mod clumps;
pub mod comparison;
pub mod flood_map;
pub mod front;
pub mod gauges;
pub mod map_grid;
pub mod observations;
pub mod plot;
pub mod probes;

use comparison::{Comparison, ErrorStats, ObservationSet};
use dambreak_terrain::polyline::Polyline;
use dambreak_terrain::{Dem, TerrainError};
use flood_map::{FloodMaps, MapExtent};
use front::FrontAlongPath;
use gauges::{GaugePoint, GaugeSummary, Gauges};
use map_grid::MapGrid;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Why writing the diagnostics failed.
#[derive(Debug, thiserror::Error)]
pub enum DiagnosticsError {
    #[error(transparent)]
    Raster(#[from] TerrainError),
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A checkpoint's record does not fit these diagnostics.
    #[error("cannot continue the diagnostics: {0}")]
    Restore(String),
}

/// The fluid as the diagnostics see it at one time.
#[derive(Clone, Copy, Debug)]
pub struct FluidSample<'a> {
    pub time: f64,
    /// Positions in the solver frame \[m\].
    pub pos: &'a [Vector3<f64>],
    /// Velocities [m/s], in f32 as the solver stores them.
    pub vel: &'a [Vector3<f32>],
    /// Particle masses \[kg\] (f32, as stored): a particle stands for
    /// mass / rho0 of water.
    pub mass: &'a [f32],
    /// Rest density [kg/m^3].
    pub rho0: f64,
    /// Water that has left the scene so far (sinks, open edges) [m^3]: the
    /// leading-volume front counts it as beyond the end of its path.
    pub removed_m3: f64,
    /// Solver frame to map coordinates.
    pub offset: Vector3<f64>,
}

impl<'a> FluidSample<'a> {
    /// Particles in map coordinates, nothing removed.
    pub fn new(
        time: f64,
        pos: &'a [Vector3<f64>],
        vel: &'a [Vector3<f32>],
        mass: &'a [f32],
        rho0: f64,
    ) -> Self {
        Self {
            time,
            pos,
            vel,
            mass,
            rho0,
            removed_m3: 0.0,
            offset: Vector3::zeros(),
        }
    }
}

/// The front tracker's settings.
#[derive(Clone, Debug)]
pub struct FrontConfig {
    pub path: Polyline,
    /// Bin width along the path \[m\].
    pub bin_m: f64,
    pub min_particles: usize,
    /// The leading-volume front is where this much water lies beyond it
    /// along the path [m^3] (see [`front`]).
    pub leading_volume_m3: f64,
    pub interval_s: f64,
    /// Water on the reservoir's side of this dam line is not the front.
    pub dam: Option<front::DamSide>,
}

/// What to compute; everything is optional except the maps, which the
/// gauges read.
#[derive(Clone, Debug)]
pub struct DiagnosticsConfig {
    /// Fluid particle spacing \[m\]: a particle's water is spread over 1.5
    /// spacings of the map.
    pub spacing: f64,
    /// Particles over a cell that make it wet.
    pub min_particles: u32,
    /// Depth at which the wave has *arrived* at a cell or gauge \[m\].
    pub arrival_depth_m: f64,
    /// Time between map samples \[s\]; 0 samples every step.
    pub sample_interval_s: f64,
    pub front: Option<FrontConfig>,
    pub gauges: Vec<GaugePoint>,
    pub gauge_interval_s: f64,
    pub observations: Vec<ObservationSet>,
    /// Times of the map-view speed snapshots (the seed's figures 2 and 5).
    pub snapshot_times_s: Vec<f64>,
    /// Write the gridded speed of every frame as a GeoTIFF.
    pub speed_frames: bool,
    /// The sea's cells, one flag per DEM cell in row-major order (see
    /// [`MapGrid::with_sea`]): water over them is neither the front nor
    /// newly flooded land.
    pub sea: Option<Vec<bool>>,
}

impl DiagnosticsConfig {
    /// Maps only, sampled every step, arrival at a tenth of the spacing.
    pub fn new(spacing: f64) -> Self {
        Self {
            spacing,
            min_particles: 1,
            arrival_depth_m: 0.1 * spacing,
            sample_interval_s: 0.0,
            front: None,
            gauges: Vec::new(),
            gauge_interval_s: 1.0,
            observations: Vec::new(),
            snapshot_times_s: Vec::new(),
            speed_frames: false,
            sea: None,
        }
    }
}

/// A map-view snapshot: (x, y, speed) of every particle at `time`.
#[derive(serde::Serialize, serde::Deserialize)]
struct Snapshot {
    time: f64,
    points: Vec<(f64, f64, f64)>,
}

/// The front's part of the summary.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FrontSummary {
    pub path_length_m: f64,
    pub path_start: (f64, f64),
    pub path_end: (f64, f64),
    pub samples: usize,
    pub final_along_path_m: Option<f64>,
    pub final_horizontal_m: Option<f64>,
    /// Largest front speed over windows of at least 10 samples [m/s].
    pub max_speed_m_s: Option<f64>,
    /// When the front first reached the end of the path \[s\].
    pub reached_path_end_s: Option<f64>,
}

/// What the diagnostics add to `summary.json`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DiagnosticsSummary {
    pub map_grid: MapGridSummary,
    pub maps: MapExtent,
    pub front: Option<FrontSummary>,
    pub gauges: Vec<GaugeSummary>,
    pub gauges_off_grid: Vec<String>,
    pub comparison: Vec<ErrorStats>,
    /// Time spent sampling \[s\] (the `diagnostics` stage of the run).
    pub sampling_s: f64,
    pub files: Vec<PathBuf>,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct MapGridSummary {
    pub cols: usize,
    pub rows: usize,
    pub cell_m: (f64, f64),
    /// Radius over which a particle's water is spread \[m\].
    pub particle_radius_m: f64,
}

/// All diagnostics of one run.
pub struct Diagnostics {
    cfg: DiagnosticsConfig,
    grid: MapGrid,
    record: Record,
    cost: Duration,
}

/// What the diagnostics have recorded so far: the part of [`Diagnostics`]
/// that is not rebuilt from the case, saved in checkpoints
/// ([`Diagnostics::record`], [`Diagnostics::restore`]).
#[derive(serde::Serialize, serde::Deserialize)]
pub struct Record {
    maps: FloodMaps,
    front: Option<FrontAlongPath>,
    gauges: Gauges,
    snapshots: Vec<Snapshot>,
    next_snapshot: usize,
    next_sample: f64,
    reached_end: Option<f64>,
}

impl Diagnostics {
    pub fn new(dem: &Dem, mut cfg: DiagnosticsConfig) -> Self {
        let mut grid = MapGrid::new(dem, cfg.spacing);
        if let Some(sea) = cfg.sea.take() {
            grid = grid.with_sea(sea);
        }
        let maps = FloodMaps::new(&grid, cfg.min_particles, cfg.arrival_depth_m);
        let front = cfg.front.as_ref().map(|f| {
            FrontAlongPath::new(&grid, &f.path, f.bin_m, f.min_particles, f.interval_s)
                .with_leading_volume(f.leading_volume_m3)
                .with_dam(f.dam.clone())
        });
        let mut points = cfg.gauges.clone();
        for set in &cfg.observations {
            for p in set.gauge_points() {
                if !points.iter().any(|g| g.name == p.name) {
                    points.push(p);
                }
            }
        }
        let gauges = Gauges::new(&grid, points, cfg.arrival_depth_m, cfg.gauge_interval_s);
        cfg.snapshot_times_s.sort_by(f64::total_cmp);
        Self {
            cfg,
            grid,
            record: Record {
                maps,
                front,
                gauges,
                snapshots: Vec::new(),
                next_snapshot: 0,
                next_sample: 0.0,
                reached_end: None,
            },
            cost: Duration::ZERO,
        }
    }

    /// What has been recorded so far, to checkpoint.
    pub fn record(&self) -> &Record {
        &self.record
    }

    /// Continues from `record`, saved from diagnostics of the same case.
    /// Refuses one whose map grid differs.
    pub fn restore(&mut self, record: Record) -> Result<(), DiagnosticsError> {
        if !record.maps.fits(&self.grid) {
            return Err(DiagnosticsError::Restore(
                "the saved flood maps are not of this map grid".into(),
            ));
        }
        self.record = record;
        Ok(())
    }

    pub fn grid(&self) -> &MapGrid {
        &self.grid
    }
    /// The path the front is tracked along, if any.
    pub fn front_path(&self) -> Option<&Polyline> {
        self.cfg.front.as_ref().map(|f| &f.path)
    }
    pub fn gauges(&self) -> &Gauges {
        &self.record.gauges
    }
    /// When the front first reached the end of its path (e.g. left the DEM).
    pub fn front_reached_path_end(&self) -> Option<f64> {
        self.record.reached_end
    }

    /// Samples the fluid. Call it after every step; it does only what is due.
    pub fn sample(&mut self, fluid: &FluidSample<'_>) {
        let started = Instant::now();
        let (time, pos, vel, offset) = (fluid.time, fluid.pos, fluid.vel, &fluid.offset);
        if time + 1e-12 >= self.record.next_sample {
            let dt = self.cfg.sample_interval_s;
            if dt > 0.0 {
                self.record.next_sample += dt
                    * ((time - self.record.next_sample) / dt + 1.0)
                        .floor()
                        .max(1.0);
            }
            self.record.maps.sample(&self.grid, fluid);
            self.record
                .gauges
                .sample(&self.grid, &self.record.maps, time);
        }
        if let Some(f) = self.record.front.as_mut() {
            if let Some(s) = f.sample(&self.grid, fluid) {
                if self.record.reached_end.is_none()
                    && s.along_path_m >= f.length() - self.cfg.spacing
                {
                    self.record.reached_end = Some(time);
                }
            }
        }
        while let Some(&t) = self.cfg.snapshot_times_s.get(self.record.next_snapshot) {
            if time + 1e-9 < t {
                break;
            }
            self.record.snapshots.push(Snapshot {
                time,
                points: pos
                    .iter()
                    .zip(vel)
                    .map(|(p, v)| (p.x + offset.x, p.y + offset.y, v.cast::<f64>().norm()))
                    .collect(),
            });
            self.record.next_snapshot += 1;
        }
        self.cost += started.elapsed();
    }

    /// Writes the gridded speed of the latest sample (a frame's speed field).
    pub fn write_speed_field(&self, path: &Path) -> Result<(), DiagnosticsError> {
        Ok(self
            .grid
            .write_geotiff(path, &self.record.maps.current_speed(&self.grid))?)
    }
    pub fn speed_frames(&self) -> bool {
        self.cfg.speed_frames
    }

    /// The comparison with the observations so far.
    pub fn comparison(&self) -> Comparison {
        comparison::compare(&self.cfg.observations, self.record.gauges.summaries())
    }

    /// Writes every output under `out` and returns the summary.
    pub fn finish(&self, out: &Path) -> Result<DiagnosticsSummary, DiagnosticsError> {
        let mut files = Vec::new();
        let maps_dir = out.join("maps");
        let plots_dir = out.join("plots");
        for d in [&maps_dir, &plots_dir] {
            std::fs::create_dir_all(d).map_err(|source| DiagnosticsError::Io {
                path: d.clone(),
                source,
            })?;
        }
        let dem = self.grid.dem();
        let shade = plot::hillshade(dem.values(), dem.cols(), dem.rows(), dem.cell_size().0);
        files.extend(self.write_maps(&maps_dir, &shade)?);
        if let Some(f) = &self.record.front {
            files.push(write_text(&out.join("front.csv"), &f.csv())?);
            let along: Vec<(f64, f64)> = f
                .samples
                .iter()
                .map(|s| (s.time_s, s.along_path_m))
                .collect();
            let horizontal: Vec<(f64, f64)> = f
                .samples
                .iter()
                .map(|s| (s.time_s, s.horizontal_m))
                .collect();
            let leading: Vec<(f64, f64)> = f
                .samples
                .iter()
                .filter_map(|s| s.leading_along_path_m.map(|l| (s.time_s, l)))
                .collect();
            let p = plots_dir.join("front.png");
            plot::line_plot(
                &p,
                "Flood front (seed figure 4)",
                "time [s]",
                "distance from the dam [m]",
                &[
                    plot::Series {
                        label: "along the valley path",
                        points: &along,
                    },
                    plot::Series {
                        label: "straight horizontal",
                        points: &horizontal,
                    },
                    plot::Series {
                        label: "leading volume, along the path",
                        points: &leading,
                    },
                ],
            )?;
            files.push(p);
        }
        let comparison = self.comparison();
        if !self.record.gauges.points().is_empty() {
            files.push(write_text(
                &out.join("gauges.csv"),
                &self.record.gauges.csv(),
            )?);
            files.push(write_text(
                &out.join("gauges_summary.csv"),
                &self.record.gauges.summary_csv(),
            )?);
            files.push(self.plot_gauges(&plots_dir)?);
        }
        if !self.cfg.observations.is_empty() {
            files.push(write_text(&out.join("comparison.csv"), &comparison.csv())?);
            files.push(self.plot_levels(&plots_dir, &comparison)?);
        }
        files.extend(self.write_snapshots(&plots_dir, &shade)?);
        let front = self.record.front.as_ref().map(|f| {
            let pts: Vec<((f64, f64), f64)> = f.vertices().collect();
            let last = f.samples.last();
            // The speed over >= 10-sample windows: d(along)/dt of single
            // samples is noisy at the particle scale.
            let max_speed = f
                .samples
                .windows(11)
                .map(|w| (w[10].along_path_m - w[0].along_path_m) / (w[10].time_s - w[0].time_s))
                .filter(|v| v.is_finite())
                .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))));
            FrontSummary {
                path_length_m: f.length(),
                path_start: pts[0].0,
                path_end: pts[pts.len() - 1].0,
                samples: f.samples.len(),
                final_along_path_m: last.map(|s| s.along_path_m),
                final_horizontal_m: last.map(|s| s.horizontal_m),
                max_speed_m_s: max_speed,
                reached_path_end_s: self.record.reached_end,
            }
        });
        Ok(DiagnosticsSummary {
            map_grid: MapGridSummary {
                cols: dem.cols(),
                rows: dem.rows(),
                cell_m: dem.cell_size(),
                particle_radius_m: self.grid.radius,
            },
            maps: self.record.maps.extent(&self.grid),
            front,
            gauges: self.record.gauges.summaries().to_vec(),
            gauges_off_grid: self
                .record
                .gauges
                .off_grid()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            comparison: comparison.stats,
            sampling_s: self.cost.as_secs_f64(),
            files,
        })
    }

    /// A raster on the map grid for the plots.
    fn raster<'a>(&self, values: &'a [f64], background: Option<&'a [f64]>) -> plot::RasterMap<'a> {
        let dem = self.grid.dem();
        let b = dem.bounds();
        plot::RasterMap {
            values,
            cols: dem.cols(),
            rows: dem.rows(),
            x_min: b.xmin,
            y_max: b.ymax,
            cell: dem.cell_size().0,
            background,
        }
    }

    fn write_maps(&self, dir: &Path, shade: &[f64]) -> Result<Vec<PathBuf>, DiagnosticsError> {
        let mut files = Vec::new();
        let maps: [(&str, Vec<f64>, &str, &str); 3] = [
            (
                "max_depth",
                self.record.maps.max_depth(),
                "Maximum water depth",
                "depth [m]",
            ),
            (
                "max_speed",
                self.record.maps.max_speed(),
                "Maximum speed",
                "speed [m/s]",
            ),
            (
                "arrival_time",
                self.record.maps.arrival_time(),
                "Time of first arrival",
                "time after the failure [s]",
            ),
        ];
        for (name, values, title, unit) in maps {
            let tif = dir.join(format!("{name}.tif"));
            self.grid.write_geotiff(&tif, &values)?;
            let png = dir.join(format!("{name}.png"));
            plot::raster_map(&png, title, unit, &self.raster(&values, Some(shade)), None)?;
            files.push(tif);
            files.push(png);
        }
        Ok(files)
    }

    fn write_snapshots(&self, dir: &Path, shade: &[f64]) -> Result<Vec<PathBuf>, DiagnosticsError> {
        let top = self
            .record
            .snapshots
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.2))
            .fold(0.0f64, f64::max);
        let mut files = Vec::new();
        for s in &self.record.snapshots {
            let p = dir.join(format!("speed_t{:05.0}s.png", s.time));
            plot::scatter_map(
                &p,
                &format!("Speed at t = {:.0} s (seed figure 5)", s.time),
                "speed [m/s]",
                Some(&self.raster(shade, None)),
                &s.points,
                Some((0.0, top.max(1e-3))),
            )?;
            files.push(p);
        }
        Ok(files)
    }

    fn plot_gauges(&self, dir: &Path) -> Result<PathBuf, DiagnosticsError> {
        let series: Vec<(String, Vec<(f64, f64)>)> = (0..self.record.gauges.points().len())
            .map(|g| {
                (
                    self.record.gauges.points()[g].name.clone(),
                    self.record.gauges.level_series(g),
                )
            })
            .filter(|(_, s)| !s.is_empty())
            .collect();
        let s: Vec<plot::Series<'_>> = series
            .iter()
            .map(|(n, p)| plot::Series {
                label: n,
                points: p,
            })
            .collect();
        let p = dir.join("gauges.png");
        plot::line_plot(
            &p,
            "Water level at the gauges",
            "time [s]",
            "water level [m]",
            &s,
        )?;
        Ok(p)
    }

    /// Simulated against observed maximum levels, point by point, one line
    /// per observation set.
    fn plot_levels(&self, dir: &Path, c: &Comparison) -> Result<PathBuf, DiagnosticsError> {
        let rows: Vec<_> = c
            .rows
            .iter()
            .filter(|r| r.quantity == "max_level_m")
            .collect();
        let mut sets: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
        for (i, r) in rows.iter().enumerate() {
            let Some(v) = r.simulated else { continue };
            match sets.iter_mut().find(|(n, _)| *n == r.set) {
                Some((_, pts)) => pts.push((i as f64 + 1.0, v)),
                None => sets.push((r.set.clone(), vec![(i as f64 + 1.0, v)])),
            }
        }
        let labels: Vec<String> = sets.iter().map(|(n, _)| format!("this run: {n}")).collect();
        let series: Vec<plot::Series<'_>> = sets
            .iter()
            .zip(&labels)
            .map(|((_, p), l)| plot::Series {
                label: l,
                points: p,
            })
            .collect();
        let obs: Vec<(f64, f64, String)> = rows
            .iter()
            .enumerate()
            .map(|(i, r)| (i as f64 + 1.0, r.observed, r.id.clone()))
            .collect();
        let p = dir.join("max_levels.png");
        plot::line_plot_with_points(
            &p,
            "Maximum water level: run against observations",
            "observation point",
            "maximum water level [m]",
            &series,
            &obs,
            "observed",
        )?;
        Ok(p)
    }
}

/// Writes a text file through a `.tmp` name renamed into place.
fn write_text(path: &Path, text: &str) -> Result<PathBuf, DiagnosticsError> {
    let tmp = path.with_extension("tmp");
    let io = |source| DiagnosticsError::Io {
        path: path.to_path_buf(),
        source,
    };
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)?;
    Ok(path.to_path_buf())
}
