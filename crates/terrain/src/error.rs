//! Typed errors of the terrain crate. Every message names the file or the
//! value at fault and what was expected.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum TerrainError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{file}: not a readable {format}: {message}")]
    Format {
        file: PathBuf,
        format: &'static str,
        message: String,
    },
    #[error("{file}: {message}")]
    Unsupported { file: PathBuf, message: String },
    #[error(
        "{file}: the DEM is in degrees ({crs}); SPH needs metres. Reproject it first, for example `gdalwarp -t_srs EPSG:326NN in.tif out.tif` (UTM zone NN), or build with the `gdal` feature, which reprojects it"
    )]
    Geographic { file: PathBuf, crs: String },
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
}

impl TerrainError {
    pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        Self::Invalid {
            what: what.into(),
            message: message.into(),
        }
    }
}
