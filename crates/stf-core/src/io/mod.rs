//! Reading frames (PLY, OBJ, glTF/GLB, Mantaflow `.bobj.gz`, USD), sequences of frames with
//! their numbers, and atomic writers (PLY, OBJ, GLB, USD), each in its format's axes.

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
use crate::mesh::attributes::VertexAttributes;
use crate::mesh::{weld::weld, Repairs, TriMesh};

pub use sequence::{index_of_number, FramePattern, FrameRange, Sequence};
pub use usd::{to_z_up, UpAxis};
pub use write::{write_atomic, write_mesh, MeshFormat};

/// Options applied to every frame as it is read.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReadOptions {
    /// Merge vertices closer than this (0 or less: no welding).
    pub weld_eps: f32,
    /// The files' up axis; `None`: each format's own ([`MeshKind::default_up`]).
    pub up: Option<UpAxis>,
}

/// The per-frame mesh files stf reads, told apart by their names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshKind {
    /// `.ply` (ASCII or binary), z up.
    Ply,
    /// Wavefront `.obj`, y up.
    Obj,
    /// `.gltf` or `.glb`.
    Gltf,
    /// Mantaflow's `.bobj.gz` mesh cache, mapped to Blender's world space ([`bobj`]).
    Bobj,
}

impl MeshKind {
    /// The kind of the file `path` names, by its extension (case-insensitive).
    pub fn of(path: &Path) -> Option<Self> {
        let name = path.file_name()?.to_str()?.to_ascii_lowercase();
        if name.ends_with(".bobj.gz") {
            return Some(MeshKind::Bobj);
        }
        match name.rsplit_once('.')?.1 {
            "ply" => Some(MeshKind::Ply),
            "obj" => Some(MeshKind::Obj),
            "gltf" | "glb" => Some(MeshKind::Gltf),
            _ => None,
        }
    }

    /// The extension as written after the frame number (`ply`, `bobj.gz`, ...).
    pub fn extension_len(self, name: &str) -> usize {
        match self {
            MeshKind::Bobj => ".bobj.gz".len(),
            _ => name.rsplit_once('.').map_or(0, |(_, e)| e.len() + 1),
        }
    }

    /// The up axis of files of this kind unless told otherwise: z for PLY (what Blender
    /// writes and reads) and for the Mantaflow cache (mapped to Blender's z-up world);
    /// y for OBJ (Blender's OBJ exporter and importer default) and glTF (its
    /// specification).
    pub fn default_up(self) -> UpAxis {
        match self {
            MeshKind::Ply | MeshKind::Bobj => UpAxis::Z,
            MeshKind::Obj | MeshKind::Gltf => UpAxis::Y,
        }
    }

    /// The output format that writes this kind, when there is one.
    pub fn format(self) -> Option<MeshFormat> {
        match self {
            MeshKind::Ply => Some(MeshFormat::Ply),
            MeshKind::Obj => Some(MeshFormat::Obj),
            MeshKind::Gltf => Some(MeshFormat::Glb),
            MeshKind::Bobj => None,
        }
    }
}

/// Parses a mesh from bytes, the format chosen by the file name, turned z up from the
/// file's up axis (`opts.up`, else the format's).
pub fn parse_mesh(bytes: &[u8], path: &Path, opts: &ReadOptions) -> Result<(TriMesh, Repairs)> {
    parse_unchecked(bytes, path, opts).map(|(m, r, _)| (m, r))
}

/// [`parse_mesh`] and the per-vertex attributes the file holds (PLY float properties;
/// velocities turned z up with the positions). Welding merges vertices, so a welded read
/// has none (ARCHITECTURE.md D17). The velocities are checked ([`check_velocities`]).
pub fn parse_mesh_attributed(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(TriMesh, Repairs, VertexAttributes)> {
    let read = parse_unchecked(bytes, path, opts)?;
    check_velocities(&read.2, path)?;
    Ok(read)
}

/// [`parse_mesh_attributed`] without the velocities' check (a read that drops them).
fn parse_unchecked(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(TriMesh, Repairs, VertexAttributes)> {
    if bytes.is_empty() {
        return Err(Error::new(ErrorKind::Empty("the file is empty")).with_path(path));
    }
    let kind = MeshKind::of(path).ok_or_else(|| {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_default();
        Error::new(ErrorKind::Unsupported(format!("file extension '{ext}'"))).with_path(path)
    })?;
    let mut attrs = VertexAttributes::default();
    let raw = match kind {
        MeshKind::Ply => ply::parse_as_stored(bytes).map(|(p, f, a)| {
            attrs = a;
            (p, f)
        }),
        MeshKind::Obj => obj::parse(bytes).map(|(p, f)| (p, ply::FaceList::Wide(f))),
        MeshKind::Gltf => {
            gltf::parse(bytes, path.parent()).map(|(p, f)| (p, ply::FaceList::Wide(f)))
        }
        MeshKind::Bobj => bobj::parse_world(bytes, path).map(|(p, f)| (p, ply::FaceList::Wide(f))),
    };
    let (positions, faces) = raw.map_err(|e| e.with_path(path))?;
    let up = opts.up.unwrap_or(kind.default_up());
    mesh_of(positions, faces, attrs, path, up, opts.weld_eps)
}

/// The mesh of what a reader gave (in `up` axes), turned z up and welded by `weld_eps`
/// (attributes are left out of a welded mesh, whose vertices are others).
pub(crate) fn mesh_of(
    mut positions: Vec<glam::Vec3>,
    faces: ply::FaceList,
    mut attrs: VertexAttributes,
    path: &Path,
    up: UpAxis,
    weld_eps: f32,
) -> Result<(TriMesh, Repairs, VertexAttributes)> {
    if up != UpAxis::Z {
        for p in &mut positions {
            *p = to_z_up(*p, up);
        }
        attrs.map_velocities(|v| to_z_up(v, up));
    }
    let made = match faces {
        ply::FaceList::Stored { faces, signed } => TriMesh::from_raw_u32(positions, faces, signed),
        ply::FaceList::Wide(wide) => TriMesh::from_raw(positions, wide),
    };
    let (mesh, mut repairs) = made.map_err(|e| e.with_path(path))?;
    if weld_eps > 0.0 {
        let (w, r) = weld(&mesh, weld_eps);
        repairs.welded_vertices += r.welded_vertices;
        repairs.dropped_repeated_index_faces += r.dropped_repeated_index_faces;
        if w.triangles.is_empty() {
            return Err(
                Error::new(ErrorKind::Empty("no triangles left after welding")).with_path(path),
            );
        }
        return Ok((w, repairs, VertexAttributes::default()));
    }
    Ok((mesh, repairs, attrs))
}

/// The velocity columns of the file at `path`, as positions are checked: finite and within
/// [`crate::mesh::COORDINATE_LIMIT`] (units per second). Done where a frame is read with
/// its attributes, to be carried to an output, so that a NaN is refused when the frame is
/// read and not when an output that carries it (USD) is written; a read that drops them
/// (extraction, welding) does not look. Other columns are the file's own values and are
/// carried as they are.
pub fn check_velocities(attrs: &VertexAttributes, path: &Path) -> Result<()> {
    let Some(xyz) = attrs.velocity_columns() else {
        return Ok(());
    };
    let limit = crate::mesh::COORDINATE_LIMIT;
    // A column at a time, with no copy: the first vertex out is looked for only where
    // the column's largest |v| (as bits, NaNs above all) says there is one.
    let out = |c: &[f32]| {
        (crate::scan::largest_magnitude_bits_f32(c) > limit.to_bits())
            .then(|| c.iter().position(|x| !x.is_finite() || x.abs() > limit))?
    };
    let Some(i) = xyz.iter().filter_map(|&k| out(&attrs.columns[k])).min() else {
        return Ok(());
    };
    let v = glam::Vec3::from_array(xyz.map(|k| attrs.columns[k].get(i).copied().unwrap_or(0.0)));
    // Only PLY and USD files have velocities.
    let format = match MeshKind::of(path) {
        Some(MeshKind::Ply) => "PLY",
        _ => "USD",
    };
    Err(Error::malformed(
        format,
        format!("the velocity {v} is not finite or beyond {limit:e}"),
    )
    .with_element(crate::error::Element::Vertex(i))
    .with_path(path))
}

/// Reads one mesh file.
pub fn read_mesh(path: &Path, opts: &ReadOptions) -> Result<(TriMesh, Repairs)> {
    read_attributed_into(path, opts, TriMesh::default()).map(|(m, r, _)| (m, r))
}

/// [`read_mesh`] into the arrays of `spare`, a mesh no longer needed, where the file is
/// read a chunk at a time (a PLY in the simulators' layout, [`ply::read_streamed_into`]).
/// The same result.
pub fn read_mesh_into(
    path: &Path,
    opts: &ReadOptions,
    spare: TriMesh,
) -> Result<(TriMesh, Repairs)> {
    read_attributed_into(path, opts, spare).map(|(m, r, _)| (m, r))
}

/// Reads one mesh file with its per-vertex attributes ([`parse_mesh_attributed`]), the
/// velocities checked.
pub fn read_mesh_attributed(
    path: &Path,
    opts: &ReadOptions,
) -> Result<(TriMesh, Repairs, VertexAttributes)> {
    let read = read_attributed_into(path, opts, TriMesh::default())?;
    check_velocities(&read.2, path)?;
    Ok(read)
}

fn read_attributed_into(
    path: &Path,
    opts: &ReadOptions,
    spare: TriMesh,
) -> Result<(TriMesh, Repairs, VertexAttributes)> {
    if MeshKind::of(path) != Some(MeshKind::Ply) {
        let bytes = file::read_bounded(path, file::MAX_MESH_BYTES, "the mesh file")?;
        return parse_unchecked(&bytes, path, opts);
    }
    // A PLY in the simulators' layout is read a chunk at a time, not held whole; any
    // other is read whole from the start, through the same open file.
    let (mut f, size) = file::open_regular(path)?;
    if size > 0 && size <= file::MAX_MESH_BYTES {
        let read = ply::read_streamed_into(&mut f, size, ply::STREAM_CHUNK, spare);
        match read.map_err(|e| Error::io(path, e))? {
            Some(Ok((p, faces, attrs))) => {
                let up = opts.up.unwrap_or(MeshKind::Ply.default_up());
                return mesh_of(p, faces, attrs, path, up, opts.weld_eps);
            }
            Some(Err(e)) => return Err(e.with_path(path)),
            None => {}
        }
        std::io::Seek::rewind(&mut f).map_err(|e| Error::io(path, e))?;
    }
    let bytes = file::read_open_bounded(path, f, size, file::MAX_MESH_BYTES, "the mesh file")?;
    parse_unchecked(&bytes, path, opts)
}

/// Whether a path names a per-frame mesh file stf reads.
pub fn is_mesh_file(path: &Path) -> bool {
    MeshKind::of(path).is_some()
}
