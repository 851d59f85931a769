//! A 1 m deep tank at rest for 20,000 steps: pressure against rho0 g d,
//! no particle lost, no spurious motion.

mod common;

#[test]
// Tank physics reads and writes nothing the I/O features change: the default
// pass runs it, the all-features pass (CI's second) need not run it again.
#[cfg_attr(
    all(feature = "gdal", feature = "hdf5"),
    ignore = "tank physics, run by the default build's tests"
)]
fn tank_at_rest_stays_hydrostatic() {
    let out = tempfile::tempdir().unwrap();
    let s = common::run_case(&common::case("hydrostatic.ron"), out.path(), &[]);
    assert_eq!(s["status"], "ok");
    assert_eq!(s["steps"], 20000);
    assert_eq!(s["particles_outflow"], 0, "a particle left the tank");
    assert_eq!(s["fluid_particles_final"], s["fluid_particles"]);
    assert_eq!(
        s["particles_inside_walls_max"], 0,
        "fluid leaked into the walls"
    );

    let (rho0, g, depth, dx): (f64, f64, f64, f64) = (1000.0, 9.81, 1.0, 0.05);
    let vmax = s["max_speed_final_m_s"].as_f64().unwrap();
    let limit = 0.01 * (g * depth).sqrt();
    eprintln!("largest speed after 20,000 steps: {vmax:.3e} m/s (limit {limit:.3e})");
    assert!(
        vmax < limit,
        "largest speed {vmax} m/s >= 1 % of sqrt(g H) = {limit}"
    );

    // The energy budget (kinetic + potential + elastic + dissipated + diffused)
    // closes at rest: measured 3e-9 of m g H over 8 s.
    let drift = s["energy_budget_drift"].as_f64().unwrap();
    assert!(drift.abs() < 1e-6, "energy budget drift {drift:e} of m g H");
    assert!(s["energy_dissipated_j"].as_f64().unwrap() >= 0.0);

    // No growing motion: density diffusion lets a lattice that its kernel does
    // not hold under pressure drift (dambreak_sph::lattice_stability). The
    // kinetic energy of the last frame must not exceed that at 1 s, after the
    // start lattice's release (cubic spline at h/dx 1.3: 2.3e-5 J at 1 s,
    // 1.8e-4 J at 5.5 s; Wendland C2 at 1.42: 6.5e-5 J, then 2.0e-5 J).
    let kinetic = |name: &str| {
        let (_, rows) = common::read_csv(&out.path().join("frames").join(name));
        let mass = rho0 * dx.powi(3);
        rows.iter()
            .map(|r| 0.5 * mass * (r[3] * r[3] + r[4] * r[4] + r[5] * r[5]))
            .sum::<f64>()
    };
    let frames: Vec<(f64, String)> = std::fs::read_to_string(out.path().join("frames/index.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[1].parse().unwrap(), f[2].to_string())
        })
        .collect();
    let at_1s = frames
        .iter()
        .min_by(|a, b| (a.0 - 1.0).abs().total_cmp(&(b.0 - 1.0).abs()))
        .unwrap();
    let end = frames.last().unwrap();
    let (early, late) = (kinetic(&at_1s.1), kinetic(&end.1));
    eprintln!(
        "kinetic energy {early:.2e} J at t = {:.2} s, {late:.2e} J at t = {:.2} s",
        at_1s.0, end.0
    );
    assert!(
        late <= early,
        "the tank's kinetic energy grew from {early:.2e} J at {:.2} s to {late:.2e} J at {:.2} s",
        at_1s.0,
        end.0
    );

    // The last frame: mean pressure of each lattice layer against rho0 g d,
    // with d measured from the free surface half a spacing above the top layer.
    let (header, rows) = common::read_csv(&out.path().join("frames").join(&end.1));
    assert_eq!(header, ["x", "y", "z", "vx", "vy", "vz", "rho", "p"]);
    let layer = |z: f64| (z / dx).floor() as i64;
    let top = rows.iter().map(|r| layer(r[2])).max().unwrap();
    let top_z: Vec<f64> = rows
        .iter()
        .filter(|r| layer(r[2]) == top)
        .map(|r| r[2])
        .collect();
    let surface = top_z.iter().sum::<f64>() / top_z.len() as f64 + 0.5 * dx;
    let mut worst: (f64, f64) = (0.0, 0.0);
    for k in 0..=top - 2 {
        let members: Vec<&Vec<f64>> = rows.iter().filter(|r| layer(r[2]) == k).collect();
        assert!(!members.is_empty(), "layer {k} is empty");
        let z = members.iter().map(|r| r[2]).sum::<f64>() / members.len() as f64;
        let p = members.iter().map(|r| r[7]).sum::<f64>() / members.len() as f64;
        let expected = rho0 * g * (surface - z);
        let err = (p - expected).abs() / expected;
        if err > worst.0 {
            worst = (err, surface - z);
        }
    }
    eprintln!(
        "largest layer-mean pressure error below the top two layers: {:.2} % at depth {:.3} m",
        worst.0 * 100.0,
        worst.1
    );
    assert!(
        worst.0 < 0.03,
        "pressure error {:.2} % at depth {:.3} m",
        worst.0 * 100.0,
        worst.1
    );
}
