//! The reference data bundle (`DAMBREAK_DATA`, default `../shared/data` beside
//! the checkout) and the curves it holds.

use std::path::{Path, PathBuf};

/// Where the data bundle is: `$DAMBREAK_DATA`, else `../shared/data` relative
/// to the workspace root `root`. `None` when that folder does not exist.
pub fn data_root(root: &Path) -> Option<PathBuf> {
    let dir = match std::env::var_os("DAMBREAK_DATA") {
        Some(d) => PathBuf::from(d),
        None => root.join("../shared/data"),
    };
    dir.is_dir().then_some(dir)
}

/// Reads a two-column CSV curve (`#` comments, one header line) such as the
/// surge-front tables `T,Z` of Martin & Moyce and Koshizuka & Oka.
pub fn read_curve(path: &Path) -> Result<Vec<(f64, f64)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Vec::new();
    let mut header_seen = false;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if !header_seen {
            header_seen = true;
            if line.chars().any(|c| c.is_alphabetic()) {
                continue;
            }
        }
        let mut cols = line.split(',').map(|c| c.trim().parse::<f64>());
        match (cols.next(), cols.next()) {
            (Some(Ok(x)), Some(Ok(y))) => out.push((x, y)),
            _ => {
                return Err(format!(
                    "{}:{}: expected two numbers, found `{line}`",
                    path.display(),
                    n + 1
                ));
            }
        }
    }
    Ok(out)
}

/// Linear interpolation of a curve sorted by x; None outside its range.
pub fn interpolate(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    let i = curve.partition_point(|p| p.0 < x);
    if i == 0 {
        return (curve.first()?.0 == x).then(|| curve[0].1);
    }
    let (a, b) = (curve[i - 1], *curve.get(i)?);
    Some(a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0))
}

/// Largest relative error |sim - ref| / ref over the reference points with x in
/// [lo, hi], with `sim` interpolated there. Returns (error, x where it occurs,
/// points compared).
pub fn max_relative_error(
    sim: &[(f64, f64)],
    reference: &[(f64, f64)],
    lo: f64,
    hi: f64,
) -> Option<(f64, f64, usize)> {
    let mut worst: Option<(f64, f64, usize)> = None;
    let mut n = 0;
    for &(x, r) in reference.iter().filter(|p| p.0 >= lo && p.0 <= hi) {
        let s = interpolate(sim, x)?;
        n += 1;
        let e = (s - r).abs() / r.abs();
        if worst.is_none_or(|w| e > w.0) {
            worst = Some((e, x, 0));
        }
    }
    worst.map(|(e, x, _)| (e, x, n))
}

/// Finds the data bundle for a case file: `$DAMBREAK_DATA`, else
/// `../shared/data` beside the checkout that holds the case (found by
/// walking up from the case file), else beside the current directory.
/// The error says where it looked and how to point at it.
pub fn find_data_root(case_file: &Path) -> Result<PathBuf, String> {
    if let Some(d) = std::env::var_os("DAMBREAK_DATA") {
        let d = PathBuf::from(d);
        return if d.is_dir() {
            Ok(d)
        } else {
            Err(format!(
                "DAMBREAK_DATA = {} is not a directory: point it at the reference data bundle",
                d.display()
            ))
        };
    }
    let mut tried = Vec::new();
    let start = std::fs::canonicalize(case_file)
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf));
    let cwd = std::env::current_dir().ok();
    for base in start
        .iter()
        .flat_map(|p| p.ancestors())
        .chain(cwd.iter().map(|p| p.as_path()))
    {
        let candidate = base.join("../shared/data");
        if candidate.is_dir() {
            return Ok(candidate);
        }
        tried.push(candidate.display().to_string());
        if tried.len() > 12 {
            break;
        }
    }
    Err(format!(
        "the reference data bundle was not found (looked for ../shared/data beside the checkout: {}); set DAMBREAK_DATA to the folder that holds dem/ and observations/",
        tried.first().cloned().unwrap_or_default()
    ))
}

/// A case's data path: absolute paths as they are, others under the data root.
pub fn resolve_data_path(path: &str, case_file: &Path) -> Result<PathBuf, String> {
    let p = Path::new(path);
    if p.is_absolute() {
        return Ok(p.to_path_buf());
    }
    let root = find_data_root(case_file).map_err(|e| format!("{path}: {e}"))?;
    let full = root.join(p);
    if full.exists() {
        Ok(full)
    } else {
        Err(format!(
            "{path}: not found in the data bundle at {} (looked for {}); set DAMBREAK_DATA if the bundle is elsewhere",
            root.display(),
            full.display()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_inside_and_refuses_outside() {
        let c = [(0.0, 0.0), (1.0, 2.0), (2.0, 3.0)];
        assert_eq!(interpolate(&c, 0.5), Some(1.0));
        assert_eq!(interpolate(&c, 1.5), Some(2.5));
        assert_eq!(interpolate(&c, 0.0), Some(0.0));
        assert_eq!(interpolate(&c, 2.5), None);
        let (e, x, n) = max_relative_error(&c, &[(0.5, 1.1), (1.5, 2.5)], 0.0, 2.0).unwrap();
        assert!((e - 0.1 / 1.1).abs() < 1e-12 && x == 0.5 && n == 2);
    }
}
