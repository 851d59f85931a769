//! Ritter's (1892) dry-bed dam break: `cases/ritter.ron` against the analytic
//! depth profile and front (`dambreak_io::ritter`, where the tolerances and
//! their reasons are). The same check as `cargo xtask validate --only ritter`.

mod common;
use dambreak_io::ritter::{DEPTH_RMS_TOLERANCE, FRONT_TOLERANCE, compare};

#[test]
// Tank physics reads and writes nothing the I/O features change: the default
// pass runs it, the all-features pass (CI's second) need not run it again.
#[cfg_attr(
    all(feature = "gdal", feature = "hdf5"),
    ignore = "tank physics, run by the default build's tests"
)]
fn depth_profile_and_front_follow_ritter() {
    let out = tempfile::tempdir().unwrap();
    let s = common::run_case(&common::case("ritter.ron"), out.path(), &[]);
    assert_eq!(s["status"], "ok");
    assert_eq!(s["particles_inside_walls_max"], 0);
    assert!(s["mass_balance_relative_error"].as_f64().unwrap().abs() < 1e-12);
    let (h0, g, dx, width) = (0.2, 9.81, 0.02, 0.2);
    let (_, front) = common::read_csv(&out.path().join("front.csv"));
    let index = std::fs::read_to_string(out.path().join("frames/index.csv")).unwrap();
    let mut compared = 0;
    for line in index.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        let t: f64 = cols[1].parse().unwrap();
        if !(0.59..=1.01).contains(&t) {
            continue;
        }
        let (_, rows) = common::read_csv(&out.path().join("frames").join(cols[2]));
        let xs: Vec<f64> = rows.iter().map(|r| r[0]).collect();
        // front.csv holds the distance from the back wall at x = -2 m.
        let xf = front
            .iter()
            .min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs()))
            .unwrap()[1]
            - 2.0;
        let c = compare(&xs, xf, t, h0, g, dx, width);
        eprintln!(
            "t = {t:.2} s: depth RMS {:.1} % (tol. {:.0} %), h(0) = {:.3} h0, front {xf:.3} m against {:.3} m: {:+.1} % (tol. {:.0} %); {:+.1} % behind 2 c0 t",
            c.depth_rms * 100.0,
            DEPTH_RMS_TOLERANCE * 100.0,
            c.depth_at_dam,
            c.resolved_front,
            c.front_error * 100.0,
            FRONT_TOLERANCE * 100.0,
            c.lag_behind_ritter * 100.0
        );
        assert!(c.passes(), "{c:?}");
        compared += 1;
    }
    assert_eq!(compared, 5, "frames at t = 0.6 .. 1.0 s");
}
