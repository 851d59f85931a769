//! What the unit tests share: the data bundle and a one-line DEM description.

use crate::dem::Dem;
use std::path::{Path, PathBuf};

/// The data bundle: `$DAMBREAK_DATA`, else `../shared/data` beside the
/// workspace. `None` (with a SKIPPED line) when it is absent.
pub(crate) fn data_bundle(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("DAMBREAK_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../..")
                .join("../shared/data")
        });
    if dir.is_dir() {
        Some(dir)
    } else {
        println!(
            "SKIPPED: {test}: data bundle not found at {} (set DAMBREAK_DATA)",
            dir.display()
        );
        None
    }
}

/// Prints what a test read: grid, origin, cell, CRS, elevation range, NoData.
pub(crate) fn describe(p: &Path, d: &Dem) {
    let t = d.transform();
    let s = d.stats();
    println!(
        "{}: {} x {}, origin ({}, {}), cell ({}, {}), CRS {}, z {:.2}..{:.2}, NoData {:.2}%",
        p.display(),
        d.cols(),
        d.rows(),
        t.origin_x,
        t.origin_y,
        t.cell_x,
        t.cell_y,
        d.crs().describe(),
        s.min,
        s.max,
        100.0 * s.nodata_fraction
    );
}
