//! Shared by the DEM targets: the readers take a path, so each input goes to
//! a file in memory (/dev/shm where there is one) with the format's extension.

use std::path::{Path, PathBuf};

/// Reads `data` as a DEM file with extension `ext`, as `dambreak terrain` does.
pub fn read_as(ext: &str, data: &[u8]) {
    let dir = if Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let path = dir.join(format!("dambreak-fuzz-{}.{ext}", std::process::id()));
    std::fs::write(&path, data).expect("the fuzz input file is writable");
    if let Ok(dem) = dambreak_terrain::read_dem(&path) {
        let _ = (dem.bounds(), dem.cell_size(), dem.crs().describe());
    }
}
