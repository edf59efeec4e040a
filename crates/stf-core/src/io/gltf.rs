//! glTF 2.0 / GLB reader: the triangle primitives of the default scene (or the first scene),
//! each under its node's world transform, merged into one mesh.
//!
//! Buffers come from the GLB binary chunk, base64 `data:` URIs, or files next to the
//! `.gltf` file (relative paths only). Every accessor read is bounds-checked against its
//! view and buffer first, and must have the type the spec requires (positions `VEC3` of
//! `FLOAT`, indices unsigned `SCALAR`), so a hostile file gives an error, not a panic.
//! Non-triangle primitives (points, lines, strips, fans) and sparse accessors are refused
//! with an error naming the accessor.

use std::path::Path;
use std::rc::Rc;

use base64::Engine;
use glam::{Mat4, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;

use crate::error::{Element, Error, Result};

const FMT: &str = "glTF";
const MAX_DEPTH: usize = 64;
/// How many times its own size a file may expand into through instancing.
const EXPANSION_LIMIT: u64 = 16;

fn load_buffers(
    doc: &gltf::Document,
    blob: Option<Vec<u8>>,
    base: Option<&Path>,
) -> Result<Vec<Rc<[u8]>>> {
    let mut blob = blob;
    // Shared, so that a file named by several buffers is held once.
    let mut out: Vec<Rc<[u8]>> = Vec::new();
    let mut by_uri: std::collections::HashMap<String, usize> = Default::default();
    for b in doc.buffers() {
        // The same file named twice is read once.
        let seen = match b.source() {
            gltf::buffer::Source::Uri(uri) => by_uri.get(uri).copied(),
            gltf::buffer::Source::Bin => None,
        };
        let data = match (seen, b.source()) {
            (Some(k), _) => out[k].clone(),
            (None, gltf::buffer::Source::Bin) => Rc::from(blob.take().ok_or_else(|| {
                Error::malformed(FMT, "buffer refers to a missing GLB binary chunk")
            })?),
            (None, gltf::buffer::Source::Uri(uri)) => {
                by_uri.insert(uri.to_string(), out.len());
                Rc::from(read_uri(uri, base)?)
            }
        };
        if data.len() < b.length() {
            return Err(Error::truncated(
                FMT,
                format!(
                    "buffer {} has {} bytes, declares {}",
                    b.index(),
                    data.len(),
                    b.length()
                ),
            ));
        }
        out.push(data);
    }
    Ok(out)
}

/// A buffer's bytes from a base64 `data:` URI or a file relative to `base`.
///
/// A file URI is percent-decoded (`my%20mesh.bin` names `my mesh.bin`, as RFC 3986
/// requires), must be relative without `..`, and must resolve, links followed, to a regular
/// file inside `base`: a link out of the directory is refused like an absolute path.
fn read_uri(uri: &str, base: Option<&Path>) -> Result<Vec<u8>> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, payload) = rest
            .split_once(";base64,")
            .ok_or_else(|| Error::unsupported_uri(uri))?;
        return base64::engine::general_purpose::STANDARD
            .decode(payload)
            .map_err(|e| Error::malformed(FMT, format!("bad base64 buffer: {e}")));
    }
    let decoded = percent_decode(uri).ok_or_else(|| Error::unsupported_uri(uri))?;
    let rel = Path::new(&decoded);
    if rel.is_absolute()
        || uri.contains("://")
        || decoded.contains('\0')
        || rel.components().any(|c| {
            !matches!(
                c,
                std::path::Component::Normal(_) | std::path::Component::CurDir
            )
        })
    {
        return Err(Error::unsupported_uri(uri));
    }
    let dir = base
        .filter(|b| !b.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let p = dir.join(rel);
    let (Ok(real_dir), Ok(real)) = (dir.canonicalize(), p.canonicalize()) else {
        return Err(Error::io(
            &p,
            std::io::Error::from(std::io::ErrorKind::NotFound),
        ));
    };
    if !real.starts_with(&real_dir) {
        return Err(Error::new(crate::error::ErrorKind::Unsupported(format!(
            "buffer URI '{}' resolves outside the glTF file's directory",
            crate::error::one_line(uri, 100)
        ))));
    }
    super::file::read_bounded(&real, super::file::MAX_MESH_BYTES, "the glTF buffer")
        .map_err(|e| e.with_path(&p))
}

/// Decodes `%XX` escapes; `None` for a malformed escape or a result that is not UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = std::str::from_utf8(b.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

impl Error {
    fn unsupported_uri(uri: &str) -> Error {
        let shown: String = uri.chars().take(60).collect();
        Error::new(crate::error::ErrorKind::Unsupported(format!(
            "buffer URI '{}' (only relative paths inside the file's directory and data: URIs)",
            crate::error::one_line(&shown, 60)
        )))
    }
}

/// The index accessors a triangle primitive may have.
const INDEX_TYPES: [(DataType, Dimensions); 3] = [
    (DataType::U8, Dimensions::Scalar),
    (DataType::U16, Dimensions::Scalar),
    (DataType::U32, Dimensions::Scalar),
];

fn check_accessor(
    a: &gltf::Accessor,
    buffers: &[Rc<[u8]>],
    want: &[(DataType, Dimensions)],
) -> Result<()> {
    let at = Element::Accessor(a.index());
    if a.sparse().is_some() {
        return Err(Error::new(crate::error::ErrorKind::Unsupported(
            "sparse accessor".into(),
        ))
        .with_element(at));
    }
    if !want.contains(&(a.data_type(), a.dimensions())) {
        return Err(Error::malformed(
            FMT,
            format!("accessor has type {:?} {:?}", a.dimensions(), a.data_type()),
        )
        .with_element(at));
    }
    let Some(view) = a.view() else {
        return Err(Error::malformed(FMT, "accessor has no buffer view").with_element(at));
    };
    let buf_len = buffers.get(view.buffer().index()).map_or(0, |b| b.len());
    let view_end = view.offset().checked_add(view.length());
    if view_end.is_none_or(|e| e > buf_len) {
        return Err(
            Error::truncated(FMT, "buffer view past the end of its buffer").with_element(at),
        );
    }
    let elem = a.size();
    if a.count() == 0 {
        return Err(Error::malformed(FMT, "accessor with count 0").with_element(at));
    }
    if view.stride().is_some_and(|s| s < elem) {
        return Err(
            Error::malformed(FMT, format!("byteStride below the element size {elem}"))
                .with_element(at),
        );
    }
    let stride = view.stride().unwrap_or(elem);
    if a.count() > 0 {
        let need = (a.count() - 1)
            .checked_mul(stride)
            .and_then(|x| x.checked_add(elem))
            .and_then(|x| x.checked_add(a.offset()));
        if need.is_none_or(|n| n > view.length()) {
            return Err(
                Error::truncated(FMT, "accessor past the end of its buffer view").with_element(at),
            );
        }
    }
    Ok(())
}

/// Raw glTF contents. `base` is the directory for relative buffer files.
pub fn parse(bytes: &[u8], base: Option<&Path>) -> Result<(Vec<Vec3>, Vec<[i64; 3]>)> {
    // gltf 1.4 subtracts 12 from the GLB length field without checking it.
    if bytes.starts_with(b"glTF") {
        let len = bytes
            .get(8..12)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
        if len.is_none_or(|l| l < 12 || l > bytes.len()) {
            return Err(Error::truncated(
                FMT,
                "GLB length field does not match the file",
            ));
        }
    }
    let g = gltf::Gltf::from_slice_without_validation(bytes)
        .map_err(|e| Error::malformed(FMT, e.to_string()))?;
    let gltf::Gltf { document, blob } = g;
    // gltf-json 1.4's validation indexes the POSITION accessor before checking that it
    // exists (a panic on hostile files), so check that reference first.
    let root = document.into_json();
    for (mi, m) in root.meshes.iter().enumerate() {
        for p in &m.primitives {
            let pos = p.attributes.get(&gltf::json::validation::Checked::Valid(
                gltf::json::mesh::Semantic::Positions,
            ));
            if let Some(i) = pos {
                if i.value() >= root.accessors.len() {
                    return Err(Error::malformed(
                        FMT,
                        format!(
                            "mesh {mi}: POSITION refers to missing accessor {}",
                            i.value()
                        ),
                    ));
                }
            }
        }
    }
    let document =
        gltf::Document::from_json(root).map_err(|e| Error::malformed(FMT, format!("{e:?}")))?;
    let buffers = load_buffers(&document, blob, base)?;
    let scene = document
        .default_scene()
        .or_else(|| document.scenes().next())
        .ok_or_else(|| Error::malformed(FMT, "no scene"))?;
    // The meshes of the scene under their world transforms, in depth-first order.
    let mut instances: Vec<(gltf::Mesh, Mat4)> = Vec::new();
    let mut visited = vec![false; document.nodes().len()];
    let mut stack: Vec<(gltf::Node, Mat4, usize)> =
        scene.nodes().map(|n| (n, Mat4::IDENTITY, 0)).collect();
    stack.reverse();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > MAX_DEPTH {
            return Err(Error::malformed(
                FMT,
                "node hierarchy deeper than 64 (a cycle?)",
            ));
        }
        // glTF nodes form a forest: a node reached twice is a malformed file.
        if std::mem::replace(&mut visited[node.index()], true) {
            return Err(Error::malformed(
                FMT,
                format!("node {} has more than one parent", node.index()),
            ));
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            instances.push((mesh, world));
        }
        for child in node.children() {
            stack.push((child, world, depth + 1));
        }
    }
    // Instancing (several nodes on one mesh, one primitive listed many times) may repeat
    // data, but the expanded mesh must stay within a bound of the input's size; it is
    // counted before anything is allocated.
    // A file several buffers name is held, and counted, once.
    let mut held: Vec<(*const u8, usize)> = buffers.iter().map(|b| (b.as_ptr(), b.len())).collect();
    held.sort_unstable();
    held.dedup();
    let input_bytes = bytes.len() as u64 + held.iter().map(|&(_, n)| n as u64).sum::<u64>();
    // Every accessor is checked against its buffer first, so that the counts summed here
    // are of data the input holds.
    let (mut vertex_total, mut index_total) = (0u64, 0u64);
    for (mesh, _) in &instances {
        for prim in mesh.primitives() {
            let v = match prim.get(&gltf::Semantic::Positions) {
                Some(a) => {
                    check_accessor(&a, &buffers, &[(DataType::F32, Dimensions::Vec3)])?;
                    a.count() as u64
                }
                None => 0,
            };
            let i = match prim.indices() {
                Some(a) => {
                    check_accessor(&a, &buffers, &INDEX_TYPES)?;
                    a.count() as u64
                }
                None => v,
            };
            vertex_total = vertex_total.saturating_add(v);
            index_total = index_total.saturating_add(i);
        }
    }
    let expanded = vertex_total
        .saturating_mul(12)
        .saturating_add(index_total.saturating_mul(8));
    let allowed = EXPANSION_LIMIT * input_bytes + (1 << 20);
    if expanded > allowed {
        return Err(Error::malformed(
            FMT,
            format!(
                "the scene expands {input_bytes} bytes into {vertex_total} vertices and {} \
                 triangles ({expanded} bytes), more than {EXPANSION_LIMIT} times the input",
                index_total / 3
            ),
        ));
    }
    let mut positions = Vec::with_capacity(vertex_total as usize);
    let mut faces = Vec::with_capacity((index_total / 3) as usize);
    for (mesh, world) in &instances {
        let world = *world;
        for prim in mesh.primitives() {
            if prim.mode() != Mode::Triangles {
                return Err(Error::new(crate::error::ErrorKind::Unsupported(format!(
                    "primitive mode {:?}",
                    prim.mode()
                ))));
            }
            if prim.get(&gltf::Semantic::Positions).is_none() {
                return Err(Error::malformed(FMT, "primitive without POSITION"));
            }
            // Its accessors were checked when the scene was counted.
            let reader = prim.reader(|b| buffers.get(b.index()).map(|v| &v[..]));
            let base_index = positions.len() as i64;
            let Some(iter) = reader.read_positions() else {
                return Err(Error::malformed(FMT, "unreadable POSITION"));
            };
            let count_before = positions.len();
            positions.extend(iter.map(|p| world.transform_point3(Vec3::from(p))));
            let n = (positions.len() - count_before) as i64;
            let idx: Vec<i64> = match reader.read_indices() {
                Some(ix) => ix.into_u32().map(|i| i as i64).collect(),
                None => (0..n).collect(),
            };
            if !idx.len().is_multiple_of(3) {
                return Err(Error::malformed(FMT, "index count is not a multiple of 3"));
            }
            for c in idx.chunks_exact(3) {
                // Indices out of the primitive's range are caught by TriMesh::from_raw
                // only if they leave the whole mesh, so check per primitive here.
                if let Some(&bad) = c.iter().find(|&&i| i >= n) {
                    return Err(Error::new(crate::error::ErrorKind::IndexOutOfRange {
                        index: bad,
                        vertices: n as usize,
                    })
                    .with_element(Element::Face(faces.len())));
                }
                faces.push([base_index + c[0], base_index + c[1], base_index + c[2]]);
            }
        }
    }
    Ok((positions, faces))
}

/// A GLB file with one mesh of one triangle primitive: `POSITION`, `NORMAL` when `normals`
/// has one per vertex, and 32-bit indices. Coordinates are written as given (the caller
/// converts to glTF's y-up).
pub fn write_glb(mesh: &crate::mesh::TriMesh, normals: &[Vec3]) -> Vec<u8> {
    let with_normals = !normals.is_empty() && normals.len() == mesh.positions.len();
    let mut bin = Vec::with_capacity(mesh.positions.len() * 24 + mesh.triangles.len() * 12);
    for p in &mesh.positions {
        for c in p.to_array() {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let pos_len = bin.len();
    if with_normals {
        for n in normals {
            for c in n.to_array() {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    let nrm_len = bin.len() - pos_len;
    for t in &mesh.triangles {
        for &i in t {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    let idx_len = bin.len() - pos_len - nrm_len;
    let bb = mesh.bounding_box();
    let v = mesh.positions.len();
    let position = format!(
        r#"{{"bufferView":0,"componentType":5126,"count":{v},"type":"VEC3","min":[{},{},{}],"max":[{},{},{}]}}"#,
        bb.min.x, bb.min.y, bb.min.z, bb.max.x, bb.max.y, bb.max.z
    );
    let (attributes, views, accessors) = if with_normals {
        (
            r#"{"POSITION":0,"NORMAL":1},"indices":2"#.to_string(),
            format!(
                r#"{{"buffer":0,"byteOffset":0,"byteLength":{pos_len},"target":34962}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{nrm_len},"target":34962}},{{"buffer":0,"byteOffset":{},"byteLength":{idx_len},"target":34963}}"#,
                pos_len + nrm_len
            ),
            format!(
                r#"{position},{{"bufferView":1,"componentType":5126,"count":{v},"type":"VEC3"}},{{"bufferView":2,"componentType":5125,"count":{},"type":"SCALAR"}}"#,
                mesh.triangles.len() * 3
            ),
        )
    } else {
        (
            r#"{"POSITION":0},"indices":1"#.to_string(),
            format!(
                r#"{{"buffer":0,"byteOffset":0,"byteLength":{pos_len},"target":34962}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{idx_len},"target":34963}}"#
            ),
            format!(
                r#"{position},{{"bufferView":1,"componentType":5125,"count":{},"type":"SCALAR"}}"#,
                mesh.triangles.len() * 3
            ),
        )
    };
    let json = format!(
        r#"{{"asset":{{"version":"2.0","generator":"stf"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],"meshes":[{{"primitives":[{{"attributes":{attributes},"mode":4}}]}}],"buffers":[{{"byteLength":{}}}],"bufferViews":[{views}],"accessors":[{accessors}]}}"#,
        bin.len()
    );
    glb_container(json.into_bytes(), bin)
}

/// The GLB container of a JSON document and its binary chunk, each padded to 4 bytes
/// (spaces and zeros, as the specification asks).
fn glb_container(mut json: Vec<u8>, mut bin: Vec<u8>) -> Vec<u8> {
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::TriMesh;
    use crate::synth::icosphere;

    #[test]
    fn glb_round_trip() {
        let m = icosphere(1.0, 2);
        let (p, f) = parse(&write_glb(&m, &[]), None).unwrap();
        let (r, _) = TriMesh::from_raw(p, f).unwrap();
        assert_eq!(r, m);
    }

    #[test]
    fn node_transforms_and_data_uri() {
        // One triangle in a data URI, instanced twice: translated and scaled.
        let mut bin = Vec::new();
        for c in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
            bin.extend_from_slice(&c.to_le_bytes());
        }
        for i in [0u16, 1, 2] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        bin.extend_from_slice(&[0, 0]);
        let uri = base64::engine::general_purpose::STANDARD.encode(&bin);
        let json = format!(
            r#"{{"asset":{{"version":"2.0"}},"scenes":[{{"nodes":[0,1]}}],"nodes":[{{"mesh":0,"translation":[0,0,5]}},{{"mesh":0,"scale":[2,2,2],"children":[2]}},{{"mesh":0,"translation":[1,0,0]}}],"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],"buffers":[{{"byteLength":{},"uri":"data:application/octet-stream;base64,{uri}"}}],"bufferViews":[{{"buffer":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":6}}],"accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},{{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}}]}}"#,
            bin.len()
        );
        let (p, f) = parse(json.as_bytes(), None).unwrap();
        assert_eq!(f.len(), 3);
        assert_eq!(p[0], Vec3::new(0.0, 0.0, 5.0));
        assert_eq!(p[4], Vec3::new(2.0, 0.0, 0.0));
        // Child of the scaled node: scale(2) * translate(1, 0, 0) maps (1,0,0) to (4,0,0).
        assert_eq!(p[7], Vec3::new(4.0, 0.0, 0.0));
        // A node with two parents (glTF requires a forest) is refused: sharing would let a
        // small file expand exponentially.
        let shared = json.replace(r#""nodes":[0,1]}"#, r#""nodes":[0,1,2]}"#);
        let e = parse(shared.as_bytes(), None).unwrap_err();
        assert!(e.to_string().contains("more than one parent"), "{e}");
        // A stride shorter than the element is refused.
        let strided = json.replace(r#""byteLength":36}"#, r#""byteLength":36,"byteStride":4}"#);
        assert!(parse(strided.as_bytes(), None).is_err());
        // A count past the end of the view is refused, naming the accessor.
        let bad = json.replace(r#""count":3,"type":"VEC3""#, r#""count":4,"type":"VEC3""#);
        let e = parse(bad.as_bytes(), None).unwrap_err();
        assert_eq!(e.element, Some(Element::Accessor(0)), "{e}");
    }

    /// A one-triangle glTF whose buffer is the file `uri` (36 bytes of positions, 6 of
    /// indices).
    fn triangle_gltf(uri: &str) -> (String, Vec<u8>) {
        let mut bin = Vec::new();
        for c in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
            bin.extend_from_slice(&c.to_le_bytes());
        }
        for i in [0u16, 1, 2] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        let json = format!(
            r#"{{"asset":{{"version":"2.0"}},"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],"buffers":[{{"byteLength":42,"uri":"{uri}"}}],"bufferViews":[{{"buffer":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":6}}],"accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},{{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}}]}}"#
        );
        (json, bin)
    }

    #[test]
    fn buffer_uris_are_decoded_and_confined_to_the_directory() {
        let d = std::env::temp_dir().join(format!("stf-gltf-uri-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let inner = d.join("scene");
        std::fs::create_dir_all(&inner).unwrap();
        let (json, bin) = triangle_gltf("my%20mesh.bin");
        std::fs::write(inner.join("my mesh.bin"), &bin).unwrap();
        let (p, f) = parse(json.as_bytes(), Some(&inner)).unwrap();
        assert_eq!((p.len(), f.len()), (3, 1));
        // Malformed escapes, absolute paths, `..` and schemes are refused.
        for uri in [
            "my%2",
            "my%zzmesh.bin",
            "/etc/passwd",
            "../scene/my%20mesh.bin",
            "file:///etc/passwd",
            "%2e%2e/x.bin",
        ] {
            let (json, _) = triangle_gltf(uri);
            assert!(parse(json.as_bytes(), Some(&inner)).is_err(), "{uri}");
        }
        #[cfg(unix)]
        {
            // A link to a file outside, a linked directory, and a link to a device.
            std::fs::write(d.join("outside.bin"), &bin).unwrap();
            std::os::unix::fs::symlink(d.join("outside.bin"), inner.join("link.bin")).unwrap();
            std::os::unix::fs::symlink(&d, inner.join("up")).unwrap();
            std::os::unix::fs::symlink("/dev/zero", inner.join("zero.bin")).unwrap();
            for uri in ["link.bin", "up/outside.bin"] {
                let (json, _) = triangle_gltf(uri);
                let e = parse(json.as_bytes(), Some(&inner)).unwrap_err();
                assert!(e.to_string().contains("outside"), "{uri}: {e}");
            }
            let (json, _) = triangle_gltf("zero.bin");
            assert!(parse(json.as_bytes(), Some(&inner)).is_err());
            // A link that stays inside the directory is fine.
            std::os::unix::fs::symlink(inner.join("my mesh.bin"), inner.join("alias.bin")).unwrap();
            let (json, _) = triangle_gltf("alias.bin");
            assert!(parse(json.as_bytes(), Some(&inner)).is_ok());
        }
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn instancing_is_bounded_before_anything_is_allocated() {
        // One 162-vertex primitive listed 90,000 times in one mesh: 5 MB of JSON that would
        // expand to 14.6M vertices.
        let m = icosphere(1.0, 2);
        assert_eq!(m.vertex_count(), 162);
        let glb = write_glb(&m, &[]);
        let json_len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
        let json = std::str::from_utf8(&glb[20..20 + json_len]).unwrap();
        let prim = r#"{"attributes":{"POSITION":0},"indices":1,"mode":4}"#;
        let many = vec![prim; 90_000].join(",");
        let json = json.replace(prim, &many);
        let bin = &glb[20 + json_len + 8..];
        let out = glb_container(json.into_bytes(), bin.to_vec());
        assert!(out.len() > 4_000_000);
        let e = parse(&out, None).unwrap_err();
        assert!(e.to_string().contains("14580000 vertices"), "{e}");
        // Sixteen instances of a mesh through distinct nodes stay within the bound.
        let nodes = vec![r#"{"mesh":0}"#; 16].join(",");
        let json = std::str::from_utf8(&glb[20..20 + json_len])
            .unwrap()
            .replace(r#""nodes":[{"mesh":0}]"#, &format!(r#""nodes":[{nodes}]"#))
            .replace(
                r#""scenes":[{"nodes":[0]}]"#,
                &format!(
                    r#""scenes":[{{"nodes":[{}]}}]"#,
                    (0..16).map(|i| i.to_string()).collect::<Vec<_>>().join(",")
                ),
            );
        let uri = base64::engine::general_purpose::STANDARD.encode(bin);
        let json = json.replace(
            r#""buffers":[{"byteLength""#,
            &format!(
                r#""buffers":[{{"uri":"data:application/octet-stream;base64,{uri}","byteLength""#
            ),
        );
        let (p, _) = parse(json.as_bytes(), None).unwrap();
        assert_eq!(p.len(), 16 * 162);
    }

    #[test]
    fn a_huge_node_matrix_gives_a_coordinate_error() {
        let (json, bin) = triangle_gltf("x");
        let uri = base64::engine::general_purpose::STANDARD.encode(&bin);
        let json = json
            .replace(
                r#""uri":"x""#,
                &format!(r#""uri":"data:application/octet-stream;base64,{uri}""#),
            )
            .replace(r#"{"mesh":0}"#, r#"{"mesh":0,"scale":[1e30,1e30,1e30]}"#);
        let (p, f) = parse(json.as_bytes(), None).unwrap();
        let e = TriMesh::from_raw(p, f).unwrap_err();
        assert!(
            matches!(e.kind, crate::error::ErrorKind::CoordinateRange { .. }),
            "{e}"
        );
    }

    #[test]
    fn hostile_glb_is_an_error() {
        let m = icosphere(1.0, 1);
        let glb = write_glb(&m, &[]);
        for len in [0, 11, 20, 100, glb.len() - 50] {
            assert!(parse(&glb[..len], None).is_err(), "prefix {len}");
        }
        // Flip every byte of the JSON chunk one at a time: never a panic.
        for i in 12..glb.len().min(400) {
            let mut b = glb.clone();
            b[i] ^= 0x5a;
            let _ = parse(&b, None);
        }
    }

    /// A file named by many buffers counts once in the bound on instanced expansion: 400
    /// buffers naming one 12 KB file do not let 3000 instances of its mesh (60 MB) in.
    #[test]
    fn a_file_named_by_many_buffers_counts_once_in_the_expansion_bound() {
        let d = crate::scratch::scratch_dir("gltf-shared-buffer");
        let n = 999;
        let mut bin = Vec::new();
        for k in 0..n {
            for c in [k as f32, 0.0, (k % 3) as f32] {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
        std::fs::write(d.join("a.bin"), &bin).unwrap();
        let buffers = vec![format!(r#"{{"byteLength":{},"uri":"a.bin"}}"#, bin.len()); 400];
        let nodes = vec![r#"{"mesh":0}"#; 3000];
        let roots: Vec<String> = (0..3000).map(|k| k.to_string()).collect();
        let json = format!(
            r#"{{"asset":{{"version":"2.0"}},"scenes":[{{"nodes":[{}]}}],"nodes":[{}],"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],"buffers":[{}],"bufferViews":[{{"buffer":0,"byteLength":{}}}],"accessors":[{{"bufferView":0,"componentType":5126,"count":{n},"type":"VEC3","min":[0,0,0],"max":[{},0,2]}}]}}"#,
            roots.join(","),
            nodes.join(","),
            buffers.join(","),
            bin.len(),
            n - 1
        );
        let e = parse(json.as_bytes(), Some(&d)).unwrap_err();
        assert!(e.to_string().contains("expands"), "{e}");
        // One instance is read.
        let one = json.replacen(&format!("[{}]", roots.join(",")), "[0]", 1);
        let (p, f) = parse(one.as_bytes(), Some(&d)).unwrap();
        assert_eq!((p.len(), f.len()), (n, n / 3));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
