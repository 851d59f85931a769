//! `dambreak terrain DEM`: the terrain crate on its own. Reads a DEM, builds
//! the boundary particles and writes them for ParaView (`.vtu`) or as CSV.

use dambreak_io::frames::{TerrainPoints, write_terrain_csv, write_terrain_vtu};
use dambreak_terrain::boundary::{BoundaryOptions, EdgeMode, boundary_particles};
use dambreak_terrain::{Bounds, read_dem_in};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct TerrainArgs {
    /// The DEM: GeoTIFF (.tif) or ESRI ASCII (.asc); any GDAL raster with the gdal feature.
    pub dem: PathBuf,
    /// Particle spacing [m]. Default: the DEM's cell size.
    #[arg(long)]
    pub spacing: Option<f64>,
    /// Layers of particles below the surface.
    #[arg(long, default_value_t = 3)]
    pub layers: usize,
    /// Keep only xmin,ymin,xmax,ymax (DEM coordinates, after any reprojection).
    #[arg(long, allow_hyphen_values = true)]
    pub crop: Option<String>,
    /// Resample (bilinear) to square cells of this size [m], after cropping.
    #[arg(long)]
    pub resample: Option<f64>,
    /// Reproject into this EPSG code (gdal feature; a geographic DEM goes to
    /// its UTM zone without it).
    #[arg(long, value_name = "EPSG")]
    pub t_srs: Option<u32>,
    /// Put a vertical wall this high [m] where the data ends (default: open edges).
    #[arg(long)]
    pub wall: Option<f64>,
    /// Write the particles: .vtu (ParaView) or .csv (x,y,z,nx,ny,nz,area).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `xmin,ymin,xmax,ymax` to a box, with a message that shows the value.
pub fn parse_crop(text: &str) -> Result<Bounds, String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("--crop {text}: expected four numbers xmin,ymin,xmax,ymax"))?;
    match v[..] {
        [xmin, ymin, xmax, ymax] if xmin < xmax && ymin < ymax => Ok(Bounds {
            xmin,
            ymin,
            xmax,
            ymax,
        }),
        _ => Err(format!(
            "--crop {text}: expected four numbers xmin,ymin,xmax,ymax with xmin < xmax and ymin < ymax"
        )),
    }
}

/// Runs the command; `Err` is a message for exit code 2 (bad input) or 1 (output).
pub fn run(a: &TerrainArgs) -> Result<(), (u8, String)> {
    let input = |m: String| (2u8, m);
    if let Some(out) = &a.out {
        out_format(out).map_err(input)?;
    }
    let started = Instant::now();
    let mut dem = read_dem_in(&a.dem, a.t_srs).map_err(|e| input(e.to_string()))?;
    if let Some(c) = &a.crop {
        dem = dem
            .crop(parse_crop(c).map_err(input)?)
            .map_err(|e| input(format!("{}: {e}", a.dem.display())))?;
    }
    if let Some(r) = a.resample {
        dem = dem
            .resample(r)
            .map_err(|e| input(format!("{}: --resample: {e}", a.dem.display())))?;
    }
    dem.require_metric().map_err(|e| input(e.to_string()))?;
    let read_s = started.elapsed().as_secs_f64();
    let spacing = a.spacing.unwrap_or(dem.cell_size().0);
    let edges = match a.wall {
        Some(height) => EdgeMode::Wall { height },
        None => EdgeMode::Open,
    };
    let opts = BoundaryOptions {
        spacing,
        layers: a.layers,
        edges,
    };
    let t = Instant::now();
    let (p, lattice) =
        boundary_particles(&dem, &opts).map_err(|e| input(format!("{}: {e}", a.dem.display())))?;
    let build_s = t.elapsed().as_secs_f64();
    let st = dem.stats();
    let b = dem.bounds();
    let (cx, cy) = dem.cell_size();
    println!("DEM          {}", a.dem.display());
    println!(
        "grid         {} x {} cells of {cx} x {cy} m",
        dem.cols(),
        dem.rows()
    );
    println!(
        "extent       x {} .. {}, y {} .. {}",
        b.xmin, b.xmax, b.ymin, b.ymax
    );
    println!("CRS          {}", dem.crs().describe());
    println!("elevation    {:.2} .. {:.2} m", st.min, st.max);
    println!("NoData       {:.2} % of cells", 100.0 * st.nodata_fraction);
    println!(
        "particles    {} at {spacing} m spacing, {} layers: {} surface columns, {} edge-wall columns{}",
        p.len(),
        a.layers,
        p.surface_columns,
        p.wall_columns,
        if p.capped_columns > 0 {
            format!(", {} columns steeper than 76 degrees", p.capped_columns)
        } else {
            String::new()
        }
    );
    println!("lattice      {} x {} columns", lattice.nx, lattice.ny);
    println!("time         read {read_s:.3} s, particles {build_s:.3} s");
    if let Some(out) = &a.out {
        write(out, &p).map_err(|e| (1u8, e))?;
        println!("written      {}", out.display());
    }
    Ok(())
}

fn write(out: &Path, p: &dambreak_terrain::boundary::TerrainParticles) -> Result<(), String> {
    let pts = TerrainPoints {
        pos: &p.pos,
        normal: &p.normal,
        area: &p.area,
        layer: &p.layer,
        wall: &p.wall,
    };
    if out_format(out)? {
        write_terrain_vtu(out, &pts).map_err(|e| e.to_string())
    } else {
        write_terrain_csv(out, &pts).map_err(|e| e.to_string())
    }
}

/// Whether `out` is `.vtu` (true) or `.csv` (false); anything else is refused.
fn out_format(out: &Path) -> Result<bool, String> {
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("vtu") => Ok(true),
        Some("csv") => Ok(false),
        _ => Err(format!(
            "--out {}: expected a .vtu (ParaView) or .csv file name",
            out.display()
        )),
    }
}
