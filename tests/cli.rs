//! The command line as a user meets it: bad input gets a clear message and
//! exit code 2 with nothing written; runs are deterministic; mass balances.

mod common;
use std::path::Path;

const SMALL: &str = r#"Case(
    name: "small",
    scene: tank((
        spacing_m: 0.02,
        interior_min: (0.0, 0.0, 0.0),
        interior_max: (0.6, 0.1, 0.3),
        water: [(min: (0.0, 0.0, 0.0), max: (0.2, 0.1, 0.3))],
        headroom_m: 0.02,
    )),
    run: (end_time_s: 0.5),
    output: (format: [vtu, csv], interval_s: 0.1),
)"#;

fn write_case(dir: &Path, text: &str) -> std::path::PathBuf {
    let p = dir.join("case.ron");
    std::fs::write(&p, text).unwrap();
    p
}

fn stderr_of(args: &[&str]) -> (i32, String) {
    let o = common::dambreak(args);
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// `dambreak run CASE --out OUT EXTRA...`: its exit code and stderr.
fn run_into(case: &Path, out: &Path, extra: &[&str]) -> (i32, String) {
    let mut args = vec![
        "run",
        case.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    stderr_of(&args)
}

#[test]
fn syntax_errors_name_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(
        dir.path(),
        &SMALL.replace("spacing_m: 0.02,", "spacing_m: 0.02\n"),
    );
    let out = dir.path().join("out");
    let (code, err) = run_into(&case, &out, &[]);
    assert_eq!(code, 2, "{err}");
    // The missing comma after line 4 is found where the next field starts.
    assert!(
        err.contains("case.ron:6:9:"),
        "no file:line:column in: {err}"
    );
    assert!(!out.exists(), "a failed parse must write nothing");
}

#[test]
fn unknown_fields_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(
        dir.path(),
        &SMALL.replace(
            "run: (end_time_s: 0.5)",
            "run: (end_time_s: 0.5, end_tme: 1.0)",
        ),
    );
    let (code, err) = run_into(&case, &dir.path().join("o"), &[]);
    assert_eq!(code, 2);
    assert!(
        err.contains("end_tme") && err.contains("case.ron:10:35:") && err.contains("end_time_s"),
        "{err}"
    );
    let case = write_case(dir.path(), SMALL);
    let (code, err) = run_into(
        &case,
        &dir.path().join("o"),
        &["--set", "scheme.boundary=adami"],
    );
    assert_eq!(code, 2);
    assert!(
        err.contains("adami") && err.contains("dynamic") && err.contains("extrapolated"),
        "{err}"
    );
}

#[test]
fn out_of_range_values_name_the_field_and_the_range() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let out = dir.path().join("o");
    let (code, err) = run_into(&case, &out, &["--set", "scheme.h_over_dx=7"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("scheme.h_over_dx = 7") && err.contains("[1, 3]"),
        "{err}"
    );
    // 0.1 m across at 0.07 m: one cell of 0.1 m would stretch the spacing by 43 %.
    let (code, err) = run_into(&case, &out, &["--set", "scene.spacing_m=0.07"]);
    assert_eq!(code, 2);
    assert!(err.contains("whole cells within 12.5 %"), "{err}");
    // Each out-of-range value: the field = value, and the range expected.
    for (set, range) in [
        ("scene.jitter=0.7", "[0, 0.5)"),
        ("scheme.wall_viscosity_factor=-1", ">= 0"),
        ("scheme.tensile_correction=2", "[0, 1]"),
        ("scheme.free_surface_floor=1.5", "[0, 1]"),
        ("scheme.bed_friction_manning=0.5", "[0, 0.2]"),
    ] {
        let (code, err) = run_into(&case, &out, &["--set", set]);
        assert_eq!(code, 2, "{set}");
        let named = set.replacen('=', " = ", 1);
        assert!(err.contains(&named) && err.contains(range), "{set}: {err}");
    }
    let bulk = r#"fluid.sound_speed={"from_bulk_flow": 0.05}"#;
    let (code, err) = run_into(&case, &out, &["--set", bulk]);
    assert_eq!(code, 2, "{bulk}");
    assert!(
        err.contains("fluid.sound_speed = from_bulk_flow(0.05)") && err.contains("from 0 to 0.01"),
        "{bulk}: {err}"
    );
    let (code, err) = stderr_of(&["run", case.to_str().unwrap(), "--set", "output.nope=1"]);
    assert_eq!(code, 2);
    assert!(err.contains("nope"), "{err}");
    let (code, err) = stderr_of(&["run", dir.path().join("missing.ron").to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("missing.ron"), "{err}");
    assert!(!out.exists());
}

#[test]
fn runs_are_bit_identical_and_refuse_to_mix_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    // One and two threads: no result may depend on how the work is split.
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let sa = common::run_case(&case, &a, &["--until", "0.2", "--threads", "1"]);
    common::run_case(&case, &b, &["--until", "0.2", "--threads", "2"]);
    assert_eq!(sa["status"], "ok");
    for f in [
        "frame_00000.csv",
        "frame_00001.csv",
        "frame_00002.csv",
        "frame_00002.vtu",
    ] {
        let fa = std::fs::read(a.join("frames").join(f)).unwrap();
        let fb = std::fs::read(b.join("frames").join(f)).unwrap();
        assert!(fa == fb, "{f} differs between 1 and 2 threads");
    }
    // The same with the walls' density set from the fluid at every
    // evaluation: extrapolated pressure, and mDBC's ghost nodes.
    for model in ["extrapolated", "modified_dynamic"] {
        let (c, d) = (
            dir.path().join(model),
            dir.path().join(format!("{model}-2")),
        );
        let set = format!("scheme.boundary={model}");
        let walls = ["--set", set.as_str(), "--until", "0.2"];
        let sc = common::run_case(&case, &c, &[&walls[..], &["--threads", "1"]].concat());
        common::run_case(&case, &d, &[&walls[..], &["--threads", "2"]].concat());
        assert_eq!(sc["status"], "ok", "{model}");
        assert_eq!(sc["scheme"]["boundary"], model);
        let f = "frames/frame_00002.csv";
        assert!(
            std::fs::read(c.join(f)).unwrap() == std::fs::read(d.join(f)).unwrap(),
            "{model} walls: {f} differs between 1 and 2 threads"
        );
        assert!(
            std::fs::read(c.join(f)).unwrap() != std::fs::read(a.join(f)).unwrap(),
            "{model} walls gave the dynamic walls' result"
        );
    }
    let index = std::fs::read_to_string(a.join("frames/index.csv")).unwrap();
    assert_eq!(index.lines().next(), Some("frame,time_s,file"));
    assert_eq!(
        index.lines().count(),
        1 + 6,
        "3 frames x 2 formats: {index}"
    );
    // A second run into the same directory is refused, then allowed with --overwrite.
    let (code, err) = run_into(&case, &a, &["--until", "0.1"]);
    assert_eq!(code, 2);
    assert!(err.contains("--overwrite"), "{err}");
    common::run_case(&case, &a, &["--until", "0.1", "--overwrite"]);
    assert!(
        !a.join("frames/frame_00002.csv").exists(),
        "stale frames were left behind"
    );
}

#[test]
fn overrides_reach_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let out = dir.path().join("o");
    let s = common::run_case(
        &case,
        &out,
        &[
            "--until",
            "0.05",
            "--set",
            r#"output.format=["csv"]"#,
            "--set",
            "scheme.kernel=WendlandC2",
            "--set",
            "preset=seed",
            "--set",
            "scheme.boundary=extrapolated",
        ],
    );
    assert_eq!(s["scheme"]["kernel"], "WendlandC2");
    assert_eq!(s["scheme"]["boundary"], "extrapolated");
    assert!(s["scheme"]["density_diffusion"].is_null());
    assert!(out.join("frames/frame_00000.csv").exists());
    assert!(!out.join("frames/frame_00000.vtu").exists());
}

#[test]
fn the_boundary_file_comes_with_paraview_frames_unless_told() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let boundary_written = |name: &str, sets: &[&str]| {
        let out = dir.path().join(name);
        let mut extra = vec!["--until", "0.01"];
        for s in sets {
            extra.extend(["--set", s]);
        }
        common::run_case(&case, &out, &extra);
        out.join("frames/boundary.vtu").exists()
    };
    assert!(boundary_written("vtu", &[]), "with vtu frames");
    assert!(
        !boundary_written("none", &["output.format=[]"]),
        "no frames"
    );
    assert!(
        !boundary_written("csv", &[r#"output.format=["csv"]"#]),
        "csv only"
    );
    let told = ["output.format=[]", "output.boundary=true"];
    assert!(boundary_written("told", &told), "asked for");
    let refused = ["output.boundary=false"];
    assert!(!boundary_written("refused", &refused), "refused with vtu");
}

#[test]
fn fluid_leaving_the_domain_is_counted_and_mass_balances() {
    // The surge runs up the far wall and over the 2 cm of headroom: it leaves the domain.
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let s = common::run_case(
        &case,
        &dir.path().join("o"),
        &["--set", r#"output.format=["csv"]"#],
    );
    assert_eq!(s["status"], "ok");
    let out_count = s["particles_outflow"].as_u64().unwrap();
    assert!(out_count > 0, "expected some fluid to leave over the wall");
    let (m0, m1, mout) = (
        s["mass_initial_kg"].as_f64().unwrap(),
        s["mass_final_kg"].as_f64().unwrap(),
        s["mass_outflow_kg"].as_f64().unwrap(),
    );
    assert!(mout > 0.0);
    assert!(
        ((m1 + mout) - m0).abs() <= 1e-12 * m0,
        "mass in {m0} != now {m1} + out {mout}"
    );
    assert_eq!(
        s["fluid_particles"].as_u64().unwrap(),
        s["fluid_particles_final"].as_u64().unwrap() + out_count
    );
}

#[test]
fn an_unstable_run_stops_with_the_particle_the_step_and_the_last_good_frame() {
    // c_s = 0.5 m/s is far below 10 V: the column compresses far beyond the density band.
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let out = dir.path().join("o");
    let o = common::dambreak(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        r#"fluid.sound_speed={"value": 0.5}"#,
        "--set",
        r#"output.format=["csv"]"#,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("unstable at step")
            && err.contains("fluid particle")
            && err.contains("density"),
        "{err}"
    );
    let s = common::summary(&out);
    let status = s["status"].as_str().unwrap();
    assert!(status.starts_with("unstable: unstable at step"), "{status}");
    assert!(
        out.join("frames/failed_step.vtu").exists(),
        "the failing state is written"
    );
    let index = std::fs::read_to_string(out.join("frames/index.csv")).unwrap();
    assert!(
        index.lines().count() >= 3,
        "the last good frame is in the index: {index}"
    );
}

#[test]
fn overlapping_water_blocks_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = SMALL.replace(
        "water: [(min: (0.0, 0.0, 0.0), max: (0.2, 0.1, 0.3))]",
        "water: [(min: (0.0, 0.0, 0.0), max: (0.2, 0.1, 0.3)), (min: (0.1, 0.0, 0.0), max: (0.3, 0.1, 0.1))]",
    );
    let case = write_case(dir.path(), &text);
    let (code, err) = run_into(&case, &dir.path().join("o"), &[]);
    assert_eq!(code, 2);
    assert!(
        err.contains("scene.water[1]") && err.contains("overlap"),
        "{err}"
    );
}

/// H5Part frames: one `particles.h5part` per run (its content is checked in
/// dambreak-io's own tests); a build without HDF5 refuses the format.
#[test]
fn h5part_frames_need_the_hdf5_feature() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let out = dir.path().join("h5");
    let args = ["--until", "0.1", "--set", "output.format=[h5part]"];
    if cfg!(feature = "hdf5") {
        common::run_case(&case, &out, &args);
        let bytes = std::fs::read(out.join("particles.h5part")).unwrap();
        assert_eq!(&bytes[..8], b"\x89HDF\r\n\x1a\n", "not an HDF5 file");
        assert!(!out.join("particles.h5part.tmp").exists());
    } else {
        let (code, err) = run_into(&case, &out, &args);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("--features hdf5"), "{err}");
    }
}

/// A tank whose sizes are not whole spacings, with a box standing in it and
/// probes: the lattices fit the geometry exactly (the mass is the water's),
/// the box stops the bore (nothing enters it), the pressure on its face
/// rises when the water arrives and the gauge in the reservoir starts at the
/// water's depth.
#[test]
fn a_box_obstacle_and_probes_in_a_tank_of_any_size() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(
        dir.path(),
        r#"Case(
    name: "box",
    scene: tank((
        spacing_m: 0.03,
        interior_min: (0.0, 0.0, 0.0),
        interior_max: (0.82, 0.2, 0.4),
        water: [(min: (0.0, 0.0, 0.0), max: (0.25, 0.2, 0.22))],
        obstacles: [(min: (0.5, 0.04, 0.0), max: (0.56, 0.16, 0.065))],
    )),
    run: (end_time_s: 0.45),
    output: (format: [csv], interval_s: 1.0),
    probes: (interval_s: 0.005, points: [
        (name: "P", kind: pressure, at: (0.5, 0.1, 0.02), normal: (-1.0, 0.0, 0.0)),
        (name: "H", kind: level, at: (0.1, 0.1, 0.0)),
    ]),
)"#,
    );
    let out = dir.path().join("o");
    let s = common::run_case(&case, &out, &[]);
    // 0.25 x 0.2 x 0.22 m of water at 1000 kg/m3; the hydrostatic density adds
    // 0.25 %. A lattice of whole 0.03 m cells would hold 3.8 % less.
    let mass = s["mass_initial_kg"].as_f64().unwrap();
    assert!(
        (mass / (0.25 * 0.2 * 0.22 * 1000.0) - 1.0).abs() < 5e-3,
        "{mass}"
    );
    assert_eq!(s["particles_inside_walls_max"], 0);
    let (header, rows) = common::read_csv(&out.join("probes.csv"));
    assert_eq!(header, ["time_s", "P", "H"]);
    assert!(
        (rows[0][2] - 0.22).abs() <= 0.03,
        "initial level {}",
        rows[0][2]
    );
    assert_eq!(rows[0][1], 0.0, "the face is dry at the start");
    let wet = rows.iter().find(|r| r[1] > 500.0).map(|r| r[0]);
    // The bore covers 0.25 m in ~0.15 s (a Ritter front at sqrt(g h) ~ 1.5 m/s is faster).
    assert!(
        wet.is_some_and(|t| t > 0.05 && t < 0.4),
        "impact at {wet:?}"
    );
}

/// `dambreak bench --json` prints one JSON object with the keys scripts read,
/// counting what it timed; bad arguments get exit code 2.
#[test]
fn bench_prints_one_json_object_with_its_measurements() {
    let o = common::dambreak(&[
        "bench",
        "--particles",
        "2000",
        "--steps",
        "3",
        "--warmup-steps",
        "1",
        "--threads",
        "1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    let n = v["particles"].as_u64().unwrap();
    assert!((1700..=2300).contains(&n), "{v}");
    assert_eq!(v["steps"], 3);
    assert_eq!(v["threads"], 1);
    assert_eq!(v["h_over_dx"], 1.3);
    for key in [
        "particle_steps_per_s",
        "interactions_per_s",
        "interactions_per_particle_step",
    ] {
        assert!(v[key].as_f64().unwrap() > 0.0, "{key}: {v}");
    }
    // Bytes per particle where the OS reports the peak resident set.
    if cfg!(target_os = "linux") {
        assert!(v["bytes_per_particle"].as_f64().unwrap() > 0.0, "{v}");
    }
    let (code, err) = stderr_of(&["bench", "--particles", "10"]);
    assert_eq!(code, 2);
    assert!(err.contains("--particles 10"), "{err}");
}

/// `dambreak bench --scaling --json` times one thread against two on two
/// copies of the scene and finds them in the same state at the end (the
/// solver's results do not depend on the thread count); it needs two
/// threads or more, and --block-steps needs --scaling.
#[test]
fn bench_scaling_compares_one_thread_with_two_on_the_same_states() {
    let o = common::dambreak(&[
        "bench",
        "--particles",
        "2000",
        "--steps",
        "7",
        "--warmup-steps",
        "1",
        "--threads",
        "2",
        "--scaling",
        "--block-steps",
        "2",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(v["identical"], true, "{v}");
    assert_eq!(v["steps"], 7);
    assert_eq!(v["block_steps"], 2);
    assert_eq!(v["one_thread"]["threads"], 1);
    assert_eq!(v["threaded"]["threads"], 2);
    // The same steps on both sides: the same interactions per particle-step.
    let per_step = |side: &str| {
        v[side]["interactions_per_s"].as_f64().unwrap()
            / v[side]["particle_steps_per_s"].as_f64().unwrap()
    };
    assert!(
        (per_step("one_thread") / per_step("threaded") - 1.0).abs() < 1e-9,
        "{v}"
    );
    let e = |k: &str| v[k].as_f64().unwrap();
    assert!(
        e("efficiency") > 0.0 && e("efficiency_min") <= e("efficiency_median"),
        "{v}"
    );
    assert!(e("efficiency_median") <= e("efficiency_max"), "{v}");
    assert!(e("host_efficiency_median") > 0.0, "{v}");
    assert!(e("round_trip_ns_median") > 0.0, "{v}");
    // Four pairs of blocks for 7 steps in blocks of 2.
    assert_eq!(v["pairs"].as_array().map(Vec::len), Some(4), "{v}");
    let (code, err) = stderr_of(&[
        "bench",
        "--particles",
        "2000",
        "--scaling",
        "--threads",
        "1",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--threads 1"), "{err}");
    let (code, err) = stderr_of(&["bench", "--block-steps", "3"]);
    assert_eq!(code, 2);
    assert!(err.contains("--scaling"), "{err}");
}

/// SIGINT or SIGTERM stops a run at the next step boundary: exit code 130,
/// a frame of the state reached, and the summary with status "interrupted".
#[cfg(unix)]
#[test]
fn a_signal_stops_the_run_with_its_outputs_and_summary() {
    use std::process::{Command, Stdio};
    for signal in ["-INT", "-TERM"] {
        let dir = tempfile::tempdir().unwrap();
        let case = write_case(
            dir.path(),
            &SMALL.replace("end_time_s: 0.5", "end_time_s: 1000.0"),
        );
        let out = dir.path().join("o");
        let child = Command::new(env!("CARGO_BIN_EXE_dambreak"))
            .args([
                "run",
                case.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--quiet",
            ])
            .args(["--set", r#"output.format=["csv"]"#])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Frame 0 is written after the handlers are installed.
        let first = out.join("frames/frame_00000.csv");
        let started = std::time::Instant::now();
        while !first.exists() {
            assert!(started.elapsed().as_secs() < 60, "the run did not start");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        std::thread::sleep(std::time::Duration::from_millis(300));
        let sent = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(sent.success());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(130), "{signal}: {err}");
        assert!(err.contains("interrupted at t = "), "{err}");
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s["status"], "interrupted");
        assert_eq!(s["stopped_by"], "interrupted");
        let t = s["sim_time_s"].as_f64().unwrap();
        assert!(t > 0.0 && t < 1000.0, "{s}");
        // The last frame is the state the run stopped at.
        let index = std::fs::read_to_string(out.join("frames/index.csv")).unwrap();
        let last: f64 = index
            .lines()
            .last()
            .unwrap()
            .split(',')
            .nth(1)
            .unwrap()
            .parse()
            .unwrap();
        // (serde_json's default float parsing may be an ulp off.)
        assert!((last - t).abs() <= 1e-12 * t, "{t}: {index}");
        assert!(s["mass_balance_relative_error"].as_f64().unwrap().abs() < 1e-12);
        // And a checkpoint of that state, to resume from (tests/restart.rs).
        let checkpoint = s["checkpoint_last"].as_str().unwrap();
        assert!(std::path::Path::new(checkpoint).is_file(), "{s}");
    }
}

/// A run that would need more memory than there is is refused before the
/// solver allocates (and before anything is written), with its estimate;
/// `--force` runs it anyway.
#[test]
fn a_case_too_big_for_the_memory_is_refused_unless_forced() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let out = dir.path().join("o");
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_dambreak"))
            .args(["run", case.to_str().unwrap(), "--out"])
            .arg(&out)
            .args(["--quiet", "--until", "0.01"])
            .args(extra)
            .env("DAMBREAK_MEMORY_LIMIT_BYTES", "1e6")
            .output()
            .unwrap()
    };
    let o = run(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("the run needs about"), "{err}");
    assert!(err.contains("DAMBREAK_MEMORY_LIMIT_BYTES"), "{err}");
    assert!(err.contains("--force"), "{err}");
    assert!(!out.exists(), "a refused run wrote {}", out.display());
    let o = run(&["--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(common::summary(&out)["status"], "ok");
    // `check` does not build it either; with room, it reports the memory.
    let check = |limit: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_dambreak"))
            .args(["check", case.to_str().unwrap()])
            .env("DAMBREAK_MEMORY_LIMIT_BYTES", limit)
            .output()
            .unwrap()
    };
    let o = check("1e6");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("the run needs about"), "{err}");
    let report: serde_json::Value = serde_json::from_slice(&check("1e12").stdout).unwrap();
    assert_eq!(report["memory_available_bytes"], 1_000_000_000_000u64);
    assert!(report["memory_estimate_bytes"].as_f64().unwrap() > 1e6);
}

/// A disk that fills during the run (here /dev/full behind the summary's
/// temporary name) fails it with exit 1, naming the file and the system's
/// reason, and leaves no half-written summary; an output directory that is
/// full already or cannot be created is bad input (exit 2), found before the
/// run. (A read-only directory is no test as root, which CI is.)
#[test]
fn a_full_disk_or_an_unwritable_output_directory_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let out = dir.path().join("o");
    std::fs::create_dir(&out).unwrap();
    std::os::unix::fs::symlink("/dev/full", out.join("summary.json.tmp")).unwrap();
    let (code, err) = run_into(&case, &out, &["--quiet", "--until", "0.01"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("summary.json.tmp"), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(!out.join("summary.json").exists());
    assert!(
        !out.join("summary.json.tmp").exists(),
        "the temporary was left"
    );

    // Full before the run starts: bad input, found before the scene is run.
    let full = dir.path().join("full");
    std::fs::create_dir(&full).unwrap();
    std::os::unix::fs::symlink("/dev/full", full.join(".dambreak-write-check")).unwrap();
    let (code, err) = run_into(&case, &full, &["--quiet", "--until", "0.01"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("cannot write into the output directory"),
        "{err}"
    );
    assert!(err.contains("No space left on device"), "{err}");

    let (code, err) = run_into(&case, Path::new("/proc/self/dambreak-out"), &["--quiet"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/proc/self/dambreak-out"), "{err}");
    assert!(err.contains("cannot create the output directory"), "{err}");
}

/// `dambreak check CASE EXTRA...`, which must succeed, as JSON.
fn check_report(case: &Path, extra: &[&str]) -> serde_json::Value {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dambreak"))
        .args(["check", case.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// `check`'s step and run-time estimates stop at the case's step limit when
/// that comes before its end time.
#[test]
fn check_estimates_no_more_steps_than_the_step_limit() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let report = |extra: &[&str]| check_report(&case, extra);
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
    let free = report(&["--set", "run.end_time_s=10"]);
    assert!(f(&free, "steps_estimate") > 100.0, "{free}");
    let limited = report(&["--set", "run.end_time_s=10", "--set", "run.max_steps=100"]);
    assert_eq!(f(&limited, "steps_estimate"), 100.0);
    let ratio = f(&limited, "run_time_estimate_s") / f(&free, "run_time_estimate_s");
    assert!(
        (ratio - 100.0 / f(&free, "steps_estimate")).abs() < 1e-9,
        "{ratio}"
    );
}

/// `check` warns about a kernel and h/dx that do not hold the start lattice
/// under pressure while density diffusion is on (the cubic spline at any
/// h/dx), and says nothing for the shipped scheme or the seed's, which has
/// no diffusion.
#[test]
fn check_warns_about_a_kernel_that_lets_the_lattice_drift() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path(), SMALL);
    let warnings = |extra: &[&str]| -> Vec<String> {
        check_report(&case, extra)["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w.as_str().unwrap().to_string())
            .collect()
    };
    let lattice = |w: &[String]| {
        w.iter()
            .any(|w| w.contains("does not hold the start lattice"))
    };
    assert!(!lattice(&warnings(&[])), "{:?}", warnings(&[]));
    assert!(!lattice(&warnings(&["--set", "preset=seed"])));
    let cubic = warnings(&[
        "--set",
        "scheme.kernel=CubicSpline",
        "--set",
        "scheme.h_over_dx=1.3",
    ]);
    assert!(lattice(&cubic), "{cubic:?}");
    assert!(cubic.iter().any(|w| w.contains("h/dx = 1.3 ")), "{cubic:?}");
}
