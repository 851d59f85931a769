//! The shipped box dam break against Martin & Moyce (1952) and Koshizuka &
//! Oka (1996): the surge front Z = x/a against T = t sqrt(2 g / a) for
//! 1 <= T <= 3.
//!
//! Issue #2 asks for 10 %. The shipped scheme measures 18-21 % ahead of the
//! experiments (like most SPH and shallow-water models: the laboratory fronts
//! lag behind inviscid theory). Until that is closed, this test holds the line
//! where we are (REGRESSION_GUARD) and reports the error against the 10 %
//! target; the README's validation table states the same numbers.

mod common;
use dambreak_io::reference::{max_relative_error, read_curve};

/// The target of issue #2 (not yet met; reported, see above).
const TARGET: f64 = 0.10;
/// Regression guard: the measured 20.7 % (KO), 20.6 % (M&M 1.125 in),
/// 18.5 % (M&M 2.25 in) of the shipped case plus a margin for rounding across
/// machines. Tightened, never loosened, as the scheme improves.
const REGRESSION_GUARD: f64 = 0.22;

#[test]
// Tank physics reads and writes nothing the I/O features change: the default
// pass runs it, the all-features pass (CI's second) need not run it again.
#[cfg_attr(
    all(feature = "gdal", feature = "hdf5"),
    ignore = "tank physics, run by the default build's tests"
)]
fn surge_front_matches_the_experiments() {
    let Some(data) = common::data_root_or_skip("surge_front_matches_the_experiments") else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    // T = 3.2 is t = 0.72 s for a = 1 m.
    let s = common::run_case(
        &common::case("dambreak-box.ron"),
        out.path(),
        &["--until", "0.75"],
    );
    assert_eq!(s["status"], "ok");
    assert_eq!(
        s["particles_inside_walls_max"], 0,
        "fluid leaked into the walls"
    );
    let balance = s["mass_balance_relative_error"].as_f64().unwrap();
    assert!(
        balance.abs() < 1e-12,
        "mass in != mass now + out: {balance}"
    );

    let (a, g): (f64, f64) = (1.0, 9.81);
    let (_, rows) = common::read_csv(&out.path().join("front.csv"));
    let sim: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r[0] * (2.0 * g / a).sqrt(), r[1] / a))
        .collect();
    let mut failures = Vec::new();
    for file in [
        "experiments/martin_moyce_1952/martin_moyce_1952_a1.125in_n2_2.csv",
        "experiments/martin_moyce_1952/martin_moyce_1952_a2.25in_n2_2.csv",
        "experiments/koshizuka_oka_1996/koshizuka_oka_1996_front.csv",
    ] {
        let reference = read_curve(&data.join(file)).unwrap();
        let (err, at, n) =
            max_relative_error(&sim, &reference, 1.0, 3.0).expect("the run covers 1 <= T <= 3");
        eprintln!(
            "{file}: largest |Z_sim - Z_exp| / Z_exp = {:.1} % at T = {at} ({n} points; target {} %{})",
            err * 100.0,
            TARGET * 100.0,
            if err <= TARGET { ", met" } else { ", NOT met" }
        );
        if err > REGRESSION_GUARD {
            failures.push(format!("{file}: {:.1} % at T = {at}", err * 100.0));
        }
    }
    assert!(
        failures.is_empty(),
        "surge front worse than the {} % guard: {failures:?}",
        REGRESSION_GUARD * 100.0
    );
    // Physics bound: no front outruns Ritter's inviscid shallow-water front Z = 1 + 2T.
    for &(t, z) in &sim {
        assert!(
            z <= 1.0 + 2.0 * t + 0.05,
            "front Z = {z} at T = {t} outruns Ritter's 1 + 2T"
        );
    }
}
