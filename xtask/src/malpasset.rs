//! Malpasset 1959 against the field data: the police survey's maximum levels
//! P1-P17 (with George's 2011 GeoClaw result as the other model), the EDF
//! scale model's maximum levels and arrival times S6-S14, and the travel
//! times of the flood between the transformers A, B and C.
//!
//! Full mode runs `cases/malpasset.ron` through 1500 s of flow at both of
//! the seed's resolutions, as it stands at 20 m (about 7 min wall on 2
//! cores; 387 s on 2026-12-18) and at 10 m with the bundle's 10 m DEM
//! (about 100 min: 99.7 min on 2026-12-18), each held to lines that take
//! its own spacing. Set `DAMBREAK_VALIDATE_MALPASSET_SPACINGS` to a comma
//! list of `20` and `10` to run only some of them (`20` for the short full
//! check), and `DAMBREAK_VALIDATE_MALPASSET_UNTIL` (seconds of flow) to run a
//! shorter full-mode check of the same code path; the report then says the
//! run was cut short, and observations the run has not reached count as
//! missed.
//!
//! Quick mode runs the first `QUICK_UNTIL_S` of flow at 20 m only (~20 s
//! wall): the bundle's DEM, the fill, the observation tables and the gauges
//! all work, the wave reaches S6 (260 m below the dam) on the time scale of
//! the scale model, P1 beside it gets wet, and the mass balances. Nothing
//! further down the valley is reached in that time, so the field-data
//! statistics are full mode only.

use crate::Ctx;
use crate::runner::{mark, root, run};
use serde_json::Value;

/// Flow simulated in quick mode \[s\]: S6's observed arrival is 10.2 s, so 30 s
/// covers it with room for an arrival twice as late.
const QUICK_UNTIL_S: f64 = 30.0;
/// Quick: S6's arrival within this factor of the observed 10.2 s (either
/// way). Why so wide: this is a time-scale check of a 20 m run 260 m below
/// the dam (13 particle spacings), where the scale model's failure was not
/// instantaneous and its gauges' threshold is not ours (0.1 x spacing = 2 m
/// of depth); it catches a wave that does not move or moves at the wrong
/// order of speed, not a 20 % error.
const QUICK_ARRIVAL_FACTOR: f64 = 2.0;
/// The resolutions full mode runs: the particle spacing \[m\] and the
/// bundle's DEM at that grid size (the case's own at 20 m). Quick mode runs
/// the first.
const RESOLUTIONS: [(f64, &str); 2] = [
    (20.0, "dem/malpasset/malpasset_bottom_20m.tif"),
    (10.0, "dem/malpasset/malpasset_bottom_10m.tif"),
];
/// Maximum levels (police survey and scale model): RMSE within the GeoClaw
/// run's RMSE over P1-P17 (3.09 m, a shallow-water model on an adaptive
/// grid) plus half the run's particle spacing: with particles s apart the
/// free surface is known to +-s/2, so a run as good as GeoClaw in its
/// physics cannot place a level closer than that (13.09 m at 20 m, 8.09 m at
/// 10 m). The same bound for S6-S14, which have no other model's number
/// beside them.
const GEOCLAW_RMSE_M: f64 = 3.09;

/// The level line for a run at `spacing` \[m\] (see [`GEOCLAW_RMSE_M`]).
fn level_rmse_line(spacing: f64) -> f64 {
    GEOCLAW_RMSE_M + 0.5 * spacing
}

/// Police marks the run leaves dry (their level is then the bed): at most a
/// quarter. The marks are high-water marks on the valley sides, the edge of
/// the flood by construction, and the edge of a run is uncertain by a
/// spacing, so a few may fall outside; a run that misses most of them does
/// not reproduce the flood's extent, whatever the RMSE says.
const DRY_FRACTION: f64 = 0.25;
/// Arrival times S6-S14 and travel times A->B, A->C: 10 % of the event's time
/// scale, the accuracy this project asks of a front elsewhere (the box case
/// against the laboratory). For arrivals the scale is the last observed
/// arrival (S14, 1139 s), for a travel time the observed travel time. A
/// 20 m run's own timing uncertainty (one spacing at a front speed of
/// 5-20 m/s, a few seconds) is far below that; what it is meant to catch is a
/// wave that is too fast or too slow down the valley (e.g. too little bed
/// resistance, which SPH without a friction law lacks: the case has
/// Manning's, `scheme.bed_friction_manning`).
const TIME_FRACTION: f64 = 0.10;
/// Mass balance: exact by construction, round-off only.
const MASS_TOL: f64 = 1e-9;

/// One quantity's statistics from `summary.json` (`diagnostics.comparison`).
fn stats<'a>(summary: &'a Value, set: &str, quantity: &str) -> Option<&'a Value> {
    summary["diagnostics"]["comparison"]
        .as_array()?
        .iter()
        .find(|s| s["set"] == set && s["quantity"] == quantity)
}

/// A row of `comparison.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub set: String,
    pub id: String,
    pub quantity: String,
    pub observed: f64,
    pub simulated: Option<f64>,
    pub error: Option<f64>,
    pub dry: bool,
}

/// Reads `comparison.csv` (`set,id,quantity,observed,simulated,error,dry`).
pub fn read_comparison(text: &str) -> Result<Vec<Row>, String> {
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let c: Vec<&str> = line.split(',').collect();
        if c.len() != 7 {
            return Err(format!(
                "comparison.csv:{}: expected 7 columns: {line}",
                n + 1
            ));
        }
        let num = |s: &str| -> Result<Option<f64>, String> {
            if s.is_empty() {
                Ok(None)
            } else {
                s.parse()
                    .map(Some)
                    .map_err(|_| format!("comparison.csv:{}: not a number: {s}", n + 1))
            }
        };
        rows.push(Row {
            set: c[0].into(),
            id: c[1].into(),
            quantity: c[2].into(),
            observed: num(c[3])?.ok_or(format!("comparison.csv:{}: no observed value", n + 1))?,
            simulated: num(c[4])?,
            error: num(c[5])?,
            dry: c[6] == "true",
        });
    }
    Ok(rows)
}

/// Root mean square of the errors that exist; None without any.
pub fn rmse(errors: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    let e: Vec<f64> = errors.into_iter().flatten().collect();
    (!e.is_empty()).then(|| (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt())
}

fn num(v: &Value, digits: usize) -> String {
    v.as_f64().map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// The resolutions full mode runs: all of [`RESOLUTIONS`], or those whose
/// spacings `DAMBREAK_VALIDATE_MALPASSET_SPACINGS` names (e.g. `20` or `20,10`).
fn full_resolutions(setting: Option<&str>) -> Result<Vec<(f64, &'static str)>, String> {
    let Some(list) = setting else {
        return Ok(RESOLUTIONS.to_vec());
    };
    let known: Vec<String> = RESOLUTIONS.iter().map(|r| format!("{}", r.0)).collect();
    let mut chosen = Vec::new();
    for item in list.split(',').map(str::trim) {
        let r = *RESOLUTIONS
            .iter()
            .find(|r| item.parse::<f64>() == Ok(r.0))
            .ok_or(format!(
                "DAMBREAK_VALIDATE_MALPASSET_SPACINGS={list}: {item:?} is not one of {}",
                known.join(", ")
            ))?;
        if !chosen.contains(&r) {
            chosen.push(r);
        }
    }
    Ok(chosen)
}

/// Malpasset against the field data at each resolution (full), or a short
/// time-scale check at 20 m (quick). Met when every resolution run meets
/// its lines.
pub fn validate(ctx: &Ctx, report: &mut String) -> Result<bool, String> {
    let (resolutions, until) = if ctx.quick {
        (vec![RESOLUTIONS[0]], Some(QUICK_UNTIL_S))
    } else {
        let setting = std::env::var("DAMBREAK_VALIDATE_MALPASSET_SPACINGS").ok();
        let until = match std::env::var("DAMBREAK_VALIDATE_MALPASSET_UNTIL") {
            Ok(v) => Some(v.parse::<f64>().ok().filter(|t| *t > 0.0).ok_or(format!(
                "DAMBREAK_VALIDATE_MALPASSET_UNTIL={v}: not a positive number of seconds"
            ))?),
            Err(_) => None,
        };
        (full_resolutions(setting.as_deref())?, until)
    };
    let mut met = true;
    for resolution in resolutions {
        met &= validate_at(ctx, resolution, until, report)?;
    }
    Ok(met)
}

/// One run at a resolution of [`RESOLUTIONS`] (to `until` s of flow when
/// given) and its checks.
fn validate_at(
    ctx: &Ctx,
    (spacing, dem): (f64, &str),
    until: Option<f64>,
    report: &mut String,
) -> Result<bool, String> {
    let first = spacing == RESOLUTIONS[0].0;
    let out = if first {
        ctx.out.join("malpasset")
    } else {
        ctx.out.join(format!("malpasset-{spacing}m"))
    };
    let case = root().join("cases/malpasset.ron");
    let until_arg = until.map(|t| format!("{t}"));
    let mut args: Vec<&str> = Vec::new();
    if let Some(u) = &until_arg {
        args.extend(["--until", u.as_str()]);
    }
    // The case itself is the first resolution; the others set theirs.
    let resolution = if first {
        Vec::new()
    } else {
        vec![
            format!("scene.spacing_m={spacing}"),
            format!("scene.dem.path=\"{dem}\""),
        ]
    };
    for setting in &resolution {
        args.extend(["--set", setting.as_str()]);
    }
    let o = run(ctx.bin, &case, &out, &args)?;
    if !o.ok {
        return Err(format!("the run failed: {}", o.summary["status"]));
    }
    let s = &o.summary;
    let sim_time = o.f("sim_time_s");
    // The run's own spacing: a `--set` given to the xtask may change it.
    let level_line = level_rmse_line(o.f("spacing_m"));
    let mb = o.f("mass_balance_relative_error");
    let mass_ok = mb.abs() <= MASS_TOL;
    report.push_str(&format!(
        "## malpasset: the 1959 flood against the field data at {} m ({})\n\n{} fluid + {} boundary particles, {:.0} s of flow in {} steps, {:.0} s wall ({} threads); mass balance {mb:.1e} (<= {MASS_TOL:.0e}: {}); sea sink took {:.1} % of the mass; area ever wet {:.2} km^2, newly flooded {:.2} km^2; front {:.0} m along the {:.0} m path.\n\n",
        s["spacing_m"],
        if ctx.quick { "quick: a time-scale check" } else if until.is_some() { "full, CUT SHORT by DAMBREAK_VALIDATE_MALPASSET_UNTIL" } else { "full" },
        s["fluid_particles"],
        s["boundary_particles"],
        sim_time,
        s["steps"],
        o.f("wall_time_s"),
        s["threads"],
        mark(mass_ok),
        100.0 * o.f("mass_sink_kg") / o.f("mass_initial_kg"),
        s["diagnostics"]["maps"]["flooded_area_m2"].as_f64().unwrap_or(f64::NAN) / 1e6,
        s["diagnostics"]["maps"]["newly_flooded_area_m2"].as_f64().unwrap_or(f64::NAN) / 1e6,
        s["diagnostics"]["front"]["final_along_path_m"].as_f64().unwrap_or(f64::NAN),
        s["diagnostics"]["front"]["path_length_m"].as_f64().unwrap_or(f64::NAN),
    ));
    let csv = out.join("comparison.csv");
    let rows = read_comparison(
        &std::fs::read_to_string(&csv).map_err(|e| format!("{}: {e}", csv.display()))?,
    )?;
    let find = |set: &str, q: &str, id: &str| {
        rows.iter()
            .find(|r| r.set == set && r.quantity == q && r.id == id)
            .ok_or(format!("comparison.csv has no {set} {q} {id}"))
    };
    if ctx.quick {
        let s6 = find("scale model", "arrival_s", "S6")?;
        let p1 = find("police survey", "max_level_m", "P1")?;
        let arrival_ok = s6.simulated.is_some_and(|t| {
            t >= s6.observed / QUICK_ARRIVAL_FACTOR && t <= s6.observed * QUICK_ARRIVAL_FACTOR
        });
        let p1_ok = !p1.dry;
        report.push_str(&format!(
            "| check | observed | run | tolerance | met |\n|---|---|---|---|---|\n| S6 arrival [s] | {:.1} | {} | within x{QUICK_ARRIVAL_FACTOR} | {} |\n| P1 wet (max level so far [m]) | {:.2} | {} | wet | {} |\n\n",
            s6.observed,
            s6.simulated.map_or("never".into(), |t| format!("{t:.1}")),
            mark(arrival_ok),
            p1.observed,
            p1.simulated
                .map_or("-".into(), |v| format!("{v:.2}{}", if p1.dry { " (dry: the bed)" } else { "" })),
            mark(p1_ok),
        ));
        report.push_str(&format!(
            "The statistics against the field data (P1-P17, S6-S14, transformers) need the whole 1500 s of flow, about 7 min wall at 20 m and 100 min at 10 m: full mode only (`cargo xtask validate --only malpasset`). Here only {QUICK_UNTIL_S} s of flow: the wave has not reached anything further down the valley.\n\n"
        ));
        return Ok(mass_ok && arrival_ok && p1_ok);
    }

    let mut met = mass_ok;
    report.push_str(
        "| observations | quantity | compared | dry / never reached | RMSE | bias | largest error (at) | other model RMSE | tolerance | met |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let max_arrival = rows
        .iter()
        .filter(|r| r.set == "scale model" && r.quantity == "arrival_s")
        .map(|r| r.observed)
        .fold(0.0f64, f64::max);
    let checks: [(&str, &str, &str, f64); 4] = [
        (
            "police survey",
            "max_level_m",
            "P1-P17 max level [m]",
            level_line,
        ),
        (
            "scale model",
            "max_level_m",
            "S6-S14 max level [m]",
            level_line,
        ),
        (
            "scale model",
            "arrival_s",
            "S6-S14 arrival [s]",
            TIME_FRACTION * max_arrival,
        ),
        (
            "transformers",
            "travel_time_s",
            "A->B, A->C travel [s]",
            f64::NAN,
        ),
    ];
    for (set, q, label, tol) in checks {
        let st = stats(s, set, q).ok_or(format!("summary.json has no statistics for {set} {q}"))?;
        let mine: Vec<&Row> = rows
            .iter()
            .filter(|r| r.set == set && r.quantity == q)
            .collect();
        let dry = mine.iter().filter(|r| r.dry).count();
        let (ok, tol_text) = match q {
            "max_level_m" => {
                let dry_ok =
                    set != "police survey" || dry as f64 <= DRY_FRACTION * mine.len() as f64;
                let ok = st["rmse"].as_f64().is_some_and(|r| r <= tol) && dry_ok;
                let extra = if set == "police survey" {
                    format!(", dry <= {:.0}", (DRY_FRACTION * mine.len() as f64).floor())
                } else {
                    String::new()
                };
                (ok, format!("RMSE <= {tol:.1}{extra}"))
            }
            "arrival_s" => (
                dry == 0 && st["rmse"].as_f64().is_some_and(|r| r <= tol),
                format!("RMSE <= {tol:.0}, all reached"),
            ),
            _ => (
                dry == 0
                    && mine.iter().all(|r| {
                        r.error
                            .is_some_and(|e| e.abs() <= TIME_FRACTION * r.observed)
                    }),
                format!("each within {:.0} %, all reached", 100.0 * TIME_FRACTION),
            ),
        };
        met &= ok;
        report.push_str(&format!(
            "| {set} | {label} | {} | {dry} | {} | {} | {} ({}) | {} | {tol_text} | {} |\n",
            st["compared"],
            num(&st["rmse"], 2),
            num(&st["bias"], 2),
            num(&st["max_abs_error"], 2),
            st["max_abs_error_at"].as_str().unwrap_or("-"),
            match st["other_model"].as_str() {
                Some(m) => format!("{} ({m})", num(&st["other_model_rmse"], 2)),
                None => "-".into(),
            },
            mark(ok),
        ));
    }
    report.push_str(
        "\n| set | id | quantity | observed | simulated | error | dry |\n|---|---|---|---|---|---|---|\n",
    );
    for r in &rows {
        let f = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.1}"));
        report.push_str(&format!(
            "| {} | {} | {} | {:.1} | {} | {} | {} |\n",
            r.set,
            r.id,
            r.quantity,
            r.observed,
            f(r.simulated),
            f(r.error),
            if r.dry { "dry" } else { "" }
        ));
    }
    let levels = rmse(
        rows.iter()
            .filter(|r| r.set == "police survey" && !r.dry)
            .map(|r| r.error),
    );
    report.push_str(&format!(
        "\nP1-P17 RMSE over the wet points only (information): {}. GeoClaw (George 2011) over all 17: {GEOCLAW_RMSE_M} m. Plots and maps: `{dir}/plots/`, `{dir}/maps/`.\n\n",
        levels.map_or("-".into(), |v| format!("{v:.2} m")),
        dir = out.file_name().map_or("".into(), |d| d.to_string_lossy()),
    ));
    if until.is_some() {
        report.push_str(&format!(
            "The run was cut short at {sim_time:.0} s of flow (DAMBREAK_VALIDATE_MALPASSET_UNTIL): what it has not reached counts as missed, so the verdict is not the full case's.\n\n"
        ));
    }
    Ok(met)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_comparison_csv() {
        let text = "set,id,quantity,observed,simulated,error,dry\npolice survey,P1,max_level_m,79.150,83.000,3.850,false\nscale model,S7,arrival_s,102.000,,,true\n";
        let rows = read_comparison(text).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].simulated, Some(83.0));
        assert!(!rows[0].dry);
        assert_eq!(rows[1].simulated, None);
        assert!(rows[1].dry);
        assert!(read_comparison("h\na,b\n").is_err());
    }

    #[test]
    fn full_mode_runs_both_resolutions_unless_told() {
        let spacings = |setting| full_resolutions(setting).map(|r| r.iter().map(|r| r.0).collect());
        assert_eq!(spacings(None), Ok(vec![20.0, 10.0]));
        assert_eq!(spacings(Some("10")), Ok(vec![10.0]));
        assert_eq!(spacings(Some("10, 20,10")), Ok(vec![10.0, 20.0]));
        assert_eq!(full_resolutions(Some("10")).unwrap()[0].1, RESOLUTIONS[1].1);
        let err = full_resolutions(Some("20,5")).unwrap_err();
        assert!(err.contains("\"5\" is not one of 20, 10"), "{err}");
        assert!(full_resolutions(Some("")).is_err());
    }

    #[test]
    fn the_level_line_takes_the_run_s_spacing() {
        assert!((level_rmse_line(20.0) - 13.09).abs() < 1e-12);
        assert!((level_rmse_line(10.0) - 8.09).abs() < 1e-12);
    }

    #[test]
    fn rmse_skips_missing_values() {
        assert_eq!(rmse([Some(3.0), None, Some(-4.0)]), Some((12.5f64).sqrt()));
        assert_eq!(rmse([None]), None);
    }
}
