//! Checkpoints and `dambreak resume`: a run stopped any way (its end time,
//! SIGINT, SIGKILL) and resumed gives, byte for byte, the outputs of the run
//! that was never stopped, on any thread count.

mod common;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A small collapse with a front tracker and probes, checkpointed every 0.05 s.
const CASE: &str = r#"Case(
    name: "restart",
    scene: tank((
        spacing_m: 0.02,
        interior_min: (0.0, 0.0, 0.0),
        interior_max: (0.6, 0.1, 0.3),
        water: [(min: (0.0, 0.0, 0.0), max: (0.2, 0.1, 0.3))],
        headroom_m: 0.02,
    )),
    run: (end_time_s: 0.4),
    output: (format: [vtu, csv], interval_s: 0.05),
    front: (min_particles: 2, interval_s: 0.005),
    probes: (interval_s: 0.002, points: [
        (name: "wall", kind: pressure, at: (0.6, 0.05, 0.02), normal: (-1.0, 0.0, 0.0)),
        (name: "gauge", kind: level, at: (0.1, 0.05, 0.0)),
    ]),
    checkpoint: (interval_s: 0.05),
)"#;

fn write_case(dir: &Path) -> PathBuf {
    let p = dir.join("case.ron");
    std::fs::write(&p, CASE).unwrap();
    p
}

/// Every output file under `dir` (not the summary, whose timings differ, nor
/// the checkpoints), by relative path; an H5Part file's name only.
fn outputs(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            let rel = p.strip_prefix(root).unwrap().to_path_buf();
            if rel == Path::new("summary.json") || rel.starts_with("checkpoints") {
                continue;
            }
            if p.is_dir() {
                walk(root, &p, out);
            } else if p.extension().is_some_and(|x| x == "h5part") {
                // Compared dataset by dataset (HDF5's free-space records differ).
                out.insert(rel, Vec::new());
            } else {
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// The outputs of `b` are those of `a`, file for file and byte for byte, and
/// the summaries agree on every result (not on wall times).
fn assert_same_run(a: &Path, b: &Path) {
    let (fa, fb) = (outputs(a), outputs(b));
    assert_eq!(
        fa.keys().collect::<Vec<_>>(),
        fb.keys().collect::<Vec<_>>(),
        "different files"
    );
    for (name, bytes) in &fa {
        assert!(bytes == &fb[name], "{} differs", name.display());
    }
    let (sa, sb) = (common::summary(a), common::summary(b));
    for key in [
        "status",
        "steps",
        "sim_time_s",
        "interactions",
        "fluid_particles_final",
        "mass_final_kg",
        "energy_final_j",
        "energy_dissipated_j",
        "energy_budget_drift",
        "max_pressure_pa",
        "frames",
        "front_final_m",
        "probe_maxima",
        "particles_inside_walls_max",
    ] {
        assert_eq!(sa[key], sb[key], "summary.{key}");
    }
}

fn resume(dir: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["resume", dir.to_str().unwrap(), "--quiet"];
    args.extend_from_slice(extra);
    let o = common::dambreak(&args);
    assert!(
        o.status.success(),
        "resume failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    common::summary(dir)
}

fn checkpoints(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("checkpoints"))
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    v.sort();
    v
}

/// Starts a run in the background and waits until it has written `n` checkpoints.
fn start_and_wait_for_checkpoints(case: &Path, out: &Path, n: usize) -> std::process::Child {
    let child = Command::new(env!("CARGO_BIN_EXE_dambreak"))
        .args(["run", case.to_str().unwrap(), "--out"])
        .arg(out)
        .args(["--quiet", "--threads", "2"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    // The newest checkpoint's step only grows; count the distinct ones seen.
    let mut seen = std::collections::BTreeSet::new();
    while seen.len() < n {
        assert!(started.elapsed().as_secs() < 120, "no checkpoints appeared");
        seen.extend(checkpoints(out));
        std::thread::sleep(Duration::from_millis(5));
    }
    child
}

#[test]
fn a_run_resumed_from_its_checkpoint_is_bit_identical_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let (full, part) = (dir.path().join("full"), dir.path().join("part"));
    let s = common::run_case(&case, &full, &["--threads", "2"]);
    assert_eq!(s["status"], "ok");
    // Checkpoints every 0.05 s, none at the end: the newest two are kept.
    let kept = checkpoints(&full);
    assert_eq!(kept.len(), 2, "{kept:?}");
    assert!(s["checkpoint_last"].as_str().unwrap().ends_with(".bin"));

    // Stopped at 0.17 s by its end time, resumed on one thread to 0.4 s.
    common::run_case(&case, &part, &["--threads", "2", "--until", "0.17"]);
    let r = resume(&part, &["--until", "0.4", "--threads", "1"]);
    let from = &r["resumed_from"];
    let t0 = from["time_s"].as_f64().unwrap();
    assert!((0.15..0.17).contains(&t0), "resumed from {from}");
    assert_same_run(&full, &part);

    // Resuming again continues from the newest checkpoint of the resumed run.
    let again = resume(&part, &["--until", "0.4", "--threads", "3"]);
    assert!(again["resumed_from"]["time_s"].as_f64().unwrap() > 0.3);
    assert_same_run(&full, &part);
}

/// A run whose c_s follows the flow raises it during the run (the collapse's
/// front outruns the free fall from the column's top), keeps its energy
/// budget closed, and resumed from a checkpoint taken after a raise gives
/// the same run: the checkpoint carries c_s.
#[test]
fn a_run_whose_sound_speed_follows_the_flow_resumes_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let (full, part) = (dir.path().join("full"), dir.path().join("part"));
    let from_flow = ["--set", "fluid.sound_speed=from_flow"];
    let s = common::run_case(&case, &full, &from_flow);
    assert_eq!(s["status"], "ok");
    let (c0, c1) = (
        s["sound_speed_initial_m_s"].as_f64().unwrap(),
        s["sound_speed_m_s"].as_f64().unwrap(),
    );
    // 10 sqrt(2 g 0.3 m) at the start.
    assert!(
        (c0 - 10.0 * (2.0f64 * 9.81 * 0.3).sqrt()).abs() < 1e-9,
        "{c0}"
    );
    assert!(c1 > 1.2 * c0, "c_s {c0} -> {c1}");
    assert_eq!(
        s["scheme"]["sound_speed_rule"]["follow_flow"]["factor"],
        10.0
    );
    let drift = s["energy_budget_drift"].as_f64().unwrap();
    assert!(drift.abs() < 1e-3, "energy budget drift {drift}");

    let mut to = from_flow.to_vec();
    to.extend(["--until", "0.27"]);
    let p = common::run_case(&case, &part, &to);
    assert!(
        p["sound_speed_m_s"].as_f64().unwrap() > c0,
        "raised before the checkpoint"
    );
    resume(&part, &["--until", "0.4"]);
    assert_same_run(&full, &part);
}

#[test]
// Nothing here that the I/O features change: the default pass runs it, the
// all-features pass (CI's second) need not run it again.
#[cfg_attr(
    all(feature = "gdal", feature = "hdf5"),
    ignore = "no I/O feature in it, run by the default build's tests"
)]
fn sigint_writes_a_checkpoint_and_sigkill_loses_at_most_one_interval() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let full = dir.path().join("full");
    common::run_case(&case, &full, &["--threads", "1"]);

    // SIGINT: a checkpoint at the step it stopped, then the summary; exit 130.
    let int = dir.path().join("int");
    let child = start_and_wait_for_checkpoints(&case, &int, 1);
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    if o.status.code() == Some(130) {
        assert!(err.contains("dambreak resume"), "{err}");
        let s = common::summary(&int);
        assert_eq!(s["status"], "interrupted");
        let newest = checkpoints(&int).pop().unwrap();
        assert_eq!(s["checkpoint_last"].as_str(), newest.to_str());
        let step: u64 = newest.file_stem().unwrap().to_str().unwrap()["checkpoint_".len()..]
            .parse()
            .unwrap();
        assert_eq!(
            s["steps"].as_u64(),
            Some(step),
            "the checkpoint is the stopped state"
        );
    } else {
        // The run finished before the signal came: nothing to resume from it.
        assert!(o.status.success(), "{err}");
    }
    let r = resume(&int, &[]);
    assert!(r["resumed_from"].is_object());
    assert_same_run(&full, &int);

    // SIGKILL: nothing is written at the kill; the newest checkpoint is at most
    // one interval (0.05 s) behind, and resuming from it gives the same run.
    let kill = dir.path().join("kill");
    let mut child = start_and_wait_for_checkpoints(&case, &kill, 2);
    child.kill().unwrap();
    child.wait().unwrap();
    // Running it again instead says how to continue it.
    let o = common::dambreak(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        kill.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("dambreak resume"), "{err}");
    let r = resume(&kill, &[]);
    assert!(r["resumed_from"]["time_s"].as_f64().unwrap() >= 0.05);
    assert_same_run(&full, &kill);
}

#[test]
fn resume_without_a_checkpoint_is_an_input_error() {
    let dir = tempfile::tempdir().unwrap();
    let o = common::dambreak(&["resume", dir.path().to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no checkpoint"), "{err}");
    // A file that is not a checkpoint is named as such.
    std::fs::create_dir(dir.path().join("checkpoints")).unwrap();
    std::fs::write(
        dir.path().join("checkpoints/checkpoint_000000000001.bin"),
        "not one",
    )
    .unwrap();
    let o = common::dambreak(&["resume", dir.path().to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("not a dambreak checkpoint"), "{err}");
}

/// The H5Part file of a resumed run holds the uninterrupted run's steps: the
/// steps written after the checkpoint are cut and written again. (HDF5's own
/// bookkeeping differs, so the datasets are compared, not the bytes.)
#[cfg(feature = "hdf5")]
#[test]
fn a_resumed_run_continues_its_h5part_file() {
    use dambreak_io::h5part::hdf5;
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(dir.path());
    let (full, part) = (dir.path().join("full"), dir.path().join("part"));
    let h5 = ["--set", "output.format=[csv, h5part]"];
    common::run_case(&case, &full, &h5);
    common::run_case(&case, &part, &[&h5[..], &["--until", "0.17"]].concat());
    resume(&part, &["--until", "0.4"]);
    assert_same_run(&full, &part);
    let open = |d: &Path| hdf5::File::open(d.join("particles.h5part")).unwrap();
    let (a, b) = (open(&full), open(&part));
    let names = a.member_names().unwrap();
    assert_eq!(names, b.member_names().unwrap());
    assert_eq!(names.len(), 9, "{names:?}");
    let steps = |f: &hdf5::File| f.attr("NumSteps").unwrap().read_scalar::<i64>().unwrap();
    assert_eq!(steps(&a), steps(&b));
    for step in &names {
        let (ga, gb) = (a.group(step).unwrap(), b.group(step).unwrap());
        let time = |g: &hdf5::Group| g.attr("TimeValue").unwrap().read_scalar::<f64>().unwrap();
        assert_eq!(time(&ga).to_bits(), time(&gb).to_bits(), "{step}");
        for column in ["x", "y", "z", "vx", "vy", "vz", "speed", "rho", "p"] {
            let read = |g: &hdf5::Group| g.dataset(column).unwrap().read_raw::<f64>().unwrap();
            let (va, vb) = (read(&ga), read(&gb));
            assert!(
                va.iter()
                    .map(|x| x.to_bits())
                    .eq(vb.iter().map(|x| x.to_bits())),
                "{step}/{column} differs"
            );
        }
        let ids = |g: &hdf5::Group| g.dataset("id").unwrap().read_raw::<i64>().unwrap();
        assert_eq!(ids(&ga), ids(&gb), "{step}/id");
    }
}

/// A terrain flood with a sea sink, flood maps, gauges, a front along the
/// valley and plots: everything it writes is the same after a resume.
#[test]
// Nothing here that the I/O features change: the default pass runs it, the
// all-features pass (CI's second) need not run it again.
#[cfg_attr(
    all(feature = "gdal", feature = "hdf5"),
    ignore = "no I/O feature in it, run by the default build's tests"
)]
fn a_resumed_terrain_flood_writes_the_same_maps_gauges_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let case = common::case("valley.ron");
    let (full, part) = (dir.path().join("full"), dir.path().join("part"));
    let set = [
        "--set",
        "checkpoint.interval_s=0.5",
        "--set",
        "output.interval_s=0.5",
        "--set",
        "output.format=[csv]",
    ];
    common::run_case(&case, &full, &[&set[..], &["--until", "2.0"]].concat());
    common::run_case(&case, &part, &[&set[..], &["--until", "1.2"]].concat());
    let r = resume(&part, &["--until", "2.0", "--threads", "1"]);
    assert!(r["resumed_from"]["time_s"].as_f64().unwrap() >= 1.0);
    assert!(part.join("maps/max_depth.tif").exists());
    assert_same_run(&full, &part);
}
