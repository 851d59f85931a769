//! Reading observation tables: CSV with `#` comment lines and a header row,
//! columns found by name ([`Table`], also how the validation reads
//! `front.csv`). The Malpasset bundle's three tables become three
//! [`ObservationSet`]s.

use crate::comparison::{ObservationSet, ObservedArrival, ObservedDelay, ObservedLevel};
use crate::gauges::GaugePoint;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ObservationError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Format {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// A CSV table: header names and rows of fields, with their line numbers.
pub struct Table {
    path: PathBuf,
    header: Vec<String>,
    rows: Vec<(usize, Vec<String>)>,
}

impl Table {
    pub fn read(path: &Path) -> Result<Self, ObservationError> {
        let text = std::fs::read_to_string(path).map_err(|source| ObservationError::Io {
            path: path.into(),
            source,
        })?;
        let mut header = None;
        let mut rows = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let fields: Vec<String> = line.split(',').map(|f| f.trim().to_string()).collect();
            if header.is_none() {
                header = Some(fields);
            } else {
                rows.push((i + 1, fields));
            }
        }
        let header = header.ok_or_else(|| ObservationError::Format {
            path: path.into(),
            line: 1,
            message: "no header row: expected a CSV table".into(),
        })?;
        Ok(Self {
            path: path.into(),
            header,
            rows,
        })
    }

    /// The (x, y) pairs of two numeric columns by name, leaving out the rows
    /// where either field is empty.
    pub fn curve(&self, x: &str, y: &str) -> Result<Vec<(f64, f64)>, ObservationError> {
        let (cx, cy) = (self.column(x)?, self.column(y)?);
        let mut out = Vec::new();
        for row in &self.rows {
            let blank = |c: usize| row.1.get(c).is_none_or(|f| f.is_empty());
            if blank(cx) || blank(cy) {
                continue;
            }
            out.push((self.number(row, cx)?, self.number(row, cy)?));
        }
        Ok(out)
    }

    fn column(&self, name: &str) -> Result<usize, ObservationError> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| ObservationError::Format {
                path: self.path.clone(),
                line: 1,
                message: format!(
                    "no column `{name}`: the header has {}",
                    self.header.join(", ")
                ),
            })
    }

    fn text(&self, row: &(usize, Vec<String>), col: usize) -> Result<String, ObservationError> {
        row.1
            .get(col)
            .cloned()
            .ok_or_else(|| ObservationError::Format {
                path: self.path.clone(),
                line: row.0,
                message: format!("{} fields: expected at least {}", row.1.len(), col + 1),
            })
    }

    fn number(&self, row: &(usize, Vec<String>), col: usize) -> Result<f64, ObservationError> {
        let t = self.text(row, col)?;
        t.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| ObservationError::Format {
                path: self.path.clone(),
                line: row.0,
                message: format!("`{t}` in column `{}`: expected a number", self.header[col]),
            })
    }
}

/// The Malpasset observations in `dir` (the bundle's
/// `observations/malpasset/`): the police survey's maximum levels at P1-P17
/// (with George's 2011 GeoClaw result beside them), the EDF scale model's
/// maximum levels and arrival times at S6-S14, and the transformers' travel
/// times A to B and A to C.
pub fn malpasset(dir: &Path) -> Result<Vec<ObservationSet>, ObservationError> {
    let police = Table::read(&dir.join("malpasset_police_survey_P1-P17.csv"))?;
    let (id, x, y, obs, geo) = (
        police.column("id")?,
        police.column("x")?,
        police.column("y")?,
        police.column("obs_max_eta_m")?,
        police.column("george2011_sim_max_eta_m")?,
    );
    let mut survey = ObservationSet {
        name: "police survey".into(),
        other_model: Some("GeoClaw (George 2011)".into()),
        ..Default::default()
    };
    for r in &police.rows {
        survey.max_levels.push(ObservedLevel {
            id: police.text(r, id)?,
            x: police.number(r, x)?,
            y: police.number(r, y)?,
            max_level_m: police.number(r, obs)?,
            other_model_m: Some(police.number(r, geo)?),
        });
    }

    let model = Table::read(&dir.join("malpasset_physical_model_S6-S14.csv"))?;
    let (id, x, y, eta, arr) = (
        model.column("id")?,
        model.column("x")?,
        model.column("y")?,
        model.column("obs_max_eta_m")?,
        model.column("obs_arrival_s")?,
    );
    let mut scale = ObservationSet {
        name: "scale model".into(),
        ..Default::default()
    };
    for r in &model.rows {
        let (name, px, py) = (model.text(r, id)?, model.number(r, x)?, model.number(r, y)?);
        scale.max_levels.push(ObservedLevel {
            id: name.clone(),
            x: px,
            y: py,
            max_level_m: model.number(r, eta)?,
            other_model_m: None,
        });
        scale.arrivals.push(ObservedArrival {
            id: name,
            x: px,
            y: py,
            arrival_s: model.number(r, arr)?,
        });
    }

    let tr = Table::read(&dir.join("malpasset_transformers_ABC.csv"))?;
    let (id, x, y, dt) = (
        tr.column("id")?,
        tr.column("x")?,
        tr.column("y")?,
        tr.column("obs_dt_from_A_s")?,
    );
    let mut transformers = ObservationSet {
        name: "transformers".into(),
        ..Default::default()
    };
    let mut first: Option<String> = None;
    for r in &tr.rows {
        let name = tr.text(r, id)?;
        transformers.points.push(GaugePoint {
            name: name.clone(),
            x: tr.number(r, x)?,
            y: tr.number(r, y)?,
        });
        match &first {
            None => first = Some(name),
            Some(a) => transformers.delays.push(ObservedDelay {
                from: a.clone(),
                to: name,
                delay_s: tr.number(r, dt)?,
            }),
        }
    }
    Ok(vec![survey, scale, transformers])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_number_names_its_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        std::fs::write(&p, "# note\nid,x\nA,1.5\nB,abc\n").unwrap();
        let t = Table::read(&p).unwrap();
        let x = t.column("x").unwrap();
        assert_eq!(t.number(&t.rows[0], x).unwrap(), 1.5);
        let e = t.number(&t.rows[1], x).unwrap_err().to_string();
        assert!(e.contains(":4:") && e.contains("`abc`"), "{e}");
        assert!(
            t.column("y")
                .unwrap_err()
                .to_string()
                .contains("no column `y`")
        );
    }

    #[test]
    fn the_malpasset_tables_read_when_the_bundle_is_there() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/data/observations/malpasset");
        let dir = std::env::var_os("DAMBREAK_DATA")
            .map(|d| PathBuf::from(d).join("observations/malpasset"))
            .unwrap_or(dir);
        if !dir.exists() {
            eprintln!("SKIPPED: no Malpasset observations at {}", dir.display());
            return;
        }
        let sets = malpasset(&dir).unwrap();
        assert_eq!(sets[0].max_levels.len(), 17);
        assert_eq!(sets[1].arrivals.len(), 9);
        assert_eq!(sets[2].delays.len(), 2);
        assert_eq!(sets[2].delays[0].delay_s, 1140.0);
        // George (2011) scores 3.09 m RMSE on P1-P17: the data must say so.
        let e: Vec<f64> = sets[0]
            .max_levels
            .iter()
            .map(|o| o.other_model_m.unwrap() - o.max_level_m)
            .collect();
        let rmse = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
        assert!((rmse - 3.09).abs() < 0.01, "{rmse}");
    }
}
