//! The H5Part writer, read back with the hdf5 crate.
#![cfg(feature = "hdf5")]

use dambreak_io::frames::Frame;
use dambreak_io::h5part::{H5PartError, H5PartWriter, UNITS};
use dambreak_sph::{Vec3, Vec3f};
use hdf5::types::VarLenUnicode;

const N: usize = 4;

struct Particles {
    id: Vec<u32>,
    pos: Vec<Vec3>,
    vel: Vec<Vec3f>,
    rho: Vec<f64>,
    p: Vec<f64>,
}

/// Step `s` of a small made-up run: kilometre coordinates, as in terrain cases.
fn particles(s: usize) -> Particles {
    let s = s as f64;
    Particles {
        id: (0..N as u32).map(|i| 10 + i).collect(),
        pos: (0..N)
            .map(|i| Vec3::new(15000.25 + i as f64 * 0.125 + s, 2.0 + s, -3.0))
            .collect(),
        vel: (0..N)
            .map(|i| Vec3f::new(3.0 * s as f32, 4.0 * s as f32, i as f32))
            .collect(),
        rho: (0..N).map(|i| 1000.0 + i as f64 + s).collect(),
        p: (0..N).map(|i| 9.81 * i as f64 + s).collect(),
    }
}

fn frame(t: f64, p: &Particles) -> Frame<'_> {
    Frame {
        time: t,
        id: &p.id,
        pos: &p.pos,
        vel: &p.vel,
        rho: &p.rho,
        pressure: &p.p,
    }
}

fn f64s(g: &hdf5::Group, name: &str) -> Vec<f64> {
    let ds = g.dataset(name).unwrap();
    assert_eq!(ds.shape(), [N], "{name}");
    assert!(ds.dtype().unwrap().is::<f64>(), "{name} is not float64");
    ds.read_raw::<f64>().unwrap()
}

fn attr_f64(loc: &hdf5::Location, name: &str) -> f64 {
    let a = loc.attr(name).unwrap();
    assert!(a.is_scalar(), "{name}");
    assert!(a.dtype().unwrap().is::<f64>(), "{name} is not float64");
    a.read_scalar().unwrap()
}

fn attr_str(loc: &hdf5::Location, name: &str) -> String {
    loc.attr(name)
        .unwrap()
        .read_scalar::<VarLenUnicode>()
        .unwrap()
        .as_str()
        .to_owned()
}

#[test]
fn three_steps_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("particles.h5part");
    let tmp = dir.path().join("particles.h5part.tmp");
    let times = [0.0, 0.05, 0.1];
    let steps: Vec<Particles> = (0..3).map(particles).collect();

    let mut w = H5PartWriter::create(&path).unwrap();
    assert_eq!(w.steps(), 0);
    assert!(tmp.exists());
    for (s, (t, p)) in times.iter().zip(&steps).enumerate() {
        w.write_step(&frame(*t, p)).unwrap();
        assert_eq!(w.steps(), s + 1);
        assert!(!path.exists(), "the final name appears only at finish");
    }
    let out = w.finish().unwrap();
    assert_eq!(out, path);
    assert!(!tmp.exists(), "the .tmp is renamed");

    let f = hdf5::File::open(&path).unwrap();
    let mut names = f.member_names().unwrap();
    names.sort();
    assert_eq!(names, ["Step#0", "Step#1", "Step#2"]);
    assert_eq!(f.attr("NumSteps").unwrap().read_scalar::<i64>().unwrap(), 3);
    assert_eq!(attr_str(&f, "Units"), UNITS);
    assert!(attr_str(&f, "Producer").starts_with("dambreak-io "));

    for (s, (t, p)) in times.iter().zip(&steps).enumerate() {
        let g = f.group(&format!("Step#{s}")).unwrap();
        let mut members = g.member_names().unwrap();
        members.sort();
        assert_eq!(
            members,
            ["id", "p", "rho", "speed", "vx", "vy", "vz", "x", "y", "z"]
        );
        assert_eq!(attr_f64(&g, "time"), *t);
        assert_eq!(attr_f64(&g, "TimeValue"), *t);

        let col = |f: fn(&Vec3) -> f64, v: &[Vec3]| v.iter().map(f).collect::<Vec<f64>>();
        assert_eq!(f64s(&g, "x"), col(|v| v.x, &p.pos));
        assert_eq!(f64s(&g, "y"), col(|v| v.y, &p.pos));
        assert_eq!(f64s(&g, "z"), col(|v| v.z, &p.pos));
        // Velocities are stored in f32 and written as float64.
        let vel: Vec<Vec3> = p.vel.iter().map(|v| v.cast::<f64>()).collect();
        assert_eq!(f64s(&g, "vx"), col(|v| v.x, &vel));
        assert_eq!(f64s(&g, "vy"), col(|v| v.y, &vel));
        assert_eq!(f64s(&g, "vz"), col(|v| v.z, &vel));
        assert_eq!(f64s(&g, "speed"), col(|v| v.norm(), &vel));
        assert_eq!(f64s(&g, "rho"), p.rho);
        assert_eq!(f64s(&g, "p"), p.p);
        // Step 2, particle 0: v = (6, 8, 0).
        if s == 2 {
            assert_eq!(f64s(&g, "speed")[0], 10.0);
        }
        // Kilometre coordinates keep their small increments (float64).
        assert_eq!(f64s(&g, "x")[1] - f64s(&g, "x")[0], 0.125);

        let id = g.dataset("id").unwrap();
        assert_eq!(id.shape(), [N]);
        assert!(id.dtype().unwrap().is::<i64>(), "id is int64 as in H5Part");
        let want: Vec<i64> = p.id.iter().map(|&i| i as i64).collect();
        assert_eq!(id.read_raw::<i64>().unwrap(), want);
    }
}

#[test]
fn the_tmp_reads_back_after_each_step() {
    // What a run that dies leaves: the .tmp as it is on disk after a step.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("particles.h5part");
    let tmp = dir.path().join("particles.h5part.tmp");
    let mut w = H5PartWriter::create(&path).unwrap();
    for s in 0..2 {
        let p = particles(s);
        w.write_step(&frame(s as f64 * 0.5, &p)).unwrap();
        let copy = dir.path().join(format!("copy{s}.h5"));
        std::fs::copy(&tmp, &copy).unwrap();
        let f = hdf5::File::open(&copy).unwrap();
        assert_eq!(f.member_names().unwrap().len(), s + 1);
        assert_eq!(
            f.attr("NumSteps").unwrap().read_scalar::<i64>().unwrap(),
            s as i64 + 1
        );
        let g = f.group(&format!("Step#{s}")).unwrap();
        assert_eq!(f64s(&g, "rho"), p.rho);
        assert_eq!(attr_f64(&g, "TimeValue"), s as f64 * 0.5);
    }
    drop(w);
    assert!(tmp.exists(), "a writer dropped unfinished leaves its .tmp");
    assert!(!path.exists(), "and never the final name");
}

#[test]
fn an_empty_frame_is_a_step_of_zero_particles() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.h5part");
    let mut w = H5PartWriter::create(&path).unwrap();
    w.write_step(&Frame {
        time: 1.5,
        id: &[],
        pos: &[],
        vel: &[],
        rho: &[],
        pressure: &[],
    })
    .unwrap();
    let path = w.finish().unwrap();
    let f = hdf5::File::open(&path).unwrap();
    let g = f.group("Step#0").unwrap();
    assert_eq!(g.dataset("x").unwrap().shape(), [0]);
    assert_eq!(
        g.dataset("id").unwrap().read_raw::<i64>().unwrap(),
        Vec::<i64>::new()
    );
    assert_eq!(attr_f64(&g, "TimeValue"), 1.5);
}

#[test]
fn a_missing_directory_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no/such/dir/particles.h5part");
    let err = H5PartWriter::create(&path).unwrap_err();
    assert!(matches!(err, H5PartError::Hdf5 { .. }), "{err:?}");
    let text = err.to_string();
    assert!(text.contains("particles.h5part.tmp"), "{text}");
    assert!(!path.exists());
}

#[test]
fn finishing_without_steps_gives_a_file_with_none() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("none.h5part");
    let path = H5PartWriter::create(&path).unwrap().finish().unwrap();
    let f = hdf5::File::open(&path).unwrap();
    assert!(f.member_names().unwrap().is_empty());
    assert_eq!(f.attr("NumSteps").unwrap().read_scalar::<i64>().unwrap(), 0);
}
