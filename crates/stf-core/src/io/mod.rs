//! Reading frames (PLY, OBJ, glTF/GLB), sequences of frames, and atomic writers.

pub mod bobj;
pub mod file;
pub mod gltf;
pub mod images;
pub mod obj;
pub mod output;
pub mod ply;
pub mod sequence;
pub mod usd;
pub mod write;

use std::path::Path;

use crate::error::{Error, ErrorKind, Result};
use crate::mesh::{weld::weld, Repairs, TriMesh};

pub use sequence::{FrameRange, Sequence};
pub use write::{write_atomic, write_mesh, MeshFormat};

/// Options applied to every frame as it is read.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReadOptions {
    /// Merge vertices closer than this (0 or less: no welding).
    pub weld_eps: f32,
}

/// Parses a mesh from bytes, the format chosen by the file extension.
pub fn parse_mesh(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<(TriMesh, Repairs)> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    if bytes.is_empty() {
        return Err(Error::new(ErrorKind::Empty("the file is empty")).with_path(path));
    }
    let raw = match ext.as_str() {
        "ply" => ply::parse(bytes),
        "obj" => obj::parse(bytes),
        "gltf" | "glb" => gltf::parse(bytes, path.parent()),
        other => Err(Error::new(ErrorKind::Unsupported(format!(
            "file extension '{other}'"
        )))),
    };
    let (positions, faces) = raw.map_err(|e| e.with_path(path))?;
    let (mesh, mut repairs) = TriMesh::from_raw(positions, faces).map_err(|e| e.with_path(path))?;
    if opts.weld_eps > 0.0 {
        let (w, r) = weld(&mesh, opts.weld_eps);
        repairs.welded_vertices += r.welded_vertices;
        repairs.dropped_repeated_index_faces += r.dropped_repeated_index_faces;
        if w.triangles.is_empty() {
            return Err(
                Error::new(ErrorKind::Empty("no triangles left after welding")).with_path(path),
            );
        }
        return Ok((w, repairs));
    }
    Ok((mesh, repairs))
}

/// Reads one mesh file.
pub fn read_mesh(path: &Path, opts: &ReadOptions) -> Result<(TriMesh, Repairs)> {
    let bytes = file::read_bounded(path, file::MAX_MESH_BYTES, "the mesh file")?;
    parse_mesh(&bytes, path, opts)
}

/// Whether a path has an extension stf reads.
pub fn is_mesh_file(path: &Path) -> bool {
    matches!(
        path.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref(),
        Some("ply" | "obj" | "gltf" | "glb")
    )
}
