//! The box dam break against Martin & Moyce (1952) and Koshizuka & Oka (1996).

use crate::Ctx;
use crate::runner::{root, run};
use dambreak_io::reference::{interpolate, max_relative_error, read_curve};

/// The experiments and their files in the data bundle.
pub const REFS: [(&str, &str); 3] = [
    (
        "Martin & Moyce 1952, a = 1.125 in",
        "experiments/martin_moyce_1952/martin_moyce_1952_a1.125in_n2_2.csv",
    ),
    (
        "Martin & Moyce 1952, a = 2.25 in",
        "experiments/martin_moyce_1952/martin_moyce_1952_a2.25in_n2_2.csv",
    ),
    (
        "Koshizuka & Oka 1996",
        "experiments/koshizuka_oka_1996/koshizuka_oka_1996_front.csv",
    ),
];

/// The box dam break against Martin & Moyce (1952) and Koshizuka & Oka (1996).
pub fn validate(ctx: &Ctx, report: &mut String) -> Result<bool, String> {
    let (bin, out_dir, quick) = (ctx.bin, ctx.out, ctx.quick);
    let data = ctx.data.ok_or("needs the data bundle")?;
    const TARGET: f64 = 0.10; // issue #2: within 10 % for 1 <= T <= 3
    let out = out_dir.join("dambreak-box");
    let until = if quick { "0.75" } else { "1.0" };
    let case = root().join("cases/dambreak-box.ron");
    let o = run(bin, &case, &out, &["--until", until])?;
    if !o.ok {
        return Err(format!("the run failed: {}", o.summary["status"]));
    }
    let summary = o.summary;
    let front = read_curve(&out.join("front.csv"))?;
    let (a, g) = (1.0f64, 9.81f64);
    let sim: Vec<(f64, f64)> = front
        .iter()
        .map(|&(t, x)| (t * (2.0 * g / a).sqrt(), x / a))
        .collect();
    report.push_str(&format!(
        "## dambreak-box: surge front against the experiments\n\n{} fluid + {} boundary particles, dx = {} m, h/dx = {:.2}, {} steps in {:.1} s wall ({:.3e} particle-steps/s, {:.3e} interactions/s, {} threads).\n\n",
        summary["fluid_particles"], summary["boundary_particles"], summary["spacing_m"], summary["h_over_dx"].as_f64().unwrap_or(0.0),
        summary["steps"], summary["wall_time_s"].as_f64().unwrap_or(0.0), summary["particle_steps_per_s"].as_f64().unwrap_or(0.0),
        summary["interactions_per_s"].as_f64().unwrap_or(0.0), summary["threads"]
    ));
    report.push_str(
        "| reference | largest error, 1 <= T <= 3 | at T | target | met |\n|---|---|---|---|---|\n",
    );
    let mut all_met = true;
    let mut table = String::from("\n| T | Z (ours) |");
    let mut curves = Vec::new();
    for (name, file) in REFS {
        let reference = read_curve(&data.join(file))?;
        let (err, at, _) =
            max_relative_error(&sim, &reference, 1.0, 3.0).ok_or("the run does not cover T = 3")?;
        let met = err <= TARGET;
        all_met &= met;
        report.push_str(&format!(
            "| {name} | {:.1} % | {at} | 10 % | {} |\n",
            err * 100.0,
            if met { "yes" } else { "no" }
        ));
        table.push_str(&format!(" {name} |"));
        curves.push(reference);
    }
    table.push_str("\n|---|---|---|---|---|\n");
    for i in 0..=8 {
        let t = 1.0 + 0.25 * i as f64;
        table.push_str(&format!(
            "| {t:.2} | {:.3} |",
            interpolate(&sim, t).unwrap_or(f64::NAN)
        ));
        for c in &curves {
            match interpolate(c, t) {
                Some(z) => table.push_str(&format!(" {z:.3} |")),
                None => table.push_str(" - |"),
            }
        }
        table.push('\n');
    }
    report.push_str(&table);
    report.push('\n');
    Ok(all_met)
}
