//! Terrain scenes end to end: `dambreak check` and `dambreak terrain`, the
//! synthetic valley flood, inconsistent cases refused, and the real DEMs of
//! the data bundle (skipped, saying so, when it is absent).

mod common;
use dambreak_terrain::{fill, polyline::Polyline, read_dem, synthetic};
use std::path::Path;

fn check(case: &Path, extra: &[&str]) -> (i32, serde_json::Value, String) {
    let mut args = vec!["check", case.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = common::dambreak(&args);
    let json = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (
        o.status.code().unwrap_or(-1),
        json,
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn f(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {v}"))
}

#[test]
fn valley_check_reports_particles_volumes_and_estimates() {
    let (code, v, err) = check(&common::case("valley.ron"), &[]);
    assert_eq!(code, 0, "{err}");
    let (nf, nb) = (f(&v, "fluid_particles"), f(&v, "boundary_particles"));
    assert!(nf > 1000.0 && nb > nf, "{v}");
    // The front's path runs from the dam (x = 200) down the valley to the sea (x = 600).
    let plan = &v["diagnostics"];
    assert!(f(plan, "front_path_length_m") > 400.0, "{plan}");
    assert!(
        (plan["front_path_start"][0].as_f64().unwrap() - 200.0).abs() < 5.0,
        "{plan}"
    );
    assert_eq!(plan["gauges"], 2);
    // The grid volume against the same reservoir on a 4x finer DEM.
    let fine = synthetic::Valley {
        cell_m: 0.5,
        ..Default::default()
    };
    let dam = Polyline::new(fine.dam_line()).unwrap();
    let exact = fill::reservoir_region(&fine.dem(), 50.0, (150.0, 0.0), &dam)
        .unwrap()
        .volume_m3;
    let vol = f(&v, "reservoir_volume_m3");
    assert!((vol / exact - 1.0).abs() < 0.01, "{vol} vs {exact}");
    // The particles stand for less: the clearance layer over the bed.
    let pvol = f(&v, "reservoir_particle_volume_m3");
    // Each column holds its depth exactly; only the steep banks' clearance
    // wedge is lost (97 % held at 2.5 m; a whole-layer lattice held 83 %).
    assert!(pvol < vol && pvol > 0.95 * vol, "{pvol} of {vol}");
    assert_eq!(v["sea"], "sink");
    assert!(f(&v, "sea_volume_m3") > 0.0);
    // dt at rest is the acoustic limit 0.2 h / c_s.
    let dt = 0.2 * f(&v, "h_m") / f(&v, "sound_speed_m_s");
    assert!((f(&v, "dt_estimate_s") / dt - 1.0).abs() < 1e-9);
    assert!(f(&v, "memory_estimate_bytes") > 0.0 && f(&v, "run_time_estimate_s") > 0.0);
    assert_eq!(v["local_origin"][1], -100.0);

    // The sea as particles instead of a sink: simulated, and counted.
    let dir = tempfile::tempdir().unwrap();
    let case = valley_variant(dir.path(), "mode: sink", "mode: particles");
    let (code, p, err) = check(&case, &[]);
    assert_eq!(code, 0, "{err}");
    let sea_n = p["terrain"]["sea_particles"].as_f64().unwrap();
    assert!(sea_n > 100.0, "{p}");
    assert_eq!(f(&p, "fluid_particles"), nf + sea_n);
    assert_eq!(p["sea"], "particles");
}

#[test]
fn valley_flood_runs_without_leaks_and_writes_map_coordinates() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let s = common::run_case(
        &common::case("valley.ron"),
        &out,
        &[
            "--until",
            "1.5",
            "--set",
            "output.format=[csv]",
            "--set",
            "output.interval_s=0.5",
        ],
    );
    assert_eq!(s["status"], "ok");
    assert_eq!(
        s["particles_inside_walls_max"], 0,
        "fluid below the terrain"
    );
    assert!(f(&s, "mass_balance_relative_error").abs() < 1e-12);
    // After 1.5 s the front has left the dam site and runs downhill.
    assert!(f(&s, "max_speed_final_m_s") > 3.0, "{s}");
    // Frames are in DEM coordinates: y spans both sides of the valley axis.
    let (header, rows) = common::read_csv(&out.join("frames/frame_00003.csv"));
    assert_eq!(header[..3], ["x", "y", "z"]);
    let ymin = rows.iter().map(|r| r[1]).fold(f64::INFINITY, f64::min);
    let ymax = rows.iter().map(|r| r[1]).fold(f64::NEG_INFINITY, f64::max);
    assert!(ymin < 0.0 && ymax > 0.0 && ymin > -100.0 && ymax < 100.0);
    assert!(rows.iter().all(|r| r[0] > 0.0 && r[0] < 700.0));
    flood_diagnostics_are_written_on_the_dem_grid(&out, &s);
}

/// The valley's `diagnostics` section: maps as GeoTIFF on the DEM's grid and
/// PNG, the front down the valley, gauges, plots.
fn flood_diagnostics_are_written_on_the_dem_grid(out: &Path, s: &serde_json::Value) {
    let dem = synthetic::Valley::default().dem();
    for name in ["max_depth", "max_speed", "arrival_time"] {
        let tif = out.join(format!("maps/{name}.tif"));
        let map = read_dem(&tif).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((map.cols(), map.rows()), (dem.cols(), dem.rows()), "{name}");
        assert_eq!(map.transform(), dem.transform(), "{name}");
        assert!(
            map.values().iter().any(|v| v.is_finite()),
            "{name} is empty"
        );
        assert!(
            map.values().iter().any(|v| v.is_nan()),
            "{name}: everything wet?"
        );
        common::assert_png(&out.join(format!("maps/{name}.png")));
    }
    // The reservoir is wet from t = 0 and about 20 m deep at the dam.
    let depth = read_dem(&out.join("maps/max_depth.tif")).unwrap();
    let at_dam = depth.elevation(190.0, 0.0).unwrap();
    assert!(at_dam > 12.0 && at_dam < 25.0, "{at_dam}");
    let arrival = read_dem(&out.join("maps/arrival_time.tif")).unwrap();
    assert_eq!(arrival.elevation(150.0, 0.0), Some(0.0));
    let (header, rows) = common::read_csv(&out.join("front.csv"));
    assert_eq!(
        header,
        [
            "time_s",
            "front_along_path_m",
            "front_horizontal_m",
            "front_speed_m_s",
            "leading_volume_along_path_m"
        ]
    );
    // The front advances; the straight distance is never more than the path's.
    assert!(rows.last().unwrap()[1] > rows[0][1], "{rows:?}");
    assert!(rows.iter().all(|r| r[2] <= r[1] + 1e-9));
    // The leading-volume front (1 % of the reservoir beyond it) is empty
    // until that much has passed the dam, then defined and behind the path's end.
    let lead: Vec<f64> = rows.iter().map(|r| r[4]).filter(|v| !v.is_nan()).collect();
    assert!(!lead.is_empty() && lead.len() < rows.len(), "{rows:?}");
    assert!(
        lead.iter()
            .all(|&l| l > 0.0 && l <= f(&s["diagnostics"]["front"], "path_length_m"))
    );
    let front = &s["diagnostics"]["front"];
    assert!(f(front, "path_length_m") > 400.0, "{front}");
    let text = std::fs::read_to_string(out.join("gauges.csv")).unwrap();
    assert!(text.starts_with("time_s,gauge,level_m,depth_m,speed_m_s\n"));
    assert!(text.contains(",below-dam,") && text.contains(",mid-valley,"));
    let summary = std::fs::read_to_string(out.join("gauges_summary.csv")).unwrap();
    assert!(
        summary.starts_with("gauge,max_level_m,arrival_s\n"),
        "{summary}"
    );
    for png in ["front.png", "gauges.png"] {
        common::assert_png(&out.join("plots").join(png));
    }
    // The area ever wet takes in the reservoir; the newly flooded land is
    // what the flood reached in 1.5 s.
    let maps = &s["diagnostics"]["maps"];
    assert!(f(maps, "flooded_area_m2") > 5e3);
    let newly = f(maps, "newly_flooded_area_m2");
    assert!(
        newly > 0.0 && newly < 0.5 * f(maps, "flooded_area_m2"),
        "{maps}"
    );
}

#[test]
fn a_sea_of_particles_is_neither_the_front_nor_newly_flooded_land() {
    let dir = tempfile::tempdir().unwrap();
    let case = valley_variant(dir.path(), "mode: sink", "mode: particles");
    let out = dir.path().join("out");
    let s = common::run_case(&case, &out, &["--until", "1", "--set", "output.format=[]"]);
    assert_eq!(s["status"], "ok");
    // The sea's water lies at the path's end (over 400 m down); the front
    // is the flood's, a few metres past the dam after 1 s.
    let (_, rows) = common::read_csv(&out.join("front.csv"));
    assert!(rows.len() >= 2, "{rows:?}");
    assert!(rows.iter().all(|r| r[1] < 50.0), "{rows:?}");
    assert!(s["diagnostics"]["front"]["reached_path_end_s"].is_null());
    // The sea is wet from the start: in the area ever wet, not newly flooded.
    let maps = &s["diagnostics"]["maps"];
    let newly = f(maps, "newly_flooded_area_m2");
    assert!(newly < 0.05 * f(maps, "flooded_area_m2"), "{maps}");
}

fn valley_variant(dir: &Path, from: &str, to: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(common::case("valley.ron")).unwrap();
    assert!(text.contains(from), "{from} not in valley.ron");
    let p = dir.join(format!("case{}.ron", text.len() + to.len()));
    std::fs::write(&p, text.replace(from, to)).unwrap();
    p
}

#[test]
fn inconsistent_terrain_cases_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "seed: (150.0, 0.0)",
            "seed: (900.0, 0.0)",
            "outside the DEM",
        ),
        (
            "level_m: 50.0",
            "level_m: 20.0",
            "at or above the water level",
        ),
        (
            "dam_line: [(200.0, -100.0), (200.0, 100.0)]",
            "dam_line: [(200.0, -5.0), (200.0, 5.0)]",
            "flows around the dam line",
        ),
        (
            "dam_line: [(200.0, -100.0), (200.0, 100.0)]",
            "dam_line: [(50.0, 90.0), (60.0, 90.0)]",
            "does not cross the valley",
        ),
        (
            "spacing_m: 2.5",
            "spacing_m: 150.0",
            "larger than half the DEM",
        ),
        (
            "level_m: 0.0, mode",
            "level_m: -50.0, mode",
            "below sea level",
        ),
        (
            "dem: valley(())",
            "dem: file((path: \"dem/no-such-dem.tif\"))",
            "DAMBREAK_DATA",
        ),
    ];
    for (from, to, expect) in cases {
        let case = valley_variant(dir.path(), from, to);
        let (code, _, err) = check(&case, &[]);
        assert_eq!(code, 2, "{to}: {err}");
        assert!(err.contains(expect), "{to}: expected `{expect}` in: {err}");
        // `run` refuses it the same way and writes nothing.
        let out = dir.path().join("never");
        let o = common::dambreak(&[
            "run",
            case.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2));
        assert!(!out.exists(), "{to}: output written for a refused case");
    }
}

#[test]
fn terrain_command_writes_particles_and_refuses_bad_dems() {
    let dir = tempfile::tempdir().unwrap();
    let bowl = synthetic::bowl(60, 40, 5.0, 50.0);
    let asc = dir.path().join("bowl.asc");
    dambreak_terrain::ascii_grid::write(&asc, &bowl).unwrap();
    let csv = dir.path().join("bowl.csv");
    let o = common::dambreak(&[
        "terrain",
        asc.to_str().unwrap(),
        "--spacing",
        "5",
        "--layers",
        "2",
        "--out",
        csv.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("60 x 40 cells") && stdout.contains("NoData       0.00 %"),
        "{stdout}"
    );
    let (header, rows) = common::read_csv(&csv);
    assert_eq!(header, ["x", "y", "z", "nx", "ny", "nz", "area"]);
    // One surface particle per column, in the DEM's coordinates, half a
    // spacing below the bowl's surface.
    let surface: Vec<&Vec<f64>> = rows
        .iter()
        .filter(|r| (r[2] - (bowl.elevation(r[0], r[1]).unwrap() - 2.5)).abs() < 1e-9)
        .collect();
    assert_eq!(surface.len(), 60 * 40);
    assert!(rows.iter().all(|r| r[0] > 1000.0 && r[1] > 2000.0));
    let vtu = dir.path().join("bowl.vtu");
    let o = common::dambreak(&[
        "terrain",
        asc.to_str().unwrap(),
        "--out",
        vtu.to_str().unwrap(),
        "--crop",
        "1050,2050,1250,2150",
    ]);
    assert!(
        o.status.success() && vtu.exists(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    // A DEM in degrees is refused with how to reproject it.
    let deg = dir.path().join("deg.asc");
    std::fs::write(
        &deg,
        "ncols 3\nnrows 2\nxllcorner 6.7\nyllcorner 43.5\ncellsize 0.0003\n1 2 3\n4 5 6\n",
    )
    .unwrap();
    let bad_cases: [(&[&str], &str); 5] = [
        (&["terrain", deg.to_str().unwrap()], "degrees"),
        (&["terrain", "no/such/file.tif"], "no/such/file.tif"),
        (
            &["terrain", asc.to_str().unwrap(), "--crop", "1,2,3"],
            "xmin,ymin,xmax,ymax",
        ),
        (
            &["terrain", asc.to_str().unwrap(), "--spacing", "1000"],
            "spacing",
        ),
        (
            &["terrain", asc.to_str().unwrap(), "--out", "x.txt"],
            ".vtu",
        ),
    ];
    for (args, expect) in bad_cases {
        let o = common::dambreak(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(expect),
            "{args:?}: expected `{expect}` in {err}"
        );
    }
}

/// The reservoir volume the Malpasset initial-depth raster holds upstream of the dam.
fn raster_reservoir_volume(data: &Path, res: &str) -> f64 {
    let dir = data.join("dem/malpasset");
    let bed = read_dem(&dir.join(format!("malpasset_bottom_{res}.tif"))).unwrap();
    let depth = read_dem(&dir.join(format!("malpasset_initial_depth_{res}.tif"))).unwrap();
    let dam = Polyline::new(vec![(4701.18, 4143.10), (4655.50, 4392.10)]).unwrap();
    fill::depth_region(&bed, &depth, 0.01, Some((4500.0, 4300.0)), Some(&dam))
        .unwrap()
        .volume_m3
}

#[test]
fn malpasset_reservoir_volume_matches_the_initial_depth_raster() {
    let Some(data) =
        common::data_root_or_skip("malpasset_reservoir_volume_matches_the_initial_depth_raster")
    else {
        return;
    };
    for (res, extra) in [
        ("20m", vec![]),
        (
            "10m",
            vec![
                "--set",
                "scene.spacing_m=10",
                "--set",
                "scene.dem.path=\"dem/malpasset/malpasset_bottom_10m.tif\"",
            ],
        ),
    ] {
        let (code, v, err) = check(&common::case("malpasset.ron"), &extra);
        assert_eq!(code, 0, "{err}");
        let raster = raster_reservoir_volume(&data, res);
        let vol = f(&v, "reservoir_volume_m3");
        eprintln!(
            "malpasset {res}: reservoir {vol:.4e} m^3 (raster {raster:.4e}), {} fluid + {} boundary particles, sea {:.4e} m^3, ingest {:.3} s",
            v["fluid_particles"],
            v["boundary_particles"],
            f(&v, "sea_volume_m3"),
            v["terrain"]["ingest_s"]
        );
        assert!(
            (vol / raster - 1.0).abs() < 0.03,
            "{res}: {vol} vs {raster}"
        );
        assert!((raster / 48.9e6 - 1.0).abs() < 0.03);
        assert_eq!(v["sea"], "sink");
        assert!(v["terrain"]["edge_wall_columns"].as_u64().unwrap() > 0);
    }
    // The same reservoir from the initial-depth raster instead of a level.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(common::case("malpasset.ron")).unwrap();
    let from = text.find("        reservoir: (").unwrap();
    let to = from + text[from..].find("        ),\n").unwrap() + "        ),\n".len();
    let depth = format!(
        "{}        initial_depth: (path: \"dem/malpasset/malpasset_initial_depth_20m.tif\", seed: (4500.0, 4300.0), dam_line: [(4701.18, 4143.10), (4655.50, 4392.10)]),\n{}",
        &text[..from],
        &text[to..]
    );
    let case = dir.path().join("malpasset-depth.ron");
    std::fs::write(&case, depth).unwrap();
    let (code, v, err) = check(&case, &[]);
    assert_eq!(code, 0, "{err}");
    let vol = f(&v, "reservoir_volume_m3");
    assert!(
        (vol / raster_reservoir_volume(&data, "20m") - 1.0).abs() < 1e-9,
        "{vol}"
    );
    assert!(
        v["terrain"]["initial_depth_particles"].as_u64().unwrap() > 500,
        "{v}"
    );
}

#[test]
fn malpasset_compares_with_the_1959_observations() {
    let Some(_) = common::data_root_or_skip("malpasset_compares_with_the_1959_observations") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // 20 s of flow: the wave reaches P1 (about 0.3 km below the dam) at about 16 s.
    let s = common::run_case(
        &common::case("malpasset.ron"),
        &out,
        &["--until", "20", "--set", "output.interval_s=100"],
    );
    let stats = s["diagnostics"]["comparison"].as_array().unwrap();
    let survey = stats
        .iter()
        .find(|x| x["set"] == "police survey" && x["quantity"] == "max_level_m")
        .unwrap();
    assert_eq!(survey["compared"], 17);
    // The GeoClaw reference the data carries scores 3.09 m.
    assert!(
        (f(survey, "other_model_rmse") - 3.09).abs() < 0.01,
        "{survey}"
    );
    let text = std::fs::read_to_string(out.join("comparison.csv")).unwrap();
    assert!(text.starts_with("set,id,quantity,observed,simulated,error,dry\n"));
    // 17 survey levels, 9 scale-model levels and arrivals, 2 travel times.
    assert_eq!(text.lines().count(), 1 + 17 + 9 + 9 + 2, "{text}");
    let p1 = text
        .lines()
        .find(|l| l.starts_with("police survey,P1,"))
        .unwrap();
    assert!(p1.ends_with(",false"), "P1 is reached within 20 s: {p1}");
    let gauges = std::fs::read_to_string(out.join("gauges_summary.csv")).unwrap();
    for g in ["P1", "P17", "S6", "S14", "A", "B", "C"] {
        assert!(gauges.contains(&format!("\n{g},")), "{g} missing: {gauges}");
    }
    common::assert_png(&out.join("plots/max_levels.png"));
}

#[test]
fn big_tujunga_fills_its_reservoir_in_utm() {
    if common::data_root_or_skip("big_tujunga_fills_its_reservoir_in_utm").is_none() {
        return;
    }
    let (code, v, err) = check(&common::case("big-tujunga.ron"), &[]);
    assert_eq!(code, 0, "{err}");
    let t = &v["terrain"];
    assert!(t["dem"]["crs"].as_str().unwrap().contains("UTM"), "{t}");
    assert!(f(&v, "fluid_particles") > 1000.0);
    // Open edges: no walls, and the domain is the crop's extent.
    assert_eq!(t["edge_wall_columns"], 0);
    let vol = f(&v, "reservoir_volume_m3");
    assert!(vol > 1e6 && vol < 1e8, "{vol}");
}

#[test]
fn terrain_command_reads_the_real_dems() {
    let Some(data) = common::data_root_or_skip("terrain_command_reads_the_real_dems") else {
        return;
    };
    for (file, grid, nodata) in [
        (
            "dem/malpasset/malpasset_bottom_20m.tif",
            "863 x 461 cells of 20 x 20 m",
            "67.",
        ),
        (
            "dem/bigtujunga/bigtujunga.tif",
            "1197 x 643 cells of 30 x 30 m",
            "0.00 %",
        ),
        (
            "dem/landlab/hugo_site.asc",
            "76 x 55 cells of 10 x 10 m",
            "48.",
        ),
    ] {
        let path = data.join(file);
        let o = common::dambreak(&["terrain", path.to_str().unwrap(), "--wall", "10"]);
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{file}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(out.contains(grid) && out.contains(nodata), "{file}: {out}");
        eprintln!("{out}");
    }
}

/// A DEM in longitude/latitude: refused by the pure-Rust build with how to
/// reproject it; reprojected to its UTM zone by the `gdal` build.
#[test]
fn geographic_dems_are_refused_or_reprojected() {
    let dir = tempfile::tempdir().unwrap();
    // 1 arc-second cells near Malpasset (6.75 E, 43.5 N): UTM zone 32N.
    let mut dem = synthetic::from_fn_at(60, 40, 1.0 / 3600.0, (6.74, 43.49), |x, y| {
        100.0 + 5000.0 * (x - 6.74) - 3000.0 * (y - 43.49)
    });
    dem.set_crs(dambreak_terrain::Crs::from_epsg(4326));
    let tif = dir.path().join("lonlat.tif");
    dambreak_terrain::geotiff::write(&tif, &dem, dambreak_terrain::geotiff::SampleType::F32)
        .unwrap();
    let o = common::dambreak(&["terrain", tif.to_str().unwrap()]);
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    if cfg!(feature = "gdal") {
        assert!(o.status.success(), "{err}");
        assert!(out.contains("EPSG:32632"), "{out}");
    } else {
        assert_eq!(o.status.code(), Some(2), "{out}");
        assert!(err.contains("degrees") && err.contains("gdalwarp"), "{err}");
        let o = common::dambreak(&["terrain", tif.to_str().unwrap(), "--t-srs", "32632"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2));
        assert!(err.contains("--features gdal"), "{err}");
    }
}
