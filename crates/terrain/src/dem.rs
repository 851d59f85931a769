//! The elevation grid and its georeference.
//!
//! A [`Dem`] is a north-up (or south-up) raster of elevations with NoData as
//! NaN, an affine pixel-to-map transform without rotation, and a coordinate
//! reference system. Elevation between pixel centres is bilinear.

use crate::error::TerrainError;
use std::path::PathBuf;

/// What kind of coordinates the DEM's x and y are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CrsKind {
    /// Metric map coordinates (UTM, a national grid, a local frame).
    Projected,
    /// Longitude and latitude in degrees.
    Geographic,
    /// Nothing said; x and y are taken as metres.
    Unknown,
}

/// Coordinate reference system as far as the file states it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Crs {
    pub kind: CrsKind,
    /// EPSG code (ProjectedCSTypeGeoKey / GeographicTypeGeoKey, or AUTHORITY in a .prj).
    pub epsg: Option<u32>,
    /// Well-known text, from a `.prj` or GDAL.
    pub wkt: Option<String>,
    /// Human-readable name (citation key or WKT name).
    pub name: Option<String>,
}

impl Crs {
    pub fn unknown() -> Self {
        Self {
            kind: CrsKind::Unknown,
            epsg: None,
            wkt: None,
            name: None,
        }
    }

    pub fn from_epsg(epsg: u32) -> Self {
        // EPSG 4000-4999 are geographic 2D/3D systems (WGS 84 is 4326).
        let kind = if (4000..5000).contains(&epsg) {
            CrsKind::Geographic
        } else {
            CrsKind::Projected
        };
        Self {
            kind,
            epsg: Some(epsg),
            wkt: None,
            name: None,
        }
    }

    /// Reads the kind, name and EPSG code off ESRI or OGC well-known text.
    pub fn from_wkt(wkt: &str) -> Self {
        let t = wkt.trim();
        let upper = t.to_ascii_uppercase();
        let kind = if upper.starts_with("PROJCS") || upper.starts_with("PROJCRS") {
            CrsKind::Projected
        } else if upper.starts_with("GEOGCS")
            || upper.starts_with("GEOGCRS")
            || upper.starts_with("GEODCRS")
        {
            CrsKind::Geographic
        } else {
            CrsKind::Unknown
        };
        let name = t.find('"').and_then(|a| {
            t[a + 1..]
                .find('"')
                .map(|b| t[a + 1..a + 1 + b].to_string())
        });
        // The outermost AUTHORITY/ID is the last one in the text.
        let epsg = ["AUTHORITY[\"EPSG\",\"", "ID[\"EPSG\","]
            .iter()
            .filter_map(|key| {
                let at = upper.rfind(key)?;
                let rest = &t[at + key.len()..];
                let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
                Some((at, digits.parse::<u32>().ok()?))
            })
            .max_by_key(|&(at, _)| at)
            .map(|(_, code)| code);
        Self {
            kind,
            epsg,
            wkt: Some(t.to_string()),
            name,
        }
    }

    /// A short description for summaries: `EPSG:32611 (WGS 84 / UTM zone 11N)`.
    pub fn describe(&self) -> String {
        match (self.epsg, &self.name) {
            (Some(c), Some(n)) => format!("EPSG:{c} ({n})"),
            (Some(c), None) => format!("EPSG:{c}"),
            (None, Some(n)) => n.clone(),
            (None, None) => match self.kind {
                CrsKind::Unknown => "none stated (taken as metres)".into(),
                k => format!("{k:?}").to_lowercase(),
            },
        }
    }
}

/// Pixel-to-map transform without rotation: the outer corner of pixel (0, 0)
/// and the signed pixel size. A north-up raster has `cell_y < 0`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct GeoTransform {
    pub origin_x: f64,
    pub origin_y: f64,
    pub cell_x: f64,
    pub cell_y: f64,
}

/// An axis-aligned box in map coordinates.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Bounds {
    pub xmin: f64,
    pub ymin: f64,
    pub xmax: f64,
    pub ymax: f64,
}

impl Bounds {
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.xmin && x <= self.xmax && y >= self.ymin && y <= self.ymax
    }
    pub fn width(&self) -> f64 {
        self.xmax - self.xmin
    }
    pub fn height(&self) -> f64 {
        self.ymax - self.ymin
    }
}

/// Elevation statistics of the valid cells.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct DemStats {
    pub min: f64,
    pub max: f64,
    pub valid_cells: usize,
    /// Share of cells that are NoData, in [0, 1].
    pub nodata_fraction: f64,
}

/// A digital elevation model: `z[row * cols + col]`, row 0 first in the file.
#[derive(Clone, Debug, PartialEq)]
pub struct Dem {
    cols: usize,
    rows: usize,
    z: Vec<f64>,
    transform: GeoTransform,
    crs: Crs,
    /// Where it was read from, for messages.
    pub source: Option<PathBuf>,
}

/// Largest raster accepted (cells): 2^31, about 17 GB as f64.
pub const MAX_CELLS: usize = 1 << 31;

impl Dem {
    /// Checks sizes and the transform; NoData must already be NaN.
    pub fn new(
        cols: usize,
        rows: usize,
        z: Vec<f64>,
        transform: GeoTransform,
        crs: Crs,
    ) -> Result<Self, TerrainError> {
        let what = "DEM";
        if cols < 2 || rows < 2 {
            return Err(TerrainError::invalid(
                what,
                format!("{cols} x {rows} cells: need at least 2 x 2"),
            ));
        }
        if cols.checked_mul(rows).is_none_or(|n| n > MAX_CELLS) {
            return Err(TerrainError::invalid(
                what,
                format!("{cols} x {rows} cells: more than the {MAX_CELLS} this reader accepts"),
            ));
        }
        if z.len() != cols * rows {
            return Err(TerrainError::invalid(
                what,
                format!(
                    "{} values for {cols} x {rows} = {} cells",
                    z.len(),
                    cols * rows
                ),
            ));
        }
        let t = transform;
        let ok = |v: f64| v.is_finite();
        if !(ok(t.origin_x) && ok(t.origin_y) && ok(t.cell_x) && ok(t.cell_y))
            || t.cell_x <= 0.0
            || t.cell_y == 0.0
        {
            return Err(TerrainError::invalid(
                what,
                format!(
                    "pixel size ({}, {}) at origin ({}, {}): expected finite values with a positive x size and a non-zero y size",
                    t.cell_x, t.cell_y, t.origin_x, t.origin_y
                ),
            ));
        }
        if let Some(v) = z.iter().find(|v| v.is_infinite()) {
            return Err(TerrainError::invalid(
                what,
                format!("elevation {v}: expected finite values or NoData"),
            ));
        }
        Ok(Self {
            cols,
            rows,
            z,
            transform,
            crs,
            source: None,
        })
    }

    pub fn with_source(mut self, source: impl Into<PathBuf>) -> Self {
        self.source = Some(source.into());
        self
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn values(&self) -> &[f64] {
        &self.z
    }
    pub fn transform(&self) -> GeoTransform {
        self.transform
    }
    pub fn crs(&self) -> &Crs {
        &self.crs
    }
    pub fn set_crs(&mut self, crs: Crs) {
        self.crs = crs;
    }
    /// Pixel size in map units (both positive).
    pub fn cell_size(&self) -> (f64, f64) {
        (self.transform.cell_x, self.transform.cell_y.abs())
    }
    pub fn cell_area(&self) -> f64 {
        let (a, b) = self.cell_size();
        a * b
    }

    /// Elevation of a cell, `None` for NoData or outside.
    #[inline]
    pub fn get(&self, col: usize, row: usize) -> Option<f64> {
        if col >= self.cols || row >= self.rows {
            return None;
        }
        let v = self.z[row * self.cols + col];
        (!v.is_nan()).then_some(v)
    }

    /// Map coordinates of a cell centre.
    #[inline]
    pub fn centre(&self, col: usize, row: usize) -> (f64, f64) {
        let t = &self.transform;
        (
            t.origin_x + (col as f64 + 0.5) * t.cell_x,
            t.origin_y + (row as f64 + 0.5) * t.cell_y,
        )
    }

    /// The cell holding a map point, if inside the raster.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let (c, r) = self.pixel_coords(x, y);
        (c >= 0.0 && r >= 0.0 && c < self.cols as f64 && r < self.rows as f64)
            .then_some((c as usize, r as usize))
    }

    /// Continuous pixel coordinates: (0, 0) is the outer corner of pixel (0, 0).
    #[inline]
    pub fn pixel_coords(&self, x: f64, y: f64) -> (f64, f64) {
        let t = &self.transform;
        ((x - t.origin_x) / t.cell_x, (y - t.origin_y) / t.cell_y)
    }

    /// The raster's outer extent.
    pub fn bounds(&self) -> Bounds {
        let t = &self.transform;
        let x1 = t.origin_x + self.cols as f64 * t.cell_x;
        let y1 = t.origin_y + self.rows as f64 * t.cell_y;
        Bounds {
            xmin: t.origin_x.min(x1),
            xmax: t.origin_x.max(x1),
            ymin: t.origin_y.min(y1),
            ymax: t.origin_y.max(y1),
        }
    }

    /// Bilinear elevation between the four nearest cell centres; `None`
    /// outside the raster or next to NoData. Within half a cell of the edge the
    /// edge cells are extended.
    pub fn elevation(&self, x: f64, y: f64) -> Option<f64> {
        let (c, r) = self.pixel_coords(x, y);
        if !(c >= 0.0 && r >= 0.0 && c <= self.cols as f64 && r <= self.rows as f64) {
            return None;
        }
        let fc = (c - 0.5).clamp(0.0, (self.cols - 1) as f64);
        let fr = (r - 0.5).clamp(0.0, (self.rows - 1) as f64);
        let (c0, r0) = (
            (fc.floor() as usize).min(self.cols - 2),
            (fr.floor() as usize).min(self.rows - 2),
        );
        let (tx, ty) = (fc - c0 as f64, fr - r0 as f64);
        let z00 = self.get(c0, r0)?;
        let z10 = self.get(c0 + 1, r0)?;
        let z01 = self.get(c0, r0 + 1)?;
        let z11 = self.get(c0 + 1, r0 + 1)?;
        Some((z00 * (1.0 - tx) + z10 * tx) * (1.0 - ty) + (z01 * (1.0 - tx) + z11 * tx) * ty)
    }

    /// Surface gradient (dz/dx, dz/dy) by central differences of
    /// [`Dem::elevation`] over one cell; `None` where undefined.
    pub fn gradient(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (dx, dy) = self.cell_size();
        let (hx, hy) = (0.5 * dx, 0.5 * dy);
        let gx = match (self.elevation(x + hx, y), self.elevation(x - hx, y)) {
            (Some(a), Some(b)) => (a - b) / dx,
            (Some(a), None) => (a - self.elevation(x, y)?) / hx,
            (None, Some(b)) => (self.elevation(x, y)? - b) / hx,
            (None, None) => return None,
        };
        let gy = match (self.elevation(x, y + hy), self.elevation(x, y - hy)) {
            (Some(a), Some(b)) => (a - b) / dy,
            (Some(a), None) => (a - self.elevation(x, y)?) / hy,
            (None, Some(b)) => (self.elevation(x, y)? - b) / hy,
            (None, None) => return None,
        };
        Some((gx, gy))
    }

    /// Minimum, maximum and the NoData share.
    pub fn stats(&self) -> DemStats {
        let (mut min, mut max, mut valid) = (f64::INFINITY, f64::NEG_INFINITY, 0usize);
        for &v in &self.z {
            if !v.is_nan() {
                min = min.min(v);
                max = max.max(v);
                valid += 1;
            }
        }
        DemStats {
            min,
            max,
            valid_cells: valid,
            nodata_fraction: 1.0 - valid as f64 / self.z.len() as f64,
        }
    }

    /// Refuses a DEM that has no valid cell, or whose x, y are degrees: the
    /// CRS says geographic, or (CRS unknown) the extent fits in longitude and
    /// latitude with cells smaller than 0.01.
    pub fn require_metric(&self) -> Result<(), TerrainError> {
        let file = self.source.clone().unwrap_or_else(|| "DEM".into());
        if self.stats().valid_cells == 0 {
            return Err(TerrainError::invalid(
                file.display().to_string(),
                "every cell is NoData or NaN: there is no terrain",
            ));
        }
        let b = self.bounds();
        let looks_like_degrees = self.crs.kind == CrsKind::Unknown
            && b.xmin >= -180.0
            && b.xmax <= 360.0
            && b.ymin >= -90.0
            && b.ymax <= 90.0
            && self.cell_size().0 < 0.01;
        if self.crs.kind == CrsKind::Geographic || looks_like_degrees {
            let crs = if looks_like_degrees {
                format!(
                    "no CRS stated, but the extent {:.4}..{:.4} x {:.4}..{:.4} with {:.2e} cells looks like longitude/latitude",
                    b.xmin,
                    b.xmax,
                    b.ymin,
                    b.ymax,
                    self.cell_size().0
                )
            } else {
                self.crs.describe()
            };
            return Err(TerrainError::Geographic { file, crs });
        }
        Ok(())
    }

    /// The cells whose centres lie in `b` (at least 2 x 2), same georeference.
    pub fn crop(&self, b: Bounds) -> Result<Dem, TerrainError> {
        let finite = [b.xmin, b.xmax, b.ymin, b.ymax]
            .iter()
            .all(|v| v.is_finite());
        if !(finite && b.xmin < b.xmax && b.ymin < b.ymax) {
            return Err(TerrainError::invalid(
                "crop",
                format!(
                    "{},{},{},{}: expected xmin,ymin,xmax,ymax with xmin < xmax and ymin < ymax",
                    b.xmin, b.ymin, b.xmax, b.ymax
                ),
            ));
        }
        let inside_cols: Vec<usize> = (0..self.cols)
            .filter(|&c| {
                let x = self.centre(c, 0).0;
                x >= b.xmin && x <= b.xmax
            })
            .collect();
        let inside_rows: Vec<usize> = (0..self.rows)
            .filter(|&r| {
                let y = self.centre(0, r).1;
                y >= b.ymin && y <= b.ymax
            })
            .collect();
        let d = self.bounds();
        if inside_cols.len() < 2 || inside_rows.len() < 2 {
            return Err(TerrainError::invalid(
                "crop",
                format!(
                    "{},{},{},{} holds {} x {} cell centres of the DEM (extent {},{},{},{}): expected at least 2 x 2",
                    b.xmin,
                    b.ymin,
                    b.xmax,
                    b.ymax,
                    inside_cols.len(),
                    inside_rows.len(),
                    d.xmin,
                    d.ymin,
                    d.xmax,
                    d.ymax
                ),
            ));
        }
        let (c0, r0) = (inside_cols[0], inside_rows[0]);
        let (nc, nr) = (inside_cols.len(), inside_rows.len());
        let mut z = Vec::with_capacity(nc * nr);
        for r in r0..r0 + nr {
            z.extend_from_slice(&self.z[r * self.cols + c0..r * self.cols + c0 + nc]);
        }
        let t = self.transform;
        let transform = GeoTransform {
            origin_x: t.origin_x + c0 as f64 * t.cell_x,
            origin_y: t.origin_y + r0 as f64 * t.cell_y,
            ..t
        };
        let mut out = Dem::new(nc, nr, z, transform, self.crs.clone())?;
        out.source = self.source.clone();
        Ok(out)
    }

    /// Bilinear resampling onto square cells of `spacing` covering the same extent.
    pub fn resample(&self, spacing: f64) -> Result<Dem, TerrainError> {
        let b = self.bounds();
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(TerrainError::invalid(
                "resample",
                format!("spacing {spacing}: expected a finite number > 0"),
            ));
        }
        let cols = (b.width() / spacing).floor() as usize;
        let rows = (b.height() / spacing).floor() as usize;
        if cols < 2 || rows < 2 || cols.saturating_mul(rows) > MAX_CELLS {
            return Err(TerrainError::invalid(
                "resample",
                format!(
                    "spacing {spacing} over a {} x {} extent gives {cols} x {rows} cells: expected between 2 x 2 and {MAX_CELLS}",
                    b.width(),
                    b.height()
                ),
            ));
        }
        let north_up = self.transform.cell_y < 0.0;
        let transform = GeoTransform {
            origin_x: b.xmin,
            origin_y: if north_up { b.ymax } else { b.ymin },
            cell_x: spacing,
            cell_y: if north_up { -spacing } else { spacing },
        };
        let mut z = vec![f64::NAN; cols * rows];
        for r in 0..rows {
            for c in 0..cols {
                let x = transform.origin_x + (c as f64 + 0.5) * transform.cell_x;
                let y = transform.origin_y + (r as f64 + 0.5) * transform.cell_y;
                z[r * cols + c] = self.elevation(x, y).unwrap_or(f64::NAN);
            }
        }
        let mut out = Dem::new(cols, rows, z, transform, self.crs.clone())?;
        out.source = self.source.clone();
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn plane(cols: usize, rows: usize, cell: f64, a: f64, b: f64, c: f64) -> Dem {
        let t = GeoTransform {
            origin_x: 1000.0,
            origin_y: 2000.0 + rows as f64 * cell,
            cell_x: cell,
            cell_y: -cell,
        };
        let mut z = Vec::new();
        for r in 0..rows {
            for col in 0..cols {
                let x = t.origin_x + (col as f64 + 0.5) * cell;
                let y = t.origin_y - (r as f64 + 0.5) * cell;
                z.push(a * x + b * y + c);
            }
        }
        Dem::new(cols, rows, z, t, Crs::unknown()).unwrap()
    }

    #[test]
    fn bilinear_is_exact_on_a_plane() {
        let d = plane(20, 10, 5.0, 0.1, -0.3, 7.0);
        for (x, y) in [(1003.0, 2004.0), (1050.5, 2031.2), (1099.0, 2049.0)] {
            let z = d.elevation(x, y).unwrap();
            // Inside the centre lattice it is exact; at the edge it is extended flat.
            if d.pixel_coords(x, y).0 > 0.5
                && d.pixel_coords(x, y).1 > 0.5
                && x < 1097.5
                && y > 2002.5
            {
                assert!((z - (0.1 * x - 0.3 * y + 7.0)).abs() < 1e-9, "{x} {y} {z}");
            }
        }
        let (gx, gy) = d.gradient(1050.0, 2025.0).unwrap();
        assert!((gx - 0.1).abs() < 1e-9 && (gy + 0.3).abs() < 1e-9);
        assert!(d.elevation(999.0, 2020.0).is_none());
    }

    #[test]
    fn crop_and_resample_keep_the_georeference() {
        let d = plane(40, 30, 10.0, 0.05, 0.02, 100.0);
        let c = d
            .crop(Bounds {
                xmin: 1100.0,
                ymin: 2100.0,
                xmax: 1200.0,
                ymax: 2250.0,
            })
            .unwrap();
        assert_eq!((c.cols(), c.rows()), (10, 15));
        let (x, y) = c.centre(3, 4);
        assert_eq!(
            c.get(3, 4),
            d.get(d.cell_of(x, y).unwrap().0, d.cell_of(x, y).unwrap().1)
        );
        let r = d.resample(25.0).unwrap();
        assert_eq!((r.cols(), r.rows()), (16, 12));
        let (x, y) = r.centre(5, 5);
        assert!((r.get(5, 5).unwrap() - (0.05 * x + 0.02 * y + 100.0)).abs() < 1e-9);
        assert!(
            d.crop(Bounds {
                xmin: 0.0,
                ymin: 0.0,
                xmax: 10.0,
                ymax: 10.0
            })
            .is_err()
        );
        assert!(d.resample(0.0).is_err());
    }

    #[test]
    fn bad_rasters_are_refused() {
        let t = GeoTransform {
            origin_x: 0.0,
            origin_y: 0.0,
            cell_x: 1.0,
            cell_y: -1.0,
        };
        assert!(Dem::new(1, 5, vec![0.0; 5], t, Crs::unknown()).is_err());
        assert!(Dem::new(3, 3, vec![0.0; 8], t, Crs::unknown()).is_err());
        let bad = GeoTransform { cell_x: 0.0, ..t };
        assert!(Dem::new(3, 3, vec![0.0; 9], bad, Crs::unknown()).is_err());
        let nan = GeoTransform {
            origin_x: f64::NAN,
            ..t
        };
        assert!(Dem::new(3, 3, vec![0.0; 9], nan, Crs::unknown()).is_err());
        let all_nodata = Dem::new(3, 3, vec![f64::NAN; 9], t, Crs::unknown()).unwrap();
        assert!(all_nodata.require_metric().is_err());
    }

    #[test]
    fn degrees_are_refused() {
        let t = GeoTransform {
            origin_x: 6.7,
            origin_y: 43.6,
            cell_x: 0.0003,
            cell_y: -0.0003,
        };
        let d = Dem::new(4, 4, vec![1.0; 16], t, Crs::unknown()).unwrap();
        let e = d.require_metric().unwrap_err().to_string();
        assert!(e.contains("degrees") && e.contains("gdalwarp"), "{e}");
        let mut m = plane(4, 4, 10.0, 0.0, 0.0, 1.0);
        m.set_crs(Crs::from_epsg(4326));
        assert!(m.require_metric().is_err());
        m.set_crs(Crs::from_epsg(32611));
        assert!(m.require_metric().is_ok());
    }

    #[test]
    fn wkt_gives_kind_name_and_code() {
        let c = Crs::from_wkt(
            r#"PROJCS["WGS 84 / UTM zone 11N",GEOGCS["WGS 84",AUTHORITY["EPSG","4326"]],AUTHORITY["EPSG","32611"]]"#,
        );
        assert_eq!(c.kind, CrsKind::Projected);
        assert_eq!(c.epsg, Some(32611));
        assert_eq!(c.name.as_deref(), Some("WGS 84 / UTM zone 11N"));
        assert_eq!(
            Crs::from_wkt("GEOGCS[\"WGS 84\"]").kind,
            CrsKind::Geographic
        );
    }
}
