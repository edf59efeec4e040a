//! Indexed triangle meshes and their basic measures.
//!
//! A [`TriMesh`] is plain data: `glam::Vec3` positions and `[u32; 3]` triangles. Meshes from
//! simulators are imperfect, so [`TriMesh::from_raw`] checks what would make later stages
//! wrong (non-finite coordinates, indices out of range, no triangles) and repairs what can be
//! repaired without changing the surface (faces that repeat a vertex are dropped and counted
//! in [`Repairs`]). Zero-area triangles and non-manifold edges are kept: every stage gives
//! them zero weight or treats them as documented in its own module.

pub mod adjacency;
pub mod attributes;
pub mod measures;
pub mod order;
pub mod refine;
pub mod subdivide;
pub mod weld;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::error::{Element, Error, ErrorKind, Result};

pub use adjacency::{VertexAdjacency, VertexTriangles};

/// An indexed triangle mesh.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TriMesh {
    /// Vertex positions: z up, in the input's length unit (ARCHITECTURE.md D16).
    pub positions: Vec<Vec3>,
    /// Indices into `positions` of each triangle's corners; counter-clockwise seen from
    /// outside is outward (a closed surface so wound has positive volume).
    pub triangles: Vec<[u32; 3]>,
}

/// What [`TriMesh::from_raw`] repaired.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Repairs {
    /// Faces that used one vertex twice (a segment or a point), dropped.
    pub dropped_repeated_index_faces: usize,
    /// Vertices merged by welding (see [`weld::weld`]).
    pub welded_vertices: usize,
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    /// The least x, y and z (+∞ when empty).
    pub min: Vec3,
    /// The greatest x, y and z (−∞ when empty).
    pub max: Vec3,
}

impl Aabb {
    /// The box of no points: `min` +∞ and `max` −∞, so that including a point gives it.
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// The box of `points` ([`Aabb::EMPTY`] for none).
    pub fn from_points(points: &[Vec3]) -> Self {
        points.iter().fold(Self::EMPTY, |b, &p| b.including(p))
    }

    /// The box grown to contain `p`.
    pub fn including(self, p: Vec3) -> Self {
        Self {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// The smallest box containing both.
    pub fn union(self, o: Aabb) -> Self {
        Self {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// The box grown by `by` on every side.
    pub fn grown(self, by: f32) -> Self {
        Self {
            min: self.min - Vec3::splat(by),
            max: self.max + Vec3::splat(by),
        }
    }

    /// Whether the two boxes share a point (closed boxes: touching counts).
    pub fn overlaps(&self, o: &Aabb) -> bool {
        !(self.min.cmpgt(o.max).any() || self.max.cmplt(o.min).any())
    }

    /// Whether the box contains no point.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x
    }

    /// The paper's characteristic length L: the length of the box diagonal (0 when empty).
    pub fn diagonal(&self) -> f32 {
        if self.is_empty() {
            0.0
        } else {
            (self.max - self.min).length()
        }
    }
}

/// The largest coordinate magnitude accepted. Areas grow with its square and volumes with
/// its cube, and both are summed in f32 and f64: 1e9 keeps a cube (1e27) and sums of
/// millions of them far from f32's 3.4e38, and is a million kilometres in metres.
pub const COORDINATE_LIMIT: f32 = 1e9;

/// Whether any index of `triangles` is `n` or more: one fold over them all without an
/// early exit (which vectorises), the faces looked at only where one is.
fn any_index_from(triangles: &[[u32; 3]], n: usize) -> bool {
    match u32::try_from(n) {
        Ok(n) => !triangles.is_empty() && crate::scan::largest(triangles.as_flattened()) >= n,
        Err(_) => false,
    }
}

/// The first vertex whose coordinates are not finite or exceed [`COORDINATE_LIMIT`].
fn check_coordinates(positions: &[Vec3]) -> Result<()> {
    // The bits of |x| order like |x|, with infinities and NaNs above every finite value:
    // one maximum without an early exit (which vectorises) says whether any is out of
    // range, and only then is the first one looked for.
    let largest = crate::scan::largest_magnitude_bits(positions);
    if largest <= COORDINATE_LIMIT.to_bits() {
        return Ok(());
    }
    for (i, p) in positions.iter().enumerate() {
        if !p.is_finite() {
            return Err(Error::new(ErrorKind::NonFinite).with_element(Element::Vertex(i)));
        }
        let m = p.abs().max_element();
        if m > COORDINATE_LIMIT {
            return Err(Error::new(ErrorKind::CoordinateRange {
                value: m,
                limit: COORDINATE_LIMIT,
            })
            .with_element(Element::Vertex(i)));
        }
    }
    Ok(())
}

/// Positions from a file: some, all finite and within [`COORDINATE_LIMIT`].
fn check_positions(positions: &[Vec3]) -> Result<()> {
    if positions.is_empty() {
        return Err(Error::new(ErrorKind::Empty("no vertices")));
    }
    check_coordinates(positions)
}

/// Index `index` of face `face` is not one of the `vertices` vertices.
fn index_out_of_range(index: i64, vertices: usize, face: usize) -> Error {
    Error::new(ErrorKind::IndexOutOfRange { index, vertices }).with_element(Element::Face(face))
}

/// Indices and CSR offsets are u32: a mesh must fit them.
fn check_sizes(vertices: usize, triangles: usize) -> Result<()> {
    if vertices >= u32::MAX as usize || triangles.saturating_mul(6) >= u32::MAX as usize {
        return Err(Error::new(ErrorKind::Unsupported(format!(
            "a mesh of {vertices} vertices and {triangles} triangles exceeds the 32-bit index range"
        ))));
    }
    Ok(())
}

impl TriMesh {
    /// Builds a mesh from raw, untrusted arrays.
    ///
    /// Errors (naming the element): a non-finite coordinate or one beyond
    /// [`COORDINATE_LIMIT`], a face index out of range, no vertices or no triangles. Repairs: faces that repeat an index are dropped.
    pub fn from_raw(positions: Vec<Vec3>, raw_faces: Vec<[i64; 3]>) -> Result<(Self, Repairs)> {
        check_positions(&positions)?;
        let n = positions.len();
        let mut faces = Vec::with_capacity(raw_faces.len());
        for (fi, f) in raw_faces.iter().enumerate() {
            if let Some(&v) = f.iter().find(|&&v| v < 0 || v as u64 >= n as u64) {
                return Err(index_out_of_range(v, n, fi));
            }
            faces.push(f.map(|v| v as u32));
        }
        Self::from_checked(positions, faces)
    }

    /// [`TriMesh::from_raw`] for faces of 32-bit indices as a file stores them (read as
    /// `i32` when `signed`), checked and filtered in place: no second array of faces is
    /// made, which at a million vertices is 65 MB of `i64` and 32 MB more. Same errors,
    /// repairs and result as `from_raw` of the same indices widened.
    pub fn from_raw_u32(
        positions: Vec<Vec3>,
        faces: Vec<[u32; 3]>,
        signed: bool,
    ) -> Result<(Self, Repairs)> {
        check_positions(&positions)?;
        let n = positions.len();
        let wide = |v: u32| {
            if signed {
                i64::from(v as i32)
            } else {
                i64::from(v)
            }
        };
        // Whether any index is out first, as `validate` does: with n ≤ 2³¹, none is out of
        // range nor negative read as `i32` (a negative one is 2³¹ or more as `u32`).
        if n as u64 > 1 << 31 || any_index_from(&faces, n) {
            for (fi, f) in faces.iter().enumerate() {
                if let Some(&v) = f
                    .iter()
                    .find(|&&v| wide(v) < 0 || wide(v) as u64 >= n as u64)
                {
                    return Err(index_out_of_range(wide(v), n, fi));
                }
            }
        }
        Self::from_checked(positions, faces)
    }

    /// The mesh of checked positions and in-range faces: faces that repeat an index are
    /// dropped (the repair), then none left or too many is an error.
    fn from_checked(positions: Vec<Vec3>, mut triangles: Vec<[u32; 3]>) -> Result<(Self, Repairs)> {
        let before = triangles.len();
        let distinct = |t: &[u32; 3]| t[0] != t[1] && t[1] != t[2] && t[0] != t[2];
        // Looked for first: `retain` moves every face even where none is dropped.
        if crate::scan::any_repeated_vertex(&triangles) {
            triangles.retain(distinct);
        }
        let repairs = Repairs {
            dropped_repeated_index_faces: before - triangles.len(),
            ..Repairs::default()
        };
        if triangles.is_empty() {
            return Err(Error::new(ErrorKind::Empty("no triangles")));
        }
        check_sizes(positions.len(), triangles.len())?;
        Ok((
            Self {
                positions,
                triangles,
            },
            repairs,
        ))
    }

    /// Checks what [`TriMesh::from_raw`] guarantees, for meshes built by hand (the fields
    /// are public): finite coordinates and triangle indices in range.
    pub fn validate(&self) -> Result<()> {
        check_sizes(self.positions.len(), self.triangles.len())?;
        check_coordinates(&self.positions)?;
        let n = self.positions.len();
        // As for the coordinates: whether any index is out first, the face only then.
        if !any_index_from(&self.triangles, n) {
            return Ok(());
        }
        for (fi, t) in self.triangles.iter().enumerate() {
            if let Some(&v) = t.iter().find(|&&v| v as usize >= n) {
                return Err(index_out_of_range(v as i64, n, fi));
            }
        }
        Ok(())
    }

    /// The number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// The number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// The box of the vertex positions (of every vertex, used or not).
    pub fn bounding_box(&self) -> Aabb {
        Aabb::from_points(&self.positions)
    }

    /// The corners of triangle `t`.
    #[inline]
    pub fn corners(&self, t: usize) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Appends another mesh (its indices shifted).
    pub fn append(&mut self, other: &TriMesh) {
        let off = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + off, t[1] + off, t[2] + off]),
        );
    }

    /// Reverses the winding of every triangle.
    pub fn flip_winding(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Vec<Vec3> {
        vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y]
    }

    #[test]
    fn index_out_of_range_names_the_face() {
        let e = TriMesh::from_raw(quad(), vec![[0, 1, 2], [0, 2, 4]]).unwrap_err();
        assert!(matches!(
            e.kind,
            ErrorKind::IndexOutOfRange { index: 4, .. }
        ));
        assert_eq!(e.element, Some(Element::Face(1)));
        let e = TriMesh::from_raw(quad(), vec![[0, -1, 2]]).unwrap_err();
        assert!(matches!(
            e.kind,
            ErrorKind::IndexOutOfRange { index: -1, .. }
        ));
    }

    #[test]
    fn nan_names_the_vertex() {
        let mut p = quad();
        p[2].y = f32::NAN;
        let e = TriMesh::from_raw(p, vec![[0, 1, 2]]).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::NonFinite));
        assert_eq!(e.element, Some(Element::Vertex(2)));
    }

    #[test]
    fn huge_finite_coordinates_name_the_vertex() {
        let mut p = quad();
        p[1].x = 3.0e37;
        let e = TriMesh::from_raw(p, vec![[0, 1, 2]]).unwrap_err();
        assert!(matches!(e.kind, ErrorKind::CoordinateRange { .. }), "{e}");
        assert_eq!(e.element, Some(Element::Vertex(1)));
        let mut p = quad();
        p[3].z = -COORDINATE_LIMIT;
        assert!(TriMesh::from_raw(p, vec![[0, 1, 3]]).is_ok());
    }

    #[test]
    fn repeated_index_faces_are_dropped_and_counted() {
        let (m, r) = TriMesh::from_raw(quad(), vec![[0, 1, 2], [0, 0, 3], [2, 3, 0]]).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [2, 3, 0]]);
        assert_eq!(r.dropped_repeated_index_faces, 1);
    }

    #[test]
    fn narrow_faces_give_what_wide_ones_give() {
        // In range, repeated, negative as i32 (huge as u32), past the end: the same mesh,
        // repairs or error (kind, index, face) either way.
        let cases: [&[[u32; 3]]; 6] = [
            &[[0, 1, 2], [2, 3, 0]],
            &[[0, 1, 2], [0, 0, 3], [2, 3, 0]],
            &[[0, 1, 2], [0, u32::MAX, 2]],
            &[[0, 1, 2], [0, 2, 4]],
            &[[0x8000_0000, 1, 2]],
            &[[1, 1, 1]],
        ];
        for faces in cases {
            for signed in [false, true] {
                let wide: Vec<[i64; 3]> = faces
                    .iter()
                    .map(|t| t.map(|v| if signed { (v as i32).into() } else { v.into() }))
                    .collect();
                let a = TriMesh::from_raw(quad(), wide);
                let b = TriMesh::from_raw_u32(quad(), faces.to_vec(), signed);
                match (a, b) {
                    (Ok((ma, ra)), Ok((mb, rb))) => {
                        assert_eq!(ma, mb);
                        assert_eq!(ra, rb);
                    }
                    (Err(ea), Err(eb)) => {
                        assert_eq!(format!("{:?}", ea.kind), format!("{:?}", eb.kind));
                        assert_eq!(ea.element, eb.element);
                    }
                    (a, b) => panic!("{faces:?} signed {signed}: {a:?} against {b:?}"),
                }
            }
        }
    }

    #[test]
    fn empty_inputs_are_errors() {
        assert!(TriMesh::from_raw(vec![], vec![]).is_err());
        assert!(TriMesh::from_raw(quad(), vec![]).is_err());
        assert!(TriMesh::from_raw(quad(), vec![[1, 1, 1]]).is_err());
    }

    #[test]
    fn aabb_diagonal() {
        let b = Aabb::from_points(&[Vec3::ZERO, Vec3::new(3.0, 4.0, 0.0)]);
        assert_eq!(b.diagonal(), 5.0);
        assert_eq!(Aabb::EMPTY.diagonal(), 0.0);
    }
}
