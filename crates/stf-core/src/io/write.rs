//! Atomic writers: nothing is lost if a write fails half-way.
//!
//! Each file is written to a temporary name in the destination directory, flushed to disk,
//! then renamed over the destination, so readers see either the old file or the new one.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};
use crate::mesh::TriMesh;

/// Output mesh formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum MeshFormat {
    /// Binary little-endian PLY.
    Ply,
    Obj,
    Glb,
}

impl MeshFormat {
    pub fn extension(self) -> &'static str {
        match self {
            MeshFormat::Ply => "ply",
            MeshFormat::Obj => "obj",
            MeshFormat::Glb => "glb",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "ply" => Some(MeshFormat::Ply),
            "obj" => Some(MeshFormat::Obj),
            "glb" | "gltf" => Some(MeshFormat::Glb),
            _ => None,
        }
    }

    /// About how many bytes a mesh of `vertices` and `triangles` takes in this format.
    pub fn estimated_size(self, vertices: u64, triangles: u64) -> u64 {
        let (v, t) = match self {
            MeshFormat::Ply => (12, 13),
            MeshFormat::Obj => (30, 24),
            MeshFormat::Glb => (12, 12),
        };
        (v * vertices).saturating_add(t * triangles) + 200
    }

    pub fn encode(self, mesh: &TriMesh) -> Vec<u8> {
        match self {
            MeshFormat::Ply => super::ply::write_binary(mesh),
            MeshFormat::Obj => super::obj::write(mesh),
            MeshFormat::Glb => super::gltf::write_glb(mesh),
        }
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
    write_atomic(path, &format.encode(mesh))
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
