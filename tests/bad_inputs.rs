//! Inputs that must not break the command line: the corpus in
//! `tests/bad_inputs/` (each file's expected error is in its `expected.txt`),
//! GeoTIFFs cut short at every eighth of their length, and seeded random
//! mutations of a case file, an ESRI ASCII grid and a GeoTIFF. Every bad
//! input gets exit code 2 and a message, never a panic.
//!
//! The mutations stand in for `cargo fuzz`, which needs a nightly toolchain
//! this project's machines do not have: the same idea (damage valid input,
//! require a clean refusal or a clean run), with a fixed seed so a failure
//! reproduces. `DAMBREAK_MUTATION_FACTOR=20 cargo test --release --test
//! bad_inputs` hunts twenty times longer.

mod common;
use std::path::Path;

fn corpus() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/bad_inputs")
}

/// Runs `dambreak ARGS`: exit code and stderr.
fn run(args: &[&str]) -> (Option<i32>, String) {
    let o = common::dambreak(args);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// `check` for a case file, `terrain` for a DEM.
fn command_for(kind: &str, file: &Path) -> Vec<String> {
    vec![kind.to_string(), file.to_str().unwrap().to_string()]
}

#[test]
fn every_bad_input_in_the_corpus_gets_its_error_and_exit_code_2() {
    let table = std::fs::read_to_string(corpus().join("expected.txt")).unwrap();
    let mut listed = Vec::new();
    for line in table
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let parts: Vec<&str> = line.split(" | ").collect();
        let (file, kind, expected) = match parts[..] {
            [file, kind, _, with_gdal] if cfg!(feature = "gdal") => (file, kind, with_gdal),
            [file, kind, expected, ..] => (file, kind, expected),
            _ => panic!("expected.txt: `{line}` is not `file | command | expected [| with gdal]`"),
        };
        listed.push(file.to_string());
        let path = corpus().join(file);
        let args = command_for(kind, &path);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, err) = run(&args);
        if expected == "accepted" {
            assert_eq!(code, Some(0), "{file}: {err}");
            continue;
        }
        assert_eq!(code, Some(2), "{file}: {err}");
        assert!(
            err.contains(expected),
            "{file}: expected `{expected}` in: {err}"
        );
        assert!(
            err.contains(file),
            "{file}: the error does not name the file: {err}"
        );
        assert!(!err.contains("panicked"), "{file}: {err}");
    }
    // Every file of the corpus is in the table.
    for entry in std::fs::read_dir(corpus()).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name != "expected.txt" {
            assert!(listed.contains(&name), "{name} has no line in expected.txt");
        }
    }
}

/// A GeoTIFF cut short anywhere is refused with a message.
#[test]
fn truncated_geotiffs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("bowl.tif");
    let bowl = dambreak_terrain::synthetic::bowl(40, 30, 5.0, 40.0);
    dambreak_terrain::geotiff::write(&whole, &bowl, dambreak_terrain::geotiff::SampleType::F32)
        .unwrap();
    let bytes = std::fs::read(&whole).unwrap();
    let (code, err) = run(&["terrain", whole.to_str().unwrap()]);
    assert_eq!(code, Some(0), "the whole file is readable: {err}");
    for eighth in 0..8 {
        let cut = dir.path().join(format!("cut{eighth}.tif"));
        std::fs::write(&cut, &bytes[..bytes.len() * eighth / 8]).unwrap();
        let (code, err) = run(&["terrain", cut.to_str().unwrap()]);
        assert_eq!(code, Some(2), "cut at {eighth}/8: {err}");
        assert!(err.contains("cut") && !err.contains("panicked"), "{err}");
    }
}

/// xorshift64*: a fixed-seed stream of mutations.
struct Mutator(u64);

impl Mutator {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    /// One to four edits: flip a byte, delete a run, duplicate a run, or
    /// put in a character that means something to the format.
    fn mutate(&mut self, input: &[u8]) -> Vec<u8> {
        let mut v = input.to_vec();
        for _ in 0..1 + self.below(4) {
            let at = self.below(v.len());
            match self.below(4) {
                0 => v[at] ^= 1 << self.below(8),
                1 => {
                    let end = (at + 1 + self.below(16)).min(v.len());
                    v.drain(at..end);
                }
                2 => {
                    let end = (at + 1 + self.below(16)).min(v.len());
                    let run = v[at..end].to_vec();
                    v.splice(at..at, run);
                }
                _ => {
                    let special = b"-0.9e99(),:\"[]\n NaN";
                    let c = special[self.below(special.len())];
                    v.insert(at, c);
                }
            }
            if v.is_empty() {
                break;
            }
        }
        v
    }
}

/// Damaged inputs either still run (exit 0) or are refused (exit 2): never
/// a panic (101) or an abort.
/// `DAMBREAK_MUTATION_FACTOR=N` runs N times the trials (a longer hunt).
fn never_panics(name: &str, input: &[u8], kind: &str, trials: usize, seed: u64) {
    let factor: usize = std::env::var("DAMBREAK_MUTATION_FACTOR")
        .ok()
        .and_then(|f| f.parse().ok())
        .unwrap_or(1);
    let trials = trials * factor;
    let dir = tempfile::tempdir().unwrap();
    let mut m = Mutator(seed);
    for trial in 0..trials {
        let damaged = m.mutate(input);
        let path = dir.path().join(name);
        std::fs::write(&path, &damaged).unwrap();
        let args = command_for(kind, &path);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, err) = run(&args);
        if !matches!(code, Some(0) | Some(2)) || err.contains("panicked") {
            let keep = std::env::temp_dir().join(format!("dambreak-mutant-{trial}-{name}"));
            std::fs::write(&keep, &damaged).unwrap();
            panic!(
                "{name}, trial {trial} (seed {seed}): exit {code:?}, kept as {}: {err}",
                keep.display()
            );
        }
    }
}

#[test]
fn mutated_case_files_never_panic() {
    // A small tank, so that a mutant that still parses builds quickly.
    let case = br#"Case(
    name: "small",
    scene: tank((
        spacing_m: 0.02,
        interior_min: (0.0, 0.0, 0.0),
        interior_max: (0.6, 0.1, 0.3),
        water: [(min: (0.0, 0.0, 0.0), max: (0.2, 0.1, 0.3))],
        obstacles: [(min: (0.4, 0.0, 0.0), max: (0.5, 0.1, 0.1))],
        headroom_m: 0.02,
    )),
    scheme: (h_over_dx: 1.3, density_diffusion: 0.1, boundary: extrapolated),
    time_step: (acoustic: 0.2),
    run: (end_time_s: 0.5),
    output: (format: [vtu, csv], interval_s: 0.1),
)"#;
    never_panics("case.ron", case, "check", 100, 0x5eed_0001);
}

#[test]
fn mutated_dems_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let bowl = dambreak_terrain::synthetic::bowl(12, 10, 5.0, 20.0);
    let asc = dir.path().join("bowl.asc");
    dambreak_terrain::ascii_grid::write(&asc, &bowl).unwrap();
    let tif = dir.path().join("bowl.tif");
    dambreak_terrain::geotiff::write(&tif, &bowl, dambreak_terrain::geotiff::SampleType::F64)
        .unwrap();
    never_panics(
        "dem.asc",
        &std::fs::read(&asc).unwrap(),
        "terrain",
        100,
        0x5eed_0002,
    );
    never_panics(
        "dem.tif",
        &std::fs::read(&tif).unwrap(),
        "terrain",
        150,
        0x5eed_0003,
    );
}
