//! Atomic writers: nothing is lost if a write fails half-way.
//!
//! Each file is written to a temporary name in the destination directory, flushed to disk,
//! then renamed over the destination, so readers see either the old file or the new one.

use std::io::Write;
use std::path::Path;

use glam::Vec3;

use super::UpAxis;
use crate::error::{Error, Result};
use crate::mesh::attributes::VertexAttributes;
use crate::mesh::TriMesh;

/// Output mesh formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum MeshFormat {
    /// Binary little-endian PLY, z up (Blender's PLY importer keeps z up).
    Ply,
    /// Wavefront OBJ, y up (what Blender's OBJ importer assumes by default).
    Obj,
    /// Binary glTF, y up (the glTF specification's axes).
    Glb,
    /// USD ASCII: one file holding every frame as time samples, z up (`upAxis = "Z"`).
    Usda,
}

impl MeshFormat {
    /// The file extension, without the dot: `ply`, `obj`, `glb` or `usda`.
    pub fn extension(self) -> &'static str {
        match self {
            MeshFormat::Ply => "ply",
            MeshFormat::Obj => "obj",
            MeshFormat::Glb => "glb",
            MeshFormat::Usda => "usda",
        }
    }

    /// The format a name (an extension or a project's `output.format`) names:
    /// `ply`, `obj`, `glb` or `gltf` (both binary glTF), `usda`, in any case; `None` for
    /// anything else.
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "ply" => Some(MeshFormat::Ply),
            "obj" => Some(MeshFormat::Obj),
            "glb" | "gltf" => Some(MeshFormat::Glb),
            "usda" => Some(MeshFormat::Usda),
            _ => None,
        }
    }

    /// The up axis files of this format have unless told otherwise: y for OBJ and glTF,
    /// z for PLY and USD as stf writes it (USD says so in its `upAxis`).
    pub fn default_up(self) -> UpAxis {
        match self {
            MeshFormat::Obj | MeshFormat::Glb => UpAxis::Y,
            MeshFormat::Ply | MeshFormat::Usda => UpAxis::Z,
        }
    }

    /// Whether one file holds the whole sequence (USD) rather than one file per frame.
    pub fn is_one_file(self) -> bool {
        matches!(self, MeshFormat::Usda)
    }

    /// About how many bytes a mesh of `vertices` and `triangles` takes in this format.
    pub fn estimated_size(self, vertices: u64, triangles: u64) -> u64 {
        let (v, t) = match self {
            MeshFormat::Ply => (24, 13),
            MeshFormat::Obj => (60, 36),
            MeshFormat::Glb => (24, 12),
            MeshFormat::Usda => (60, 24),
        };
        (v * vertices).saturating_add(t * triangles) + 200
    }

    /// One frame in this format, up axis [`Self::default_up`], with per-vertex normals
    /// (area-weighted).
    pub fn encode(self, mesh: &TriMesh) -> Result<Vec<u8>> {
        self.encode_up(mesh, self.default_up())
    }

    /// One frame in this format with `up` as its up axis (stf's own frames are z up).
    pub fn encode_up(self, mesh: &TriMesh, up: UpAxis) -> Result<Vec<u8>> {
        self.encode_attributed(mesh, &VertexAttributes::default(), up)
    }

    /// [`Self::encode_up`] with per-vertex attributes: PLY writes every column (velocities
    /// turned with the axes), USD the velocities; OBJ and glTF have no place for them.
    pub fn encode_attributed(
        self,
        mesh: &TriMesh,
        attrs: &VertexAttributes,
        up: UpAxis,
    ) -> Result<Vec<u8>> {
        let (mesh, normals) = oriented_with_normals(mesh, up);
        let mut attrs = attrs.clone();
        attrs.map_velocities(|v| from_z_up(v, up));
        Ok(match self {
            MeshFormat::Ply => super::ply::write_binary(&mesh, &normals, &attrs),
            MeshFormat::Obj => super::obj::write(&mesh, &normals),
            MeshFormat::Glb => super::gltf::write_glb(&mesh, &normals),
            MeshFormat::Usda => {
                let velocities = attrs
                    .velocities()
                    .filter(|v| v.len() == mesh.positions.len());
                let frame = super::usd::UsdFrame::of_mesh(&mesh, normals, velocities, 0.0);
                super::usd::write_usda(&[frame], &super::usd::UsdStage::new(up, 24.0, 0.0, 0.0))?
                    .into_bytes()
            }
        })
    }
}

/// `mesh` (z up) turned so that `up` is up, and its vertex normals turned with it.
pub fn oriented_with_normals(mesh: &TriMesh, up: UpAxis) -> (TriMesh, Vec<Vec3>) {
    let vt = crate::mesh::VertexTriangles::build(mesh);
    let normals = crate::mesh::measures::vertex_normals(mesh, &vt);
    match up {
        UpAxis::Z => (mesh.clone(), normals),
        UpAxis::Y => {
            let turn = |v: Vec3| from_z_up(v, UpAxis::Y);
            (
                TriMesh {
                    positions: mesh.positions.iter().map(|&p| turn(p)).collect(),
                    triangles: mesh.triangles.clone(),
                },
                normals.into_iter().map(turn).collect(),
            )
        }
    }
}

/// A z-up vector in a frame whose up axis is `up` (the inverse of [`super::to_z_up`]).
pub fn from_z_up(v: Vec3, up: UpAxis) -> Vec3 {
    match up {
        UpAxis::Z => v,
        UpAxis::Y => Vec3::new(v.x, v.z, -v.y),
    }
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| Error::invalid_parameter(format!("not a file path: {}", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// Writes a mesh atomically. A mesh that stf could not read back (no triangles, a
/// coordinate that is not finite or beyond [`crate::mesh::COORDINATE_LIMIT`], an index out
/// of range) is refused before anything is written.
pub fn write_mesh(path: &Path, mesh: &TriMesh, format: MeshFormat) -> Result<()> {
    if mesh.triangles.is_empty() {
        return Err(Error::new(crate::error::ErrorKind::Empty(
            "the frame has no triangles left, and stf does not write frames it cannot read",
        ))
        .with_path(path));
    }
    mesh.validate().map_err(|e| e.with_path(path))?;
    write_atomic(path, &format.encode(mesh).map_err(|e| e.with_path(path))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::obj::tests::face_corners;
    use crate::io::{read_mesh, ReadOptions};
    use crate::synth::icosphere;

    #[test]
    fn every_format_round_trips_through_disk() {
        let dir = std::env::temp_dir().join(format!("stf-write-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = icosphere(1.0, 1);
        for f in [MeshFormat::Ply, MeshFormat::Obj, MeshFormat::Glb] {
            let p = dir.join(format!("m.{}", f.extension()));
            write_mesh(&p, &m, f).unwrap();
            let (r, _) = read_mesh(&p, &ReadOptions::default()).unwrap();
            let (a, b) = (face_corners(&r), face_corners(&m));
            assert_eq!(a.len(), b.len());
            for (x, y) in a.iter().flatten().zip(b.iter().flatten()) {
                assert!((*x - *y).length() < 1e-6, "{f:?}");
            }
        }
        // No temporary file is left behind.
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(left.is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn failed_write_reports_the_path() {
        let e = write_atomic(Path::new("/nonexistent-dir-stf/x.ply"), b"x").unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir-stf/x.ply"));
    }
}
