//! `cargo xtask validate [--quick] [--only NAME] [--out DIR]`: runs the
//! validation cases with the release binary, compares each with its
//! reference and writes `DIR/report.md` (default `target/validation/`).
//! Exits non-zero when a case misses its tolerance. Each tolerance is a
//! constant next to its case, with the reason for its value.
//!
//! Cases: `dambreak-box` (laboratory fronts), `ritter` (analytic dry-bed dam
//! break), `stability` (stress tests). The validation issue grows the rest
//! (SPHERIC test 2, sweeps of run time against error, Malpasset).

mod box_front;
mod ritter;
mod runner;
mod stability;

use dambreak_io::reference::data_root;
use std::path::PathBuf;
use std::process::ExitCode;

struct Args {
    quick: bool,
    only: Option<String>,
    out: PathBuf,
}

const CASES: [&str; 3] = ["dambreak-box", "ritter", "stability"];

fn parse_args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    match it.next().as_deref() {
        Some("validate") => {}
        other => {
            return Err(format!(
                "unknown task {other:?}; usage: cargo xtask validate [--quick] [--only NAME] [--out DIR]"
            ));
        }
    }
    let mut args = Args {
        quick: false,
        only: None,
        out: runner::root().join("target/validation"),
    };
    while let Some(a) = it.next() {
        match a.as_str() {
            "--quick" => args.quick = true,
            "--only" => {
                let name = it.next().ok_or("--only needs a case name")?;
                if !CASES.contains(&name.as_str()) {
                    return Err(format!("--only {name}: expected one of {CASES:?}"));
                }
                args.only = Some(name);
            }
            "--out" => args.out = PathBuf::from(it.next().ok_or("--out needs a directory")?),
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(args)
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let Some(data) = data_root(&runner::root()) else {
        eprintln!(
            "error: the reference data bundle is missing: set DAMBREAK_DATA or place it at ../shared/data"
        );
        return ExitCode::from(2);
    };
    if let Err(e) = std::fs::create_dir_all(&args.out) {
        eprintln!("error: {}: {e}", args.out.display());
        return ExitCode::from(2);
    }
    let bin = match runner::build() {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let mut report = format!(
        "# dambreak validation report ({})\n\n",
        if args.quick { "quick" } else { "full" }
    );
    let mut ok = true;
    for name in CASES {
        if args.only.as_deref().is_some_and(|n| n != name) {
            continue;
        }
        let started = std::time::Instant::now();
        eprintln!("validate: {name} ...");
        let result = match name {
            "dambreak-box" => box_front::validate(&bin, &args.out, args.quick, &data, &mut report),
            "ritter" => ritter::validate(&bin, &args.out, args.quick, &mut report),
            _ => stability::validate(&bin, &args.out, args.quick, &mut report),
        };
        match result {
            Ok(met) => ok &= met,
            Err(e) => {
                eprintln!("error: {name}: {e}");
                return ExitCode::from(1);
            }
        }
        let took = started.elapsed().as_secs_f64();
        eprintln!("validate: {name} took {took:.0} s");
        report.push_str(&format!("({name}: {took:.0} s wall)\n\n"));
    }
    let path = args.out.join("report.md");
    if let Err(e) = std::fs::write(&path, &report) {
        eprintln!("error: {}: {e}", path.display());
        return ExitCode::from(1);
    }
    print!("{report}");
    eprintln!("report written to {}", path.display());
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
