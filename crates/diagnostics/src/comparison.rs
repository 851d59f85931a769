//! A run's gauges against observations: maximum water levels, arrival times
//! and arrival-time differences, with the RMSE and the largest error of each
//! set (the Malpasset police survey, the EDF scale model, the transformers).

use crate::gauges::{GaugePoint, GaugeSummary};

/// An observed maximum water level [m a.s.l.].
#[derive(Clone, Debug, PartialEq)]
pub struct ObservedLevel {
    pub id: String,
    pub x: f64,
    pub y: f64,
    pub max_level_m: f64,
    /// Another model's result at the same point, for comparison (e.g. the
    /// GeoClaw run of George 2011), if the data gives one.
    pub other_model_m: Option<f64>,
}

/// An observed wave arrival time [s after the failure].
#[derive(Clone, Debug, PartialEq)]
pub struct ObservedArrival {
    pub id: String,
    pub x: f64,
    pub y: f64,
    pub arrival_s: f64,
}

/// An observed travel time between two points (e.g. transformer A to B).
#[derive(Clone, Debug, PartialEq)]
pub struct ObservedDelay {
    pub from: String,
    pub to: String,
    pub delay_s: f64,
}

/// One set of observations.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObservationSet {
    /// e.g. "police survey P1-P17".
    pub name: String,
    pub max_levels: Vec<ObservedLevel>,
    pub arrivals: Vec<ObservedArrival>,
    /// Points that only mark places for `delays` (e.g. transformers).
    pub points: Vec<GaugePoint>,
    pub delays: Vec<ObservedDelay>,
    /// Name of the model in `ObservedLevel::other_model_m`.
    pub other_model: Option<String>,
}

impl ObservationSet {
    /// Every point of the set, as gauges (unique names).
    pub fn gauge_points(&self) -> Vec<GaugePoint> {
        let mut out: Vec<GaugePoint> = Vec::new();
        let mut add = |name: &str, x: f64, y: f64| {
            if !out.iter().any(|g| g.name == name) {
                out.push(GaugePoint {
                    name: name.into(),
                    x,
                    y,
                });
            }
        };
        for o in &self.max_levels {
            add(&o.id, o.x, o.y);
        }
        for o in &self.arrivals {
            add(&o.id, o.x, o.y);
        }
        for p in &self.points {
            add(&p.name, p.x, p.y);
        }
        out
    }
}

/// One observed value against the run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ComparisonRow {
    pub set: String,
    pub id: String,
    pub quantity: &'static str,
    pub observed: f64,
    /// None when the run gives no value (the point stayed dry; for a level,
    /// the bed is used instead and `dry` is set).
    pub simulated: Option<f64>,
    pub error: Option<f64>,
    pub dry: bool,
}

/// Error statistics of one quantity of one set.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ErrorStats {
    pub set: String,
    pub quantity: &'static str,
    pub compared: usize,
    /// Points the run has no value for (never reached).
    pub missing: usize,
    pub rmse: Option<f64>,
    /// Mean of simulated - observed.
    pub bias: Option<f64>,
    pub max_abs_error: Option<f64>,
    pub max_abs_error_at: Option<String>,
    /// The same statistics for the other model the data carries, if any.
    pub other_model: Option<String>,
    pub other_model_rmse: Option<f64>,
    pub other_model_max_abs_error: Option<f64>,
}

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Comparison {
    pub rows: Vec<ComparisonRow>,
    pub stats: Vec<ErrorStats>,
}

impl Comparison {
    /// `comparison.csv`: set,id,quantity,observed,simulated,error,dry.
    pub fn csv(&self) -> String {
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.3}"));
        let mut s = String::from("set,id,quantity,observed,simulated,error,dry\n");
        for r in &self.rows {
            s.push_str(&format!(
                "{},{},{},{:.3},{},{},{}\n",
                r.set,
                r.id,
                r.quantity,
                r.observed,
                opt(r.simulated),
                opt(r.error),
                r.dry
            ));
        }
        s
    }
}

fn stats_of(
    set: &str,
    quantity: &'static str,
    rows: &[ComparisonRow],
    other: Option<(&str, Vec<f64>)>,
) -> ErrorStats {
    let errs: Vec<(&str, f64)> = rows
        .iter()
        .filter_map(|r| r.error.map(|e| (r.id.as_str(), e)))
        .collect();
    let n = errs.len();
    let rmse = (n > 0).then(|| (errs.iter().map(|e| e.1 * e.1).sum::<f64>() / n as f64).sqrt());
    let bias = (n > 0).then(|| errs.iter().map(|e| e.1).sum::<f64>() / n as f64);
    let worst = errs.iter().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()));
    let (other_model, other_rmse, other_max) = match other {
        Some((name, e)) if !e.is_empty() => (
            Some(name.to_string()),
            Some((e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()),
            e.iter()
                .map(|x| x.abs())
                .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x)))),
        ),
        _ => (None, None, None),
    };
    ErrorStats {
        set: set.into(),
        quantity,
        compared: n,
        missing: rows.iter().filter(|r| r.simulated.is_none()).count(),
        rmse,
        bias,
        max_abs_error: worst.map(|w| w.1.abs()),
        max_abs_error_at: worst.map(|w| w.0.to_string()),
        other_model,
        other_model_rmse: other_rmse,
        other_model_max_abs_error: other_max,
    }
}

/// Compares the gauges (by name) with every observation set.
pub fn compare(sets: &[ObservationSet], gauges: &[GaugeSummary]) -> Comparison {
    let find = |id: &str| gauges.iter().find(|g| g.name == id);
    let mut out = Comparison::default();
    for set in sets {
        if !set.max_levels.is_empty() {
            let rows: Vec<ComparisonRow> = set
                .max_levels
                .iter()
                .map(|o| {
                    let g = find(&o.id);
                    // A point the water never reached has the bed as its highest level.
                    let wet = g.and_then(|g| g.max_level_m);
                    let sim = wet.or_else(|| g.and_then(|g| g.bed_m));
                    ComparisonRow {
                        set: set.name.clone(),
                        id: o.id.clone(),
                        quantity: "max_level_m",
                        observed: o.max_level_m,
                        simulated: sim,
                        error: sim.map(|s| s - o.max_level_m),
                        dry: wet.is_none(),
                    }
                })
                .collect();
            let other: Vec<f64> = set
                .max_levels
                .iter()
                .filter_map(|o| o.other_model_m.map(|m| m - o.max_level_m))
                .collect();
            let other = set.other_model.as_deref().map(|n| (n, other));
            out.stats
                .push(stats_of(&set.name, "max_level_m", &rows, other));
            out.rows.extend(rows);
        }
        if !set.arrivals.is_empty() {
            let rows: Vec<ComparisonRow> = set
                .arrivals
                .iter()
                .map(|o| {
                    let sim = find(&o.id).and_then(|g| g.arrival_s);
                    ComparisonRow {
                        set: set.name.clone(),
                        id: o.id.clone(),
                        quantity: "arrival_s",
                        observed: o.arrival_s,
                        simulated: sim,
                        error: sim.map(|s| s - o.arrival_s),
                        dry: sim.is_none(),
                    }
                })
                .collect();
            out.stats
                .push(stats_of(&set.name, "arrival_s", &rows, None));
            out.rows.extend(rows);
        }
        if !set.delays.is_empty() {
            let rows: Vec<ComparisonRow> = set
                .delays
                .iter()
                .map(|d| {
                    let t = |id: &str| find(id).and_then(|g| g.arrival_s);
                    let sim = t(&d.from).zip(t(&d.to)).map(|(a, b)| b - a);
                    ComparisonRow {
                        set: set.name.clone(),
                        id: format!("{}->{}", d.from, d.to),
                        quantity: "travel_time_s",
                        observed: d.delay_s,
                        simulated: sim,
                        error: sim.map(|s| s - d.delay_s),
                        dry: sim.is_none(),
                    }
                })
                .collect();
            out.stats
                .push(stats_of(&set.name, "travel_time_s", &rows, None));
            out.rows.extend(rows);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gauge(name: &str, level: Option<f64>, arrival: Option<f64>) -> GaugeSummary {
        GaugeSummary {
            name: name.into(),
            x: 0.0,
            y: 0.0,
            bed_m: Some(10.0),
            max_level_m: level,
            max_depth_m: level.map(|l| l - 10.0),
            max_speed_m_s: None,
            arrival_s: arrival,
        }
    }

    #[test]
    fn errors_rmse_and_the_dry_points() {
        let lvl = |id: &str, v: f64, other: f64| ObservedLevel {
            id: id.into(),
            x: 0.0,
            y: 0.0,
            max_level_m: v,
            other_model_m: Some(other),
        };
        let set = ObservationSet {
            name: "survey".into(),
            max_levels: vec![
                lvl("P1", 20.0, 23.0),
                lvl("P2", 30.0, 26.0),
                lvl("P3", 15.0, 15.0),
            ],
            other_model: Some("GeoClaw".into()),
            points: vec![GaugePoint {
                name: "A".into(),
                x: 0.0,
                y: 0.0,
            }],
            delays: vec![ObservedDelay {
                from: "A".into(),
                to: "P1".into(),
                delay_s: 100.0,
            }],
            ..Default::default()
        };
        let gauges = vec![
            gauge("P1", Some(21.0), Some(150.0)),
            gauge("P2", Some(27.0), None),
            gauge("P3", None, None), // dry: the bed (10 m) is its level
            gauge("A", Some(12.0), Some(40.0)),
        ];
        let c = compare(&[set], &gauges);
        let s = &c.stats[0];
        // Errors 1, -3, -5.
        assert_eq!(s.compared, 3);
        assert!((s.rmse.unwrap() - (35.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(s.max_abs_error, Some(5.0));
        assert_eq!(s.max_abs_error_at.as_deref(), Some("P3"));
        assert!((s.bias.unwrap() + 7.0 / 3.0).abs() < 1e-12);
        // The other model's errors: 3, -4, 0.
        assert!((s.other_model_rmse.unwrap() - (25.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!(c.rows.iter().any(|r| r.id == "P3" && r.dry));
        // Travel time A -> P1: 150 - 40 = 110 against 100.
        let d = c
            .rows
            .iter()
            .find(|r| r.quantity == "travel_time_s")
            .unwrap();
        assert_eq!(d.error, Some(10.0));
        assert!(c.csv().lines().count() == 1 + 4);
    }
}
