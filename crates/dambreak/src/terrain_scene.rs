//! A terrain scene: DEM to boundary particles, reservoir / sea / depth-raster
//! fills to fluid particles, the sea as a sink, all shifted into a local
//! frame at the DEM's corner (the shift is reported and outputs add it back).

use crate::scene::{Built, scheme_params, sound_speed};
use dambreak_io::case::{Case, DemFile, DemSource, Edges, SeaMode, Terrain};
use dambreak_io::reference::resolve_data_path;
use dambreak_sph::{BoundaryParticles, Domain, FluidParticles, Sink, Solid, Vec3, setup};
use dambreak_terrain::boundary::{BoundaryOptions, EdgeMode, SurfaceGrid, boundary_particles};
use dambreak_terrain::fill::{self, FillLattice, FluidFill};
use dambreak_terrain::lattice::LocalFrame;
use dambreak_terrain::polyline::Polyline;
use dambreak_terrain::sink::SeaSink;
use dambreak_terrain::{Bounds, Dem, read_dem_in};
use serde::Serialize;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// The DEM as the run used it.
#[derive(Clone, Debug, Serialize)]
pub struct DemReport {
    pub source: String,
    pub cols: usize,
    pub rows: usize,
    pub cell_m: (f64, f64),
    pub crs: String,
    pub epsg: Option<u32>,
    pub bounds: Bounds,
    pub elevation_min_m: f64,
    pub elevation_max_m: f64,
    pub nodata_fraction: f64,
}

/// What the terrain scene built, for `check` and the run summary.
#[derive(Clone, Debug, Serialize)]
pub struct TerrainReport {
    pub dem: DemReport,
    /// Map = solver + offset \[m\].
    pub local_origin: [f64; 3],
    pub boundary_spacing_m: f64,
    pub boundary_layers: usize,
    pub edge_wall_columns: usize,
    /// Water volume on the DEM grid [m^3] (sum of depth x cell area).
    pub reservoir_volume_m3: Option<f64>,
    pub reservoir_particles: Option<usize>,
    /// n dx^3 of the reservoir particles: less than the grid volume by the
    /// clearance layer over the bed [m^3].
    pub reservoir_particle_volume_m3: Option<f64>,
    pub sea_volume_m3: Option<f64>,
    /// `sink` or `particles`.
    pub sea_mode: Option<&'static str>,
    pub sea_particles: Option<usize>,
    pub sea_area_m2: Option<f64>,
    pub initial_depth_volume_m3: Option<f64>,
    pub initial_depth_particles: Option<usize>,
    /// Wall time to read the DEM and build the particles \[s\].
    pub ingest_s: f64,
}

impl TerrainReport {
    /// What the user should know about the fill before running.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if let (Some(grid), Some(particles)) =
            (self.reservoir_volume_m3, self.reservoir_particle_volume_m3)
        {
            let share = particles / grid;
            if share < 0.9 {
                w.push(format!(
                    "the reservoir's particles stand for {:.0} % of its {grid:.4e} m^3: water shallower than half a spacing holds no particle, and on steep banks the half spacing of clearance from the terrain holds none, which at this spacing is a large part of the reservoir; a finer spacing_m holds more",
                    100.0 * share
                ));
            }
        }
        w
    }
}

/// Counts fluid below the terrain's surface particles (a leak through the
/// ground): below the top particle of the column it stands over.
struct Ground {
    surface: SurfaceGrid,
    offset: Vec3,
}

impl Solid for Ground {
    fn contains(&self, p: &Vec3) -> bool {
        let m = p + self.offset;
        self.surface.is_below(m.x, m.y, m.z)
    }
}

struct SeaSinkInFrame {
    sea: SeaSink,
    offset: Vec3,
}

impl Sink for SeaSinkInFrame {
    fn absorbs(&self, p: &Vec3) -> bool {
        let m = p + self.offset;
        self.sea.absorbs(m.x, m.y, m.z)
    }
}

fn terrain_err(e: dambreak_terrain::TerrainError) -> String {
    e.to_string()
}

/// Reads (or generates) the DEM, crops and resamples it, and refuses degrees.
pub fn load_dem(t: &Terrain, case_file: &Path) -> Result<Dem, String> {
    let dem = match &t.dem {
        DemSource::Valley(v) => v.dem().with_source("synthetic valley"),
        DemSource::File(f) => read_like_dem(&f.path, Some(f), case_file, "scene.dem")?,
    };
    dem.require_metric().map_err(terrain_err)?;
    Ok(dem)
}

/// Reads a raster from the data root and gives it what the case does to the
/// DEM (reprojection, crop, resampling), so that a depth raster lands on the
/// DEM's grid too.
fn read_like_dem(
    path: &str,
    like: Option<&DemFile>,
    case_file: &Path,
    field: &str,
) -> Result<Dem, String> {
    let path = resolve_data_path(path, case_file)?;
    let mut raster =
        read_dem_in(&path, like.and_then(|f| f.reproject_epsg)).map_err(terrain_err)?;
    if let Some((xmin, ymin, xmax, ymax)) = like.and_then(|f| f.crop) {
        raster = raster
            .crop(Bounds {
                xmin,
                ymin,
                xmax,
                ymax,
            })
            .map_err(|e| format!("{field}: crop: {e}"))?;
    }
    if let Some(r) = like.and_then(|f| f.resample_m) {
        raster = raster
            .resample(r)
            .map_err(|e| format!("{field}: resample_m: {e}"))?;
    }
    Ok(raster)
}

fn dem_report(dem: &Dem) -> DemReport {
    let st = dem.stats();
    DemReport {
        source: dem
            .source
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
        cols: dem.cols(),
        rows: dem.rows(),
        cell_m: dem.cell_size(),
        crs: dem.crs().describe(),
        epsg: dem.crs().epsg,
        bounds: dem.bounds(),
        elevation_min_m: st.min,
        elevation_max_m: st.max,
        nodata_fraction: st.nodata_fraction,
    }
}

fn polyline(field: &str, pts: &[(f64, f64)]) -> Result<Polyline, String> {
    Polyline::new(pts.to_vec()).map_err(|e| format!("scene.{field}: {e}"))
}

pub fn build(case: &Case, t: &Terrain, case_file: &Path) -> Result<Built, String> {
    let started = Instant::now();
    let dem = load_dem(t, case_file)?;
    let dx = t.spacing_m;
    let dxb = t.boundary_spacing_m.unwrap_or(dx);
    let h = case.h_over_dx() * dx;
    let layers = t
        .boundary_layers
        .unwrap_or_else(|| setup::layers_for_support(2.0 * h, dxb));
    let edges = match t.edges {
        Edges::Wall(height) => EdgeMode::Wall { height },
        Edges::Open => EdgeMode::Open,
    };
    let opts = BoundaryOptions {
        spacing: dxb,
        layers,
        edges,
    };
    let (terrain, columns) = boundary_particles(&dem, &opts).map_err(|e| format!("scene: {e}"))?;
    // The fluid lattice shares the boundary's columns when the spacings agree.
    let fluid_columns = if dxb == dx {
        columns
    } else {
        dambreak_terrain::lattice::ColumnLattice::over(&dem, dx, 0)
    };

    let mut water = FluidFill {
        spacing: dx,
        ..Default::default()
    };
    let (mut res_vol, mut res_n, mut res_pvol) = (None, None, None);
    let (mut depth_vol, mut depth_n, mut depth_pvol) = (None, None, None);
    let mut reservoir_mask = None;
    let mut dam_x = None;
    if let Some(r) = &t.reservoir {
        let dam = polyline("reservoir.dam_line", &r.dam_line)?;
        let region = fill::reservoir_region(&dem, r.level_m, r.seed, &dam)
            .map_err(|e| format!("scene.reservoir: {e}"))?;
        let lattice = FillLattice {
            columns: fluid_columns,
        };
        let level = r.level_m;
        let f = fill::fill_particles(&dem, &region, &lattice, |_, _| Some(level));
        if f.is_empty() {
            return Err(format!(
                "scene.reservoir: no fluid particle fits: the reservoir ({:.3e} m^3) is shallower than about two spacings ({dx} m) everywhere; use a finer spacing_m",
                region.volume_m3
            ));
        }
        res_vol = Some(region.volume_m3);
        res_n = Some(f.len());
        res_pvol = Some(f.particle_volume_m3());
        dam_x = Some(r.dam_line.iter().map(|p| p.0).sum::<f64>() / r.dam_line.len() as f64);
        reservoir_mask = Some(region.mask);
        water.extend(f);
    }
    if let Some(d) = &t.initial_depth {
        let like = match &t.dem {
            DemSource::File(f) => Some(f),
            DemSource::Valley(_) => None,
        };
        let depth = read_like_dem(&d.path, like, case_file, "scene.initial_depth")?;
        let barrier = match &d.dam_line {
            Some(l) => Some(polyline("initial_depth.dam_line", l)?),
            None => None,
        };
        let region = fill::depth_region(&dem, &depth, d.min_depth_m, d.seed, barrier.as_ref())
            .map_err(|e| format!("scene.initial_depth: {e}"))?;
        let lattice = FillLattice {
            columns: fluid_columns,
        };
        let f = fill::fill_particles(&dem, &region, &lattice, |x, y| {
            Some(dem.elevation(x, y)? + depth.elevation(x, y)?)
        });
        depth_vol = Some(region.volume_m3);
        depth_n = Some(f.len());
        depth_pvol = Some(f.particle_volume_m3());
        water.extend(f);
    }
    let (mut sea_vol, mut sea_mode, mut sea_n, mut sea_area) = (None, None, None, None);
    let mut sink: Option<SeaSink> = None;
    let mut sea_cells = None;
    if let Some(sea) = &t.sea {
        let region =
            fill::sea_region(&dem, sea.level_m, sea.seed).map_err(|e| format!("scene.sea: {e}"))?;
        if let Some(m) = &reservoir_mask {
            if m.cells
                .iter()
                .zip(&region.mask.cells)
                .any(|(a, b)| *a && *b)
            {
                return Err(format!(
                    "scene.sea: the sea at {} m reaches into the reservoir: expected them apart (check the dam line and the levels)",
                    sea.level_m
                ));
            }
        }
        sea_vol = Some(region.volume_m3);
        sea_cells = Some(region.mask.cells.clone());
        match sea.mode {
            SeaMode::Particles => {
                let lattice = FillLattice {
                    columns: fluid_columns,
                };
                let level = sea.level_m;
                let f = fill::fill_particles(&dem, &region, &lattice, |_, _| Some(level));
                sea_mode = Some("particles");
                sea_n = Some(f.len());
                water.extend(f);
            }
            SeaMode::Sink => {
                let s = SeaSink::new(&dem, &region, sea.level_m, dx);
                sea_area = Some(s.area_m2());
                sea_mode = Some("sink");
                sink = Some(s);
            }
        }
    }
    if water.is_empty() {
        return Err("scene: no fluid particles were placed: the water is shallower than the spacing everywhere".into());
    }

    let frame = LocalFrame::at_corner_of(&dem);
    let offset = Vec3::from(frame.offset);
    let stats = dem.stats();
    let water_top = water
        .surface
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let drop_height = (water_top - stats.min).max(dx);
    // The deepest particle's own depth, which sets its hydrostatic pressure.
    let deepest_water = water
        .pos
        .iter()
        .zip(&water.surface)
        .map(|(p, top)| top - p.z)
        .fold(dx, f64::max);
    let params = scheme_params(case, dx, sound_speed(case, drop_height, deepest_water)?);
    let eos = params.eos;
    let g = params.gravity.norm();

    let mut fluid = FluidParticles::new(eos.rho0);
    for ((p, top), volume) in water.pos.iter().zip(&water.surface).zip(&water.volume) {
        let rho = setup::hydrostatic_density(&eos, g, top - p.z);
        fluid.push_with_volume(&[p - offset], *volume, |_| rho);
    }
    let mut boundary = BoundaryParticles::default();
    let mirrored =
        (terrain.pos.iter().enumerate()).map(|(i, p)| (p - offset, terrain.mirror_offset(i)));
    boundary.push_mirrored(mirrored, dxb * dxb * dxb, eos.rho0);

    // The domain: the boundary's columns (open edges: the DEM's extent, so
    // fluid that runs off leaves at once), from below the deepest particle to
    // headroom above the highest water or ground.
    let b = match edges {
        EdgeMode::Open => dem.bounds(),
        EdgeMode::Wall { .. } => columns.bounds(),
    };
    let zmin = terrain
        .pos
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    let ztop = terrain.pos.iter().map(|p| p.z).fold(water_top, f64::max);
    let margin = 2.0 * dxb;
    let headroom = t.headroom_m.unwrap_or(drop_height).max(2.0 * h);
    let domain = Domain {
        min: Vec3::new(b.xmin - margin, b.ymin - margin, zmin - margin) - offset,
        max: Vec3::new(b.xmax + margin, b.ymax + margin, ztop + headroom) - offset,
    };
    let solid: Arc<dyn Solid> = Arc::new(Ground {
        surface: SurfaceGrid::new(columns, &terrain),
        offset,
    });
    let report = TerrainReport {
        dem: dem_report(&dem),
        local_origin: frame.offset,
        boundary_spacing_m: dxb,
        boundary_layers: layers,
        edge_wall_columns: terrain.wall_columns,
        reservoir_volume_m3: res_vol,
        reservoir_particles: res_n,
        reservoir_particle_volume_m3: res_pvol,
        sea_volume_m3: sea_vol,
        sea_mode,
        sea_particles: sea_n,
        sea_area_m2: sea_area,
        initial_depth_volume_m3: depth_vol,
        initial_depth_particles: depth_n,
        ingest_s: started.elapsed().as_secs_f64(),
    };
    tracing::info!(
        fluid = fluid.len(),
        boundary = boundary.len(),
        ingest_s = report.ingest_s,
        "terrain scene built"
    );
    let front_origin_x = dam_x
        .map(|x| x - offset.x)
        .unwrap_or_else(|| fluid.pos.iter().map(|p| p.x).fold(f64::INFINITY, f64::min));
    Ok(Built {
        params,
        fluid,
        boundary,
        domain,
        solid,
        spacing: dx,
        drop_height,
        front_origin_x,
        sink: sink.map(|sea| Arc::new(SeaSinkInFrame { sea, offset }) as Arc<dyn Sink>),
        offset,
        terrain: Some(report),
        ground: Some(crate::scene::GroundInfo {
            dam_line: match (
                &t.reservoir,
                t.initial_depth.as_ref().and_then(|d| d.dam_line.as_ref()),
            ) {
                (Some(r), _) => Some(polyline("reservoir.dam_line", &r.dam_line)?),
                (None, Some(l)) => Some(polyline("initial_depth.dam_line", l)?),
                (None, None) => None,
            },
            upstream_point: t
                .reservoir
                .as_ref()
                .map(|r| r.seed)
                .or_else(|| t.initial_depth.as_ref().and_then(|d| d.seed)),
            sea_level: t.sea.as_ref().map(|s| s.level_m),
            sea_cells,
            flood_water_m3: res_pvol.unwrap_or(0.0) + depth_pvol.unwrap_or(0.0),
            dem,
        }),
    })
}
