//! Wavefront OBJ reader (tobj), merging all objects and groups into one mesh, and writer.
//!
//! Objects and groups only name parts of one vertex list, so they are merged by index:
//! a vertex shared by two groups stays one vertex.
//!
//! Only positions and faces are read (texture coordinates, normals and materials are
//! ignored). Polygons are triangulated by tobj. tobj renumbers vertices in order of first use by a
//! face and drops unused ones, so vertex indices can differ from the file's; faces keep
//! their order. tobj reports an out-of-range face index without saying
//! where; the reader then scans the text for the first such `f` line and names it.

use std::io::BufReader;

use glam::Vec3;

use crate::error::{Element, Error, ErrorKind, Result};
use crate::mesh::TriMesh;

const FMT: &str = "OBJ";

/// Parses OBJ text (read as UTF-8, invalid bytes replaced) into positions and triangles.
///
/// All objects and groups form one mesh; polygons are triangulated. Face indices are
/// 0-based into the returned positions, which are renumbered by tobj in order of first use
/// (unused vertices dropped); they are returned unchecked, for [`TriMesh::from_raw`] to
/// validate. A face naming a vertex not defined before it is an
/// [`ErrorKind::IndexOutOfRange`] at its 1-based [`Element::Line`] (or, when that line
/// cannot be found, [`ErrorKind::Malformed`], as is any other error tobj reports).
/// Positions are in the file's units and axes.
pub fn parse(bytes: &[u8]) -> Result<(Vec<Vec3>, Vec<[i64; 3]>)> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // Only positions are used: keep `v` lines and the position index of each face corner, so
    // that texture and normal indices (whose arithmetic overflows inside tobj on hostile
    // files) never reach tobj. `o` and `g` lines are dropped: tobj splits models apart and
    // duplicates the positions they share, which would cut one closed surface written as
    // two groups into open pieces. One output line per input line.
    let text = String::from_utf8_lossy(bytes);
    let mut clean = String::with_capacity(text.len());
    for line in text.lines() {
        let t = line.trim_start();
        let mut w = t.split_whitespace();
        match w.next() {
            Some("v") => clean.push_str(t),
            Some("f") => {
                clean.push('f');
                for tok in w {
                    clean.push(' ');
                    clean.push_str(tok.split('/').next().unwrap_or(""));
                }
            }
            _ => {}
        }
        clean.push('\n');
    }
    let mut reader = BufReader::new(clean.as_bytes());
    let (models, _) =
        match tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed)) {
            Ok(r) => r,
            Err(tobj::LoadError::FaceVertexOutOfBounds) => return Err(locate_bad_index(bytes)),
            Err(e) => return Err(Error::malformed(FMT, e.to_string())),
        };
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    for m in &models {
        let base = positions.len() as i64;
        let p = &m.mesh.positions;
        positions.extend(p.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])));
        faces.extend(
            m.mesh
                .indices
                .chunks_exact(3)
                .map(|c| [base + c[0] as i64, base + c[1] as i64, base + c[2] as i64]),
        );
    }
    Ok((positions, faces))
}

/// Finds the first face line with a vertex index outside the vertices read so far.
fn locate_bad_index(bytes: &[u8]) -> Error {
    let text = String::from_utf8_lossy(bytes);
    let mut vertices: i64 = 0;
    for (ln, line) in text.lines().enumerate() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => vertices += 1,
            Some("f") => {
                for tok in w {
                    let Some(Ok(i)) = tok.split('/').next().map(str::parse::<i64>) else {
                        continue;
                    };
                    let abs = if i < 0 { vertices + i } else { i - 1 };
                    if abs < 0 || abs >= vertices {
                        return Error::new(ErrorKind::IndexOutOfRange {
                            index: i,
                            vertices: vertices as usize,
                        })
                        .with_element(Element::Line(ln + 1));
                    }
                }
            }
            _ => {}
        }
    }
    Error::malformed(FMT, "face vertex index out of range")
}

/// OBJ text: `v` lines, `vn` lines when `normals` has one per vertex (faces then name
/// them, `f a//a b//b c//c`, and Blender shades smooth), and triangle faces.
pub fn write(mesh: &TriMesh, normals: &[Vec3]) -> Vec<u8> {
    use std::fmt::Write;
    let with_normals = !normals.is_empty() && normals.len() == mesh.positions.len();
    let mut s = String::with_capacity(mesh.positions.len() * 60 + mesh.triangles.len() * 30);
    s.push_str("# written by stf\n");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    if with_normals {
        for n in normals {
            let _ = writeln!(s, "vn {} {} {}", n.x, n.y, n.z);
        }
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        let _ = if with_normals {
            writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}")
        } else {
            writeln!(s, "f {a} {b} {c}")
        };
    }
    s.into_bytes()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::synth::icosphere;

    /// Each face as its three corner positions: equal for meshes equal up to renumbering.
    pub(crate) fn face_corners(m: &TriMesh) -> Vec<[glam::Vec3; 3]> {
        (0..m.triangle_count()).map(|t| m.corners(t)).collect()
    }

    #[test]
    fn round_trip() {
        let m = icosphere(2.0, 1);
        let (p, f) = parse(&write(&m, &[])).unwrap();
        let (r, _) = TriMesh::from_raw(p, f).unwrap();
        assert_eq!(r.vertex_count(), m.vertex_count());
        assert_eq!(face_corners(&r), face_corners(&m));
    }

    #[test]
    fn quads_groups_and_negative_indices() {
        let src = b"o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\no b\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf -3 -2 -1\n";
        let (p, f) = parse(src).unwrap();
        assert_eq!(p.len(), 7);
        assert_eq!(f.len(), 3);
        let (m, _) = TriMesh::from_raw(p, f).unwrap();
        assert_eq!(m.triangles[2], [4, 5, 6]);
    }

    #[test]
    fn groups_sharing_vertices_stay_one_closed_surface() {
        let m = icosphere(1.0, 2);
        let text = String::from_utf8(write(&m, &[])).unwrap();
        // The same faces split into two groups after the vertex list.
        let mut split = String::new();
        let half = m.triangle_count() / 2;
        let mut face = 0;
        for line in text.lines() {
            if line.starts_with("f ") {
                if face == 0 {
                    split.push_str("g first\n");
                }
                if face == half {
                    split.push_str("o second\ng second\n");
                }
                face += 1;
            }
            split.push_str(line);
            split.push('\n');
        }
        let (p, f) = parse(split.as_bytes()).unwrap();
        let (r, _) = TriMesh::from_raw(p, f).unwrap();
        assert_eq!(r.vertex_count(), m.vertex_count());
        let comps = crate::segment::frame_features(
            &r,
            &crate::detect::FrameGeometry::build(&r),
            &crate::detect::Region::full(r.vertex_count()),
            0,
        );
        assert_eq!(comps.len(), 1);
        assert!(comps[0].closed);
    }

    #[test]
    fn texture_and_normal_indices_are_ignored() {
        let src =
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\nf 1/1/7000000000000000000 2//1 3/1\n";
        let (p, f) = parse(src).unwrap();
        assert_eq!((p.len(), f.len()), (3, 1));
    }

    #[test]
    fn out_of_range_index_names_the_line() {
        let src = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n";
        let e = parse(src).unwrap_err();
        assert!(
            matches!(
                e.kind,
                ErrorKind::IndexOutOfRange {
                    index: 9,
                    vertices: 3
                }
            ),
            "{e}"
        );
        assert_eq!(e.element, Some(Element::Line(5)));
    }

    #[test]
    fn nan_and_garbage() {
        let (p, f) = parse(b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        let e = TriMesh::from_raw(p, f).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::NonFinite));
        assert!(
            parse(b"v a b c\nf 1 2 3\n").is_err() || {
                let (p, f) = parse(b"v a b c\nf 1 2 3\n").unwrap();
                TriMesh::from_raw(p, f).is_err()
            }
        );
        let (p, f) = parse(b"").unwrap();
        assert!(TriMesh::from_raw(p, f).is_err());
    }
}
