//! Any raster GDAL reads (GeoTIFF, USGS ASCII DEM, DTED, SRTM `.hgt`, VRT,
//! ESRI ASCII grid, ...), with reprojection of geographic DEMs into metres.
//!
//! Band 1 is the elevation. NoData (and cells masked out by a mask or alpha
//! band) become NaN. A raster in longitude/latitude is warped, bilinearly, to
//! the UTM zone of its centre unless told otherwise, since SPH needs metres.

use crate::dem::{Crs, CrsKind, Dem, GeoTransform, MAX_CELLS};
use crate::error::TerrainError;
use gdal::errors::GdalError;
use gdal::raster::{Buffer, GdalDataType};
use gdal::spatial_ref::{AxisMappingStrategy, CoordTransform, SpatialRef};
use gdal::{Dataset, DatasetOptions, DriverManager, GdalOpenFlags};
use std::path::Path;

/// The `format` named in [`TerrainError::Format`].
const FORMAT: &str = "raster (GDAL)";

/// Points sampled along each edge of the source extent when the target grid
/// is computed: a projected edge is curved, its corners alone can miss it.
const EDGE_SAMPLES: usize = 32;

/// Metres per degree of longitude at the equator and of latitude (mean), for
/// the pixel size of a geographic raster.
const M_PER_DEG_LON: f64 = 111_320.0;
const M_PER_DEG_LAT: f64 = 110_574.0;

/// Whether [`read`] warps the raster into another CRS.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Reprojection {
    /// Only a geographic raster, into the WGS 84 UTM zone of its centre
    /// (EPSG 326zz north of the equator, 327zz south).
    #[default]
    Auto,
    /// Into this EPSG CRS unless the raster is already in it.
    ToEpsg(u32),
    /// Never; a geographic raster comes back in degrees (and
    /// [`Dem::require_metric`] refuses it).
    Off,
}

/// Reads band 1 of any raster GDAL opens, reprojected as `reprojection` says.
pub fn read(path: &Path, reprojection: Reprojection) -> Result<Dem, TerrainError> {
    // GDAL reports a missing file as "not recognized"; the OS says why. GDAL's
    // virtual file systems (/vsizip/, /vsicurl/, ...) have no local file to check.
    if !path.to_string_lossy().starts_with("/vsi") {
        std::fs::metadata(path).map_err(|source| TerrainError::Io {
            file: path.to_path_buf(),
            source,
        })?;
    }
    let ds = Dataset::open_ex(
        path,
        DatasetOptions {
            // Raster drivers only: a text file must not open as a CSV layer.
            open_flags: GdalOpenFlags::GDAL_OF_RASTER
                | GdalOpenFlags::GDAL_OF_READONLY
                | GdalOpenFlags::GDAL_OF_VERBOSE_ERROR,
            ..Default::default()
        },
    )
    .map_err(|e| format_error(path, "GDAL cannot open it", &e))?;
    let driver = ds.driver().short_name();
    let (dem, srs) = read_dataset(&ds, path)?;
    tracing::info!(
        file = %path.display(),
        driver = %driver,
        crs = %dem.crs().describe(),
        cols = dem.cols(),
        rows = dem.rows(),
        cell_x = dem.cell_size().0,
        cell_y = dem.cell_size().1,
        "read raster with GDAL"
    );
    let target = match reprojection {
        Reprojection::Off => None,
        Reprojection::Auto if dem.crs().kind == CrsKind::Geographic => {
            let b = dem.bounds();
            // Geographic units are degrees in practice; scale in case they are not.
            let deg = degrees_per_unit(srs.as_ref());
            Some(utm_epsg(
                0.5 * (b.xmin + b.xmax) * deg,
                0.5 * (b.ymin + b.ymax) * deg,
            ))
        }
        Reprojection::Auto => None,
        Reprojection::ToEpsg(code) => {
            if dem.crs().epsg == Some(code) {
                None
            } else {
                let Some(src) = srs.as_ref() else {
                    return Err(TerrainError::Unsupported {
                        file: path.to_path_buf(),
                        message: format!(
                            "the raster states no CRS, so it cannot be reprojected to EPSG:{code}; assign its CRS first, e.g. `gdal_edit.py -a_srs EPSG:NNNN file`"
                        ),
                    });
                };
                // Same CRS without an EPSG code on the file (WKT only): nothing to do.
                let same = target_srs(code)?.eq(src);
                (!same).then_some(code)
            }
        }
    };
    let dem = match (target, srs) {
        (Some(code), Some(src)) => reproject(&dem, &src, code, path)?,
        _ => dem,
    };
    Ok(dem.with_source(path))
}

/// The elevation grid and CRS of band 1, NoData as NaN, without reprojection.
fn read_dataset(ds: &Dataset, path: &Path) -> Result<(Dem, Option<SpatialRef>), TerrainError> {
    if ds.raster_count() == 0 {
        return Err(format_error_msg(path, "it holds no raster band"));
    }
    let (cols, rows) = ds.raster_size();
    let gt = ds.geo_transform().map_err(|_| TerrainError::Unsupported {
        file: path.to_path_buf(),
        message: "no georeference (geotransform): the pixel size in metres is unknown; add one, e.g. `gdal_translate -a_ullr ulx uly lrx lry -a_srs EPSG:NNNN in out.tif`".into(),
    })?;
    // gt = [x0, pixel width, row rotation, y0, column rotation, pixel height].
    if gt[2] != 0.0 || gt[4] != 0.0 {
        return Err(TerrainError::Unsupported {
            file: path.to_path_buf(),
            message: format!(
                "rotated or sheared grid (geotransform rotation terms {} and {}): make it north-up first, e.g. `gdalwarp in.tif out.tif`",
                gt[2], gt[4]
            ),
        });
    }
    let band = ds
        .rasterband(1)
        .map_err(|e| format_error(path, "band 1", &e))?;
    let (_, mut z) = band
        .read_band_as::<f64>()
        .map_err(|e| format_error(path, "reading band 1", &e))?
        .into_shape_and_vec();

    if let Some(nodata) = band.no_data_value() {
        // A Float32 NoData written as decimal text may differ from the stored
        // float once widened to f64; compare at the band's own precision.
        let single = band.band_type() == GdalDataType::Float32;
        let nodata32 = nodata as f32;
        for v in z.iter_mut() {
            if *v == nodata || (single && (*v as f32) == nodata32) {
                *v = f64::NAN;
            }
        }
    }
    // A mask or alpha band (not one derived from NoData, done above) also
    // marks cells without data.
    let flags = band
        .mask_flags()
        .map_err(|e| format_error(path, "mask of band 1", &e))?;
    if !flags.is_all_valid() && !flags.is_nodata() {
        let mask = band
            .open_mask_band()
            .and_then(|m| m.read_band_as::<u8>())
            .map_err(|e| format_error(path, "reading the mask of band 1", &e))?;
        for (v, &m) in z.iter_mut().zip(mask.data()) {
            if m == 0 {
                *v = f64::NAN;
            }
        }
    }
    // Some DEMs store scaled integers (e.g. decimetres); GDAL leaves the
    // scaling to the reader.
    let scale = band.scale().unwrap_or(1.0);
    let offset = band.offset().unwrap_or(0.0);
    if scale != 1.0 || offset != 0.0 {
        for v in z.iter_mut() {
            *v = *v * scale + offset;
        }
    }

    let mut transform = GeoTransform {
        origin_x: gt[0],
        origin_y: gt[3],
        cell_x: gt[1],
        cell_y: gt[5],
    };
    // Columns running east to west: mirror them, Dem wants x to grow with the column.
    if transform.cell_x < 0.0 && cols > 0 {
        for row in z.chunks_mut(cols) {
            row.reverse();
        }
        transform.origin_x += cols as f64 * transform.cell_x;
        transform.cell_x = -transform.cell_x;
    }

    let srs = ds.spatial_ref().ok();
    let crs = srs.as_ref().map(crs_of).unwrap_or_else(Crs::unknown);
    let dem = Dem::new(cols, rows, z, transform, crs).map_err(|e| name_file(e, path))?;
    Ok((dem, srs))
}

/// The CRS as [`Dem`] records it.
fn crs_of(srs: &SpatialRef) -> Crs {
    let kind = if srs.is_projected() {
        CrsKind::Projected
    } else if srs.is_geographic() {
        CrsKind::Geographic
    } else {
        CrsKind::Unknown
    };
    Crs {
        kind,
        epsg: epsg_of(srs),
        wkt: srs.to_wkt().ok(),
        name: srs.name().ok(),
    }
}

/// The EPSG code of the CRS itself (not of its base CRS); when the file gives
/// WKT without an authority, GDAL's identification of well-known systems.
fn epsg_of(srs: &SpatialRef) -> Option<u32> {
    let stated = |s: &SpatialRef| -> Option<u32> {
        if s.auth_name().ok()?.eq_ignore_ascii_case("EPSG") {
            u32::try_from(s.auth_code().ok()?).ok()
        } else {
            None
        }
    };
    stated(srs).or_else(|| {
        let mut guess = srs.clone();
        guess.auto_identify_epsg().ok()?;
        stated(&guess)
    })
}

/// WGS 84 / UTM zone of a point: zone = floor((lon + 180) / 6) + 1.
fn utm_epsg(lon: f64, lat: f64) -> u32 {
    // Longitudes in 0..360 are folded into -180..180 first.
    let lon = (lon + 180.0).rem_euclid(360.0) - 180.0;
    let zone = (((lon + 180.0) / 6.0).floor() as i64 + 1).clamp(1, 60) as u32;
    if lat >= 0.0 {
        32600 + zone
    } else {
        32700 + zone
    }
}

/// The target CRS, refused when it is not in metres-like map units.
fn target_srs(code: u32) -> Result<SpatialRef, TerrainError> {
    let what = || format!("reprojection target EPSG:{code}");
    let srs = SpatialRef::from_epsg(code).map_err(|e| {
        TerrainError::invalid(
            what(),
            format!("unknown to GDAL/PROJ: {}", gdal_message(&e)),
        )
    })?;
    if srs.is_geographic() || !srs.is_projected() {
        return Err(TerrainError::invalid(
            what(),
            "not a projected CRS: SPH needs metres; choose a projected one such as the UTM zone (EPSG:326NN / 327NN)",
        ));
    }
    Ok(srs)
}

/// Degrees per angular unit of a geographic CRS (1 for degrees).
fn degrees_per_unit(srs: Option<&SpatialRef>) -> f64 {
    let d = srs.map_or(1.0, |s| s.angular_units().to_degrees());
    if d.is_finite() && d > 0.0 { d } else { 1.0 }
}

/// The source pixel size in metres at the raster centre: the smaller of the
/// two directions, so that the warp loses no resolution.
fn source_pixel_metres(dem: &Dem, srs: &SpatialRef) -> f64 {
    let (cx, cy) = dem.cell_size();
    if dem.crs().kind == CrsKind::Geographic {
        let deg = degrees_per_unit(Some(srs));
        let b = dem.bounds();
        let lat = (0.5 * (b.ymin + b.ymax) * deg).to_radians();
        (cx * deg * M_PER_DEG_LON * lat.cos()).min(cy * deg * M_PER_DEG_LAT)
    } else {
        let m = srs.linear_units();
        cx.min(cy) * if m.is_finite() && m > 0.0 { m } else { 1.0 }
    }
}

/// Rounds down to three significant digits (25.55 -> 25.5, 0.8334 -> 0.833,
/// 926.6 -> 926): a tidy pixel size, never coarser than the source.
fn round_cell(size: f64) -> f64 {
    let e = size.log10().floor() as i32 - 2;
    // Divide by an exact power of ten where possible, to land on the decimal.
    if e >= 0 {
        let step = 10f64.powi(e);
        (size / step + 1e-9).floor() * step
    } else {
        let inv = 10f64.powi(-e);
        (size * inv + 1e-9).floor() / inv
    }
}

/// Warps `dem` (CRS `src`) into EPSG `code` on a north-up grid of square cells.
fn reproject(dem: &Dem, src: &SpatialRef, code: u32, path: &Path) -> Result<Dem, TerrainError> {
    let unsupported = |what: &str, e: &GdalError| TerrainError::Unsupported {
        file: path.to_path_buf(),
        message: format!(
            "reprojecting to EPSG:{code}: {what}: {}; reproject it beforehand with `gdalwarp -t_srs EPSG:{code} -r bilinear in out.tif`",
            gdal_message(e)
        ),
    };
    // With GDAL 3 EPSG:4326 is latitude first unless told otherwise; rasters
    // and this code use x = longitude.
    let mut src = src.clone();
    src.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
    let mut dst = target_srs(code)?;
    dst.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
    let ct = CoordTransform::new(&src, &dst).map_err(|e| unsupported("no transformation", &e))?;

    // Outline of the source extent, corners included.
    let b = dem.bounds();
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for i in 0..=EDGE_SAMPLES {
        let t = i as f64 / EDGE_SAMPLES as f64;
        let x = b.xmin + t * b.width();
        let y = b.ymin + t * b.height();
        xs.extend([x, x, b.xmin, b.xmax]);
        ys.extend([b.ymin, b.ymax, y, y]);
    }
    ct.transform_coords(&mut xs, &mut ys, &mut [])
        .map_err(|e| unsupported("the extent does not transform (crop the raster first?)", &e))?;
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (&x, &y) in xs.iter().zip(&ys) {
        if x.is_finite() && y.is_finite() {
            xmin = xmin.min(x);
            xmax = xmax.max(x);
            ymin = ymin.min(y);
            ymax = ymax.max(y);
        }
    }

    // Pixel size in the target's units (metres for UTM).
    let dst_unit = dst.linear_units();
    let dst_unit = if dst_unit.is_finite() && dst_unit > 0.0 {
        dst_unit
    } else {
        1.0
    };
    let cell = round_cell(source_pixel_metres(dem, &src) / dst_unit);
    if !(xmin < xmax && ymin < ymax && cell.is_finite() && cell > 0.0) {
        return Err(TerrainError::Unsupported {
            file: path.to_path_buf(),
            message: format!(
                "reprojecting to EPSG:{code}: the extent maps to {xmin},{ymin},{xmax},{ymax} with {cell} cells; reproject it with `gdalwarp -t_srs EPSG:{code}`"
            ),
        });
    }
    // Snap the grid to multiples of the cell size: tidy coordinates, and
    // rasters of the same area reprojected separately line up.
    let (x0, y1) = ((xmin / cell).floor() * cell, (ymax / cell).ceil() * cell);
    let cols = ((xmax - x0) / cell - 1e-9).ceil().max(2.0) as usize;
    let rows = ((y1 - ymin) / cell - 1e-9).ceil().max(2.0) as usize;
    if cols.checked_mul(rows).is_none_or(|n| n > MAX_CELLS) {
        return Err(TerrainError::invalid(
            path.display().to_string(),
            format!(
                "reprojected to EPSG:{code} with {cell} cells it would be {cols} x {rows} cells, more than the {MAX_CELLS} accepted: crop it first"
            ),
        ));
    }
    tracing::info!(
        file = %path.display(),
        from = %dem.crs().describe(),
        to = code,
        cols,
        rows,
        cell,
        "reprojecting (bilinear)"
    );

    let mem =
        DriverManager::get_driver_by_name("MEM").map_err(|e| unsupported("MEM driver", &e))?;
    // The source goes through memory too, so that NoData, masks and scaling
    // (already applied) reach the warper as NaN.
    let src_ds = mem_dataset(
        &mem,
        dem.cols(),
        dem.rows(),
        dem.transform(),
        &src,
        Some(dem.values()),
    )
    .map_err(|e| unsupported("copying the source", &e))?;
    let out_t = GeoTransform {
        origin_x: x0,
        origin_y: y1,
        cell_x: cell,
        cell_y: -cell,
    };
    let dst_ds = mem_dataset(&mem, cols, rows, out_t, &dst, None)
        .map_err(|e| unsupported("creating the target grid", &e))?;
    // GDALReprojectImage takes the NoData (NaN) of both bands, so cells without
    // valid source neighbours stay NaN.
    gdal::raster::reproject(&src_ds, &dst_ds).map_err(|e| unsupported("warping", &e))?;
    let (_, z) = dst_ds
        .rasterband(1)
        .and_then(|b| b.read_band_as::<f64>())
        .map_err(|e| unsupported("reading the result", &e))?
        .into_shape_and_vec();
    Dem::new(cols, rows, z, out_t, crs_of(&dst)).map_err(|e| name_file(e, path))
}

/// A one-band Float64 MEM dataset with NoData NaN, filled with `values` or NaN.
fn mem_dataset(
    mem: &gdal::Driver,
    cols: usize,
    rows: usize,
    t: GeoTransform,
    srs: &SpatialRef,
    values: Option<&[f64]>,
) -> Result<Dataset, GdalError> {
    let mut ds = mem.create_with_band_type::<f64, _>("", cols, rows, 1)?;
    ds.set_geo_transform(&[t.origin_x, t.cell_x, 0.0, t.origin_y, 0.0, t.cell_y])?;
    ds.set_spatial_ref(srs)?;
    {
        let mut band = ds.rasterband(1)?;
        band.set_no_data_value(Some(f64::NAN))?;
        match values {
            Some(v) => band.write(
                (0, 0),
                (cols, rows),
                &mut Buffer::new((cols, rows), v.to_vec()),
            )?,
            None => band.fill(f64::NAN, None)?,
        }
    }
    Ok(ds)
}

/// GDAL's own message, without the Rust wrapper's decoration.
fn gdal_message(e: &GdalError) -> String {
    match e {
        GdalError::CplError { msg, .. } | GdalError::NullPointer { msg, .. }
            if !msg.trim().is_empty() =>
        {
            msg.trim().to_string()
        }
        other => other.to_string(),
    }
}

fn format_error(path: &Path, what: &str, e: &GdalError) -> TerrainError {
    format_error_msg(path, &format!("{what}: {}", gdal_message(e)))
}

fn format_error_msg(path: &Path, message: &str) -> TerrainError {
    TerrainError::Format {
        file: path.to_path_buf(),
        format: FORMAT,
        message: message.to_string(),
    }
}

/// `Dem::new` names the "DEM"; name the file instead.
fn name_file(e: TerrainError, path: &Path) -> TerrainError {
    match e {
        TerrainError::Invalid { message, .. } => TerrainError::Invalid {
            what: path.display().to_string(),
            message,
        },
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::Bounds;
    use crate::test_support::data_bundle as bundle;

    /// `Dem`'s `==` fails on NaN (NoData); this treats NaN as equal to NaN.
    fn assert_same(a: &Dem, b: &Dem) {
        assert_eq!((a.cols(), a.rows()), (b.cols(), b.rows()));
        assert_eq!(a.transform(), b.transform());
        assert_eq!(a.crs(), b.crs());
        assert_eq!(a.source, b.source);
        let same = |(x, y): (&f64, &f64)| x == y || (x.is_nan() && y.is_nan());
        assert!(a.values().iter().zip(b.values()).all(same), "values differ");
    }

    #[test]
    fn gdal_raster_reads_bigtujunga_geotiff() {
        let Some(data) = bundle("gdal_raster_reads_bigtujunga_geotiff") else {
            return;
        };
        let path = data.join("dem/bigtujunga/bigtujunga.tif");
        let dem = read(&path, Reprojection::Auto).unwrap();
        assert_eq!((dem.cols(), dem.rows()), (1197, 643));
        let (cx, cy) = dem.cell_size();
        assert!(
            (cx - 30.0).abs() < 0.01 && (cy - 30.0).abs() < 0.01,
            "{cx} {cy}"
        );
        assert!(dem.transform().cell_y < 0.0, "north-up");
        assert_eq!(dem.crs().epsg, Some(32611));
        assert_eq!(dem.crs().kind, CrsKind::Projected);
        assert!(dem.crs().wkt.is_some() && dem.crs().name.is_some());
        assert_eq!(dem.source.as_deref(), Some(path.as_path()));
        // The file's NoData is 32767; it must be NaN, never an elevation.
        let ds = Dataset::open(&path).unwrap();
        assert_eq!(ds.rasterband(1).unwrap().no_data_value(), Some(32767.0));
        assert!(dem.values().iter().all(|&v| v != 32767.0));
        let s = dem.stats();
        assert!(
            (s.min - 315.0).abs() < 1.0 && (s.max - 2295.0).abs() < 1.0,
            "{s:?}"
        );
        assert!(dem.require_metric().is_ok());
        // Already UTM 11N: neither Auto nor ToEpsg(32611) changes anything.
        assert_same(&read(&path, Reprojection::ToEpsg(32611)).unwrap(), &dem);
        assert_same(&read(&path, Reprojection::Off).unwrap(), &dem);
    }

    #[test]
    fn gdal_raster_reads_malpasset_and_its_ascii_twin() {
        let Some(data) = bundle("gdal_raster_reads_malpasset_and_its_ascii_twin") else {
            return;
        };
        let tif = read(
            &data.join("dem/malpasset/malpasset_bottom_20m.tif"),
            Reprojection::Auto,
        )
        .unwrap();
        assert_eq!((tif.cols(), tif.rows()), (863, 461));
        let t = tif.transform();
        assert!(
            (t.origin_x - 520.0).abs() < 1e-6 && (t.origin_y - 6860.0).abs() < 1e-6,
            "{t:?}"
        );
        assert!(
            (t.cell_x - 20.0).abs() < 1e-9 && (t.cell_y + 20.0).abs() < 1e-9,
            "{t:?}"
        );
        let asc = read(
            &data.join("dem/malpasset/malpasset_bottom_20m.asc"),
            Reprojection::Auto,
        )
        .unwrap();
        assert_eq!((asc.cols(), asc.rows()), (863, 461));
        assert_eq!(asc.transform(), t);
        let mut compared = 0;
        for (c, r) in [
            (0, 0),
            (100, 50),
            (431, 230),
            (700, 400),
            (862, 460),
            (300, 300),
        ] {
            match (tif.get(c, r), asc.get(c, r)) {
                (Some(a), Some(b)) => {
                    assert!((a - b).abs() < 1e-3, "cell {c},{r}: {a} vs {b}");
                    compared += 1;
                }
                (None, None) => {}
                other => panic!("cell {c},{r}: NoData in one file only: {other:?}"),
            }
        }
        assert!(compared >= 3, "only {compared} valid cells compared");
        let (st, sa) = (tif.stats(), asc.stats());
        assert_eq!(st.valid_cells, sa.valid_cells);
        assert!((st.min - sa.min).abs() < 1e-3 && (st.max - sa.max).abs() < 1e-3);
    }

    /// Known smooth terrain: a plane in longitude/latitude, metres.
    fn plane(lon: f64, lat: f64) -> f64 {
        500.0 + 30_000.0 * (lon + 118.2) - 20_000.0 * (lat - 34.3)
    }

    const ARCSEC: f64 = 1.0 / 3600.0;

    /// A 60 x 40 GeoTIFF in EPSG:4326 centred on (-118.2, 34.3), 1" cells,
    /// with NoData (-9999) in its 5 x 5 north-west corner.
    fn geographic_tiff(path: &Path) -> gdal::GeoTransform {
        let (cols, rows) = (60, 40);
        let gt = [
            -118.2 - 30.0 * ARCSEC,
            ARCSEC,
            0.0,
            34.3 + 20.0 * ARCSEC,
            0.0,
            -ARCSEC,
        ];
        let mut z = Vec::with_capacity(cols * rows);
        for r in 0..rows {
            for c in 0..cols {
                let lon = gt[0] + (c as f64 + 0.5) * gt[1];
                let lat = gt[3] + (r as f64 + 0.5) * gt[5];
                z.push(if c < 5 && r < 5 {
                    -9999.0
                } else {
                    plane(lon, lat)
                });
            }
        }
        write_tiff(path, cols, rows, gt, 4326, Some(-9999.0), z);
        gt
    }

    fn write_tiff<T: gdal::raster::GdalType + Copy>(
        path: &Path,
        cols: usize,
        rows: usize,
        gt: gdal::GeoTransform,
        epsg: u32,
        nodata: Option<f64>,
        z: Vec<T>,
    ) {
        let driver = DriverManager::get_driver_by_name("GTiff").unwrap();
        let mut ds = driver
            .create_with_band_type::<T, _>(path, cols, rows, 1)
            .unwrap();
        ds.set_geo_transform(&gt).unwrap();
        ds.set_spatial_ref(&SpatialRef::from_epsg(epsg).unwrap())
            .unwrap();
        {
            // The band borrows the dataset, which must be free to close.
            let mut band = ds.rasterband(1).unwrap();
            band.set_no_data_value(nodata).unwrap();
            band.write((0, 0), (cols, rows), &mut Buffer::new((cols, rows), z))
                .unwrap();
        }
        ds.close().unwrap();
    }

    fn lonlat_to_utm11() -> CoordTransform {
        let mut a = SpatialRef::from_epsg(4326).unwrap();
        a.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
        let mut b = SpatialRef::from_epsg(32611).unwrap();
        b.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
        CoordTransform::new(&a, &b).unwrap()
    }

    #[test]
    fn gdal_raster_reprojects_geographic_to_utm() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("geo.tif");
        let gt = geographic_tiff(&path);

        // Off: degrees, which the caller then refuses.
        let raw = read(&path, Reprojection::Off).unwrap();
        assert_eq!(raw.crs().kind, CrsKind::Geographic);
        assert_eq!(raw.crs().epsg, Some(4326));
        assert_eq!((raw.cols(), raw.rows()), (60, 40));
        assert!(raw.get(0, 0).is_none() && raw.get(5, 5).is_some());
        assert!(raw.require_metric().is_err());

        let dem = read(&path, Reprojection::Auto).unwrap();
        assert_eq!(dem.crs().epsg, Some(32611));
        assert_eq!(dem.crs().kind, CrsKind::Projected);
        assert!(dem.require_metric().is_ok());
        let (cx, cy) = dem.cell_size();
        assert_eq!(cx, cy);
        assert!((25.0..=31.0).contains(&cx), "cell {cx}");
        assert_eq!(dem.source.as_deref(), Some(path.as_path()));

        // The extent covers the transformed corners, with less than a cell to spare.
        let ct = lonlat_to_utm11();
        let x1 = gt[0] + 60.0 * gt[1];
        let y1 = gt[3] + 40.0 * gt[5];
        let mut xs = [gt[0], x1, gt[0], x1];
        let mut ys = [gt[3], gt[3], y1, y1];
        ct.transform_coords(&mut xs, &mut ys, &mut []).unwrap();
        let corners = Bounds {
            xmin: xs.iter().copied().fold(f64::INFINITY, f64::min),
            xmax: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            ymin: ys.iter().copied().fold(f64::INFINITY, f64::min),
            ymax: ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        };
        let b = dem.bounds();
        for (got, want, outward) in [
            (b.xmin, corners.xmin, -1.0),
            (b.ymin, corners.ymin, -1.0),
            (b.xmax, corners.xmax, 1.0),
            (b.ymax, corners.ymax, 1.0),
        ] {
            let beyond = (got - want) * outward;
            assert!(
                (-1e-6..=cx + 1e-6).contains(&beyond),
                "bounds {b:?} vs corners {corners:?}"
            );
        }

        // Interior elevations equal the plane at the inverse-transformed
        // point (bilinear is exact on a plane in the source coordinates).
        let inv = {
            let mut a = SpatialRef::from_epsg(32611).unwrap();
            a.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
            let mut g = SpatialRef::from_epsg(4326).unwrap();
            g.set_axis_mapping_strategy(AxisMappingStrategy::TraditionalGisOrder);
            CoordTransform::new(&a, &g).unwrap()
        };
        let mut checked = 0;
        for (fc, fr) in [(0.5, 0.5), (0.3, 0.7), (0.7, 0.3), (0.8, 0.8), (0.4, 0.25)] {
            let c = (fc * dem.cols() as f64) as usize;
            let r = (fr * dem.rows() as f64) as usize;
            let (x, y) = dem.centre(c, r);
            let (mut lon, mut lat) = ([x], [y]);
            inv.transform_coords(&mut lon, &mut lat, &mut []).unwrap();
            assert!(
                (-118.21..-118.19).contains(&lon[0]) && (34.29..34.31).contains(&lat[0]),
                "{lon:?} {lat:?}"
            );
            let z = dem.get(c, r).expect("interior cell has data");
            assert!(
                (z - plane(lon[0], lat[0])).abs() < 0.05,
                "cell {c},{r}: {z} vs {}",
                plane(lon[0], lat[0])
            );
            checked += 1;
        }
        assert_eq!(checked, 5);

        // The NoData corner stays NaN and no -9999 leaks through the bilinear kernel.
        let mut nw = [gt[0] + 2.0 * ARCSEC];
        let mut nwy = [gt[3] - 2.0 * ARCSEC];
        ct.transform_coords(&mut nw, &mut nwy, &mut []).unwrap();
        let (c, r) = dem.cell_of(nw[0], nwy[0]).unwrap();
        assert!(dem.get(c, r).is_none());
        let s = dem.stats();
        assert!(s.min > 0.0 && s.nodata_fraction > 0.0, "{s:?}");

        // An explicit target works the same; the raster's own CRS is left
        // alone; another geographic target is refused (SPH needs metres).
        assert_same(&read(&path, Reprojection::ToEpsg(32611)).unwrap(), &dem);
        assert_same(&read(&path, Reprojection::ToEpsg(4326)).unwrap(), &raw);
        match read(&path, Reprojection::ToEpsg(4269)) {
            Err(TerrainError::Invalid { what, .. }) => {
                assert!(what.contains("EPSG:4269"), "{what}")
            }
            other => panic!(
                "EPSG:4269 target: expected Invalid, got {:?}",
                other.map(|d| d.crs().clone())
            ),
        }
    }

    #[test]
    fn gdal_raster_keeps_a_utm_raster_as_it_is() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("utm.tif");
        let gt = [380_000.0, 10.0, 0.0, 3_800_000.0, 0.0, -10.0];
        let z: Vec<f64> = (0..12 * 8).map(|i| 100.0 + i as f64).collect();
        write_tiff(&path, 12, 8, gt, 32611, None, z.clone());
        let off = read(&path, Reprojection::Off).unwrap();
        assert_eq!(off.values(), z.as_slice());
        assert_eq!(
            off.transform(),
            GeoTransform {
                origin_x: 380_000.0,
                origin_y: 3_800_000.0,
                cell_x: 10.0,
                cell_y: -10.0
            }
        );
        assert_eq!(read(&path, Reprojection::ToEpsg(32611)).unwrap(), off);
        assert_eq!(read(&path, Reprojection::Auto).unwrap(), off);
        // Into the next zone: a real warp, still about 10 m cells.
        let z12 = read(&path, Reprojection::ToEpsg(32612)).unwrap();
        assert_eq!(z12.crs().epsg, Some(32612));
        assert!(
            (9.0..=10.0).contains(&z12.cell_size().0),
            "{:?}",
            z12.cell_size()
        );
    }

    #[test]
    fn gdal_raster_turns_integer_and_float32_nodata_into_nan() {
        let dir = tempfile::tempdir().unwrap();
        let gt = [380_000.0, 30.0, 0.0, 3_800_000.0, 0.0, -30.0];
        // Int16 with 32767 as NoData, like bigtujunga.tif.
        let path = dir.path().join("int16.tif");
        let mut z: Vec<i16> = (0..16).map(|i| 300 + i).collect();
        z[5] = 32767;
        write_tiff(&path, 4, 4, gt, 32611, Some(32767.0), z);
        let dem = read(&path, Reprojection::Auto).unwrap();
        assert_eq!(dem.get(1, 1), None);
        assert_eq!(dem.get(2, 1), Some(306.0));
        assert_eq!(dem.stats().valid_cells, 15);
        // Float32 with the most negative float as NoData, whose decimal text
        // form need not round-trip exactly through f64.
        let path = dir.path().join("float32.tif");
        let nodata = f32::MIN;
        let mut z: Vec<f32> = (0..16).map(|i| 10.5 + i as f32).collect();
        z[0] = nodata;
        z[15] = f32::NAN;
        write_tiff(&path, 4, 4, gt, 32611, Some(-3.40282346638529e38), z);
        let dem = read(&path, Reprojection::Auto).unwrap();
        assert_eq!((dem.get(0, 0), dem.get(3, 3)), (None, None));
        assert_eq!(dem.get(1, 0), Some(11.5));
        assert_eq!(dem.stats().valid_cells, 14);
    }

    #[test]
    fn gdal_raster_refuses_rotation_non_rasters_and_missing_files() {
        let dir = tempfile::tempdir().unwrap();
        let rotated = dir.path().join("rotated.tif");
        write_tiff(
            &rotated,
            4,
            4,
            [0.0, 10.0, 1.0, 0.0, 1.0, -10.0],
            32611,
            None,
            vec![1.0; 16],
        );
        let e = read(&rotated, Reprojection::Auto).unwrap_err();
        assert!(
            matches!(e, TerrainError::Unsupported { .. }) && e.to_string().contains("gdalwarp"),
            "{e}"
        );

        let text = dir.path().join("notes.txt");
        std::fs::write(&text, "Notes on the dam.\nNot a raster at all.\n").unwrap();
        let e = read(&text, Reprojection::Auto).unwrap_err();
        // GDAL's own words come through ("... not recognized as a supported file format").
        assert!(
            matches!(&e, TerrainError::Format { message, .. } if message.contains("not recognized")),
            "{e}"
        );
        // Rows of numbers make GDAL's XYZ driver try it, and fail: still a Format error.
        std::fs::write(&text, "this is not a raster\n1 2 3\n").unwrap();
        let e = read(&text, Reprojection::Auto).unwrap_err();
        assert!(matches!(e, TerrainError::Format { .. }), "{e}");

        let e = read(&dir.path().join("missing.tif"), Reprojection::Auto).unwrap_err();
        assert!(matches!(e, TerrainError::Io { .. }), "{e}");
    }

    #[test]
    fn gdal_raster_utm_zone_and_cell_rounding() {
        assert_eq!(utm_epsg(-118.2, 34.3), 32611);
        assert_eq!(utm_epsg(6.75, 43.5), 32632);
        assert_eq!(utm_epsg(-70.6, -33.4), 32719);
        assert_eq!(utm_epsg(180.0, 10.0), 32601);
        assert_eq!(utm_epsg(241.8, 34.3), 32611);
        assert_eq!(round_cell(25.55), 25.5);
        assert_eq!(round_cell(30.0), 30.0);
        assert_eq!(round_cell(0.8334), 0.833);
        assert_eq!(round_cell(926.6), 926.0);
    }
}
