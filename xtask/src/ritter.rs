//! Ritter (1892): the dry-bed dam break against shallow-water theory.
//!
//! The depth profile h(x, t) from the particles (volume per x-bin over the
//! channel width) against h = (2 c0 - x/t)^2 / (9 g) over the rarefaction
//! -c0 t <= x <= c0 t, and the front. A particle method cannot hold water
//! thinner than about half a spacing, so the front is compared with the
//! point where Ritter's depth falls to dx/2, x = t (2 c0 - 3 sqrt(g dx / 2)),
//! which tends to Ritter's 2 c0 t as dx -> 0; the lag behind 2 c0 t itself
//! is reported too.

use crate::runner::{Outcome, frames, mark, read_frame, root, run};
use std::path::Path;

/// RMS depth error over the rarefaction, relative to h0. Set from the first
/// measurement (6.0-6.6 % at dx = 0.02 m, 10 particles across) with room for
/// the noise of counting particles in 5-spacing bins; it is the 1-D theory
/// against a 3-D flow with walls, so a few per cent is the floor.
pub const DEPTH_RMS_TOLERANCE: f64 = 0.08;
/// Front against the resolved front x(h = dx/2): within 10 % (measured -9 % at
/// t = 0.6 s falling to -5 % at 1.0 s for dx = 0.02 m).
pub const FRONT_TOLERANCE: f64 = 0.10;

const H0: f64 = 0.2;
const G: f64 = 9.81;
const WIDTH: f64 = 0.2;

fn ritter_depth(x: f64, t: f64) -> f64 {
    let c0 = (G * H0).sqrt();
    if x <= -c0 * t {
        H0
    } else if x >= 2.0 * c0 * t {
        0.0
    } else {
        (2.0 * c0 - x / t).powi(2) / (9.0 * G)
    }
}

/// Depth per bin of `bin` metres from particle counts (each particle dx^3).
fn depth_profile(rows: &[[f64; 8]], dx: f64, bin: f64) -> Vec<(f64, f64)> {
    let mut count = std::collections::BTreeMap::new();
    for r in rows {
        *count.entry((r[0] / bin).floor() as i64).or_insert(0usize) += 1;
    }
    count
        .into_iter()
        .map(|(b, n)| {
            (
                (b as f64 + 0.5) * bin,
                n as f64 * dx.powi(3) / (bin * WIDTH),
            )
        })
        .collect()
}

pub fn validate(
    bin: &Path,
    out_dir: &Path,
    quick: bool,
    report: &mut String,
) -> Result<bool, String> {
    let dx = if quick { 0.02 } else { 0.01 };
    let case = root().join("cases/ritter.ron");
    let out = out_dir.join(format!("ritter-dx{dx}"));
    let spacing = format!("scene.spacing_m={dx}");
    let o: Outcome = run(bin, &case, &out, &["--set", &spacing])?;
    let c0 = (G * H0).sqrt();
    report.push_str(&format!(
        "## ritter: dry-bed dam break against Ritter (1892)\n\nh0 = {H0} m, c0 = {c0:.3} m/s, dx = {dx} m ({} fluid + {} boundary particles, h/dx = {:.2}), {} steps in {:.1} s ({:.3e} particle-steps/s). Depth from particle volume in bins of 5 dx; RMS over -c0 t <= x <= c0 t, relative to h0 (tolerance {:.0} %). Front: furthest x with 2 particles in a {dx} m bin, against the resolved front x(h = dx/2) (tolerance {:.0} %) and Ritter's 2 c0 t.\n\n",
        o.summary["fluid_particles"], o.summary["boundary_particles"], o.f("h_over_dx"), o.summary["steps"], o.f("wall_time_s"), o.f("particle_steps_per_s"),
        DEPTH_RMS_TOLERANCE * 100.0, FRONT_TOLERANCE * 100.0
    ));
    if !o.ok {
        report.push_str(&format!("**The run failed: {}**\n\n", o.summary["status"]));
        return Ok(false);
    }
    report.push_str("| t [s] | depth RMS / h0 | h(0) / h0 (Ritter 0.444) | front x [m] | resolved x(h = dx/2) | error | Ritter 2 c0 t | lag | |\n|---|---|---|---|---|---|---|---|---|\n");
    let front = dambreak_io::reference::read_curve(&out.join("front.csv"))?;
    let mut all = true;
    for (t, path) in frames(&out)? {
        if !(0.59..=1.01).contains(&t) {
            continue;
        }
        let rows = read_frame(&path)?;
        let prof = depth_profile(&rows, dx, 5.0 * dx);
        let errs: Vec<f64> = prof
            .iter()
            .filter(|(x, _)| (-c0 * t..=c0 * t).contains(x))
            .map(|(x, h)| (h - ritter_depth(*x, t)) / H0)
            .collect();
        let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len().max(1) as f64).sqrt();
        let at_dam = prof
            .iter()
            .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
            .map(|p| p.1 / H0)
            .unwrap_or(f64::NAN);
        // front.csv is measured from the back wall at x = -2 m.
        let xf = dambreak_io::reference::interpolate(&front, t).unwrap_or(f64::NAN) - 2.0;
        let resolved = t * (2.0 * c0 - 3.0 * (G * dx / 2.0).sqrt());
        let err = xf / resolved - 1.0;
        let pass = rms <= DEPTH_RMS_TOLERANCE && err.abs() <= FRONT_TOLERANCE;
        all &= pass;
        report.push_str(&format!(
            "| {t:.2} | {:.1} % | {at_dam:.3} | {xf:.3} | {resolved:.3} | {:+.1} % | {:.3} | {:+.1} % | {} |\n",
            rms * 100.0,
            err * 100.0,
            2.0 * c0 * t,
            (xf / (2.0 * c0 * t) - 1.0) * 100.0,
            mark(pass)
        ));
    }
    report.push_str(&format!(
        "\nMass balance {:.1e}; particles below the floor: {}.\n\n",
        o.f("mass_balance_relative_error"),
        o.summary["particles_inside_walls_max"]
    ));
    Ok(all)
}
