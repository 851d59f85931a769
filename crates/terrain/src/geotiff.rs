//! GeoTIFF in pure Rust, on the `tiff` crate.
//!
//! Reads band 1 of striped or tiled rasters in whatever compression and
//! predictor `tiff` decodes, with the georeference from ModelPixelScale +
//! ModelTiepoint or a ModelTransformation without rotation, NoData from
//! GDAL_NODATA and the CRS from the GeoKey directory. Writes single-band
//! Float32/Float64 GeoTIFFs that GDAL and QGIS open in place.

use crate::ascii_grid::{name_the_file, replace_atomically};
use crate::dem::{Crs, CrsKind, Dem, GeoTransform, MAX_CELLS};
use crate::error::TerrainError;
use std::io::{BufReader, BufWriter, Seek, Write};
use std::path::Path;
use tiff::decoder::ifd::Value;
use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::encoder::colortype::{ColorType, Gray32Float, Gray64Float};
use tiff::encoder::{
    Compression, DeflateLevel, TiffEncoder, TiffKind, TiffKindBig, TiffKindStandard, TiffValue,
};
use tiff::tags::Tag;
use tiff::{TiffError, TiffFormatError};

const FORMAT: &str = "GeoTIFF";

// GeoKey ids and values (GeoTIFF 1.1, OGC 19-008r4).
const GT_MODEL_TYPE: u16 = 1024;
const GT_RASTER_TYPE: u16 = 1025;
const GT_CITATION: u16 = 1026;
const GEOGRAPHIC_TYPE: u16 = 2048;
const GEOG_CITATION: u16 = 2049;
const PROJECTED_CS_TYPE: u16 = 3072;
const PCS_CITATION: u16 = 3073;
const PROJ_LINEAR_UNITS: u16 = 3076;
const PROJ_LINEAR_UNIT_SIZE: u16 = 3077;
const MODEL_PROJECTED: u16 = 1;
const MODEL_GEOGRAPHIC: u16 = 2;
const RASTER_PIXEL_IS_AREA: u16 = 1;
const RASTER_PIXEL_IS_POINT: u16 = 2;
const USER_DEFINED: u16 = 32767;
const LINEAR_METRE: u16 = 9001;
const GEO_KEY_DIRECTORY: u16 = 34735;
const GEO_DOUBLE_PARAMS: u16 = 34736;
const GEO_ASCII_PARAMS: u16 = 34737;
const ESRI_PE: &str = "ESRI PE String = ";
/// GDAL reads PE strings into a 2400-byte buffer.
const ESRI_PE_MAX: usize = 2300;

/// Sample type of a written GeoTIFF.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleType {
    /// Float32: 7 significant digits, ample for elevations and depths.
    F32,
    /// Float64.
    F64,
}

fn format_error(path: &Path, message: impl Into<String>) -> TerrainError {
    TerrainError::Format {
        file: path.to_path_buf(),
        format: FORMAT,
        message: message.into(),
    }
}

fn unsupported(path: &Path, message: impl Into<String>) -> TerrainError {
    TerrainError::Unsupported {
        file: path.to_path_buf(),
        message: message.into(),
    }
}

fn tiff_error(path: &Path, e: TiffError) -> TerrainError {
    use std::io::ErrorKind;
    const REWRITE: &str = "rewrite it with `gdal_translate -co COMPRESS=DEFLATE in.tif out.tif`";
    match e {
        TiffError::FormatError(
            TiffFormatError::TiffSignatureNotFound | TiffFormatError::TiffSignatureInvalid,
        ) => format_error(
            path,
            "no TIFF signature (II*\\0 or MM\\0*): not a TIFF file",
        ),
        TiffError::IoError(e) if e.kind() == ErrorKind::UnexpectedEof => format_error(
            path,
            "truncated: the file ends before the data its directory points to",
        ),
        // Decompression failures come as I/O errors; they are corrupt data.
        TiffError::IoError(e)
            if matches!(e.kind(), ErrorKind::InvalidData | ErrorKind::InvalidInput) =>
        {
            format_error(path, format!("corrupt data: {e}"))
        }
        TiffError::IoError(source) => TerrainError::Io {
            file: path.to_path_buf(),
            source,
        },
        TiffError::UnsupportedError(u) => unsupported(path, format!("{u}; {REWRITE}")),
        TiffError::LimitsExceeded => unsupported(
            path,
            format!("the image or a tag is larger than this reader accepts ({MAX_CELLS} cells)"),
        ),
        e => format_error(path, e.to_string()),
    }
}

/// Any numeric tag value as f64s (GeoTIFF says DOUBLE, some writers use FLOAT).
fn doubles(v: Value) -> Vec<f64> {
    match v {
        Value::List(items) => items.into_iter().flat_map(doubles).collect(),
        Value::Double(x) => vec![x],
        Value::Float(x) => vec![x as f64],
        Value::Byte(x) => vec![x as f64],
        Value::Short(x) => vec![x as f64],
        Value::SignedByte(x) => vec![x as f64],
        Value::SignedShort(x) => vec![x as f64],
        Value::Signed(x) => vec![x as f64],
        Value::SignedBig(x) => vec![x as f64],
        Value::Unsigned(x) => vec![x as f64],
        Value::UnsignedBig(x) => vec![x as f64],
        Value::Rational(n, d) => vec![n as f64 / d as f64],
        Value::SRational(n, d) => vec![n as f64 / d as f64],
        _ => Vec::new(),
    }
}

fn shorts(v: Value) -> Vec<u16> {
    match v {
        Value::List(items) => items.into_iter().flat_map(shorts).collect(),
        Value::Short(x) => vec![x],
        Value::Byte(x) => vec![x.into()],
        Value::Unsigned(x) => vec![u16::try_from(x).unwrap_or(u16::MAX)],
        _ => Vec::new(),
    }
}

/// The GeoKey directory with its parameter tags. Every index into them comes
/// from the file, so every lookup is checked.
struct GeoKeys {
    directory: Vec<u16>,
    doubles: Vec<f64>,
    ascii: String,
}

impl GeoKeys {
    /// (location, count, value or offset) of a key.
    fn entry(&self, key: u16) -> Option<(u16, u16, u16)> {
        let declared = *self.directory.get(3)? as usize;
        self.directory
            .get(4..)?
            .chunks_exact(4)
            .take(declared)
            .find(|e| e[0] == key)
            .map(|e| (e[1], e[2], e[3]))
    }

    fn short(&self, key: u16) -> Option<u16> {
        match self.entry(key)? {
            (0, _, v) => Some(v),
            (GEO_KEY_DIRECTORY, _, at) => self.directory.get(at as usize).copied(),
            _ => None,
        }
    }

    fn double(&self, key: u16) -> Option<f64> {
        match self.entry(key)? {
            (GEO_DOUBLE_PARAMS, _, at) => self.doubles.get(at as usize).copied(),
            _ => None,
        }
    }

    /// An ASCII key up to its '|' terminator.
    fn ascii(&self, key: u16) -> Option<String> {
        let (GEO_ASCII_PARAMS, count, at) = self.entry(key)? else {
            return None;
        };
        let (at, count) = (at as usize, count as usize);
        let end = (at + count).min(self.ascii.len());
        let text = self.ascii.get(at..end)?;
        let text = text.split('|').next().unwrap_or("").trim();
        (!text.is_empty()).then(|| text.to_string())
    }

    /// A code usable as EPSG: not 0 (undefined), 32767 (user-defined) or the
    /// private range above.
    fn epsg(&self, key: u16) -> Option<u32> {
        self.short(key)
            .filter(|&c| c != 0 && c < USER_DEFINED)
            .map(u32::from)
    }

    fn crs(&self, path: &Path) -> Crs {
        let model = self.short(GT_MODEL_TYPE);
        let kind = match model {
            Some(MODEL_PROJECTED) => CrsKind::Projected,
            Some(MODEL_GEOGRAPHIC) => CrsKind::Geographic,
            // Some writers leave the model out but name the system.
            None if self.short(PROJECTED_CS_TYPE).is_some() => CrsKind::Projected,
            None if self.short(GEOGRAPHIC_TYPE).is_some() => CrsKind::Geographic,
            _ => CrsKind::Unknown,
        };
        let epsg = match kind {
            CrsKind::Projected => self.epsg(PROJECTED_CS_TYPE),
            CrsKind::Geographic => self.epsg(GEOGRAPHIC_TYPE),
            CrsKind::Unknown => None,
        };
        let mut citations = vec![PCS_CITATION, GT_CITATION];
        if kind == CrsKind::Geographic {
            citations.push(GEOG_CITATION);
        }
        let citations: Vec<String> = citations
            .into_iter()
            .filter_map(|k| self.ascii(k))
            .collect();
        // ArcGIS, and this writer when there is no EPSG code, put the whole
        // WKT in a citation; GDAL reads it from there.
        if let Some(wkt) = citations.iter().find_map(|c| c.strip_prefix(ESRI_PE)) {
            let w = Crs::from_wkt(wkt);
            return Crs {
                kind: if kind == CrsKind::Unknown {
                    w.kind
                } else {
                    kind
                },
                epsg: epsg.or(w.epsg),
                ..w
            };
        }
        let name = citations.first().map(|n| citation_name(n));
        if kind == CrsKind::Projected {
            // User-defined units state their size in metres (a double).
            let unit = self.short(PROJ_LINEAR_UNITS);
            let size = self.double(PROJ_LINEAR_UNIT_SIZE);
            let metres = match unit {
                None | Some(LINEAR_METRE) => true,
                Some(USER_DEFINED) => size.is_none_or(|s| s == 1.0),
                Some(_) => false,
            };
            if !metres {
                tracing::warn!(
                    "{}: ProjLinearUnitsGeoKey is {:?} (size {size:?} m), not metres; x and y are used as metres",
                    path.display(),
                    unit.unwrap_or_default()
                );
            }
        }
        Crs {
            kind,
            epsg,
            wkt: None,
            name,
        }
    }
}

/// A readable name from a citation: ESRI writes `PCS Name = X`.
fn citation_name(c: &str) -> String {
    ["PCS Name = ", "GCS Name = "]
        .iter()
        .find_map(|p| c.strip_prefix(p))
        .unwrap_or(c)
        .trim()
        .to_string()
}

/// The pixel-to-map transform from the GeoTIFF tags, as if PixelIsArea.
fn transform_from_tags(
    path: &Path,
    scale: Option<Vec<f64>>,
    ties: Option<Vec<f64>>,
    matrix: Option<Vec<f64>>,
) -> Result<GeoTransform, TerrainError> {
    let ties = ties.unwrap_or_default();
    if let Some(s) = scale.filter(|s| s.len() >= 2) {
        let (sx, sy) = (s[0], s[1]);
        if !(sx.is_finite() && sx > 0.0 && sy.is_finite() && sy != 0.0) {
            return Err(format_error(
                path,
                format!(
                    "ModelPixelScale ({sx}, {sy}): expected finite sizes, x > 0 and y non-zero"
                ),
            ));
        }
        let Some(t) = ties.get(0..6) else {
            return Err(format_error(
                path,
                format!(
                    "ModelPixelScale without a ModelTiepoint ({} values, expected 6)",
                    ties.len()
                ),
            ));
        };
        // A positive y scale means y decreases down the rows: north-up.
        return Ok(GeoTransform {
            origin_x: t[3] - t[0] * sx,
            origin_y: t[4] + t[1] * sy,
            cell_x: sx,
            cell_y: -sy,
        });
    }
    if let Some(m) = matrix {
        let Some(m) = m.get(0..8) else {
            return Err(format_error(
                path,
                format!("ModelTransformation has {} values, expected 16", m.len()),
            ));
        };
        let (a, b, d, e, f, h) = (m[0], m[1], m[3], m[4], m[5], m[7]);
        if !m.iter().all(|v| v.is_finite()) || a == 0.0 || f == 0.0 {
            return Err(format_error(
                path,
                format!(
                    "ModelTransformation {m:?}: expected finite values and non-zero pixel sizes"
                ),
            ));
        }
        let rotated = b.abs() > 1e-10 * a.abs() || e.abs() > 1e-10 * f.abs();
        if rotated || a < 0.0 {
            return Err(unsupported(
                path,
                format!(
                    "the ModelTransformation (x = {a} col + {b} row + {d}, y = {e} col + {f} row + {h}) is rotated, sheared or mirrored; make it north-up first: `gdalwarp in.tif out.tif`"
                ),
            ));
        }
        return Ok(GeoTransform {
            origin_x: d,
            origin_y: h,
            cell_x: a,
            cell_y: f,
        });
    }
    if ties.len() >= 12 {
        return Err(unsupported(
            path,
            format!(
                "{} ground control points and no pixel scale: warp it onto a grid first: `gdalwarp in.tif out.tif`",
                ties.len() / 6
            ),
        ));
    }
    Err(format_error(
        path,
        "no georeference (ModelPixelScale + ModelTiepoint or ModelTransformation): expected a GeoTIFF",
    ))
}

/// Band 1 of interleaved samples as f64, NoData as NaN.
fn band<T: Copy>(
    data: &[T],
    stride: usize,
    n: usize,
    to_f64: impl Fn(T) -> f64,
    is_nodata: impl Fn(T) -> bool,
) -> Vec<f64> {
    data.iter()
        .step_by(stride)
        .take(n)
        .map(|&v| if is_nodata(v) { f64::NAN } else { to_f64(v) })
        .collect()
}

/// Reads band 1 of a GeoTIFF; NoData (GDAL_NODATA) becomes NaN.
pub fn read(path: &Path) -> Result<Dem, TerrainError> {
    let file = std::fs::File::open(path).map_err(|source| TerrainError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let tiff = |e| tiff_error(path, e);
    let mut dec = Decoder::new(BufReader::new(file)).map_err(tiff)?;
    let (w, h) = dec.dimensions().map_err(tiff)?;
    let (cols, rows) = (w as usize, h as usize);
    let cells = cols
        .checked_mul(rows)
        .filter(|&n| n <= MAX_CELLS)
        .ok_or_else(|| {
            unsupported(
                path,
                format!(
                    "{cols} x {rows} cells: more than the {MAX_CELLS} this reader accepts; crop it first (`gdal_translate -projwin ...`)"
                ),
            )
        })?;

    let samples = dec
        .find_tag_unsigned::<u16>(Tag::SamplesPerPixel)
        .map_err(tiff)?
        .unwrap_or(1)
        .max(1) as usize;
    let bits = dec
        .find_tag(Tag::BitsPerSample)
        .map_err(tiff)?
        .map(shorts)
        .unwrap_or_else(|| vec![1]);
    let formats = dec
        .find_tag(Tag::SampleFormat)
        .map_err(tiff)?
        .map(shorts)
        .unwrap_or_else(|| vec![1]);
    let (b0, f0) = (
        bits.first().copied().unwrap_or(1),
        formats.first().copied().unwrap_or(1),
    );
    // SampleFormat 1, 2, 3: unsigned, signed, IEEE float (no 8-bit floats).
    let supported = matches!(f0, 1..=3) && [8, 16, 32, 64].contains(&b0) && !(f0 == 3 && b0 == 8);
    if !supported {
        return Err(unsupported(
            path,
            format!(
                "{b0}-bit samples of SampleFormat {f0}: expected 8 to 64-bit integers or 16 to 64-bit floats; convert it with `gdal_translate -ot Float32 in.tif out.tif`"
            ),
        ));
    }
    // `tiff` inverts WhiteIsZero samples, which would turn heights upside
    // down; GDAL reads the values as stored.
    if dec
        .find_tag_unsigned::<u16>(Tag::PhotometricInterpretation)
        .map_err(tiff)?
        == Some(0)
    {
        return Err(unsupported(
            path,
            "PhotometricInterpretation WhiteIsZero: the decoder would invert the values; rewrite it with `gdal_translate -co PHOTOMETRIC=MINISBLACK in.tif out.tif`",
        ));
    }
    if let Some(o) = dec
        .find_tag_unsigned::<u16>(Tag::Orientation)
        .map_err(tiff)?
        .filter(|&o| o != 1)
    {
        tracing::warn!(
            "{}: TIFF Orientation {o} is ignored, as GDAL does: row 0 is taken as the top",
            path.display()
        );
    }
    let planar = dec
        .find_tag_unsigned::<u16>(Tag::PlanarConfiguration)
        .map_err(tiff)?
        .unwrap_or(1);
    if samples > 1 {
        tracing::warn!(
            "{}: {samples} bands: band 1 is taken as the elevation",
            path.display()
        );
    }

    let scale = dec
        .find_tag(Tag::ModelPixelScaleTag)
        .map_err(tiff)?
        .map(doubles);
    let ties = dec
        .find_tag(Tag::ModelTiepointTag)
        .map_err(tiff)?
        .map(doubles);
    let matrix = dec
        .find_tag(Tag::ModelTransformationTag)
        .map_err(tiff)?
        .map(doubles);
    let mut transform = transform_from_tags(path, scale, ties, matrix)?;

    let keys = GeoKeys {
        directory: dec
            .find_tag(Tag::GeoKeyDirectoryTag)
            .map_err(tiff)?
            .map(shorts)
            .unwrap_or_default(),
        doubles: dec
            .find_tag(Tag::GeoDoubleParamsTag)
            .map_err(tiff)?
            .map(doubles)
            .unwrap_or_default(),
        ascii: match dec.find_tag(Tag::GeoAsciiParamsTag).map_err(tiff)? {
            Some(Value::Ascii(s)) => s,
            _ => String::new(),
        },
    };
    match keys.short(GT_RASTER_TYPE) {
        // The tiepoint is the centre of pixel (0, 0): the outer corner is
        // half a pixel up and left.
        Some(RASTER_PIXEL_IS_POINT) => {
            transform.origin_x -= 0.5 * transform.cell_x;
            transform.origin_y -= 0.5 * transform.cell_y;
        }
        None | Some(RASTER_PIXEL_IS_AREA) => {}
        Some(other) => tracing::warn!(
            "{}: GTRasterTypeGeoKey {other} is neither PixelIsArea nor PixelIsPoint; taken as PixelIsArea",
            path.display()
        ),
    }
    let crs = keys.crs(path);

    let nodata = match dec.find_tag(Tag::GdalNodata).map_err(tiff)? {
        Some(Value::Ascii(s)) => {
            let s = s.trim();
            match s.parse::<f64>() {
                Ok(v) => Some(v),
                Err(_) if s.is_empty() => None,
                Err(_) => {
                    tracing::warn!(
                        "{}: GDAL_NODATA '{s}' is not a number; no NoData value is used",
                        path.display()
                    );
                    None
                }
            }
        }
        _ => None,
    };

    // Interleaved bands decode together; planar ones decode band 1 alone.
    let stride = if planar == 2 { 1 } else { samples };
    let needed = cells.saturating_mul(stride).saturating_mul(b0 as usize / 8);
    // The decoder allocates the whole band before reading it. DEFLATE and
    // LZW expand at most ~1000 and ~2700 times, so a file claiming more than
    // 4096 bytes per byte it holds is corrupt, and refusing it here keeps a
    // few damaged bytes from reserving gigabytes.
    let file_len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(u64::MAX);
    if needed as u64 > file_len.saturating_mul(4096) {
        return Err(format_error(
            path,
            format!(
                "{cols} x {rows} cells of {b0}-bit samples ({needed} bytes) cannot come out of a {file_len}-byte file: truncated or corrupt"
            ),
        ));
    }
    let mut limits = Limits::default();
    limits.decoding_buffer_size = limits.decoding_buffer_size.max(needed);
    let mut dec = dec.with_limits(limits);
    let data = dec.read_image().map_err(tiff)?;

    // NaN never equals anything, so "no NoData" is a NaN marker. Float32
    // data is compared in float32, as GDAL does, so "-3.4e38" matches.
    let nd = nodata.unwrap_or(f64::NAN);
    let nd32 = nd as f32;
    let z = match &data {
        DecodingResult::U8(v) => band(v, stride, cells, f64::from, |x| f64::from(x) == nd),
        DecodingResult::I8(v) => band(v, stride, cells, f64::from, |x| f64::from(x) == nd),
        DecodingResult::U16(v) => band(v, stride, cells, f64::from, |x| f64::from(x) == nd),
        DecodingResult::I16(v) => band(v, stride, cells, f64::from, |x| f64::from(x) == nd),
        DecodingResult::U32(v) => band(v, stride, cells, f64::from, |x| f64::from(x) == nd),
        DecodingResult::I32(v) => band(v, stride, cells, f64::from, |x| f64::from(x) == nd),
        DecodingResult::U64(v) => band(v, stride, cells, |x| x as f64, |x| x as f64 == nd),
        DecodingResult::I64(v) => band(v, stride, cells, |x| x as f64, |x| x as f64 == nd),
        DecodingResult::F16(v) => band(v, stride, cells, |x| x.to_f64(), |x| x.to_f64() == nd),
        DecodingResult::F32(v) => band(v, stride, cells, f64::from, |x| x == nd32),
        DecodingResult::F64(v) => band(v, stride, cells, |x| x, |x| x == nd),
    };
    if z.len() != cells {
        return Err(format_error(
            path,
            format!(
                "decoded {} values of band 1 for {cols} x {rows} = {cells} cells",
                z.len()
            ),
        ));
    }
    if let Some(v) = z.iter().find(|v| v.is_infinite()) {
        return Err(format_error(
            path,
            format!(
                "a cell is {v} and GDAL_NODATA is {nodata:?}: expected finite elevations or NoData"
            ),
        ));
    }
    Dem::new(cols, rows, z, transform, crs)
        .map(|d| d.with_source(path))
        .map_err(|e| name_the_file(path, e))
}

/// What goes into the GeoTIFF tags of a written file.
struct GeoTags {
    scale: [f64; 3],
    tiepoint: [f64; 6],
    keys: Vec<u16>,
    ascii: String,
}

/// The GeoKey directory: header [1, 1, 0, N], then N entries
/// [key, location, count, value] sorted by key.
///
/// With an EPSG code that code is the CRS. Without one, well-known text goes
/// in as an ESRI PE string under a user-defined model, which is how GDAL
/// and QGIS recover a CRS that has no code; else only the name is kept.
fn key_directory(crs: &Crs) -> (Vec<u16>, String) {
    let mut entries: Vec<[u16; 4]> = vec![[GT_RASTER_TYPE, 0, 1, RASTER_PIXEL_IS_AREA]];
    let mut ascii = String::new();
    // TIFF ASCII is 7-bit and '|' ends a GeoKey string.
    let clean = |n: &str| -> String {
        n.trim()
            .chars()
            .map(|c| match c {
                '|' => '/',
                c if c.is_ascii() && !c.is_ascii_control() => c,
                _ => '?',
            })
            .collect()
    };
    let mut cite = |key: u16, text: String| {
        entries.push([
            key,
            GEO_ASCII_PARAMS,
            text.len() as u16 + 1,
            ascii.len() as u16,
        ]);
        ascii.push_str(&text);
        ascii.push('|');
    };
    let code = crs
        .epsg
        .and_then(|c| u16::try_from(c).ok())
        .filter(|&c| c != 0 && c < USER_DEFINED);
    let wkt = crs
        .wkt
        .as_deref()
        .filter(|w| w.is_ascii() && !w.contains('|') && w.len() <= ESRI_PE_MAX)
        .filter(|_| code.is_none() && crs.kind != CrsKind::Unknown);
    let name = crs.name.as_deref().map(clean).filter(|n| !n.is_empty());
    if let Some(w) = wkt {
        let w: String = w.lines().map(str::trim).collect();
        cite(PCS_CITATION, format!("{ESRI_PE}{w}"));
    } else if let Some(n) = name {
        cite(GT_CITATION, n.chars().take(1000).collect());
    }
    match (crs.kind, code, wkt) {
        (_, _, Some(_)) => entries.push([GT_MODEL_TYPE, 0, 1, USER_DEFINED]),
        (CrsKind::Projected, Some(c), _) => {
            entries.push([GT_MODEL_TYPE, 0, 1, MODEL_PROJECTED]);
            entries.push([PROJECTED_CS_TYPE, 0, 1, c]);
        }
        (CrsKind::Geographic, Some(c), _) => {
            entries.push([GT_MODEL_TYPE, 0, 1, MODEL_GEOGRAPHIC]);
            entries.push([GEOGRAPHIC_TYPE, 0, 1, c]);
        }
        (CrsKind::Projected, None, None) => entries.push([GT_MODEL_TYPE, 0, 1, MODEL_PROJECTED]),
        (CrsKind::Geographic, None, None) => entries.push([GT_MODEL_TYPE, 0, 1, MODEL_GEOGRAPHIC]),
        (CrsKind::Unknown, _, None) => {}
    }
    if crs.kind != CrsKind::Unknown && code.is_none() && wkt.is_none() {
        tracing::warn!(
            "CRS {} has no EPSG code (below 32767) and no usable WKT: the GeoTIFF names it but GIS software cannot place it",
            crs.describe()
        );
    }
    entries.sort_by_key(|e| e[0]);
    let mut keys = vec![1, 1, 0, entries.len() as u16];
    keys.extend(entries.iter().flatten());
    (keys, ascii)
}

fn encode<W, K, C>(
    encoder: TiffEncoder<W, K>,
    cols: u32,
    rows: u32,
    data: &[C::Inner],
    geo: &GeoTags,
) -> tiff::TiffResult<()>
where
    W: Write + Seek,
    K: TiffKind,
    C: ColorType,
    [C::Inner]: TiffValue,
{
    let mut encoder = encoder.with_compression(Compression::Deflate(DeflateLevel::Balanced));
    let mut image = encoder.new_image::<C>(cols, rows)?;
    let dir = image.encoder();
    dir.write_tag(Tag::ModelPixelScaleTag, &geo.scale[..])?;
    dir.write_tag(Tag::ModelTiepointTag, &geo.tiepoint[..])?;
    dir.write_tag(Tag::GeoKeyDirectoryTag, &geo.keys[..])?;
    if !geo.ascii.is_empty() {
        dir.write_tag(Tag::GeoAsciiParamsTag, geo.ascii.as_str())?;
    }
    dir.write_tag(Tag::GdalNodata, "nan")?;
    image.write_data(data)
}

/// Writes a single-band, DEFLATE-compressed, north-up GeoTIFF (PixelIsArea,
/// NoData "nan") through a `.tmp` file renamed into place. A south-up DEM
/// is written with its rows reversed.
pub fn write(path: &Path, dem: &Dem, sample: SampleType) -> Result<(), TerrainError> {
    let (cols, rows) = (dem.cols(), dem.rows());
    let (w, h) = match (u32::try_from(cols), u32::try_from(rows)) {
        (Ok(w), Ok(h)) => (w, h),
        _ => {
            return Err(unsupported(
                path,
                format!("{cols} x {rows} cells: a TIFF holds at most 2^32 - 1 per side"),
            ));
        }
    };
    let t = dem.transform();
    let south_up = t.cell_y > 0.0;
    let top = if south_up {
        t.origin_y + rows as f64 * t.cell_y
    } else {
        t.origin_y
    };
    let (keys, ascii) = key_directory(dem.crs());
    let geo = GeoTags {
        scale: [t.cell_x, t.cell_y.abs(), 0.0],
        tiepoint: [0.0, 0.0, 0.0, t.origin_x, top, 0.0],
        keys,
        ascii,
    };
    let z = dem.values();
    let north_up_rows = || {
        (0..rows).flat_map(move |r| {
            let src = if south_up { rows - 1 - r } else { r };
            z[src * cols..(src + 1) * cols].iter().copied()
        })
    };
    let bytes = match sample {
        SampleType::F32 => 4,
        SampleType::F64 => 8,
    };
    // Classic TIFF offsets are 32-bit; DEFLATE may not shrink noise, so
    // the raw size decides. GDAL and QGIS read BigTIFF.
    let big = (cols * rows).saturating_mul(bytes) > 4_000_000_000;
    if sample == SampleType::F32 {
        if let Some(v) = z.iter().find(|v| v.abs() > f32::MAX as f64) {
            return Err(TerrainError::invalid(
                path.display().to_string(),
                format!("value {v} does not fit in Float32: write it as Float64"),
            ));
        }
    }

    let err = |e: TiffError| match e {
        TiffError::IoError(e) => e,
        e => std::io::Error::other(e.to_string()),
    };
    replace_atomically(path, |file| {
        let mut out = BufWriter::new(file);
        let r = match (sample, big) {
            (SampleType::F32, false) => {
                let data: Vec<f32> = north_up_rows().map(|v| v as f32).collect();
                TiffEncoder::<_, TiffKindStandard>::new_generic(&mut out)
                    .and_then(|e| encode::<_, _, Gray32Float>(e, w, h, &data, &geo))
            }
            (SampleType::F32, true) => {
                let data: Vec<f32> = north_up_rows().map(|v| v as f32).collect();
                TiffEncoder::<_, TiffKindBig>::new_generic(&mut out)
                    .and_then(|e| encode::<_, _, Gray32Float>(e, w, h, &data, &geo))
            }
            (SampleType::F64, false) => {
                let data: Vec<f64> = north_up_rows().collect();
                TiffEncoder::<_, TiffKindStandard>::new_generic(&mut out)
                    .and_then(|e| encode::<_, _, Gray64Float>(e, w, h, &data, &geo))
            }
            (SampleType::F64, true) => {
                let data: Vec<f64> = north_up_rows().collect();
                TiffEncoder::<_, TiffKindBig>::new_generic(&mut out)
                    .and_then(|e| encode::<_, _, Gray64Float>(e, w, h, &data, &geo))
            }
        };
        r.map_err(err)?;
        out.flush()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{data_bundle, describe};
    use std::path::PathBuf;
    use tiff::encoder::colortype::GrayI16;

    /// A tag to add to a hand-made TIFF.
    enum Extra {
        Doubles(u16, Vec<f64>),
        Shorts(u16, Vec<u16>),
        Ascii(u16, &'static str),
    }

    /// A TIFF written with the plain encoder plus `extra` tags.
    fn plain_tiff<C: ColorType>(path: &Path, w: u32, h: u32, data: &[C::Inner], extra: &[Extra])
    where
        [C::Inner]: TiffValue,
    {
        let mut file = std::fs::File::create(path).unwrap();
        let mut enc = TiffEncoder::new(&mut file).unwrap();
        let mut image = enc.new_image::<C>(w, h).unwrap();
        for e in extra {
            let dir = image.encoder();
            match e {
                Extra::Doubles(t, v) => dir.write_tag(Tag::Unknown(*t), &v[..]),
                Extra::Shorts(t, v) => dir.write_tag(Tag::Unknown(*t), &v[..]),
                Extra::Ascii(t, v) => dir.write_tag(Tag::Unknown(*t), *v),
            }
            .unwrap();
        }
        image.write_data(data).unwrap();
    }

    fn geo_tags(keys: Vec<u16>) -> Vec<Extra> {
        vec![
            Extra::Doubles(33550, vec![10.0, 5.0, 0.0]),
            Extra::Doubles(33922, vec![0.0, 0.0, 0.0, 1000.0, 2000.0, 0.0]),
            Extra::Shorts(34735, keys),
        ]
    }

    fn refused(path: &Path) -> String {
        match read(path) {
            Ok(d) => panic!(
                "{}: accepted as {} x {}",
                path.display(),
                d.cols(),
                d.rows()
            ),
            Err(e) => e.to_string(),
        }
    }

    fn sample_dem(crs: Crs) -> Dem {
        let (cols, rows) = (13, 7);
        let t = GeoTransform {
            origin_x: 376_313.655_454_263_5,
            origin_y: 3_807_917.827_628_375_5,
            cell_x: 30.0,
            cell_y: -30.0,
        };
        let mut z: Vec<f64> = (0..cols * rows)
            .map(|i| 315.0 + i as f64 * 2.718_4 + 1e-3 / (1.0 + i as f64))
            .collect();
        for i in [0, 5, 17, 90] {
            z[i] = f64::NAN;
        }
        Dem::new(cols, rows, z, t, crs).unwrap()
    }

    #[test]
    fn geotiff_round_trip_f32_and_f64() {
        let dir = tempfile::tempdir().unwrap();
        let crs = Crs {
            name: Some("WGS 84 / UTM zone 11N".into()),
            ..Crs::from_epsg(32611)
        };
        let dem = sample_dem(crs.clone());
        for sample in [SampleType::F32, SampleType::F64] {
            let p = dir.path().join(format!("{sample:?}.tif"));
            write(&p, &dem, sample).unwrap();
            assert!(!dir.path().join(format!("{sample:?}.tif.tmp")).exists());
            let back = read(&p).unwrap();
            assert_eq!((back.cols(), back.rows()), (dem.cols(), dem.rows()));
            assert_eq!(back.transform(), dem.transform());
            assert_eq!(back.crs(), &crs);
            assert_eq!(back.source.as_deref(), Some(p.as_path()));
            for (a, b) in dem.values().iter().zip(back.values()) {
                assert_eq!(a.is_nan(), b.is_nan());
                if !a.is_nan() {
                    match sample {
                        SampleType::F32 => assert_eq!(*a as f32 as f64, *b),
                        SampleType::F64 => assert_eq!(a, b),
                    }
                }
            }
        }
        // No CRS stays no CRS; a geographic one keeps its code.
        let p = dir.path().join("none.tif");
        write(&p, &sample_dem(Crs::unknown()), SampleType::F32).unwrap();
        assert_eq!(read(&p).unwrap().crs(), &Crs::unknown());
        write(&p, &sample_dem(Crs::from_epsg(4326)), SampleType::F32).unwrap();
        assert_eq!(read(&p).unwrap().crs(), &Crs::from_epsg(4326));
    }

    #[test]
    fn geotiff_tags_follow_the_spec() {
        let dir = tempfile::tempdir().unwrap();
        let crs = Crs {
            name: Some("WGS 84 / UTM zone 11N".into()),
            ..Crs::from_epsg(32611)
        };
        let p = dir.path().join("tags.tif");
        write(&p, &sample_dem(crs), SampleType::F32).unwrap();
        let mut dec = Decoder::new(std::fs::File::open(&p).unwrap()).unwrap();
        let keys = dec.get_tag_u16_vec(Tag::GeoKeyDirectoryTag).unwrap();
        let name_len = "WGS 84 / UTM zone 11N|".len() as u16;
        #[rustfmt::skip]
        let expected = vec![
            1, 1, 0, 4,
            1024, 0, 1, 1,
            1025, 0, 1, 1,
            1026, 34737, name_len, 0,
            3072, 0, 1, 32611,
        ];
        assert_eq!(keys, expected);
        assert_eq!(
            dec.get_tag_ascii_string(Tag::GeoAsciiParamsTag).unwrap(),
            "WGS 84 / UTM zone 11N|"
        );
        assert_eq!(dec.get_tag_ascii_string(Tag::GdalNodata).unwrap(), "nan");
        assert_eq!(dec.get_tag_u32(Tag::Compression).unwrap(), 8);
        assert_eq!(dec.get_tag_u32(Tag::SampleFormat).unwrap(), 3);
        assert_eq!(
            dec.get_tag_f64_vec(Tag::ModelPixelScaleTag).unwrap(),
            vec![30.0, 30.0, 0.0]
        );
        assert_eq!(
            dec.get_tag_f64_vec(Tag::ModelTiepointTag).unwrap(),
            vec![
                0.0,
                0.0,
                0.0,
                376_313.655_454_263_5,
                3_807_917.827_628_375_5,
                0.0
            ]
        );
    }

    #[test]
    fn geotiff_keeps_a_crs_known_only_as_wkt() {
        // ESRI .prj text has no AUTHORITY, hence no EPSG code.
        let wkt = r#"PROJCS["WGS_1984_UTM_Zone_11N",GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,298.257223563]],PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],PARAMETER["False_Easting",500000.0],PARAMETER["False_Northing",0.0],PARAMETER["Central_Meridian",-117.0],PARAMETER["Scale_Factor",0.9996],PARAMETER["Latitude_Of_Origin",0.0],UNIT["Meter",1.0]]"#;
        let crs = Crs::from_wkt(wkt);
        assert_eq!(crs.epsg, None);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("wkt.tif");
        write(&p, &sample_dem(crs.clone()), SampleType::F32).unwrap();
        assert_eq!(read(&p).unwrap().crs(), &crs);

        let mut dec = Decoder::new(std::fs::File::open(&p).unwrap()).unwrap();
        let pe = format!("ESRI PE String = {wkt}|");
        #[rustfmt::skip]
        let expected = vec![
            1, 1, 0, 3,
            1024, 0, 1, 32767,
            1025, 0, 1, 1,
            3073, 34737, pe.len() as u16, 0,
        ];
        assert_eq!(
            dec.get_tag_u16_vec(Tag::GeoKeyDirectoryTag).unwrap(),
            expected
        );
        assert_eq!(
            dec.get_tag_ascii_string(Tag::GeoAsciiParamsTag).unwrap(),
            pe
        );

        // With a code, the code is the CRS and the WKT is not repeated.
        let coded = Crs {
            epsg: Some(32611),
            ..crs
        };
        write(&p, &sample_dem(coded), SampleType::F32).unwrap();
        let back = read(&p).unwrap();
        assert_eq!(back.crs().epsg, Some(32611));
        assert_eq!(back.crs().wkt, None);
        assert_eq!(back.crs().name.as_deref(), Some("WGS_1984_UTM_Zone_11N"));
    }

    #[test]
    fn geotiff_writes_south_up_as_north_up() {
        let dir = tempfile::tempdir().unwrap();
        let n = sample_dem(Crs::from_epsg(32611));
        let (cols, rows) = (n.cols(), n.rows());
        let t = n.transform();
        let flipped: Vec<f64> = (0..rows)
            .rev()
            .flat_map(|r| n.values()[r * cols..(r + 1) * cols].to_vec())
            .collect();
        let south = GeoTransform {
            origin_y: t.origin_y + rows as f64 * t.cell_y,
            cell_y: -t.cell_y,
            ..t
        };
        let s = Dem::new(cols, rows, flipped, south, n.crs().clone()).unwrap();
        let p = dir.path().join("s.tif");
        write(&p, &s, SampleType::F64).unwrap();
        let back = read(&p).unwrap();
        assert_eq!(back.transform(), t);
        assert_eq!(back.values().len(), n.values().len());
        for (a, b) in n.values().iter().zip(back.values()) {
            assert!(a == b || (a.is_nan() && b.is_nan()));
        }
    }

    #[test]
    fn geotiff_reads_integer_point_and_matrix_rasters() {
        let dir = tempfile::tempdir().unwrap();
        // Int16 with NoData 32767, PixelIsPoint, a user-defined projected CRS.
        let mut data: Vec<i16> = (0..12).map(|i| 300 + i).collect();
        data[4] = 32767;
        let mut tags = geo_tags(vec![
            1, 1, 0, 4, 1024, 0, 1, 1, 1025, 0, 1, 2, 3072, 0, 1, 32767, 3073, 34737, 11, 0,
        ]);
        tags.push(Extra::Ascii(34737, "My UTM grid|"));
        tags.push(Extra::Ascii(42113, "32767"));
        let p = dir.path().join("i16.tif");
        plain_tiff::<GrayI16>(&p, 4, 3, &data, &tags);
        let d = read(&p).unwrap();
        let t = d.transform();
        assert_eq!(
            (t.origin_x, t.origin_y, t.cell_x, t.cell_y),
            (995.0, 2002.5, 10.0, -5.0)
        );
        assert_eq!(d.get(0, 1), None);
        assert_eq!(d.get(3, 2), Some(311.0));
        assert_eq!(d.crs().kind, CrsKind::Projected);
        assert_eq!(d.crs().epsg, None);
        assert_eq!(d.crs().name.as_deref(), Some("My UTM grid"));

        // Geographic: the EPSG is GeographicType, not a stray ProjectedCSType.
        let tags = geo_tags(vec![
            1, 1, 0, 3, 1024, 0, 1, 2, 2048, 0, 1, 4326, 3072, 0, 1, 32611,
        ]);
        plain_tiff::<Gray32Float>(&p, 3, 2, &[1.0; 6], &tags);
        assert_eq!(read(&p).unwrap().crs(), &Crs::from_epsg(4326));

        // A ModelTransformation without rotation.
        #[rustfmt::skip]
        let m = vec![2.0, 0.0, 0.0, 500.0, 0.0, -3.0, 0.0, 900.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        plain_tiff::<Gray64Float>(&p, 3, 2, &[1.0; 6], &[Extra::Doubles(34264, m.clone())]);
        let t = read(&p).unwrap().transform();
        assert_eq!(
            (t.origin_x, t.origin_y, t.cell_x, t.cell_y),
            (500.0, 900.0, 2.0, -3.0)
        );

        // Rotated: refused, pointing at gdalwarp.
        let mut r = m;
        r[1] = 0.5;
        plain_tiff::<Gray64Float>(&p, 3, 2, &[1.0; 6], &[Extra::Doubles(34264, r)]);
        let e = read(&p).unwrap_err();
        assert!(
            matches!(e, TerrainError::Unsupported { .. }) && e.to_string().contains("gdalwarp"),
            "{e}"
        );
    }

    #[test]
    fn geotiff_refuses_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.tif");

        std::fs::write(&p, "ncols 3\nnrows 2\n").unwrap();
        assert!(refused(&p).contains("not a TIFF"));
        std::fs::write(&p, "").unwrap();
        assert!(refused(&p).contains("not a TIFF"));

        plain_tiff::<Gray32Float>(&p, 3, 2, &[1.0; 6], &[]);
        let e = refused(&p);
        assert!(
            e.contains("no georeference") && e.contains("expected a GeoTIFF"),
            "{e}"
        );

        for scale in [
            vec![0.0, 5.0, 0.0],
            vec![f64::NAN, 5.0, 0.0],
            vec![10.0, 0.0, 0.0],
        ] {
            let tags = [
                Extra::Doubles(33550, scale),
                Extra::Doubles(33922, vec![0.0, 0.0, 0.0, 1000.0, 2000.0, 0.0]),
            ];
            plain_tiff::<Gray32Float>(&p, 3, 2, &[1.0; 6], &tags);
            assert!(refused(&p).contains("ModelPixelScale"));
        }
        // Short and inconsistent tag arrays.
        let tags = [
            Extra::Doubles(33550, vec![10.0, 5.0, 0.0]),
            Extra::Doubles(33922, vec![0.0, 0.0, 0.0]),
        ];
        plain_tiff::<Gray32Float>(&p, 3, 2, &[1.0; 6], &tags);
        assert!(refused(&p).contains("ModelTiepoint"));
        let mut tags = geo_tags(vec![
            1, 1, 0, 200, 1026, 34737, 5000, 9000, 3072, 34735, 1, 9999,
        ]);
        tags.push(Extra::Ascii(34737, "ab|"));
        plain_tiff::<Gray32Float>(&p, 3, 2, &[1.0; 6], &tags);
        assert_eq!(read(&p).unwrap().crs(), &Crs::unknown());
        // Infinite cells are neither elevations nor NoData.
        plain_tiff::<Gray32Float>(
            &p,
            3,
            2,
            &[1.0, f32::INFINITY, 1.0, 1.0, 1.0, 1.0],
            &geo_tags(vec![]),
        );
        assert!(refused(&p).contains("inf"));

        // Truncated GeoTIFFs.
        let good = dir.path().join("good.tif");
        write(&good, &sample_dem(Crs::from_epsg(32611)), SampleType::F32).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        for cut in [bytes.len() / 2, bytes.len() - 20, 100, 9, 3] {
            std::fs::write(&p, &bytes[..cut]).unwrap();
            let e = refused(&p);
            assert!(e.contains("not a readable GeoTIFF"), "cut at {cut}: {e}");
        }
        assert!(matches!(
            read(&dir.path().join("absent.tif")),
            Err(TerrainError::Io { .. })
        ));
    }

    /// Little-endian classic TIFF: sets the (single) value of a tag in the
    /// first IFD.
    fn patch_tag(bytes: &mut [u8], tag: u16, value: u32) {
        let ifd = u32::from_le_bytes(bytes[4..8].try_into().unwrap()) as usize;
        let n = u16::from_le_bytes(bytes[ifd..ifd + 2].try_into().unwrap()) as usize;
        for i in 0..n {
            let e = ifd + 2 + 12 * i;
            if u16::from_le_bytes(bytes[e..e + 2].try_into().unwrap()) == tag {
                match u16::from_le_bytes(bytes[e + 2..e + 4].try_into().unwrap()) {
                    3 => bytes[e + 8..e + 10].copy_from_slice(&(value as u16).to_le_bytes()),
                    _ => bytes[e + 8..e + 12].copy_from_slice(&value.to_le_bytes()),
                }
                return;
            }
        }
        panic!("no tag {tag}");
    }

    #[test]
    fn geotiff_refuses_absurd_sizes_and_sample_formats() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.tif");
        let good = dir.path().join("good.tif");
        write(&good, &sample_dem(Crs::from_epsg(32611)), SampleType::F32).unwrap();
        let bytes = std::fs::read(&good).unwrap();

        let mut b = bytes.clone();
        patch_tag(&mut b, 256, 100_000);
        patch_tag(&mut b, 257, 100_000);
        patch_tag(&mut b, 278, 100_000);
        std::fs::write(&p, &b).unwrap();
        let e = refused(&p);
        assert!(e.contains("more than"), "{e}");
        // Within MAX_CELLS but far more than a small file can hold.
        let mut b = bytes.clone();
        patch_tag(&mut b, 256, 40_000);
        patch_tag(&mut b, 257, 40_000);
        patch_tag(&mut b, 278, 40_000);
        std::fs::write(&p, &b).unwrap();
        assert!(refused(&p).contains("truncated or corrupt"));

        let mut b = bytes.clone();
        patch_tag(&mut b, 262, 0);
        std::fs::write(&p, &b).unwrap();
        assert!(refused(&p).contains("WhiteIsZero"));

        for format in [4, 5, 6] {
            let mut b = bytes.clone();
            patch_tag(&mut b, 339, format);
            std::fs::write(&p, &b).unwrap();
            let e = read(&p).unwrap_err();
            assert!(
                matches!(
                    e,
                    TerrainError::Unsupported { .. } | TerrainError::Format { .. }
                ),
                "{e}"
            );
        }
    }

    /// Damaged bytes anywhere give an error or a DEM, never a panic.
    #[test]
    fn geotiff_survives_damaged_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("good.tif");
        write(&good, &sample_dem(Crs::from_epsg(32611)), SampleType::F32).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        let p = dir.path().join("damaged.tif");
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let (mut ok, mut refused) = (0, 0);
        for _ in 0..1500 {
            let mut b = bytes.clone();
            for _ in 0..1 + next() % 4 {
                let at = (next() % b.len() as u64) as usize;
                b[at] = next() as u8;
            }
            std::fs::write(&p, &b).unwrap();
            match std::panic::catch_unwind(|| read(&p)) {
                Ok(Ok(_)) => ok += 1,
                Ok(Err(_)) => refused += 1,
                Err(_) => panic!("panicked on damaged bytes; saved in {}", p.display()),
            }
        }
        println!("damaged GeoTIFFs: {ok} read, {refused} refused");
    }

    fn bundle_file(data: &Path, rel: &str) -> PathBuf {
        let p = data.join(rel);
        assert!(p.is_file(), "{}: missing from the data bundle", p.display());
        p
    }

    #[test]
    fn geotiff_reads_malpasset() {
        let Some(data) = data_bundle("geotiff_reads_malpasset") else {
            return;
        };
        let p = bundle_file(&data, "dem/malpasset/malpasset_bottom_20m.tif");
        let d = read(&p).unwrap();
        describe(&p, &d);
        assert_eq!((d.cols(), d.rows()), (863, 461));
        let t = d.transform();
        assert_eq!(
            (t.origin_x, t.origin_y, t.cell_x, t.cell_y),
            (520.0, 6860.0, 20.0, -20.0)
        );
        assert_eq!(d.crs().epsg, None);
        let s = d.stats();
        assert!(s.min > -25.0 && s.max < 105.0, "{s:?}");
        assert!(s.nodata_fraction > 0.1 && s.nodata_fraction < 0.99, "{s:?}");

        // The ASCII grid of the same raster: same cells to its 2 decimals.
        let pa = bundle_file(&data, "dem/malpasset/malpasset_bottom_20m.asc");
        let a = crate::ascii_grid::read(&pa).unwrap();
        assert_eq!((a.cols(), a.rows()), (d.cols(), d.rows()));
        assert_eq!(a.transform(), d.transform());
        let mut worst = 0.0_f64;
        for (i, (x, y)) in d.values().iter().zip(a.values()).enumerate() {
            assert_eq!(x.is_nan(), y.is_nan(), "NoData differs at cell {i}");
            if !x.is_nan() {
                worst = worst.max((x - y).abs());
            }
        }
        println!("malpasset 20 m: tif and asc agree within {worst:.4} m");
        assert!(worst <= 0.01, "{worst}");

        let p = bundle_file(&data, "dem/malpasset/malpasset_bottom_10m.tif");
        let d10 = read(&p).unwrap();
        describe(&p, &d10);
        assert_eq!((d10.cols(), d10.rows()), (1726, 922));
        assert_eq!(d10.cell_size(), (10.0, 10.0));
        assert_eq!(d10.bounds(), d.bounds());
    }

    #[test]
    fn geotiff_reads_bigtujunga() {
        let Some(data) = data_bundle("geotiff_reads_bigtujunga") else {
            return;
        };
        let p = bundle_file(&data, "dem/bigtujunga/bigtujunga.tif");
        let d = read(&p).unwrap();
        describe(&p, &d);
        assert_eq!((d.cols(), d.rows()), (1197, 643));
        assert_eq!(d.cell_size(), (30.0, 30.0));
        assert_eq!(d.crs().kind, CrsKind::Projected);
        assert_eq!(d.crs().epsg, Some(32611));
        let s = d.stats();
        assert!(
            (s.min - 315.0).abs() < 1.0 && (s.max - 2295.0).abs() < 1.0,
            "{s:?}"
        );
        assert!(d.values().iter().all(|&v| v != 32767.0));

        // The 30 m crop is cut from the same grid.
        let c = crate::ascii_grid::read(&bundle_file(
            &data,
            "dem/bigtujunga/bigtujunga_dam_crop_30m.asc",
        ))
        .unwrap();
        let (mut same, mut differ) = (0, 0);
        for row in 0..c.rows() {
            for col in 0..c.cols() {
                let (x, y) = c.centre(col, row);
                let (tc, tr) = d.cell_of(x, y).unwrap();
                if c.get(col, row) == d.get(tc, tr) {
                    same += 1;
                } else {
                    differ += 1;
                }
            }
        }
        println!("30 m crop against the tif: {same} cells equal, {differ} differ");
        assert_eq!(differ, 0);
    }
}
