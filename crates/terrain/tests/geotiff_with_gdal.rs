//! Our pure-Rust GeoTIFF writer checked by GDAL itself (as QGIS reads it):
//! the georeference, the CRS and NoData of a written file must come back.
#![cfg(feature = "gdal")]

use dambreak_terrain::gdal_raster::{Reprojection, read as gdal_read};
use dambreak_terrain::geotiff::{SampleType, write};
use dambreak_terrain::{Crs, synthetic};

#[test]
fn gdal_reads_our_geotiffs_in_place() {
    let dir = tempfile::tempdir().unwrap();
    let plane = synthetic::from_fn_at(40, 30, 30.0, (390000.0, 3795000.0), |x, y| {
        600.0 + 0.01 * (x - 390000.0) - 0.02 * (y - 3795000.0)
    });
    let mut dem = synthetic::with_nodata(&plane, |c, r| c < 3 && r < 2);
    dem.set_crs(Crs::from_epsg(32611));
    for sample in [SampleType::F32, SampleType::F64] {
        let path = dir.path().join(format!("plane_{sample:?}.tif"));
        write(&path, &dem, sample).unwrap();
        let back = gdal_read(&path, Reprojection::Off).unwrap();
        assert_eq!((back.cols(), back.rows()), (40, 30));
        assert_eq!(back.transform(), dem.transform(), "{sample:?}");
        assert_eq!(back.crs().epsg, Some(32611), "{:?}", back.crs());
        for r in 0..30 {
            for c in 0..40 {
                match (dem.get(c, r), back.get(c, r)) {
                    (Some(a), Some(b)) => assert!((a - b).abs() < 1e-3, "{a} {b}"),
                    (None, None) => {}
                    other => panic!("cell ({c}, {r}): {other:?}"),
                }
            }
        }
    }
}
