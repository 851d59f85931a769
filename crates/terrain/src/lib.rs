//! # dambreak-terrain: digital elevation models to SPH particles
//!
//! Reads a DEM (GeoTIFF and ESRI ASCII grids in pure Rust; any GDAL raster
//! with the `gdal` feature), crops and resamples it, and turns it into what a
//! particle solver needs, without depending on one:
//!
//! - boundary particles on the terrain surface, with normals, areas and the
//!   layers below ([`boundary::boundary_particles`]);
//! - fluid particles at rest: a reservoir behind a dam line, the sea, or a
//!   prescribed depth raster ([`fill`]); or the sea as a sink ([`sink`]);
//! - the georeference, so results go back on the map ([`lattice::LocalFrame`]).
//!
//! ```
//! use dambreak_terrain::{boundary::*, fill::*, lattice::*, polyline::Polyline, synthetic};
//! let valley = synthetic::Valley::default();
//! let dem = valley.dem();
//! let opts = BoundaryOptions { spacing: 5.0, layers: 3, edges: EdgeMode::Wall { height: 10.0 } };
//! let (terrain, columns) = boundary_particles(&dem, &opts).unwrap();
//! let dam = Polyline::new(valley.dam_line()).unwrap();
//! let reservoir = reservoir_region(&dem, 50.0, (150.0, 0.0), &dam).unwrap();
//! let lattice = FillLattice { columns };
//! let water = fill_particles(&dem, &reservoir, &lattice, |_, _| Some(50.0));
//! assert!(terrain.len() > 1000 && water.len() > 100);
//! assert!(reservoir.volume_m3 > water.particle_volume_m3());
//! ```

pub mod ascii_grid;
pub mod boundary;
pub mod dem;
mod error;
pub mod fill;
pub mod flow_path;
#[cfg(feature = "gdal")]
pub mod gdal_raster;
pub mod geotiff;
pub mod lattice;
pub mod polyline;
pub mod sink;
pub mod synthetic;
#[cfg(test)]
mod test_support;

pub use dem::{Bounds, Crs, CrsKind, Dem, DemStats, GeoTransform};
pub use error::TerrainError;

use std::path::Path;

/// Reads a DEM by its extension: `.tif`/`.tiff` (GeoTIFF) or `.asc` (ESRI
/// ASCII grid). With the `gdal` feature every file goes to GDAL, and a
/// geographic DEM is reprojected to the UTM zone of its centre.
pub fn read_dem(path: &Path) -> Result<Dem, TerrainError> {
    read_dem_in(path, None)
}

/// As [`read_dem`], reprojected into `target_epsg` when given (needs the
/// `gdal` feature; without it a target is refused with that reason).
pub fn read_dem_in(path: &Path, target_epsg: Option<u32>) -> Result<Dem, TerrainError> {
    if !path.exists() {
        return Err(TerrainError::Io {
            file: path.into(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        });
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    #[cfg(feature = "gdal")]
    {
        let _ = ext;
        let how = match target_epsg {
            Some(code) => gdal_raster::Reprojection::ToEpsg(code),
            None => gdal_raster::Reprojection::Auto,
        };
        gdal_raster::read(path, how)
    }
    #[cfg(not(feature = "gdal"))]
    {
        if let Some(code) = target_epsg {
            return Err(TerrainError::Unsupported {
                file: path.into(),
                message: format!(
                    "reprojection to EPSG:{code} needs GDAL: build with `--features gdal`, or reproject first with `gdalwarp -t_srs EPSG:{code}`"
                ),
            });
        }
        match ext.as_str() {
            "tif" | "tiff" | "gtiff" => geotiff::read(path),
            "asc" => ascii_grid::read(path),
            _ => Err(TerrainError::Unsupported {
                file: path.into(),
                message: format!(
                    "`.{ext}` is not a format this build reads: expected a GeoTIFF (.tif) or an ESRI ASCII grid (.asc); build with `--features gdal` for every raster format GDAL reads"
                ),
            }),
        }
    }
}
