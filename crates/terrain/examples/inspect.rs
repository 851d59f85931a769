//! Loads a DEM and prints what the terrain crate builds from it.
//!
//! ```text
//! cargo run --release -p dambreak-terrain --example inspect -- DEM [SPACING]
//!     [--reservoir LEVEL SEED_X SEED_Y X1 Y1 X2 Y2 ...] [--depth RASTER]
//! ```
//! With `--reservoir`, fills the reservoir behind the dam line X1 Y1 X2 Y2 ...
//! and prints its volume; with `--depth`, the volume a depth raster holds and
//! its deepest cell.

use dambreak_terrain::boundary::{BoundaryOptions, EdgeMode, boundary_particles};
use dambreak_terrain::fill::{FillLattice, fill_particles, reservoir_region};
use dambreak_terrain::{polyline::Polyline, read_dem};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

fn number(args: &[String], i: usize) -> Result<f64, String> {
    let a = args.get(i).ok_or("missing a number after --reservoir")?;
    a.parse().map_err(|_| format!("`{a}` is not a number"))
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else {
        return Err("usage: inspect DEM [SPACING] [--reservoir LEVEL SX SY X1 Y1 X2 Y2 ...] [--depth RASTER]".into());
    };
    let t = Instant::now();
    let dem = read_dem(&PathBuf::from(path)).map_err(|e| e.to_string())?;
    let read_s = t.elapsed().as_secs_f64();
    let st = dem.stats();
    let b = dem.bounds();
    println!(
        "{path}: {} x {} cells of {:?} m, read in {read_s:.3} s",
        dem.cols(),
        dem.rows(),
        dem.cell_size()
    );
    println!(
        "  extent x {}..{}, y {}..{}; CRS {}",
        b.xmin,
        b.xmax,
        b.ymin,
        b.ymax,
        dem.crs().describe()
    );
    println!(
        "  elevation {:.2}..{:.2} m, NoData {:.1} %",
        st.min,
        st.max,
        100.0 * st.nodata_fraction
    );
    dem.require_metric().map_err(|e| e.to_string())?;

    let spacing = match args.get(1) {
        Some(s) if !s.starts_with("--") => s
            .parse()
            .map_err(|_| format!("spacing `{s}` is not a number"))?,
        _ => dem.cell_size().0,
    };
    let t = Instant::now();
    let opts = BoundaryOptions {
        spacing,
        layers: 3,
        edges: EdgeMode::Wall { height: 20.0 },
    };
    let (p, lattice) = boundary_particles(&dem, &opts).map_err(|e| e.to_string())?;
    println!(
        "  boundary: {} particles at {spacing} m ({} surface + {} wall columns) in {:.3} s",
        p.len(),
        p.surface_columns,
        p.wall_columns,
        t.elapsed().as_secs_f64()
    );

    if let Some(i) = args.iter().position(|a| a == "--reservoir") {
        let level = number(&args, i + 1)?;
        let seed = (number(&args, i + 2)?, number(&args, i + 3)?);
        let mut line = Vec::new();
        let mut k = i + 4;
        while k + 1 < args.len() && !args[k].starts_with("--") {
            line.push((number(&args, k)?, number(&args, k + 1)?));
            k += 2;
        }
        let dam = Polyline::new(line).map_err(|e| e.to_string())?;
        let t = Instant::now();
        let region = reservoir_region(&dem, level, seed, &dam).map_err(|e| e.to_string())?;
        let fill = fill_particles(&dem, &region, &FillLattice { columns: lattice }, |_, _| {
            Some(level)
        });
        println!(
            "  reservoir to {level} m: {:.4e} m^3 on the grid ({} cells); {} particles standing for {:.4e} m^3; {:.3} s",
            region.volume_m3,
            region.mask.count(),
            fill.len(),
            fill.particle_volume_m3(),
            t.elapsed().as_secs_f64()
        );
    }
    if let Some(i) = args.iter().position(|a| a == "--depth") {
        let d = read_dem(&PathBuf::from(
            args.get(i + 1).ok_or("missing a raster after --depth")?,
        ))
        .map_err(|e| e.to_string())?;
        let (mut vol, mut deepest) = (0.0, (0.0, 0, 0));
        for r in 0..d.rows() {
            for c in 0..d.cols() {
                if let Some(v) = d.get(c, r) {
                    vol += v.max(0.0);
                    if v > deepest.0 {
                        deepest = (v, c, r);
                    }
                }
            }
        }
        let (x, y) = d.centre(deepest.1, deepest.2);
        println!(
            "  depth raster: {:.4e} m^3 of water; deepest {:.2} m at ({x}, {y})",
            vol * d.cell_area(),
            deepest.0
        );
    }
    Ok(())
}
