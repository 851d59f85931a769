//! The sweeps of `cargo xtask validate`: the box column collapse (case 2)
//! and Ritter's dry-bed dam break (case 3). Each is a list of settings, the
//! common arguments and a scorer; a further case (SPHERIC test 2) is one more
//! function like [`box_sweep`] and a call in [`validate`].

use super::{
    Row, Scored, Setting, Sweep, curve_distance, estimate, family, fitted_order, fmt_dx,
    pair_orders, report_rows, run_sweep, self_convergence_order,
};
use crate::Ctx;
use crate::runner::{frames, read_frame, root, run};
use dambreak_io::reference::{interpolate, max_relative_error, read_curve};
use dambreak_io::ritter;
use std::path::Path;

/// Pass line 1: the shipped scheme ("base") must stay stable at every swept
/// spacing; an unstable shipped setting is a defect. Other options may go
/// unstable: that is a finding, reported, not a failure.
const BASE_MUST_BE_STABLE: bool = true;
/// Pass line 2: Ritter's depth error must not grow under refinement: the
/// least-squares order over the spacing family must be >= 0. Not higher: the
/// error has a floor of a few per cent (1-D theory against a 3-D flow with
/// walls and viscosity, `dambreak_io::ritter::DEPTH_RMS_TOLERANCE`), so near
/// it the order drops towards 0 without anything being wrong.
const RITTER_MIN_ORDER: f64 = 0.0;

/// Options swept at the middle spacing (quick) or at two spacings (full):
/// (name, `--set` assignments, full mode only).
type Opt = (&'static str, &'static [&'static str], bool);

const BOX_OPTIONS: &[Opt] = &[
    (
        "cubic",
        &["scheme.kernel=CubicSpline", "scheme.h_over_dx=1.3"],
        false,
    ),
    ("no-diffusion", &["scheme.density_diffusion=0.0"], false),
    ("cfl-0.3", &["time_step.acoustic=0.3"], false),
    ("mdbc", &["scheme.boundary=modified_dynamic"], false),
    ("free-slip", &["scheme.wall_viscosity_factor=0"], true),
    ("extrapolated", &["scheme.boundary=extrapolated"], true),
    ("layers-3", &["scene.boundary_layers=3"], true),
    ("seed", &["preset=seed"], true),
    ("cfl-0.4", &["time_step.acoustic=0.4"], true),
    ("layers-4", &["scene.boundary_layers=4"], true),
    ("h-1.5", &["scheme.h_over_dx=1.5"], true),
];

// Ritter's preset has no artificial viscosity, so "seed" is "no-diffusion".
const RITTER_OPTIONS: &[Opt] = &[
    (
        "cubic",
        &["scheme.kernel=CubicSpline", "scheme.h_over_dx=1.3"],
        false,
    ),
    ("no-diffusion", &["scheme.density_diffusion=0.0"], false),
    ("cfl-0.3", &["time_step.acoustic=0.3"], false),
    ("mdbc", &["scheme.boundary=modified_dynamic"], false),
    ("extrapolated", &["scheme.boundary=extrapolated"], true),
    ("layers-3", &["scene.boundary_layers=3"], true),
    ("cfl-0.4", &["time_step.acoustic=0.4"], true),
    ("layers-4", &["scene.boundary_layers=4"], true),
    ("h-1.5", &["scheme.h_over_dx=1.5"], true),
];

/// The spacing family (option "base" at each spacing) and the options at the
/// `at` spacings.
fn settings(
    spacings: &[f64],
    shipped: &[f64],
    opts: &[Opt],
    at: &[f64],
    quick: bool,
) -> Vec<Setting> {
    let is_shipped = |dx: f64| shipped.iter().any(|s| (s - dx).abs() < 1e-9);
    let mut out: Vec<Setting> = spacings
        .iter()
        .map(|&dx| Setting::new("base", dx, &[], is_shipped(dx)))
        .collect();
    for &dx in at {
        for (name, sets, full_only) in opts {
            if !(quick && *full_only) {
                out.push(Setting::new(name, dx, sets, false));
            }
        }
    }
    out
}

// The box: column a = 1 m wide, 2a high. The sweep's tank is 0.2 m wide (the
// shipped one 0.3 m) and 2.4 m high (2.5 m) so that dx = 1/15 m fits; 1/10,
// 1/15, 1/20, 1/30, 1/40 all divide 0.2, 1, 2, 2.4 and 5 m.
const BOX_SPACINGS_QUICK: &[f64] = &[0.1, 1.0 / 15.0, 0.05];
const BOX_SPACINGS_FULL: &[f64] = &[0.1, 1.0 / 15.0, 0.05, 1.0 / 30.0, 0.025];
/// `cases/dambreak-box.ron`.
const BOX_SHIPPED_DX: &[f64] = &[0.05];
/// T = t sqrt(2 g / a) = 3 at t = 0.677 s.
const BOX_UNTIL: &str = "0.68";

fn box_sweep(quick: bool) -> Sweep {
    let (spacings, at): (&[f64], &[f64]) = if quick {
        (BOX_SPACINGS_QUICK, &[1.0 / 15.0])
    } else {
        (BOX_SPACINGS_FULL, &[1.0 / 15.0, 0.05])
    };
    Sweep {
        name: "dambreak-box",
        title: "box column collapse (case 2)",
        error_column: "worst front error",
        error_scale: (100.0, "%"),
        extra_columns: vec!["mean front error [%]"],
        extra_scale: vec![],
        common: [
            "--until",
            BOX_UNTIL,
            "--set",
            "scene.interior_max=(5.0, 0.2, 2.4)",
            "--set",
            "scene.water=[(min: (0.0, 0.0, 0.0), max: (1.0, 0.2, 2.0))]",
            "--set",
            "output.format=[]",
        ]
        .map(String::from)
        .to_vec(),
        settings: settings(spacings, BOX_SHIPPED_DX, BOX_OPTIONS, at, quick),
    }
}

use crate::box_front::REFS as BOX_REFS;

/// Box scorer: the largest relative error of Z(T) over 1 <= T <= 3 against
/// each experiment (as `box_front.rs`); the error is the worst of the three,
/// the extra column their mean; the curve is Z(T).
fn box_scorer<'a>(
    ctx: &'a Ctx,
    refs: &'a [Vec<(f64, f64)>],
) -> impl Fn(&Path, &[String]) -> Result<Scored, String> + 'a {
    move |out: &Path, args: &[String]| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run(ctx.bin, &root().join("cases/dambreak-box.ron"), out, &args)?;
        let (a, g) = (1.0f64, 9.81f64);
        let sim: Vec<(f64, f64)> = read_curve(&out.join("front.csv"))
            .unwrap_or_default()
            .iter()
            .map(|&(t, x)| (t * (2.0 * g / a).sqrt(), x / a))
            .collect();
        let errs: Vec<f64> = refs
            .iter()
            .map(|r| max_relative_error(&sim, r, 1.0, 3.0).map_or(f64::NAN, |e| e.0))
            .collect();
        let worst = errs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        let mut s = Scored::new(o, if worst.is_finite() { worst } else { f64::NAN });
        s.extra = vec![mean];
        s.curve = sim;
        Ok(s)
    }
}

// Ritter: h0 = 0.2 m, channel 0.2 m wide. Spacings 1/25, 1/35, 1/50, 1/70,
// 1/100 m (ratio about 1.4) divide 0.2, 2, 8 m and the sweep's 0.4 m wall
// height (the shipped 0.3 m is not a multiple of 1/35).
const RITTER_SPACINGS_QUICK: &[f64] = &[0.04, 1.0 / 35.0, 0.02];
const RITTER_SPACINGS_FULL: &[f64] = &[0.04, 1.0 / 35.0, 0.02, 1.0 / 70.0, 0.01];
/// `xtask/src/ritter.rs`: 0.02 m quick, 0.01 m full (and `cases/ritter.ron`).
const RITTER_SHIPPED_DX: &[f64] = &[0.02, 0.01];
const H0: f64 = 0.2;
const G: f64 = 9.81;
const WIDTH: f64 = 0.2;

fn ritter_until(quick: bool) -> f64 {
    if quick { 0.6 } else { 1.0 }
}

fn ritter_sweep(quick: bool) -> Sweep {
    let (spacings, at): (&[f64], &[f64]) = if quick {
        (RITTER_SPACINGS_QUICK, &[1.0 / 35.0])
    } else {
        (RITTER_SPACINGS_FULL, &[1.0 / 35.0, 0.02])
    };
    Sweep {
        name: "ritter",
        title: "Ritter dry-bed dam break (case 3)",
        error_column: "depth RMS / h0",
        error_scale: (100.0, "%"),
        extra_columns: vec!["front error [%]", "lag behind 2 c0 t [%]"],
        extra_scale: vec![],
        common: vec![
            "--until".into(),
            ritter_until(quick).to_string(),
            "--set".into(),
            "scene.interior_max=(6.0, 0.2, 0.4)".into(),
        ],
        settings: settings(spacings, RITTER_SHIPPED_DX, RITTER_OPTIONS, at, quick),
    }
}

/// Ritter scorer (as `ritter.rs`): every frame with 0.6 <= t <= the end is
/// compared with `dambreak_io::ritter::compare`; the error is the mean depth
/// RMS / h0, the extras the mean front error (against x(h = dx/2)) and the
/// mean lag behind Ritter's front 2 c0 t.
fn ritter_scorer<'a>(ctx: &'a Ctx) -> impl Fn(&Path, &[String]) -> Result<Scored, String> + 'a {
    move |out: &Path, args: &[String]| {
        let dx: f64 = args
            .iter()
            .find_map(|a| a.strip_prefix("scene.spacing_m="))
            .and_then(|v| v.parse().ok())
            .ok_or("the ritter sweep needs scene.spacing_m")?;
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run(ctx.bin, &root().join("cases/ritter.ron"), out, &argv)?;
        if !o.ok {
            return Ok(Scored::new(o, f64::NAN));
        }
        // front.csv is measured from the back wall at x = -2 m.
        let front = read_curve(&out.join("front.csv"))?;
        let mut cs = Vec::new();
        for (t, path) in frames(out)? {
            if t < 0.59 {
                continue;
            }
            let xs: Vec<f64> = read_frame(&path)?.iter().map(|r| r[0]).collect();
            let xf = interpolate(&front, t).unwrap_or(f64::NAN) - 2.0;
            cs.push(ritter::compare(&xs, xf, t, H0, G, dx, WIDTH));
        }
        let mean = |f: &dyn Fn(&ritter::Comparison) -> f64| {
            cs.iter().map(f).sum::<f64>() / cs.len() as f64
        };
        let mut s = Scored::new(o, mean(&|c| c.depth_rms));
        s.extra = vec![mean(&|c| c.front_error), mean(&|c| c.lag_behind_ritter)];
        Ok(s)
    }
}

/// Observed orders of the Ritter errors along the spacing family. Returns the
/// fitted order of the depth error.
fn ritter_orders(rows: &[Row], report: &mut String) -> Option<f64> {
    let fam = family(rows);
    let ok: Vec<&&Row> = fam.iter().filter(|r| r.ok).collect();
    let dx: Vec<f64> = ok.iter().map(|r| r.setting.dx).collect();
    let depth: Vec<f64> = ok.iter().map(|r| r.error).collect();
    let lag: Vec<f64> = ok.iter().map(|r| r.extra[1].abs()).collect();
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|p| format!("{p:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let fit_depth = fitted_order(&dx, &depth);
    let fit_lag = fitted_order(&dx, &lag);
    report.push_str(&format!(
        "Observed order of convergence against the analytic solution, base scheme, dx = {}: depth RMS p = {} between successive spacings, least-squares p = {}; front lag behind 2 c0 t p = {}, least-squares p = {}. (p = ln(e1/e2) / ln(dx1/dx2).)\n\n",
        dx.iter().map(|d| fmt_dx(*d)).collect::<Vec<_>>().join(", "),
        fmt(&pair_orders(&dx, &depth)),
        fit_depth.map_or("-".into(), |p| format!("{p:.2}")),
        fmt(&pair_orders(&dx, &lag)),
        fit_lag.map_or("-".into(), |p| format!("{p:.2}")),
    ));
    fit_depth
}

/// SPHERIC: the order of the level error and of the impact lag against the
/// measurement, base scheme (both have a floor: the experiment's own
/// repeatability and what the boundary model leaves, so the order is the
/// trend over these spacings, not an asymptotic rate).
fn spheric_orders(rows: &[Row], report: &mut String) {
    let fam = family(rows);
    let ok: Vec<&&Row> = fam.iter().filter(|r| r.ok && r.error.is_finite()).collect();
    let dx: Vec<f64> = ok.iter().map(|r| r.setting.dx).collect();
    let level: Vec<f64> = ok.iter().map(|r| r.error).collect();
    let lag: Vec<f64> = ok.iter().map(|r| r.extra[0].abs()).collect();
    let p = |v: &[f64]| fitted_order(&dx, v).map_or("-".into(), |p| format!("{p:.2}"));
    report.push_str(&format!(
        "Observed order against the measurement, base scheme, dx = {}: level RMSE least-squares p = {}, P1 impact lag p = {} (p = ln(e1/e2) / ln(dx1/dx2) fitted over the spacings).\n\n",
        dx.iter().map(|d| fmt_dx(*d)).collect::<Vec<_>>().join(", "),
        p(&level),
        p(&lag),
    ));
}

/// Self-convergence of the box front Z(T), 1 <= T <= 3: the measured error is
/// dominated by the experiments' scatter, so the order is taken from the
/// distances between successive solutions (RMS over T).
fn box_orders(rows: &[Row], report: &mut String) {
    let fam = family(rows);
    let ok: Vec<&&Row> = fam.iter().filter(|r| r.ok).collect();
    let mut parts = Vec::new();
    for w in ok.windows(3) {
        let h = [w[0].setting.dx, w[1].setting.dx, w[2].setting.dx];
        let d12 = curve_distance(&w[0].curve, &w[1].curve, 1.0, 3.0, 40);
        let d23 = curve_distance(&w[1].curve, &w[2].curve, 1.0, 3.0, 40);
        if let (Some(d12), Some(d23)) = (d12, d23) {
            let p = self_convergence_order(h, d12, d23);
            parts.push(format!(
                "dx = {} / {} / {}: |Z1 - Z2| = {d12:.4}, |Z2 - Z3| = {d23:.4}, p = {}",
                fmt_dx(h[0]),
                fmt_dx(h[1]),
                fmt_dx(h[2]),
                match p {
                    None => "- (no p in [-20, 20] fits)".into(),
                    // The schemes are at most second order: far outside
                    // 0.5..4 the coarse spacing is not yet asymptotic.
                    Some(p) if !(0.5..=4.0).contains(&p) => format!(
                        "{p:.2} (outside 0.5..4: not in the asymptotic range, the coarsest spacing is too coarse)"
                    ),
                    Some(p) => format!("{p:.2}"),
                }
            ));
        }
    }
    let z3: Vec<String> = ok
        .iter()
        .map(|r| {
            format!(
                "{:.3} (dx {})",
                interpolate(&r.curve, 3.0).unwrap_or(f64::NAN),
                fmt_dx(r.setting.dx)
            )
        })
        .collect();
    report.push_str(&format!(
        "Observed order of convergence: self-convergence of Z(T) between successive spacings of the base scheme, since the error against the experiments is dominated by the experiments (their scatter, and the front here runs ahead of them){}: RMS distances over 1 <= T <= 3 and p from |Z1 - Z2| / |Z2 - Z3| = (h1^p - h2^p) / (h2^p - h3^p), which is ln(|Z1 - Z2| / |Z2 - Z3|) / ln r for a constant ratio r: {}. Z at T = 3: {}.\n\n",
        if ok.windows(2).any(|w| w[1].error > w[0].error) {
            " and does not fall steadily under refinement"
        } else {
            ""
        },
        if parts.is_empty() {
            "not enough stable spacings".into()
        } else {
            parts.join("; ")
        },
        z3.join(", ")
    ));
}

/// Each option against the base scheme at the same spacing: its cost (CPU
/// time, which other load on the machine does not change) and its error.
fn option_effects(rows: &[Row]) -> String {
    let base_at = |dx: f64| {
        rows.iter()
            .find(|r| r.setting.option == "base" && (r.setting.dx - dx).abs() < 1e-12)
    };
    let parts: Vec<String> = rows
        .iter()
        .filter(|r| r.setting.option != "base")
        .filter_map(|r| {
            let b = base_at(r.setting.dx)?;
            Some(if !r.ok {
                format!("{}: unstable ({})", r.setting.label(), r.status)
            } else {
                let same = same_result(r, b);
                format!(
                    "{}: CPU {:+.0} % (steps {:+.0} %), error {:.2} -> {:.2} %{}",
                    r.setting.label(),
                    (r.cpu_s / b.cpu_s - 1.0) * 100.0,
                    (r.steps as f64 / b.steps as f64 - 1.0) * 100.0,
                    b.error * 100.0,
                    r.error * 100.0,
                    if same {
                        " (the same result to 6 digits)"
                    } else {
                        ""
                    }
                )
            })
        })
        .collect();
    if parts.is_empty() {
        return String::new();
    }
    format!(
        "Options against the base scheme at the same spacing: {}.\n\n",
        parts.join("; ")
    )
}

/// Whether two runs gave the same error and extra measures to 6 digits.
fn same_result(a: &Row, b: &Row) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-6 * x.abs().max(y.abs()).max(1e-12);
    a.ok && b.ok
        && close(a.error, b.error)
        && a.extra.len() == b.extra.len()
        && a.extra.iter().zip(&b.extra).all(|(x, y)| close(*x, *y))
}

/// Whether the shipped scheme was stable at every spacing; reports those that
/// were not.
fn base_stable(rows: &[Row], report: &mut String) -> bool {
    let bad: Vec<String> = family(rows)
        .iter()
        .filter(|r| !r.ok)
        .map(|r| format!("dx = {} ({})", fmt_dx(r.setting.dx), r.status))
        .collect();
    if bad.is_empty() {
        return true;
    }
    report.push_str(&format!(
        "**FAIL: the shipped scheme went unstable at {}.**\n\n",
        bad.join(", ")
    ));
    !BASE_MUST_BE_STABLE
}

pub fn validate(ctx: &Ctx, report: &mut String) -> Result<bool, String> {
    let data = ctx.data.ok_or("needs the data bundle")?;
    let started = std::time::Instant::now();
    report.push_str(&format!(
        "## sweep: run time against error\n\nEach case is run over particle spacings (the shipped scheme, \"base\") and, at {}, over the scheme options that matter: kernel (`cubic`: the seed's cubic spline at its h/dx = 1.3 instead of Wendland C2 at 1.42), density diffusion off (`no-diffusion`: delta = 0 instead of 0.1{}), the acoustic time-step factor (`cfl-0.3`{}: instead of 0.2) and the boundary model (`mdbc`: wall density from a corrected interpolation at each wall particle's mirror image in the fluid, English et al. 2022{}; instead of dynamic boundary particles{}){}. Wall time and steps are from each run's summary, particle-steps = fluid particles x steps, CPU time is user + system over all threads (the cost without the machine's other load; wall times on a shared machine vary by tens of per cent). Pareto-best: no other setting has both less wall time and less error.\n\n",
        if ctx.quick { "the middle spacing" } else { "two spacings" },
        if ctx.quick { "" } else { "; `seed`: the seed scheme exactly, also without artificial viscosity" },
        if ctx.quick { "" } else { ", `cfl-0.4`" },
        if ctx.quick { "" } else { "; `extrapolated`: wall pressure extrapolated from the fluid, Adami et al. 2012" },
        if ctx.quick { "" } else { "; `layers-3`, `layers-4`: the number of wall layers instead of the default ceil(2h/dx) - 1 = 2, the layers within the support of fluid resting one spacing above the outer one" },
        if ctx.quick { "" } else { ", h/dx (`h-1.5` instead of 1.42; Wendland C2 no longer holds the start lattice there) and, for the box and SPHERIC, the walls' friction (`free-slip`: wall viscosity factor 0 instead of 1; Ritter has no viscosity to remove)" },
    ));

    // Case 2: the box.
    let refs: Vec<Vec<(f64, f64)>> = BOX_REFS
        .iter()
        .map(|(_, f)| read_curve(&data.join(f)))
        .collect::<Result<_, _>>()?;
    let bx = box_sweep(ctx.quick);
    let rows_box = run_sweep(ctx, &bx, &box_scorer(ctx, &refs))?;
    report.push_str(&format!(
        "### {}\n\nThe tank of `cases/dambreak-box.ron` narrowed to 0.2 m (0.3 m shipped) and lowered to 2.4 m so that dx = 1/15 m fits (at dx = 0.1 m it is 2 particles wide and the column 10 particles across: the coarsest point shows where the resolution runs out); run to T = 3 (t = {BOX_UNTIL} s). Error: the largest relative error of the front Z(T) over 1 <= T <= 3 against each of {}; the table's error is the worst of the three, the mean is beside it.\n\n",
        bx.title,
        BOX_REFS.map(|r| r.0).join(", ")
    ));
    report_rows(ctx, &bx, &rows_box, report)?;
    report.push_str(&option_effects(&rows_box));
    box_orders(&rows_box, report);
    let mut ok = base_stable(&rows_box, report);

    // Case 3: Ritter.
    let rt = ritter_sweep(ctx.quick);
    let rows_rt = run_sweep(ctx, &rt, &ritter_scorer(ctx))?;
    report.push_str(&format!(
        "### {}\n\n`cases/ritter.ron` (walls raised to 0.4 m so that dx = 1/35 m fits) run to t = {} s; every frame from t = 0.6 s on is compared with Ritter's solution as in the `ritter` case: depth RMS over -c0 t <= x <= c0 t relative to h0 (the table's error), the front against the resolved front x(h = dx/2), and the lag behind Ritter's 2 c0 t (means over the frames).\n\n",
        rt.title,
        ritter_until(ctx.quick)
    ));
    report_rows(ctx, &rt, &rows_rt, report)?;
    report.push_str(&option_effects(&rows_rt));
    let p = ritter_orders(&rows_rt, report);
    ok &= base_stable(&rows_rt, report);
    match p {
        Some(p) if p < RITTER_MIN_ORDER => {
            report.push_str(&format!("**FAIL: Ritter's depth error grows under refinement (least-squares order {p:.2} < {RITTER_MIN_ORDER}).**\n\n"));
            ok = false;
        }
        None => {
            report.push_str("**FAIL: too few stable spacings for an order of convergence.**\n\n");
            ok = false;
        }
        _ => {}
    }

    // Case 4: SPHERIC test 2.
    let exp = crate::spheric::read_experiment(&data.join(crate::spheric::EXPERIMENT))?;
    let sp = spheric_sweep(ctx.quick);
    let rows_sp = run_sweep(ctx, &sp, &spheric_scorer(ctx, &exp))?;
    report.push_str(&format!(
        "### {}\n\n`cases/spheric-test2.ron` run to t = {SPHERIC_UNTIL} s (the release, the bore and its impact on the box); the probes against the MARIN series as in the `spheric` case: the error is the level RMSE of H1-H4 relative to H0 = 0.55 m (mean of the four), beside it the lag of the impact on the box face at P1 (10 ms mean first above 1 kPa), both on the record's clock aligned on the reservoir gauge H4 as in the `spheric` case. {}\n\n",
        sp.title,
        if ctx.quick {
            "Quick mode sweeps the spacing only; the options run in full mode, at dx = 0.06 m."
        } else {
            "Options at dx = 0.06 m."
        }
    ));
    report_rows(ctx, &sp, &rows_sp, report)?;
    report.push_str(&option_effects(&rows_sp));
    spheric_orders(&rows_sp, report);
    ok &= base_stable(&rows_sp, report);

    report.push_str(&shipped_note(&rows_box, &rows_rt));
    report.push_str(&format!(
        "Pass lines: the shipped scheme stable at every swept spacing of both cases; Ritter's depth error not growing under refinement (least-squares order >= {RITTER_MIN_ORDER}, measured {}). Result: {}.\n\n",
        p.map_or("-".into(), |p| format!("{p:.2}")),
        crate::runner::mark(ok)
    ));
    let took = started.elapsed().as_secs_f64();
    if ctx.quick {
        let (bx_full, rt_full) = (box_sweep(false), ritter_sweep(false));
        let quick_labels = |rows: &[Row]| -> Vec<(String, f64)> {
            rows.iter()
                .map(|r| (r.setting.option.clone(), r.setting.dx))
                .collect()
        };
        let not_run = |full: &Sweep, run: &[(String, f64)]| -> Vec<Setting> {
            full.settings
                .iter()
                .filter(|s| {
                    !run.iter()
                        .any(|(o, d)| *o == s.option && (d - s.dx).abs() < 1e-12)
                })
                .cloned()
                .collect()
        };
        let rt_ratio = ritter_until(false) / ritter_until(true);
        let e_box = estimate(&rows_box, &not_run(&bx_full, &quick_labels(&rows_box)), 1.0);
        // The full Ritter run also repeats the quick settings to t = 1.0 s.
        let e_rt = estimate(&rows_rt, &rt_full.settings, rt_ratio);
        let wall = e_box.0 + e_rt.0 + rows_box.iter().map(|r| r.wall_s).sum::<f64>();
        let cpu = e_box.1
            + e_rt.1
            + rows_box
                .iter()
                .map(|r| r.cpu_s / r.threads.max(1) as f64)
                .sum::<f64>();
        report.push_str(&format!(
            "Full mode (`cargo xtask validate --only sweep`: spacings down to dx = {} m for the box and {} m for Ritter run to t = 1.0 s, {} + {} settings): estimated {:.0} min on this machine from the quick timings ({:.0} min from CPU time over the threads, i.e. unloaded), scaling each run by (dx_measured / dx)^4 and the simulated time. This quick sweep took {took:.0} s.\n\n",
            fmt_dx(*BOX_SPACINGS_FULL.last().unwrap()),
            fmt_dx(*RITTER_SPACINGS_FULL.last().unwrap()),
            bx_full.settings.len(),
            rt_full.settings.len(),
            wall / 60.0,
            cpu / 60.0,
        ));
    } else {
        report.push_str(&format!("This full sweep took {:.0} min.\n\n", took / 60.0));
    }
    Ok(ok)
}

// SPHERIC test 2 (case 4): the geometry is not a multiple of any spacing, so
// every lattice is fitted (whole cells within 12.5 % of dx). The spacings are
// those at which the 0.161 m box still fits: 0.08 (2 cells), 0.06 (3), 0.045
// (4); full mode adds 0.035 (5) and 0.025 (6). Run to 0.55 s: the release,
// the bore and its impact on the box, the part of the record the spacing
// decides (the levels afterwards depend on the impact).
const SPHERIC_SPACINGS_QUICK: &[f64] = &[0.08, 0.06, 0.045];
const SPHERIC_SPACINGS_FULL: &[f64] = &[0.08, 0.06, 0.045, 0.035, 0.025];
const SPHERIC_UNTIL: f64 = 0.55;
/// `xtask/src/spheric.rs`: 0.05 m quick, 0.025 m full.
const SPHERIC_SHIPPED_DX: &[f64] = &[0.025];
const SPHERIC_OPTIONS: &[Opt] = &[
    (
        "cubic",
        &["scheme.kernel=CubicSpline", "scheme.h_over_dx=1.3"],
        true,
    ),
    ("no-diffusion", &["scheme.density_diffusion=0.0"], true),
    ("cfl-0.3", &["time_step.acoustic=0.3"], true),
    ("no-alpha", &["scheme.artificial_viscosity=0.0"], true),
    ("mdbc", &["scheme.boundary=modified_dynamic"], true),
    ("free-slip", &["scheme.wall_viscosity_factor=0"], true),
];

fn spheric_sweep(quick: bool) -> Sweep {
    let spacings = if quick {
        SPHERIC_SPACINGS_QUICK
    } else {
        SPHERIC_SPACINGS_FULL
    };
    Sweep {
        name: "spheric",
        title: "SPHERIC test 2, dam break against a box (case 4)",
        error_column: "level RMSE / H0, mean of H1-H4",
        error_scale: (100.0, "%"),
        extra_columns: vec!["P1 impact, ours - measured [ms]"],
        extra_scale: vec![1e3],
        common: vec![
            "--until".into(),
            SPHERIC_UNTIL.to_string(),
            "--set".into(),
            "output.format=[]".into(),
        ],
        settings: settings(
            spacings,
            SPHERIC_SHIPPED_DX,
            SPHERIC_OPTIONS,
            &[0.06],
            quick,
        ),
    }
}

/// SPHERIC scorer (as `spheric.rs`): the probes against the measured series;
/// the error is the mean level RMSE over H1-H4 relative to H0, the extra the
/// lag of the impact on the box face (P1).
fn spheric_scorer<'a>(
    ctx: &'a Ctx,
    exp: &'a crate::spheric::Record,
) -> impl Fn(&Path, &[String]) -> Result<Scored, String> + 'a {
    move |out: &Path, args: &[String]| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run(ctx.bin, &root().join("cases/spheric-test2.ron"), out, &args)?;
        let c = crate::spheric::read_probes(&out.join("probes.csv"))
            .and_then(|sim| crate::spheric::compare(&sim, exp, SPHERIC_UNTIL));
        let mut s = match &c {
            Ok(c) => Scored::new(o, c.level_error),
            Err(_) => Scored::new(o, f64::NAN),
        };
        s.extra = vec![c.ok().and_then(|c| c.impact_lag_s).unwrap_or(f64::NAN)];
        Ok(s)
    }
}

/// What the shipped cases use and why, against the sweep's findings.
fn shipped_note(rows_box: &[Row], rows_rt: &[Row]) -> String {
    let verdict = |rows: &[Row]| -> String {
        rows.iter()
            .filter(|r| r.setting.shipped)
            .map(|r| {
                let v = |b: bool| if b { "Pareto-best" } else { "dominated" };
                if r.pareto == r.pareto_cpu {
                    format!(
                        "dx = {} is {} (by wall and by CPU time)",
                        fmt_dx(r.setting.dx),
                        v(r.pareto)
                    )
                } else {
                    format!(
                        "dx = {} is {} by wall time and {} by CPU time",
                        fmt_dx(r.setting.dx),
                        v(r.pareto),
                        v(r.pareto_cpu)
                    )
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    // An option against base at the same spacing, in both cases.
    let pairs = |opt: &str| -> Vec<(&Row, &Row)> {
        [rows_box, rows_rt]
            .iter()
            .flat_map(|rows| {
                rows.iter()
                    .filter(|r| r.setting.option == opt)
                    .filter_map(|r| {
                        let b = rows.iter().find(|b| {
                            b.setting.option == "base"
                                && (b.setting.dx - r.setting.dx).abs() < 1e-12
                        })?;
                        Some((r, b))
                    })
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let mut found = Vec::new();
    let layers = pairs("layers-3");
    if !layers.is_empty() && layers.iter().all(|(r, b)| same_result(r, b)) {
        found.push(format!(
            "3 wall layers (the default before 2026-12-17) give the same result as the default 2 to 6 digits in both cases (CPU {}): at h/dx = 1.42 the third layer, 3 dx from a fluid particle resting dx/2 above the wall, lies outside the 2h = 2.84 dx support and matters only to a particle within 0.34 dx of the wall",
            layers
                .iter()
                .map(|(r, b)| format!("{:+.0} %", (r.cpu_s / b.cpu_s - 1.0) * 100.0))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let cfl = pairs("cfl-0.3");
    if !cfl.is_empty()
        && cfl
            .iter()
            .all(|(r, b)| r.ok && (r.error / b.error - 1.0).abs() < 0.01)
    {
        found.push(format!(
            "the acoustic factor 0.3 gives the same error to 1 % with fewer steps ({}): time integration is not what limits the accuracy, so 0.3 is the cheaper choice; 0.2 is kept because the `stability` case asks the shipped factor to be at most half the largest stable one",
            cfl.iter()
                .map(|(r, b)| format!("{:+.0} %", (r.steps as f64 / b.steps as f64 - 1.0) * 100.0))
                .collect::<Vec<_>>()
                .join(" / ")
        ));
    }
    let describe = |opt: &str, what: &str| -> Option<String> {
        let p = pairs(opt);
        if p.is_empty() {
            return None;
        }
        Some(format!(
            "{what}: {}",
            p.iter()
                .map(|(r, b)| {
                    let case = if rows_box.iter().any(|x| std::ptr::eq(x, *r)) {
                        "box"
                    } else {
                        "Ritter"
                    };
                    if r.ok {
                        format!(
                            "{case} dx {} error {:.2} -> {:.2} %",
                            fmt_dx(r.setting.dx),
                            b.error * 100.0,
                            r.error * 100.0
                        )
                    } else {
                        format!("{case} dx {} unstable", fmt_dx(r.setting.dx))
                    }
                })
                .collect::<Vec<_>>()
                .join(", ")
        ))
    };
    found.extend(describe("cubic", "the cubic spline at h/dx 1.3"));
    found.extend(describe("extrapolated", "extrapolated wall pressure"));
    found.extend(describe("mdbc", "mDBC walls"));
    found.extend(describe("no-diffusion", "without density diffusion"));
    format!(
        "### What the shipped cases use\n\nThe box and Ritter cases (and `cases/spheric-test2.ron` at dx = 0.04 m, validated at 0.05 m quick and 0.025 m full) use the `delta` preset: the Wendland C2 kernel at h/dx = 1.42, density diffusion delta = 0.1 (Fourtakas et al. 2019), acoustic time-step factor 0.2, dynamic boundary particles with ceil(2h/dx) - 1 = 2 layers (those within the support of fluid resting one spacing above the outer one); the box also has artificial viscosity alpha = 0.01, Ritter none (its flow is meant to be frictionless). The box runs at dx = 0.05 m, Ritter at 0.02 m (quick) and 0.01 m (full). Why: with density diffusion on, the kernel must hold the simple cubic start lattice under pressure, which the seed's cubic spline does at no h/dx and Wendland C2 does for h/dx 1.39-1.46 (`dambreak_sph::lattice_stability`; with the cubic spline the hydrostatic tank's kinetic energy grows without bound, see the stability case), so the kernel is not chosen by this sweep's errors; density diffusion keeps the thinning Ritter flow inside the density band (without it the seed scheme stops at t = 0.9 s, `cases/ritter.ron`); the spacings are what the quick validation can afford. In this sweep: box {}; Ritter {}.\n\nFindings: {}.\n\n",
        verdict(rows_box),
        verdict(rows_rt),
        found.join("; ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every spacing of both modes divides the lengths the case validation
    /// asks to be whole numbers of spacings (as `dambreak_sph::setup::cells_along`).
    #[test]
    fn the_spacings_fit_the_geometry() {
        let whole = |len: f64, dx: f64| {
            let n = (len / dx).round();
            (n * dx - len).abs() <= 1e-6 * len.max(dx) && n >= 1.0
        };
        for quick in [true, false] {
            for (sweep, lengths) in [
                (box_sweep(quick), [5.0, 0.2, 2.4, 1.0, 2.0]),
                (ritter_sweep(quick), [8.0, 0.2, 0.4, 2.0, 0.2]),
            ] {
                for s in &sweep.settings {
                    for l in lengths {
                        assert!(
                            whole(l, s.dx),
                            "{} {}: {l} / {}",
                            sweep.name,
                            s.option,
                            s.dx
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn quick_is_a_subset_of_full_with_the_shipped_marked() {
        for (quick, full) in [
            (box_sweep(true), box_sweep(false)),
            (ritter_sweep(true), ritter_sweep(false)),
        ] {
            assert!(quick.settings.len() < full.settings.len());
            for s in &quick.settings {
                assert!(
                    full.settings
                        .iter()
                        .any(|f| f.option == s.option && f.dx == s.dx && f.shipped == s.shipped)
                );
            }
            // Exactly the base rows at a shipped spacing are shipped; each
            // shipped spacing is in the full sweep.
            assert!(
                full.settings
                    .iter()
                    .all(|s| !s.shipped || s.option == "base")
            );
            assert!(full.settings.iter().any(|s| s.shipped));
        }
        assert_eq!(box_sweep(false).settings.len(), 5 + 2 * BOX_OPTIONS.len());
        assert_eq!(ritter_sweep(true).settings.len(), 3 + 4);
    }
}
