//! Particle frames in one H5Part file (HDF5), for ParaView's and VisIt's H5Part
//! readers and for h5py. Behind the cargo feature `hdf5` (needs libhdf5).
//!
//! Layout (the H5Part convention: one group per step, one 1-D dataset per
//! particle quantity, all of the step's particle count):
//!
//! ```text
//! /                      attributes: Producer, Units (strings), NumSteps (int64)
//! /Step#0                attributes: time, TimeValue (float64, seconds)
//! /Step#0/x, y, z        float64, m
//! /Step#0/vx, vy, vz     float64, m/s
//! /Step#0/speed          float64, m/s (|v|)
//! /Step#0/rho            float64, kg/m^3
//! /Step#0/p              float64, Pa
//! /Step#0/id             int64 (H5Part's integer type; ids are u32 in memory)
//! /Step#1 ...
//! ```
//!
//! ParaView's reader (`vtkH5PartReader`) takes the point coordinates from the
//! datasets named `x`, `y`, `z`, reads float64 and int64 datasets as point
//! arrays, and takes its time axis from the step attribute `TimeValue` (a
//! float64 with one element) where every step has one; otherwise it numbers the
//! steps 0, 1, 2, ... Checked with the VTK Python wheels: VTK 9.3.1 and 9.5.2
//! (the H5Part library) show the times 0, 0.05, 0.1 of a test file; VTK 9.6.2
//! and 9.7.2 (rebuilt on H5hut) read the same arrays but number the steps for
//! every file, also for `TimeValue` written by h5py, so there the time axis is
//! the step number. `time` is the same value under the name other H5Part tools
//! read.
//!
//! The file is `<path>.tmp` while the run goes and is renamed to `path` by
//! [`H5PartWriter::finish`]; after each step the file is flushed (`H5Fflush`), so
//! a run that dies leaves a `.tmp` that reads back up to its last whole step.

use crate::frames::Frame;
/// The HDF5 bindings this module writes with, for readers of its files.
pub use hdf5;
use hdf5::plist::CharEncoding;
use hdf5::types::VarLenUnicode;
use std::path::{Path, PathBuf};

/// What the root attribute `Units` says.
pub const UNITS: &str = "SI: x, y, z in m; vx, vy, vz, speed in m/s; rho in kg/m^3; p in Pa; \
                         time, TimeValue in s";

/// Errors writing an H5Part file.
#[derive(Debug, thiserror::Error)]
pub enum H5PartError {
    /// The HDF5 library refused; `what` says what was being done.
    #[error("{path}: HDF5: {what}: {message}")]
    Hdf5 {
        path: PathBuf,
        what: String,
        message: String,
    },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A frame's slices do not all have the length of `pos`.
    #[error("{path}: step {step}: `{field}` has {len} values for {n} particles")]
    Length {
        path: PathBuf,
        step: usize,
        field: &'static str,
        len: usize,
        n: usize,
    },
}

/// One H5Part file for the whole run: `/Step#0`, `/Step#1`, ... (see the module
/// documentation for the layout).
///
/// Dropped without [`finish`](Self::finish) (a failed run), the file is closed
/// and left as `<path>.tmp`, readable up to the last step written; `path` is not
/// created.
#[derive(Debug)]
pub struct H5PartWriter {
    /// `None` only once `finish` has closed it.
    file: Option<hdf5::File>,
    path: PathBuf,
    tmp: PathBuf,
    steps: usize,
    scratch: Vec<f64>,
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    PathBuf::from(tmp)
}

/// A scalar attribute; ASCII names keep version-1 attribute messages, which the
/// oldest HDF5 readers need.
fn scalar_attr<T: hdf5::H5Type>(loc: &hdf5::Location, name: &str, value: &T) -> hdf5::Result<()> {
    loc.new_attr::<T>()
        .char_encoding(CharEncoding::Ascii)
        .create(name)?
        .write_scalar(value)
}

fn string_attr(loc: &hdf5::Location, name: &str, value: &str) -> hdf5::Result<()> {
    let value: VarLenUnicode = value
        .parse()
        .map_err(|e| hdf5::Error::from(format!("{e}")))?;
    scalar_attr(loc, name, &value)
}

impl H5PartWriter {
    /// Creates (truncates) `<path>.tmp` and writes the root attributes.
    /// A missing directory or an unwritable place is an error.
    pub fn create(path: &Path) -> Result<Self, H5PartError> {
        let tmp = tmp_path(path);
        let file = hdf5::File::create(&tmp).map_err(|e| H5PartError::Hdf5 {
            path: tmp.clone(),
            what: "cannot create the file".into(),
            message: e.to_string(),
        })?;
        let writer = Self::opened(file, path, tmp, 0);
        let root = writer.file();
        let header = (|| {
            let producer = concat!("dambreak-io ", env!("CARGO_PKG_VERSION"), " (H5Part)");
            string_attr(root, "Producer", producer)?;
            string_attr(root, "Units", UNITS)?;
            scalar_attr(root, "NumSteps", &0i64)?;
            root.flush()
        })();
        header.map_err(|e| writer.hdf5_error("cannot write the root attributes", e))?;
        Ok(writer)
    }

    /// Reopens the file of an interrupted run (`<path>.tmp`, or `path` if that
    /// run had finished) to continue after its first `steps` steps: later steps
    /// (written after the checkpoint being resumed) are removed, so the steps
    /// stay 0..n and the resumed run writes the same ones again.
    pub fn reopen(path: &Path, steps: usize) -> Result<Self, H5PartError> {
        let tmp = tmp_path(path);
        if !tmp.exists() && path.exists() {
            std::fs::rename(path, &tmp).map_err(|source| H5PartError::Io {
                path: path.into(),
                source,
            })?;
        }
        let file = hdf5::File::open_rw(&tmp).map_err(|e| H5PartError::Hdf5 {
            path: tmp.clone(),
            what: "cannot reopen the file to continue it".into(),
            message: e.to_string(),
        })?;
        let writer = Self::opened(file, path, tmp, steps);
        let f = writer.file();
        let trimmed = (|| -> hdf5::Result<usize> {
            let mut have = 0;
            for name in f.member_names()? {
                match name
                    .strip_prefix("Step#")
                    .and_then(|k| k.parse::<usize>().ok())
                {
                    Some(k) if k >= steps => f.unlink(&name)?,
                    Some(_) => have += 1,
                    None => {}
                }
            }
            f.attr("NumSteps")?.write_scalar(&(steps as i64))?;
            f.flush()?;
            Ok(have)
        })();
        match trimmed {
            Ok(have) if have == steps => Ok(writer),
            Ok(have) => Err(H5PartError::Hdf5 {
                path: writer.tmp.clone(),
                what: "cannot continue the file".into(),
                message: format!("it holds {have} of the {steps} steps the checkpoint expects"),
            }),
            Err(e) => Err(writer.hdf5_error("cannot trim the steps after the checkpoint", e)),
        }
    }

    /// A writer on `file` (open at `tmp`) whose next step is `steps`.
    fn opened(file: hdf5::File, path: &Path, tmp: PathBuf, steps: usize) -> Self {
        Self {
            file: Some(file),
            path: path.into(),
            tmp,
            steps,
            scratch: Vec::new(),
        }
    }

    /// The file while it is open.
    fn file(&self) -> &hdf5::File {
        self.file
            .as_ref()
            .expect("the H5Part file is open until finish")
    }

    fn hdf5_error(&self, what: impl Into<String>, e: hdf5::Error) -> H5PartError {
        H5PartError::Hdf5 {
            path: self.tmp.clone(),
            what: what.into(),
            message: e.to_string(),
        }
    }

    /// Writes `frame` as the group `Step#<steps()>` and flushes the file.
    ///
    /// On error the step's group is removed again (as far as HDF5 allows) and the
    /// step count is unchanged, so the steps in the file stay numbered 0..n.
    pub fn write_step(&mut self, frame: &Frame<'_>) -> Result<(), H5PartError> {
        let step = self.steps;
        let n = frame.pos.len();
        let lengths = [
            ("id", frame.id.len()),
            ("vel", frame.vel.len()),
            ("rho", frame.rho.len()),
            ("pressure", frame.pressure.len()),
        ];
        for (field, len) in lengths {
            if len != n {
                return Err(H5PartError::Length {
                    path: self.tmp.clone(),
                    step,
                    field,
                    len,
                    n,
                });
            }
        }
        // H5Part's integer type; every u32 id fits.
        let ids: Vec<i64> = frame.id.iter().map(|&id| i64::from(id)).collect();

        let name = format!("Step#{step}");
        // A field borrow, not `self.file()`: `self.scratch` is borrowed below.
        let file = self
            .file
            .as_ref()
            .expect("the H5Part file is open until finish");
        let group = file
            .create_group(&name)
            .map_err(|e| self.hdf5_error(format!("cannot create /{name}"), e))?;
        let mut scratch = std::mem::take(&mut self.scratch);
        let result = (|| -> hdf5::Result<()> {
            scalar_attr(&group, "time", &frame.time)?;
            scalar_attr(&group, "TimeValue", &frame.time)?;
            let mut column = |name: &str, value: &dyn Fn(usize) -> f64| -> hdf5::Result<()> {
                scratch.clear();
                scratch.extend((0..n).map(value));
                group
                    .new_dataset_builder()
                    .with_data(scratch.as_slice())
                    .create(name)?;
                Ok(())
            };
            column("x", &|i| frame.pos[i].x)?;
            column("y", &|i| frame.pos[i].y)?;
            column("z", &|i| frame.pos[i].z)?;
            let vel = |i: usize| frame.vel[i].cast::<f64>();
            column("vx", &|i| vel(i).x)?;
            column("vy", &|i| vel(i).y)?;
            column("vz", &|i| vel(i).z)?;
            column("speed", &|i| vel(i).norm())?;
            column("rho", &|i| frame.rho[i])?;
            column("p", &|i| frame.pressure[i])?;
            group
                .new_dataset_builder()
                .with_data(ids.as_slice())
                .create("id")?;
            file.attr("NumSteps")?.write_scalar(&(step as i64 + 1))?;
            file.flush()
        })();
        drop(group);
        self.scratch = scratch;
        if let Err(e) = result {
            // Take the half-written step out again so that the steps stay 0..n.
            let _ = file.unlink(&name);
            let _ = file
                .attr("NumSteps")
                .and_then(|a| a.write_scalar(&(step as i64)));
            let _ = file.flush();
            return Err(self.hdf5_error(format!("cannot write /{name}"), e));
        }
        self.steps += 1;
        Ok(())
    }

    /// The number of steps written so far (the next step's number).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The path given to `create`; the file is at `<path>.tmp` until `finish`.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes and closes the file, syncs it to disk and renames `<path>.tmp` to
    /// `path`; returns `path`.
    pub fn finish(mut self) -> Result<PathBuf, H5PartError> {
        let file = self.file.take().expect("finish is called once");
        let closed = file.flush().and_then(|()| file.close());
        closed.map_err(|e| self.hdf5_error("cannot close the file", e))?;
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| H5PartError::Io { path, source }
        };
        std::fs::File::open(&self.tmp)
            .and_then(|f| f.sync_all())
            .map_err(io(&self.tmp))?;
        std::fs::rename(&self.tmp, &self.path).map_err(io(&self.path))?;
        Ok(std::mem::take(&mut self.path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dambreak_sph::{Vec3, Vec3f};

    #[test]
    fn the_writer_can_go_to_an_output_thread() {
        fn send<T: Send>() {}
        send::<H5PartWriter>();
    }

    #[test]
    fn a_bad_frame_is_an_error_and_not_a_step() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.h5part");
        let mut w = H5PartWriter::create(&path).unwrap();
        let pos = [Vec3::zeros(); 2];
        let vel = [Vec3f::zeros(); 1];
        let short = Frame {
            time: 0.0,
            id: &[0, 1],
            pos: &pos,
            vel: &vel,
            rho: &[1.0, 1.0],
            pressure: &[0.0, 0.0],
        };
        let err = w.write_step(&short).unwrap_err();
        assert!(
            matches!(err, H5PartError::Length { field: "vel", .. }),
            "{err}"
        );
        assert_eq!(w.steps(), 0);
        let vel = [Vec3f::zeros(); 2];
        let good = Frame {
            id: &[0, u32::MAX],
            vel: &vel,
            ..short
        };
        w.write_step(&good).unwrap();
        assert_eq!(w.steps(), 1);
        let path = w.finish().unwrap();
        let f = hdf5::File::open(&path).unwrap();
        assert_eq!(f.member_names().unwrap(), ["Step#0"]);
    }
}
