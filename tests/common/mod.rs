//! Helpers shared by the end-to-end tests: run the `dambreak` binary, read its outputs.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root (tests run with the CLI crate as working directory).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

pub fn case(name: &str) -> PathBuf {
    root().join("cases").join(name)
}

/// Runs `dambreak` with `args`; returns its output.
pub fn dambreak(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dambreak"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("dambreak runs")
}

/// Runs a case into `out` and panics with its stderr if it fails.
pub fn run_case(case_file: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "run",
        case_file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let o = dambreak(&args);
    assert!(
        o.status.success(),
        "dambreak failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    summary(out)
}

pub fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// The rows of a numeric CSV file with a header line (an empty cell is NaN).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| {
                    if v.is_empty() {
                        f64::NAN
                    } else {
                        v.parse().unwrap()
                    }
                })
                .collect()
        })
        .collect();
    (header, rows)
}

/// The data bundle, or None with a message saying the test is skipped.
pub fn data_root_or_skip(test: &str) -> Option<PathBuf> {
    let found = dambreak_io::reference::data_root(&root());
    if found.is_none() {
        eprintln!(
            "SKIPPED {test}: the reference data bundle is missing (set DAMBREAK_DATA or place it at ../shared/data)"
        );
    }
    found
}

/// A PNG that decodes, is of a plausible size and is not one flat colour.
pub fn assert_png(path: &Path) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoder = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert!(
        info.width >= 300 && info.height >= 200,
        "{}",
        path.display()
    );
    let px = &buf[..info.buffer_size()];
    assert!(
        px.chunks(3).any(|c| c != &px[..3]),
        "{}: a single colour",
        path.display()
    );
}
