//! Any bytes as a .asc DEM. Errors are fine; a panic, an abort, a hang or a
//! huge allocation is a bug.
#![no_main]
#[path = "dem_file.rs"]
mod dem_file;

libfuzzer_sys::fuzz_target!(|data: &[u8]| dem_file::read_as("asc", data));
