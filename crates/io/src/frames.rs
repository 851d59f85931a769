//! Particle frames: VTK XML unstructured grids of vertices (`.vtu`, opens in
//! ParaView) and CSV (`x,y,z,vx,vy,vz,rho,p`), plus `frames/index.csv`.

use crate::atomic::{OutputError, write_atomic, write_text};
use dambreak_sph::{Vec3, Vec3f};
use std::io::Write;
use std::path::{Path, PathBuf};
use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells, DataSet, IOBuffer, UnstructuredGridPiece,
    Version, VertexNumbers, Vtk,
};

/// One frame of fluid particles.
pub struct Frame<'a> {
    pub time: f64,
    pub id: &'a [u32],
    pub pos: &'a [Vec3],
    /// Velocities, in f32 as the solver stores them (written as Float64).
    pub vel: &'a [Vec3f],
    pub rho: &'a [f64],
    pub pressure: &'a [f64],
}

fn points(pos: &[Vec3]) -> IOBuffer {
    // Float64 so that kilometre coordinates keep their small increments.
    IOBuffer::F64(pos.iter().flat_map(|p| [p.x, p.y, p.z]).collect())
}

fn vertex_grid(pos: &[Vec3], point_data: Vec<Attribute>, title: String) -> Vtk {
    let n = pos.len() as u64;
    Vtk {
        version: Version::new((1, 0)),
        title,
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(UnstructuredGridPiece {
            points: points(pos),
            cells: Cells {
                cell_verts: VertexNumbers::XML {
                    connectivity: (0..n).collect(),
                    offsets: (1..=n).collect(),
                },
                types: vec![CellType::Vertex; n as usize],
            },
            data: Attributes {
                point: point_data,
                cell: vec![],
            },
        }),
    }
}

fn write_vtk(path: &Path, vtk: Vtk) -> Result<(), OutputError> {
    write_atomic(path, |w| {
        vtk.write_xml(w).map_err(|e| OutputError::Vtk {
            path: path.into(),
            message: format!("{e:?}"),
        })
    })
}

/// Writes a fluid frame as `.vtu` with velocity, speed, density, pressure and id.
pub fn write_vtu(path: &Path, f: &Frame) -> Result<(), OutputError> {
    let vel = || f.vel.iter().map(|v| v.cast::<f64>());
    let velocity: Vec<f64> = vel().flat_map(|v| [v.x, v.y, v.z]).collect();
    let speed: Vec<f64> = vel().map(|v| v.norm()).collect();
    let data = vec![
        Attribute::vectors("velocity").with_data(velocity),
        Attribute::scalars("speed", 1).with_data(speed),
        Attribute::scalars("density", 1).with_data(f.rho.to_vec()),
        Attribute::scalars("pressure", 1).with_data(f.pressure.to_vec()),
        Attribute::scalars("id", 1).with_data(f.id.to_vec()),
    ];
    write_vtk(
        path,
        vertex_grid(f.pos, data, format!("dambreak fluid t = {} s", f.time)),
    )
}

/// Writes the boundary particles (static) as `.vtu` with their density.
pub fn write_boundary_vtu(path: &Path, pos: &[Vec3], rho: &[f64]) -> Result<(), OutputError> {
    let data = vec![Attribute::scalars("density", 1).with_data(rho.to_vec())];
    write_vtk(
        path,
        vertex_grid(pos, data, "dambreak boundary particles".into()),
    )
}

/// Terrain boundary particles as built by `dambreak terrain` (map coordinates).
pub struct TerrainPoints<'a> {
    pub pos: &'a [Vec3],
    pub normal: &'a [Vec3],
    pub area: &'a [f64],
    /// Layer below the surface (0 on it); walls: columns from the data.
    pub layer: &'a [u16],
    pub wall: &'a [bool],
}

/// Writes terrain particles as `.vtu` with normal, area, layer and wall (0/1).
pub fn write_terrain_vtu(path: &Path, t: &TerrainPoints) -> Result<(), OutputError> {
    let normal: Vec<f64> = t.normal.iter().flat_map(|n| [n.x, n.y, n.z]).collect();
    let data = vec![
        Attribute::normals("normal").with_data(normal),
        Attribute::scalars("area", 1).with_data(t.area.to_vec()),
        Attribute::scalars("layer", 1)
            .with_data(t.layer.iter().map(|&l| l as u32).collect::<Vec<u32>>()),
        Attribute::scalars("wall", 1)
            .with_data(t.wall.iter().map(|&w| w as u8).collect::<Vec<u8>>()),
    ];
    write_vtk(
        path,
        vertex_grid(t.pos, data, "dambreak terrain boundary particles".into()),
    )
}

/// Writes terrain particles as CSV with the header `x,y,z,nx,ny,nz,area`.
pub fn write_terrain_csv(path: &Path, t: &TerrainPoints) -> Result<(), OutputError> {
    write_atomic(path, |w| {
        let io = OutputError::io(path);
        let mut body = || -> std::io::Result<()> {
            writeln!(w, "x,y,z,nx,ny,nz,area")?;
            for i in 0..t.pos.len() {
                let (p, n) = (t.pos[i], t.normal[i]);
                writeln!(
                    w,
                    "{},{},{},{},{},{},{}",
                    p.x, p.y, p.z, n.x, n.y, n.z, t.area[i]
                )?;
            }
            Ok(())
        };
        body().map_err(io)
    })
}

/// Writes a fluid frame as CSV with the header `x,y,z,vx,vy,vz,rho,p`.
pub fn write_csv(path: &Path, f: &Frame) -> Result<(), OutputError> {
    write_atomic(path, |w| {
        let io = OutputError::io(path);
        let mut body = || -> std::io::Result<()> {
            writeln!(w, "x,y,z,vx,vy,vz,rho,p")?;
            for i in 0..f.pos.len() {
                let (p, v) = (f.pos[i], f.vel[i]);
                writeln!(
                    w,
                    "{},{},{},{},{},{},{},{}",
                    p.x, p.y, p.z, v.x, v.y, v.z, f.rho[i], f.pressure[i]
                )?;
            }
            Ok(())
        };
        body().map_err(io)
    })
}

/// `frames/index.csv`: one row per written file, rewritten atomically after each frame.
#[derive(Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct FrameIndex {
    rows: Vec<(usize, f64, String)>,
}

impl FrameIndex {
    pub fn push(&mut self, frame: usize, time: f64, file: &Path) {
        let name = file
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        self.rows.push((frame, time, name));
    }
    pub fn write(&self, path: &Path) -> Result<(), OutputError> {
        let mut text = String::from("frame,time_s,file\n");
        for (f, t, name) in &self.rows {
            text.push_str(&format!("{f},{t},{name}\n"));
        }
        write_text(path, &text)
    }
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
}

/// The path of frame `n` with extension `ext` in `dir`.
pub fn frame_path(dir: &Path, n: usize, ext: &str) -> PathBuf {
    dir.join(format!("frame_{n:05}.{ext}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vtu_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let pos = vec![Vec3::new(15000.25, 2.0, 3.0), Vec3::new(15000.5, 2.0, 3.0)];
        let vel = vec![Vec3f::new(1.0, 0.0, 0.0); 2];
        let f = Frame {
            time: 0.5,
            id: &[0, 1],
            pos: &pos,
            vel: &vel,
            rho: &[1000.0, 1001.0],
            pressure: &[0.0, 9.0],
        };
        let path = dir.path().join("f.vtu");
        write_vtu(&path, &f).unwrap();
        let back = Vtk::import(&path).unwrap();
        let DataSet::UnstructuredGrid { pieces, .. } = back.data else {
            panic!("not an unstructured grid")
        };
        let piece = pieces[0].load_piece_data(None).unwrap();
        assert_eq!(piece.num_points(), 2);
        match piece.points {
            IOBuffer::F64(p) => assert_eq!(p[3], 15000.5),
            other => panic!("points stored as {other:?}"),
        }
        assert_eq!(piece.data.point.len(), 5);
        assert!(!dir.path().join("f.vtu.tmp").exists());
    }

    #[test]
    fn csv_has_the_documented_header() {
        let dir = tempfile::tempdir().unwrap();
        let pos = vec![Vec3::new(1.0, 2.0, 3.0)];
        let vel = vec![Vec3f::new(0.5, 0.0, -0.5)];
        let f = Frame {
            time: 0.0,
            id: &[7],
            pos: &pos,
            vel: &vel,
            rho: &[1000.0],
            pressure: &[12.5],
        };
        let path = dir.path().join("f.csv");
        write_csv(&path, &f).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, "x,y,z,vx,vy,vz,rho,p\n1,2,3,0.5,0,-0.5,1000,12.5\n");
    }
}
