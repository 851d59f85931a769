//! ESRI ASCII grids (`.asc`), with the CRS from a `.prj` beside them.
//!
//! A header of `key value` lines (ncols, nrows, xllcorner or xllcenter,
//! yllcorner or yllcenter, cellsize or dx and dy, NODATA_value) followed by
//! nrows x ncols numbers, northernmost row first. Rows need not be one per
//! line: only the total count matters.

use crate::dem::{Crs, Dem, GeoTransform, MAX_CELLS};
use crate::error::TerrainError;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

const FORMAT: &str = "ESRI ASCII grid";

/// NoData marker on write: what GDAL and ArcGIS write, and not an elevation.
const NODATA_OUT: f64 = -9999.0;

const HEADER_KEYS: &str = "ncols, nrows, xllcorner or xllcenter, yllcorner or yllcenter, cellsize (or dx and dy), NODATA_value";

fn format_error(path: &Path, message: impl Into<String>) -> TerrainError {
    TerrainError::Format {
        file: path.to_path_buf(),
        format: FORMAT,
        message: message.into(),
    }
}

fn io_error(path: &Path, source: std::io::Error) -> TerrainError {
    TerrainError::Io {
        file: path.to_path_buf(),
        source,
    }
}

/// Puts the file name, not "DEM", on the errors of [`Dem::new`].
pub(crate) fn name_the_file(path: &Path, e: TerrainError) -> TerrainError {
    match e {
        TerrainError::Invalid { message, .. } => TerrainError::Invalid {
            what: path.display().to_string(),
            message,
        },
        e => e,
    }
}

/// The header as read: each key with the line it was on.
#[derive(Default)]
struct Header {
    ncols: Option<(usize, u64)>,
    nrows: Option<(usize, u64)>,
    xllcorner: Option<(usize, f64)>,
    xllcenter: Option<(usize, f64)>,
    yllcorner: Option<(usize, f64)>,
    yllcenter: Option<(usize, f64)>,
    cellsize: Option<(usize, f64)>,
    dx: Option<(usize, f64)>,
    dy: Option<(usize, f64)>,
    nodata: Option<(usize, f64)>,
}

/// Reads an ESRI ASCII grid; NoData cells become NaN. The CRS comes from
/// `<stem>.prj` (or `.PRJ`) when there is one.
pub fn read(path: &Path) -> Result<Dem, TerrainError> {
    let bytes = std::fs::read(path).map_err(|e| io_error(path, e))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        format_error(
            path,
            format!(
                "byte {} is not text (invalid UTF-8): expected an ASCII grid",
                e.valid_up_to()
            ),
        )
    })?;
    let (cols, rows, z, transform) = parse(path, text)?;
    let crs = read_prj(path)?;
    Dem::new(cols, rows, z, transform, crs)
        .map(|d| d.with_source(path))
        .map_err(|e| name_the_file(path, e))
}

fn parse(path: &Path, text: &str) -> Result<(usize, usize, Vec<f64>, GeoTransform), TerrainError> {
    let err = |m: String| format_error(path, m);
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l)).peekable();
    let mut h = Header::default();

    // Header lines start with a word; the first line that starts with a
    // number (or "nan") is data.
    while let Some(&(n, line)) = lines.peek() {
        let mut tokens = line.split_ascii_whitespace();
        let Some(key) = tokens.next() else {
            lines.next();
            continue;
        };
        if !key.starts_with(|c: char| c.is_ascii_alphabetic()) || key.parse::<f64>().is_ok() {
            break;
        }
        lines.next();
        let value = tokens
            .next()
            .ok_or_else(|| err(format!("line {n}: header key '{key}' has no value")))?;
        if let Some(extra) = tokens.next() {
            return Err(err(format!(
                "line {n}: '{extra}' after '{key} {value}': expected one value per header line"
            )));
        }
        let lower = key.to_ascii_lowercase();
        let whole = |v: &str| {
            v.parse::<u64>().map_err(|_| {
                err(format!(
                    "line {n}: {key} '{v}': expected a whole number of cells"
                ))
            })
        };
        let real = |v: &str| match v.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => Err(err(format!("line {n}: {key} '{v}' is not a finite number"))),
        };
        let nodata = |v: &str| {
            v.parse::<f64>()
                .map_err(|_| err(format!("line {n}: {key} '{v}' is not a number")))
        };
        fn set<T>(slot: &mut Option<(usize, T)>, n: usize, v: T) -> Result<(), usize> {
            match slot {
                Some((first, _)) => Err(*first),
                None => {
                    *slot = Some((n, v));
                    Ok(())
                }
            }
        }
        let r = match lower.as_str() {
            "ncols" => set(&mut h.ncols, n, whole(value)?),
            "nrows" => set(&mut h.nrows, n, whole(value)?),
            "xllcorner" => set(&mut h.xllcorner, n, real(value)?),
            "xllcenter" => set(&mut h.xllcenter, n, real(value)?),
            "yllcorner" => set(&mut h.yllcorner, n, real(value)?),
            "yllcenter" => set(&mut h.yllcenter, n, real(value)?),
            "cellsize" => set(&mut h.cellsize, n, nodata(value)?),
            "dx" => set(&mut h.dx, n, nodata(value)?),
            "dy" => set(&mut h.dy, n, nodata(value)?),
            "nodata_value" | "nodata" => set(&mut h.nodata, n, nodata(value)?),
            _ => {
                return Err(err(format!(
                    "line {n}: unknown header key '{key}': expected {HEADER_KEYS}"
                )));
            }
        };
        if let Err(first) = r {
            return Err(err(format!(
                "line {n}: {key} given again (first on line {first})"
            )));
        }
    }

    let missing = |what: &str| {
        err(format!(
            "the header has no {what}: expected {HEADER_KEYS} before the values"
        ))
    };
    let (_, ncols) = h.ncols.ok_or_else(|| missing("ncols"))?;
    let (_, nrows) = h.nrows.ok_or_else(|| missing("nrows"))?;
    let too_big = || {
        err(format!(
            "ncols {ncols} x nrows {nrows} cells: more than the {MAX_CELLS} this reader accepts"
        ))
    };
    let cols = usize::try_from(ncols).map_err(|_| too_big())?;
    let rows = usize::try_from(nrows).map_err(|_| too_big())?;
    // Checked before anything is allocated.
    let cells = cols
        .checked_mul(rows)
        .filter(|&c| c <= MAX_CELLS)
        .ok_or_else(too_big)?;
    if cols < 2 || rows < 2 {
        return Err(err(format!(
            "ncols {cols} x nrows {rows}: a DEM needs at least 2 x 2 cells"
        )));
    }

    let (cell_x, cell_y) = match (h.dx, h.dy, h.cellsize) {
        (Some((_, dx)), Some((_, dy)), _) => (dx, dy),
        (None, None, Some((_, c))) => (c, c),
        (Some(_), None, _) => return Err(missing("dy (there is a dx)")),
        (None, Some(_), _) => return Err(missing("dx (there is a dy)")),
        (None, None, None) => return Err(missing("cellsize")),
    };
    for (name, v) in [("cell width", cell_x), ("cell height", cell_y)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(err(format!("{name} {v}: expected a finite number > 0")));
        }
    }
    let x0 = match (h.xllcorner, h.xllcenter) {
        (Some((_, x)), None) => x,
        (None, Some((_, x))) => x - 0.5 * cell_x,
        (Some(_), Some((n, _))) => {
            return Err(err(format!(
                "line {n}: both xllcorner and xllcenter: expected one of them"
            )));
        }
        (None, None) => return Err(missing("xllcorner or xllcenter")),
    };
    let y0 = match (h.yllcorner, h.yllcenter) {
        (Some((_, y)), None) => y,
        (None, Some((_, y))) => y - 0.5 * cell_y,
        (Some(_), Some((n, _))) => {
            return Err(err(format!(
                "line {n}: both yllcorner and yllcenter: expected one of them"
            )));
        }
        (None, None) => return Err(missing("yllcorner or yllcenter")),
    };
    let nodata = h.nodata.map(|(_, v)| v);

    // Every value takes at least two bytes, which bounds the allocation by
    // the file size whatever the header claims.
    let mut z = Vec::with_capacity(cells.min(text.len() / 2 + 1));
    let mut last_line = 0;
    for (n, line) in lines.by_ref() {
        last_line = n;
        for (i, token) in line.split_ascii_whitespace().enumerate() {
            if z.len() == cells {
                let extra = 1
                    + line.split_ascii_whitespace().skip(i + 1).count()
                    + lines
                        .map(|(_, l)| l.split_ascii_whitespace().count())
                        .sum::<usize>();
                return Err(err(format!(
                    "ncols {cols} x nrows {rows}: expected {cells} values, found {} (the first extra one is on line {n}, value {})",
                    cells + extra,
                    i + 1
                )));
            }
            let v: f64 = token.parse().map_err(|_| {
                err(format!(
                    "line {n}, value {}: '{token}' is not a number",
                    i + 1
                ))
            })?;
            if v.is_infinite() {
                return Err(err(format!(
                    "line {n}, value {}: '{token}' is not a finite number",
                    i + 1
                )));
            }
            z.push(if Some(v) == nodata { f64::NAN } else { v });
        }
    }
    if z.len() < cells {
        return Err(err(format!(
            "ncols {cols} x nrows {rows}: expected {cells} values, found {} (the file ends on line {last_line})",
            z.len()
        )));
    }

    let transform = GeoTransform {
        origin_x: x0,
        origin_y: y0 + rows as f64 * cell_y,
        cell_x,
        cell_y: -cell_y,
    };
    Ok((cols, rows, z, transform))
}

/// The `.prj` beside a grid, if any.
fn prj_path(path: &Path) -> Option<PathBuf> {
    ["prj", "PRJ"]
        .iter()
        .map(|ext| path.with_extension(ext))
        .find(|p| p.is_file())
}

fn read_prj(path: &Path) -> Result<Crs, TerrainError> {
    let Some(prj) = prj_path(path) else {
        return Ok(Crs::unknown());
    };
    let bytes = std::fs::read(&prj).map_err(|e| io_error(&prj, e))?;
    let text = String::from_utf8_lossy(&bytes);
    Ok(if text.trim().is_empty() {
        Crs::unknown()
    } else {
        Crs::from_wkt(&text)
    })
}

/// Runs `write` on `<path>.tmp`, then renames that over `path`, so that a
/// reader never sees half a file.
pub(crate) fn replace_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<(), TerrainError> {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    let tmp = path.with_file_name(name);
    let result = std::fs::File::create(&tmp)
        .and_then(|mut f| {
            write(&mut f)?;
            f.sync_all()
        })
        .and_then(|()| std::fs::rename(&tmp, path));
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        // The one I/O variant says "cannot read": say what failed.
        let what = std::io::Error::new(e.kind(), format!("writing {}: {e}", tmp.display()));
        io_error(path, what)
    })
}

/// Shortest text that reads back as the same f32 when the value is one,
/// else as the same f64.
fn push_value(out: &mut String, v: f64) {
    let a = v.abs();
    // Plain notation for ordinary elevations; exponents only at the extremes,
    // where `{}` would print dozens of zeros.
    let exp = v != 0.0 && !(1e-4..1e15).contains(&a);
    let f = v as f32;
    let _ = match (f as f64 == v, exp) {
        (true, false) => write!(out, "{f}"),
        (true, true) => write!(out, "{f:e}"),
        (false, false) => write!(out, "{v}"),
        (false, true) => write!(out, "{v:e}"),
    };
}

/// Writes an ESRI ASCII grid (north-up, NoData -9999) and, when the CRS has
/// well-known text, a `.prj` beside it. Cells must be square.
pub fn write(path: &Path, dem: &Dem) -> Result<(), TerrainError> {
    let (cols, rows) = (dem.cols(), dem.rows());
    let t = dem.transform();
    let (dx, dy) = dem.cell_size();
    if (dx - dy).abs() > 1e-9 * dx {
        return Err(TerrainError::Unsupported {
            file: path.to_path_buf(),
            message: format!(
                "cells are {dx} x {dy}: an ESRI ASCII grid has square cells; write a GeoTIFF or resample the DEM first"
            ),
        });
    }
    // A south-up DEM is written with its rows reversed.
    let south_up = t.cell_y > 0.0;
    let yll = if south_up {
        t.origin_y
    } else {
        t.origin_y + rows as f64 * t.cell_y
    };
    let z = dem.values();
    if z.contains(&NODATA_OUT) {
        tracing::warn!(
            "{}: some cells are exactly {NODATA_OUT}, the NoData marker: they will read back as NoData",
            path.display()
        );
    }

    let mut out = String::with_capacity(cols * rows * 8 + 200);
    let _ = write!(
        out,
        "ncols {cols}\nnrows {rows}\nxllcorner {}\nyllcorner {yll}\ncellsize {dx}\nNODATA_value {NODATA_OUT}\n",
        t.origin_x
    );
    for r in 0..rows {
        let src = if south_up { rows - 1 - r } else { r };
        for (c, &v) in z[src * cols..(src + 1) * cols].iter().enumerate() {
            if c > 0 {
                out.push(' ');
            }
            push_value(&mut out, if v.is_nan() { NODATA_OUT } else { v });
        }
        out.push('\n');
    }

    if let Some(wkt) = &dem.crs().wkt {
        let prj = path.with_extension("prj");
        replace_atomically(&prj, |f| f.write_all(wkt.as_bytes()))?;
    } else if let Some(stale) = prj_path(path) {
        tracing::warn!(
            "{}: left in place, but the grid written beside it has no CRS text",
            stale.display()
        );
    }
    replace_atomically(path, |f| f.write_all(out.as_bytes()))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::dem::CrsKind;

    use crate::test_support::{data_bundle, describe};

    fn write_text(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn message(r: Result<Dem, TerrainError>) -> String {
        match r {
            Ok(_) => panic!("accepted a bad grid"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn ascii_grid_round_trip_keeps_values_nodata_and_prj() {
        let dir = tempfile::tempdir().unwrap();
        let (cols, rows) = (7, 5);
        let t = GeoTransform {
            origin_x: 387_473.655_454_263_5,
            origin_y: 3_798_527.827_628_375_5,
            cell_x: 30.0,
            cell_y: -30.0,
        };
        let mut z: Vec<f64> = (0..cols * rows)
            .map(|i| 1400.0 + i as f64 * 1.37 - (i % 3) as f64 * 1e-7)
            .collect();
        z[3] = f64::NAN;
        z[20] = f64::NAN;
        z[4] = 12.3_f32 as f64;
        z[5] = -0.000_012_5;
        let wkt = r#"PROJCS["WGS_1984_UTM_Zone_11N",GEOGCS["GCS_WGS_1984"],UNIT["Meter",1.0]]"#;
        let dem = Dem::new(cols, rows, z.clone(), t, Crs::from_wkt(wkt)).unwrap();
        let p = dir.path().join("grid.asc");
        write(&p, &dem).unwrap();
        assert!(dir.path().join("grid.prj").is_file());
        assert!(!dir.path().join("grid.asc.tmp").exists());

        let back = read(&p).unwrap();
        assert_eq!((back.cols(), back.rows()), (cols, rows));
        let bt = back.transform();
        assert!((bt.origin_x - t.origin_x).abs() < 1e-6 && (bt.origin_y - t.origin_y).abs() < 1e-6);
        assert_eq!((bt.cell_x, bt.cell_y), (30.0, -30.0));
        for (a, b) in z.iter().zip(back.values()) {
            assert_eq!(a.is_nan(), b.is_nan());
            if !a.is_nan() {
                assert_eq!(*a as f32, *b as f32, "{a} read back as {b}");
            }
        }
        assert_eq!(
            back.values()[4],
            12.3,
            "an f32 is written in its short form"
        );
        assert_eq!(back.crs().kind, CrsKind::Projected);
        assert_eq!(back.crs().name.as_deref(), Some("WGS_1984_UTM_Zone_11N"));
        assert_eq!(back.source.as_deref(), Some(p.as_path()));

        // South-up in memory, north-up in the file, same place on the ground.
        let flipped: Vec<f64> = (0..rows)
            .rev()
            .flat_map(|r| z[r * cols..(r + 1) * cols].to_vec())
            .collect();
        let south = GeoTransform {
            origin_y: t.origin_y + rows as f64 * t.cell_y,
            cell_y: 30.0,
            ..t
        };
        let s = Dem::new(cols, rows, flipped, south, Crs::unknown()).unwrap();
        let ps = dir.path().join("south.asc");
        write(&ps, &s).unwrap();
        let sb = read(&ps).unwrap();
        assert!((sb.transform().origin_y - t.origin_y).abs() < 1e-6);
        assert_eq!(
            sb.get(1, 0).map(|v| v as f32),
            dem.get(1, 0).map(|v| v as f32)
        );
        assert_eq!(sb.crs(), &Crs::unknown());

        let nowhere = dir.path().join("no/such/dir/g.asc");
        let e = write(&nowhere, &dem).unwrap_err().to_string();
        assert!(e.contains("writing"), "{e}");

        let rect = Dem::new(
            cols,
            rows,
            z,
            GeoTransform { cell_x: 10.0, ..t },
            Crs::unknown(),
        )
        .unwrap();
        assert!(matches!(
            write(&dir.path().join("r.asc"), &rect),
            Err(TerrainError::Unsupported { .. })
        ));
    }

    #[test]
    fn ascii_grid_header_variants() {
        let dir = tempfile::tempdir().unwrap();
        let p = write_text(
            dir.path(),
            "c.asc",
            "NCOLS 3\r\nNRows 2\r\nXLLCENTER 105\r\nyllCenter 205\r\nDX 10\r\nDY 5\r\n1 2 3\r\n4 nan 6\r\n",
        );
        let d = read(&p).unwrap();
        let t = d.transform();
        assert_eq!(
            (t.origin_x, t.origin_y, t.cell_x, t.cell_y),
            (100.0, 212.5, 10.0, -5.0)
        );
        assert_eq!(d.get(0, 0), Some(1.0));
        assert_eq!(d.get(1, 1), None);
        // Values may wrap across lines; NODATA_value may be absent.
        let p = write_text(
            dir.path(),
            "w.asc",
            "nrows 2\nncols 3\ncellsize 1\nxllcorner 0\nyllcorner 0\n1 2\n3 4\n5 6\n",
        );
        assert_eq!(read(&p).unwrap().get(2, 1), Some(6.0));
    }

    #[test]
    fn ascii_grid_refuses_malformed_files() {
        let dir = tempfile::tempdir().unwrap();
        let head = "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 10\nNODATA_value -9999\n";
        let bad = |name: &str, text: &str| message(read(&write_text(dir.path(), name, text)));

        let e = bad("few.asc", &format!("{head}1 2 3\n4 5\n"));
        assert!(e.contains("expected 6 values, found 5"), "{e}");
        let e = bad("many.asc", &format!("{head}1 2 3\n4 5 6\n7 8\n"));
        assert!(
            e.contains("expected 6 values, found 8") && e.contains("line 9"),
            "{e}"
        );
        let e = bad("garbage.asc", &format!("{head}1 2 3\n4 abc 6\n"));
        assert!(e.contains("line 8, value 2: 'abc' is not a number"), "{e}");
        let e = bad(
            "nocols.asc",
            "nrows 2\nxllcorner 0\nyllcorner 0\ncellsize 10\n1 2 3\n4 5 6\n",
        );
        assert!(e.contains("no ncols"), "{e}");
        let e = bad("neg.asc", &head.replace("cellsize 10", "cellsize -10"));
        assert!(e.contains("cell width -10"), "{e}");
        let e = bad(
            "nan.asc",
            &format!(
                "{}1 2 3\n4 5 6\n",
                head.replace("cellsize 10", "cellsize nan")
            ),
        );
        assert!(e.contains("cell width NaN"), "{e}");
        let e = bad(
            "huge.asc",
            &format!("{}1 2 3\n", head.replace("ncols 3", "ncols 1000000000000")),
        );
        assert!(e.contains("more than"), "{e}");
        let e = bad("zero.asc", &head.replace("nrows 2", "nrows 0"));
        assert!(e.contains("at least 2 x 2"), "{e}");
        let e = bad("key.asc", &format!("foo 3\n{head}"));
        assert!(e.contains("unknown header key 'foo'"), "{e}");
        let e = bad("dup.asc", &format!("{head}ncols 4\n"));
        assert!(
            e.contains("line 7: ncols given again (first on line 1)"),
            "{e}"
        );
        let e = bad("inf.asc", &format!("{head}1 2 3\n4 1e999 6\n"));
        assert!(e.contains("not a finite number"), "{e}");
        let e = bad("bin.asc", "ncols \u{0}\u{ff}");
        assert!(!e.is_empty());
        let p = dir.path().join("binary.asc");
        std::fs::write(&p, [0x49, 0x49, 0x2a, 0x00, 0xff, 0xfe]).unwrap();
        assert!(message(read(&p)).contains("not text"));
        assert!(matches!(
            read(&dir.path().join("absent.asc")),
            Err(TerrainError::Io { .. })
        ));
    }

    #[test]
    fn ascii_grid_reads_the_bundle_grids() {
        let Some(data) = data_bundle("ascii_grid_reads_the_bundle_grids") else {
            return;
        };
        let p = data.join("dem/bigtujunga/bigtujunga_dam_crop_30m.asc");
        let d = read(&p).unwrap();
        describe(&p, &d);
        assert_eq!((d.cols(), d.rows()), (220, 170));
        assert_eq!(d.cell_size(), (30.0, 30.0));
        assert_eq!(d.crs().kind, CrsKind::Projected);
        assert_eq!(d.crs().name.as_deref(), Some("WGS_1984_UTM_Zone_11N"));
        assert!(d.values().iter().all(|&v| v != 32767.0));
        let s = d.stats();
        assert!(s.min > 300.0 && s.max < 2400.0, "{s:?}");

        let p = data.join("dem/landlab/hugo_site.asc");
        let d = read(&p).unwrap();
        describe(&p, &d);
        let s = d.stats();
        assert_eq!((d.cols(), d.rows()), (76, 55));
        assert_eq!(d.cell_size(), (10.0, 10.0));
        assert_eq!(d.crs().kind, CrsKind::Unknown);
        assert!(s.valid_cells > 0 && s.nodata_fraction > 0.0);

        let p = data.join("dem/malpasset/malpasset_bottom_20m.asc");
        let start = std::time::Instant::now();
        let d = read(&p).unwrap();
        let took = start.elapsed();
        println!(
            "{}: {} x {} read in {took:?}",
            p.display(),
            d.cols(),
            d.rows()
        );
        assert_eq!((d.cols(), d.rows()), (863, 461));
        assert_eq!(d.transform().origin_y, 6860.0);
    }
}
