//! Checkpoints of a run: one file per checkpoint in `DIR/checkpoints/`,
//! written atomically (temporary name, fsync, rename, see [`crate::atomic`]),
//! the newest [`KEEP`] kept.
//!
//! A file is the magic line `DAMBREAK-CHECKPOINT\n`, the format version (u32,
//! little-endian), the payload in postcard (serde's compact binary form:
//! floats as their exact bits, so a restored run is bit-identical), then the
//! payload's length (u64) and CRC-32 (u32), so that a truncated or damaged
//! file is recognised and the one before it used instead.
//!
//! ```
//! # let dir = tempfile::tempdir().unwrap();
//! use dambreak_io::checkpoint;
//! checkpoint::write(dir.path(), 10, &(1.5f64, vec![1u32, 2])).unwrap();
//! checkpoint::write(dir.path(), 20, &(2.5f64, vec![3u32])).unwrap();
//! let latest = checkpoint::read_latest::<(f64, Vec<u32>)>(dir.path()).unwrap();
//! assert_eq!(latest.value, (2.5, vec![3]));
//! ```

use crate::atomic::{OutputError, write_atomic};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::io::Write;
use std::path::{Path, PathBuf};

pub const MAGIC: &[u8] = b"DAMBREAK-CHECKPOINT\n";
/// Bumped whenever what a checkpoint holds changes shape (2: the fluid's
/// velocities, densities and masses stored in f32; 3: the flood maps' cells
/// wet at the start and the front's water over the sea at the start).
pub const VERSION: u32 = 3;
/// Checkpoints kept: the newest and the one before (in case the newest is damaged).
pub const KEEP: usize = 2;
/// Length and CRC after the payload.
const TRAILER: usize = 12;

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error(transparent)]
    Write(#[from] OutputError),
    #[error("{path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "{path}: not a dambreak checkpoint (it does not start with {:?})",
        String::from_utf8_lossy(MAGIC)
    )]
    NotACheckpoint { path: PathBuf },
    #[error("{path}: checkpoint format {found}; this dambreak reads format {expected}")]
    Version {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("{path}: damaged checkpoint: {why}")]
    Damaged { path: PathBuf, why: String },
    #[error(
        "{dir}: no checkpoint (a run writes them every `checkpoint: (interval_s: ...)` of its case, and when SIGINT or SIGTERM stops it)"
    )]
    Missing { dir: PathBuf },
}

/// The file of the checkpoint taken after `step` steps.
pub fn file_name(step: u64) -> String {
    format!("checkpoint_{step:012}.bin")
}

/// The checkpoints in `dir`, oldest first, by step.
pub fn list(dir: &Path) -> Vec<(u64, PathBuf)> {
    let mut found: Vec<(u64, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let step = name
                .strip_prefix("checkpoint_")?
                .strip_suffix(".bin")?
                .parse()
                .ok()?;
            Some((step, e.path()))
        })
        .collect();
    found.sort();
    found
}

/// Counts what passes through and its CRC-32.
struct Checksummed<W> {
    inner: W,
    crc: crc32fast::Hasher,
    len: u64,
}

impl<W: Write> Write for Checksummed<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.crc.update(&buf[..n]);
        self.len += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes `value` as the checkpoint after `step` steps in `dir` (created if
/// need be) and removes all but the newest [`KEEP`]. Returns its path.
pub fn write<T: Serialize>(dir: &Path, step: u64, value: &T) -> Result<PathBuf, CheckpointError> {
    std::fs::create_dir_all(dir).map_err(OutputError::io(dir))?;
    let path = dir.join(file_name(step));
    write_atomic(&path, |w| {
        let io = OutputError::io(&path);
        (|| {
            w.write_all(MAGIC)?;
            w.write_all(&VERSION.to_le_bytes())?;
            let mut body = Checksummed {
                inner: &mut *w,
                crc: crc32fast::Hasher::new(),
                len: 0,
            };
            postcard::to_io(value, &mut body).map_err(std::io::Error::other)?;
            let (len, crc) = (body.len, body.crc.finalize());
            w.write_all(&len.to_le_bytes())?;
            w.write_all(&crc.to_le_bytes())
        })()
        .map_err(io)
    })?;
    let all = list(dir);
    for (_, old) in &all[..all.len().saturating_sub(KEEP)] {
        if let Err(e) = std::fs::remove_file(old) {
            tracing::warn!("{}: cannot remove an old checkpoint: {e}", old.display());
        }
    }
    // A process killed while writing one leaves its temporary file.
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        if e.file_name()
            .to_str()
            .is_some_and(|n| n.ends_with(".bin.tmp"))
        {
            let _ = std::fs::remove_file(e.path());
        }
    }
    Ok(path)
}

/// Reads one checkpoint file, checking its magic, version, length and CRC.
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Read {
        path: path.into(),
        source,
    })?;
    let damaged = |why: String| CheckpointError::Damaged {
        path: path.into(),
        why,
    };
    let head = MAGIC.len() + 4;
    if !bytes.starts_with(MAGIC) {
        return Err(CheckpointError::NotACheckpoint { path: path.into() });
    }
    if bytes.len() < head + TRAILER {
        return Err(damaged(format!("only {} bytes", bytes.len())));
    }
    let found = u32::from_le_bytes(bytes[MAGIC.len()..head].try_into().expect("4 bytes"));
    if found != VERSION {
        return Err(CheckpointError::Version {
            path: path.into(),
            found,
            expected: VERSION,
        });
    }
    let (payload, trailer) = bytes[head..].split_at(bytes.len() - head - TRAILER);
    let len = u64::from_le_bytes(trailer[..8].try_into().expect("8 bytes"));
    let crc = u32::from_le_bytes(trailer[8..].try_into().expect("4 bytes"));
    if len != payload.len() as u64 {
        return Err(damaged(format!(
            "{} payload bytes, the trailer says {len} (truncated?)",
            payload.len()
        )));
    }
    if crc32fast::hash(payload) != crc {
        return Err(damaged("the CRC-32 does not match".into()));
    }
    postcard::from_bytes(payload).map_err(|e| damaged(format!("cannot decode: {e}")))
}

/// The newest checkpoint that reads back whole, and the newer ones that did not.
#[derive(Debug)]
pub struct Latest<T> {
    pub path: PathBuf,
    pub step: u64,
    pub value: T,
    /// Newer checkpoints skipped because they are damaged.
    pub skipped: Vec<CheckpointError>,
}

/// Reads the newest checkpoint in `dir`, falling back to older ones if it is damaged.
pub fn read_latest<T: DeserializeOwned>(dir: &Path) -> Result<Latest<T>, CheckpointError> {
    let mut skipped = Vec::new();
    for (step, path) in list(dir).into_iter().rev() {
        match read(&path) {
            Ok(value) => {
                return Ok(Latest {
                    path,
                    step,
                    value,
                    skipped,
                });
            }
            Err(e) => skipped.push(e),
        }
    }
    match skipped.pop() {
        // Only damaged ones: the oldest's error says why.
        Some(e) => Err(e),
        None => Err(CheckpointError::Missing { dir: dir.into() }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_floats_bit_for_bit_and_keeps_the_newest_two() {
        let dir = tempfile::tempdir().unwrap();
        let values = vec![0.1f64, -0.0, f64::NAN, f64::MIN_POSITIVE / 3.0, 1e300];
        for step in [5u64, 10, 15] {
            write(dir.path(), step, &(step, &values)).unwrap();
        }
        let steps: Vec<u64> = list(dir.path()).iter().map(|c| c.0).collect();
        assert_eq!(steps, vec![10, 15]);
        let latest = read_latest::<(u64, Vec<f64>)>(dir.path()).unwrap();
        assert_eq!(latest.step, 15);
        assert_eq!(latest.value.0, 15);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&latest.value.1), bits(&values));
        assert!(latest.skipped.is_empty());
    }

    #[test]
    fn a_damaged_newest_checkpoint_falls_back_to_the_one_before() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), 1, &vec![1u32; 100]).unwrap();
        let newest = write(dir.path(), 2, &vec![2u32; 100]).unwrap();
        let mut bytes = std::fs::read(&newest).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x40;
        std::fs::write(&newest, &bytes).unwrap();
        let latest = read_latest::<Vec<u32>>(dir.path()).unwrap();
        assert_eq!(latest.step, 1);
        assert!(matches!(latest.skipped[0], CheckpointError::Damaged { .. }));
        // Truncated: the trailer no longer matches.
        std::fs::write(&newest, &bytes[..mid]).unwrap();
        assert!(matches!(
            read::<Vec<u32>>(&newest),
            Err(CheckpointError::Damaged { .. })
        ));
        std::fs::write(&newest, b"hello").unwrap();
        assert!(matches!(
            read::<Vec<u32>>(&newest),
            Err(CheckpointError::NotACheckpoint { .. })
        ));
        let empty = tempfile::tempdir().unwrap();
        let e = read_latest::<Vec<u32>>(empty.path()).unwrap_err();
        assert!(e.to_string().contains("no checkpoint"), "{e}");
    }
}
