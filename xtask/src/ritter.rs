//! Ritter (1892): the dry-bed dam break against shallow-water theory
//! (`dambreak_io::ritter` holds the solution, the comparison and the
//! tolerances with their reasons; `tests/ritter.rs` runs the same check).

use crate::Ctx;
use crate::runner::{Outcome, frames, mark, read_frame, root, run};
use dambreak_io::ritter::{self, DEPTH_RMS_TOLERANCE, FRONT_TOLERANCE};

const H0: f64 = 0.2;
const G: f64 = 9.81;
const WIDTH: f64 = 0.2;

pub fn validate(ctx: &Ctx, report: &mut String) -> Result<bool, String> {
    let (bin, out_dir, quick) = (ctx.bin, ctx.out, ctx.quick);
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
        let xs: Vec<f64> = rows.iter().map(|r| r[0]).collect();
        // front.csv is measured from the back wall at x = -2 m.
        let xf = dambreak_io::reference::interpolate(&front, t).unwrap_or(f64::NAN) - 2.0;
        let c = ritter::compare(&xs, xf, t, H0, G, dx, WIDTH);
        let pass = c.passes();
        let (rms, at_dam, resolved, err) =
            (c.depth_rms, c.depth_at_dam, c.resolved_front, c.front_error);
        all &= pass;
        report.push_str(&format!(
            "| {t:.2} | {:.1} % | {at_dam:.3} | {xf:.3} | {resolved:.3} | {:+.1} % | {:.3} | {:+.1} % | {} |\n",
            rms * 100.0,
            err * 100.0,
            2.0 * c0 * t,
            c.lag_behind_ritter * 100.0,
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
