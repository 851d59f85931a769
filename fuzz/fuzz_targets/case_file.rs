//! Any bytes as a case file: parsed, range-checked and overridden as
//! `dambreak run` does. Errors are fine; a panic, an abort or a hang is a bug.
#![no_main]
use dambreak_io::case::Case;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let file = Path::new("fuzz.ron");
    if let Ok(case) = Case::from_ron(text, file) {
        let _ = case.validate(file);
        for set in [
            "run.end_time_s=0.5",
            "scene.spacing_m=0.02",
            "output.format=[csv]",
        ] {
            if let Ok(c) = dambreak_io::overrides::apply(&case, &[set.to_string()]) {
                let _ = c.validate(file);
            }
        }
    }
});
