//! Cotangent Laplace–Beltrami operator and the normalised diffusion operator built from it.
//!
//! Conventions (ARCHITECTURE.md D1). The operator is the positive semidefinite one of geometry
//! processing,
//!
//! ```text
//! Δf_i = 1/A_i · Σ_j w_ij (f_i − f_j),   w_ij = (cot α_ij + cot β_ij) / 2,
//! ```
//!
//! with A_i the mixed Voronoi area of Meyer et al. 2003 (obtuse triangles split by halves and
//! quarters). With outward normals, `n·Δpos` (the paper's Eq. 1) is then `+2H`: `2/r` on a
//! sphere of radius r, 0 on a plane, positive on crests and negative in troughs. That sign is
//! also the one for which Eq. 2, `f − λΔf`, smooths rather than sharpens.
//!
//! For diffusion the weights are clamped at zero and divided by their row sum,
//! `Δ̂f_i = Σ_j ŵ_ij (f_i − f_j)` with `ŵ_ij = max(w_ij, 0) / Σ_k max(w_ik, 0)` (uniform
//! weights when that sum is zero). One step of Eq. 2 is then the convex combination
//! `(1 − λ) f_i + λ Σ_j ŵ_ij f_j`, which never leaves the range of the input for
//! λ ∈ [0, 1]; λ = 1 is a neighbourhood average.
//!
//! Boundary and degenerate rules: a triangle whose corner angle cannot be measured (zero or
//! non-finite cross product) contributes no weight and no area, so zero-area slivers give
//! finite values; a vertex with zero area gets Δ = 0; rows with no neighbour (isolated
//! vertices) are left unchanged by diffusion. Boundary vertices use the same one-sided sum.
//! Non-manifold edges sum the cotangents of all their faces.
//!
//! Reference: M. Meyer, M. Desbrun, P. Schröder, A. Barr, "Discrete differential-geometry
//! operators for triangulated 2-manifolds", 2003; Botsch et al., "Polygon Mesh Processing".

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::mesh::adjacency::{for_chunks_mut, VertexAdjacency, VertexTriangles, CHUNK, PAR_MIN};
use crate::mesh::TriMesh;

/// The cotangent Laplacian of one mesh: weights aligned with `adjacency.neighbors`.
#[derive(Debug, Clone)]
pub struct CotanLaplacian {
    /// The one-ring of each vertex: the sparsity pattern of the operator.
    pub adjacency: VertexAdjacency,
    /// `w_ij`, unclamped, one per entry of `adjacency.neighbors`; empty in the geometry
    /// an extraction builds for kernels that select from the curvature alone
    /// ([`crate::Kernels::selects_from_curvature`]), which it never returns.
    pub weights: Vec<f32>,
    /// Mixed Voronoi area of each vertex.
    pub areas: Vec<f32>,
    /// `ŵ_ij` of the diffusion operator (module docs), aligned with `weights`.
    pub diffusion_weights: Vec<f32>,
}

/// One triangle's quantities, held together: a vertex's row reads one record per
/// incident triangle, not four arrays (on a million-vertex frame those reads miss the
/// cache, and one record is one or two lines instead of four).
#[derive(Debug, Clone, Copy, Default)]
pub struct TriangleQuantities {
    /// The triangle's corners, as in the mesh.
    pub vertices: [u32; 3],
    /// Cotangent of each corner's angle (0 for a triangle whose angles cannot be measured).
    pub cot: [f64; 3],
    /// Each corner's share of the mixed Voronoi area.
    pub area: [f64; 3],
    /// Unnormalised normal (twice the area vector).
    pub cross: Vec3,
}

/// Per-triangle quantities computed once and gathered per vertex.
#[derive(Debug, Clone)]
pub struct TriangleGeometry {
    /// One record per triangle, in the order the geometry was built for.
    pub triangles: Vec<TriangleQuantities>,
}

impl TriangleGeometry {
    /// The quantities of every triangle of `mesh`, in triangle order.
    pub fn build(mesh: &TriMesh) -> Self {
        let mut tg = TriangleGeometry {
            triangles: Vec::new(),
        };
        let m = mesh.triangles.len();
        tg.fill(mesh, m, |k| k, m > PAR_MIN);
        tg
    }

    /// The records of triangles `id(0..m)` of `mesh` in `self`, its buffer reused (a
    /// block's records fill the last block's, ARCHITECTURE.md D20), each written once (not
    /// set to a default first); in parallel when `parallel`, else four at a time where the
    /// processor has AVX (D28).
    fn fill(
        &mut self,
        mesh: &TriMesh,
        m: usize,
        id: impl Fn(usize) -> usize + Sync,
        parallel: bool,
    ) {
        self.triangles.clear();
        let one = |k: usize| quantities(mesh, mesh.triangles[id(k)]);
        if parallel {
            self.triangles.par_extend((0..m).into_par_iter().map(one));
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if quad::available() {
            // SAFETY: AVX is available, just checked.
            unsafe { quad::fill(&mut self.triangles, mesh, m, &id) };
            return;
        }
        self.triangles.extend((0..m).map(one));
    }
}

/// The quantities of triangle `t` of `mesh`.
#[inline(always)]
fn quantities(mesh: &TriMesh, t: [u32; 3]) -> TriangleQuantities {
    let mut out = TriangleQuantities {
        vertices: t,
        ..TriangleQuantities::default()
    };
    let p = t.map(|v| mesh.positions[v as usize].as_dvec3());
    let e = [p[1] - p[0], p[2] - p[1], p[0] - p[2]];
    let cross = e[0].cross(-e[2]);
    out.cross = cross.as_vec3();
    // |cross| is twice the area for every corner: cot_i = (u·v) / |u×v|.
    let dbl = cross.length();
    let l2 = [
        e[0].length_squared(),
        e[1].length_squared(),
        e[2].length_squared(),
    ];
    // A comparison, not `f64::max`, whose NaN rule costs six instructions: the squares
    // of finite coordinates are not NaN, and where one overflows `dbl` is not finite.
    let larger = |a: f64, b: f64| if a > b { a } else { b };
    let scale = larger(larger(l2[0], l2[1]), l2[2]);
    if dbl * dbl <= 1e-24 * scale * scale || !dbl.is_finite() {
        return out;
    }
    let c = [
        -e[0].dot(e[2]) / dbl, // corner 0: between p1−p0 and p2−p0
        -e[1].dot(e[0]) / dbl, // corner 1: between p2−p1 and p0−p1
        -e[2].dot(e[1]) / dbl, // corner 2: between p0−p2 and p1−p2
    ];
    let tri_area = 0.5 * dbl;
    // Edge opposite corner k has squared length l2[(k + 1) % 3]; the corner between
    // edges i–a and i–b has its Voronoi share from the corners a and b they are opposite.
    out.area = if c[0] >= 0.0 && c[1] >= 0.0 && c[2] >= 0.0 {
        let voronoi = |i: usize| {
            let (a, b) = ((i + 1) % 3, (i + 2) % 3);
            (l2[(b + 1) % 3] * c[b] + l2[(a + 1) % 3] * c[a]) / 8.0
        };
        [voronoi(0), voronoi(1), voronoi(2)]
    } else {
        // Obtuse: half the area to the obtuse corner, a quarter to each other one.
        let share = |i: usize| {
            if c[i] < 0.0 {
                tri_area / 2.0
            } else {
                tri_area / 4.0
            }
        };
        [share(0), share(1), share(2)]
    };
    out.cot = c;
    out
}

/// Triangle quantities four at a time, one triangle in each lane of AVX's `f64` vectors
/// (ARCHITECTURE.md D28): [`quantities`]' operations in the same order, so that each lane
/// rounds as the scalar path does. Both of its branches are taken and each lane's result
/// chosen by its own comparisons, IEEE's as the scalar ones are (false where a NaN is
/// compared).
///
/// AVX is detected at run time. Its intrinsics are called in `unsafe` blocks in the lanes'
/// methods, which are private to this module and run only inside [`quantities_quad`],
/// whose callers guarantee AVX: [`fill`], itself compiled for AVX so that they inline, and
/// the test after detecting it. None takes a pointer.
#[cfg(target_arch = "x86_64")]
mod quad {
    use super::{quantities, TriMesh, TriangleQuantities};
    use glam::Vec3;
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// Whether this processor has AVX (detected once, then cached by the standard library).
    pub(super) fn available() -> bool {
        std::is_x86_feature_detected!("avx")
    }

    /// The records of triangles `id(0..m)` of `mesh` appended to `out`, four at a time,
    /// the last `m % 4` one at a time.
    ///
    /// # Safety
    /// The processor has AVX ([`available`]).
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn fill(
        out: &mut Vec<TriangleQuantities>,
        mesh: &TriMesh,
        m: usize,
        id: &impl Fn(usize) -> usize,
    ) {
        let ts = &mesh.triangles;
        // A flat map of arrays has a known length: no capacity test per record, around
        // which the registers were spilled.
        out.extend((0..m / 4).flat_map(|k| {
            let t = [
                ts[id(4 * k)],
                ts[id(4 * k + 1)],
                ts[id(4 * k + 2)],
                ts[id(4 * k + 3)],
            ];
            // SAFETY: AVX, this function's own requirement.
            unsafe { quantities_quad(mesh, t) }
        }));
        out.extend((4 * (m / 4)..m).map(|k| quantities(mesh, ts[id(k)])));
    }

    /// The quantities of triangles `t` of `mesh`, [`quantities`]' of each bit for bit.
    ///
    /// # Safety
    /// The processor has AVX ([`available`]).
    #[inline(always)]
    pub(super) unsafe fn quantities_quad(
        mesh: &TriMesh,
        t: [[u32; 3]; 4],
    ) -> [TriangleQuantities; 4] {
        // The corners one by one, not by arrays' `map`, which LLVM left as calls.
        let pos = &mesh.positions;
        let corner = |k: usize| {
            let (a, b, c, d) = (
                pos[t[0][k] as usize],
                pos[t[1][k] as usize],
                pos[t[2][k] as usize],
                pos[t[3][k] as usize],
            );
            V4 {
                x: F4::new([a.x, b.x, c.x, d.x]),
                y: F4::new([a.y, b.y, c.y, d.y]),
                z: F4::new([a.z, b.z, c.z, d.z]),
            }
        };
        let p = [corner(0), corner(1), corner(2)];
        let e = [p[1] - p[0], p[2] - p[1], p[0] - p[2]];
        let cross = e[0].cross(-e[2]);
        let dbl = cross.dot(cross).sqrt();
        let l2 = [e[0].dot(e[0]), e[1].dot(e[1]), e[2].dot(e[2])];
        let larger = |a: F4, b: F4| F4::select(a.gt(b), a, b);
        let scale = larger(larger(l2[0], l2[1]), l2[2]);
        // The lanes `quantities` does not return early from (it leaves zeros there).
        let flat = (dbl * dbl).le(F4::splat(1e-24) * scale * scale);
        let keep = dbl.is_finite().and_not(flat);
        let c = [
            -e[0].dot(e[2]) / dbl,
            -e[1].dot(e[0]) / dbl,
            -e[2].dot(e[1]) / dbl,
        ];
        let tri_area = F4::splat(0.5) * dbl;
        let zero = F4::splat(0.0);
        let acute = c[0].ge(zero).and(c[1].ge(zero)).and(c[2].ge(zero));
        let eight = F4::splat(8.0);
        let voronoi = [
            (l2[0] * c[2] + l2[2] * c[1]) / eight,
            (l2[1] * c[0] + l2[0] * c[2]) / eight,
            (l2[2] * c[1] + l2[1] * c[0]) / eight,
        ];
        let (half, quarter) = (tri_area / F4::splat(2.0), tri_area / F4::splat(4.0));
        let share = |c: F4| F4::select(c.lt(zero), half, quarter);
        let area = [
            keep.and(F4::select(acute, voronoi[0], share(c[0]))).lanes(),
            keep.and(F4::select(acute, voronoi[1], share(c[1]))).lanes(),
            keep.and(F4::select(acute, voronoi[2], share(c[2]))).lanes(),
        ];
        let cot = [
            keep.and(c[0]).lanes(),
            keep.and(c[1]).lanes(),
            keep.and(c[2]).lanes(),
        ];
        let cross = [cross.x.as_f32(), cross.y.as_f32(), cross.z.as_f32()];
        let record = |i: usize| TriangleQuantities {
            vertices: t[i],
            cot: [cot[0][i], cot[1][i], cot[2][i]],
            area: [area[0][i], area[1][i], area[2][i]],
            cross: Vec3::new(cross[0][i], cross[1][i], cross[2][i]),
        };
        [record(0), record(1), record(2), record(3)]
    }

    // SAFETY (every `unsafe` block below): AVX, which every caller of `quantities_quad`,
    // where all these values are made, guarantees; no intrinsic takes a pointer.

    /// One value of each of four triangles; a comparison's result is a mask, all ones in
    /// a lane where it holds.
    #[derive(Clone, Copy)]
    struct F4(__m256d);

    /// A vector of each of four triangles.
    #[derive(Clone, Copy)]
    struct V4 {
        x: F4,
        y: F4,
        z: F4,
    }

    impl F4 {
        /// Lane i is `a[i]`, widened exactly.
        #[inline(always)]
        fn new(a: [f32; 4]) -> F4 {
            F4(unsafe { _mm256_cvtps_pd(std::mem::transmute::<[f32; 4], __m128>(a)) })
        }
        #[inline(always)]
        fn splat(x: f64) -> F4 {
            F4(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn sqrt(self) -> F4 {
            F4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        /// `f64::is_finite`: |x| < ∞, which a NaN is not.
        #[inline(always)]
        fn is_finite(self) -> F4 {
            F4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
                .lt(F4::splat(f64::INFINITY))
        }
        /// The bits of `self` not in the mask `m`.
        #[inline(always)]
        fn and_not(self, m: F4) -> F4 {
            F4(unsafe { _mm256_andnot_pd(m.0, self.0) })
        }
        /// `a` where the mask `m` is set, else `b`.
        #[inline(always)]
        fn select(m: F4, a: F4, b: F4) -> F4 {
            F4(unsafe { _mm256_blendv_pd(b.0, a.0, m.0) })
        }
        #[inline(always)]
        fn lanes(self) -> [f64; 4] {
            unsafe { std::mem::transmute::<__m256d, [f64; 4]>(self.0) }
        }
        /// Every lane rounded to `f32` as `as f32` rounds it.
        #[inline(always)]
        fn as_f32(self) -> [f32; 4] {
            unsafe { std::mem::transmute::<__m128, [f32; 4]>(_mm256_cvtpd_ps(self.0)) }
        }
    }

    /// Comparisons, each a mask of the lanes where it holds (IEEE's, ordered: false where
    /// a NaN is, as the scalar comparisons are).
    macro_rules! compare {
        ($($name:ident => $predicate:ident;)*) => {
            impl F4 {
                $(
                    #[inline(always)]
                    fn $name(self, b: F4) -> F4 {
                        F4(unsafe { _mm256_cmp_pd::<$predicate>(self.0, b.0) })
                    }
                )*
            }
        };
    }
    compare! {
        gt => _CMP_GT_OQ;
        ge => _CMP_GE_OQ;
        lt => _CMP_LT_OQ;
        le => _CMP_LE_OQ;
    }

    impl F4 {
        /// The bits of both.
        #[inline(always)]
        fn and(self, b: F4) -> F4 {
            F4(unsafe { _mm256_and_pd(self.0, b.0) })
        }
    }

    /// An arithmetic operator, one intrinsic lane by lane.
    macro_rules! lanewise {
        ($trait:ident, $method:ident, $intrinsic:ident) => {
            impl $trait for F4 {
                type Output = F4;
                #[inline(always)]
                fn $method(self, b: F4) -> F4 {
                    F4(unsafe { $intrinsic(self.0, b.0) })
                }
            }
        };
    }
    lanewise!(Add, add, _mm256_add_pd);
    lanewise!(Sub, sub, _mm256_sub_pd);
    lanewise!(Mul, mul, _mm256_mul_pd);
    lanewise!(Div, div, _mm256_div_pd);

    impl Neg for F4 {
        type Output = F4;
        /// The sign bit flipped, as scalar negation does.
        #[inline(always)]
        fn neg(self) -> F4 {
            F4(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    impl Sub for V4 {
        type Output = V4;
        #[inline(always)]
        fn sub(self, b: V4) -> V4 {
            V4 {
                x: self.x - b.x,
                y: self.y - b.y,
                z: self.z - b.z,
            }
        }
    }

    impl Neg for V4 {
        type Output = V4;
        #[inline(always)]
        fn neg(self) -> V4 {
            V4 {
                x: -self.x,
                y: -self.y,
                z: -self.z,
            }
        }
    }

    impl V4 {
        /// As `DVec3::dot`: `(x·x' + y·y') + z·z'`.
        #[inline(always)]
        fn dot(self, b: V4) -> F4 {
            self.x * b.x + self.y * b.y + self.z * b.z
        }
        /// As `DVec3::cross`.
        #[inline(always)]
        fn cross(self, b: V4) -> V4 {
            V4 {
                x: self.y * b.z - b.y * self.z,
                y: self.z * b.x - b.z * self.x,
                z: self.x * b.y - b.x * self.y,
            }
        }
    }
}

/// Everything per-vertex that detection and segmentation need from one frame, built in one
/// pass over each vertex's incident triangles.
#[derive(Debug, Clone)]
pub struct FrameGeometry {
    /// The cotangent Laplacian, its diffusion weights and the one-ring adjacency.
    pub laplacian: CotanLaplacian,
    /// Area-weighted unit normals (zero where undefined); empty in the geometry an
    /// extraction builds for kernels that select from the curvature alone
    /// ([`crate::Kernels::selects_from_curvature`]), which it never returns.
    pub normals: Vec<Vec3>,
    /// Whether every edge at the vertex has exactly two faces (a closed, edge-manifold star).
    pub closed_star: Vec<bool>,
    /// Eq. 1, the signed curvature `n · Δpos` (0 where undefined), gathered with the rows:
    /// what [`crate::detect::curvature::signed_curvature`] gives, bit for bit.
    pub curvature: Vec<f32>,
}

/// What a build gathers besides the rows' pattern, diffusion weights, areas, normals and
/// stars.
#[derive(Clone, Copy)]
struct Parts<'a> {
    /// The Laplacian's weights.
    weights: bool,
    /// The unit normals (each vertex's is made for Eq. 1 whether or not it is kept).
    normals: bool,
    /// Eq. 1 at each vertex, from these positions (the mesh's).
    curvature: Option<&'a [Vec3]>,
}

/// Vertices whose rows are gathered together in [`FrameGeometry::build`]: the quantities of
/// the triangles of one block at a time are held (about 5 MB), not those of the whole mesh
/// (140 MB at a million vertices, ARCHITECTURE.md D20).
const BLOCK: usize = 1 << 15;

// A frame of at most a block is gathered on one thread (`build_by_blocks`).
const _: () = assert!(BLOCK <= PAR_MIN);

/// The arrays of one frame's [`FrameGeometry`] and of its building (the incidence, the
/// map of a block's triangles, a block's records), kept to build the next frame's in, and
/// how the next is to be built (ARCHITECTURE.md D24): at 1.35M vertices they are 180 MB
/// that the kernel would otherwise map and zero again for every frame.
#[derive(Debug, Default)]
pub(crate) struct GeometryBuffers {
    columns: Columns,
    incidence: VertexTriangles,
    local: Vec<u32>,
    /// The records of a block's triangles (of the whole mesh's for a small one), at most
    /// [`KEPT_RECORDS_MAX`].
    quantities: Vec<TriangleQuantities>,
    /// How the next frame is built (ARCHITECTURE.md D24).
    pub(crate) threads: Threads,
}

/// Triangle records kept from one frame for the next at most (19 MB, about four blocks'
/// worth): a frame of few vertices and very many triangles keeps none, instead of holding
/// them through every frame after.
const KEPT_RECORDS_MAX: usize = 8 * BLOCK;

/// The threads a frame's geometry is built on.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Threads {
    /// In parallel where the frame is large.
    #[default]
    Auto,
    /// On the calling thread alone, other frames keeping the other threads busy: the rows
    /// of a mesh in first-use order (D23) then go straight into the frame's arrays, not by
    /// chunks made in parallel and copied after.
    One,
    /// In parallel whatever the size (the parallel path tested on small meshes).
    #[cfg(test)]
    All,
}

impl GeometryBuffers {
    /// The array of the map of a block's triangles (one `u32` per triangle, about two per
    /// vertex), free between builds: the renumbering of the next frame (its new indices)
    /// and the components of this one (their labels) are made in it, instead of in arrays
    /// of their own kept beside it (ARCHITECTURE.md D24).
    pub(crate) fn scratch(&mut self) -> &mut Vec<u32> {
        &mut self.local
    }

    /// Keeps the arrays of `geometry`, no longer needed, for the next frame's, and the
    /// triangle records if there are not too many ([`KEPT_RECORDS_MAX`]).
    pub(crate) fn keep(&mut self, geometry: FrameGeometry) {
        self.columns = Columns::of(geometry);
        if self.quantities.capacity() > KEPT_RECORDS_MAX {
            self.quantities = Vec::new();
        }
    }
}

/// Rows as they are made: of one chunk of vertices, or of a whole frame in its arrays
/// ([`Rows::in_arrays`]).
struct Rows {
    lens: Vec<u32>,
    nbrs: Vec<u32>,
    weights: Vec<f32>,
    diffusion: Vec<f32>,
    areas: Vec<f32>,
    normals: Vec<Vec3>,
    closed: Vec<bool>,
    curvature: Vec<f32>,
}

impl Rows {
    /// No rows yet, room for `m` vertices' (of the `parts` gathered).
    fn with_room(m: usize, parts: Parts<'_>) -> Rows {
        Rows {
            lens: Vec::with_capacity(m),
            nbrs: Vec::with_capacity(m * 7),
            weights: Vec::with_capacity(len_if(parts.weights, m * 7)),
            diffusion: Vec::with_capacity(m * 7),
            areas: Vec::with_capacity(m),
            normals: Vec::with_capacity(len_if(parts.normals, m)),
            closed: Vec::with_capacity(m),
            curvature: Vec::with_capacity(len_if(parts.curvature.is_some(), m)),
        }
    }

    /// No rows yet, in the arrays of `spare`, made room for `n` vertices and `nnz`
    /// entries; the lengths after a first 0, so that their running sums are the offsets
    /// in place ([`Columns::of_rows`]).
    fn in_arrays(spare: Columns, n: usize, nnz: usize, parts: Parts<'_>) -> Rows {
        let c = Columns::reserved(spare, n, nnz, parts);
        Rows {
            lens: c.offsets,
            nbrs: c.neighbors,
            weights: c.weights,
            diffusion: c.diffusion_weights,
            areas: c.areas,
            normals: c.normals,
            closed: c.closed_star,
            curvature: c.curvature,
        }
    }
}

impl Parts<'_> {
    /// Every part, the curvature from `mesh`'s positions.
    fn all(mesh: &TriMesh) -> Parts<'_> {
        Parts {
            weights: true,
            normals: true,
            curvature: Some(&mesh.positions),
        }
    }
}

/// A column's length: `len` where its part is gathered, else 0.
fn len_if(gathered: bool, len: usize) -> usize {
    if gathered {
        len
    } else {
        0
    }
}

impl FrameGeometry {
    /// The geometry of `mesh` (of large meshes in parallel, by chunks of vertices).
    pub fn build(mesh: &TriMesh) -> Self {
        let fresh = &mut GeometryBuffers::default();
        Self::build_by_blocks(mesh, BLOCK, &|j| j, Parts::all(mesh), fresh)
    }

    /// The geometry an extraction analyses a frame with (ARCHITECTURE.md D25):
    /// - without the Laplacian's weights and the normals unless `whole` (32 MB and 16 MB
    ///   at 1.35M vertices that a selection from the curvature does not read);
    /// - for a mesh numbered again, each row in the order of its neighbours' former
    ///   indices `old_of`, so that the rows, and every sum over them, are those of the mesh
    ///   as it was numbered, entry for entry (rows do not ascend by neighbour then, as
    ///   [`VertexAdjacency`] otherwise has them);
    /// - in the arrays of `buffers` (another frame's, whatever its size), which keep those
    ///   of the building after (D24). The same result as in fresh arrays.
    pub(crate) fn build_for_analysis(
        mesh: &TriMesh,
        old_of: Option<&[u32]>,
        whole: bool,
        buffers: &mut GeometryBuffers,
    ) -> Self {
        let parts = Parts {
            weights: whole,
            normals: whole,
            ..Parts::all(mesh)
        };
        match old_of {
            Some(o) => {
                let key = |j: u32| o.get(j as usize).copied().unwrap_or(j);
                Self::build_by_blocks(mesh, BLOCK, &key, parts, buffers)
            }
            None => Self::build_by_blocks(mesh, BLOCK, &|j| j, parts, buffers),
        }
    }

    /// [`FrameGeometry::build`] with the triangle quantities of about `block` vertices at a
    /// time, each row ascending by `key` of its neighbours (a one-to-one map); the result
    /// does not depend on `block`, nor on the arrays `buffers` gives, nor on whether it is
    /// built on one thread; the building's are left in it.
    fn build_by_blocks(
        mesh: &TriMesh,
        block: usize,
        key: &(impl Fn(u32) -> u32 + Sync),
        parts: Parts<'_>,
        buffers: &mut GeometryBuffers,
    ) -> Self {
        let n = mesh.positions.len();
        let spare = std::mem::take(buffers);
        buffers.threads = spare.threads;
        let vt = VertexTriangles::build_in(mesh, spare.incidence);
        // Whether a pass over `len` elements is split between threads.
        let split = |len: usize| match spare.threads {
            Threads::Auto => len > PAR_MIN,
            Threads::One => false,
            #[cfg(test)]
            Threads::All => true,
        };
        let parallel = split(n);
        let mut tg = TriangleGeometry {
            triangles: spare.quantities,
        };
        if n <= block {
            tg.fill(
                mesh,
                mesh.triangles.len(),
                |k| k,
                split(mesh.triangles.len()),
            );
            let at = |t: u32| &tg.triangles[t as usize];
            // Straight into the frame's arrays, on this thread (a frame of at most a block
            // is below `PAR_MIN`), with room for every row of a closed or once-bounded star.
            let nnz = vt.triangles.len() + n;
            let mut rows = Rows::in_arrays(spare.columns, n, nnz, parts);
            gather_rows(&vt, &at, 0..n, key, parts, MERGE, &mut rows);
            let out = Columns::of_rows(rows);
            buffers.incidence = vt;
            buffers.local = spare.local;
            buffers.quantities = tg.triangles;
            return out.into_geometry();
        }
        let (order, starts) = by_first_triangle(&vt, 2 * block.max(1));
        // Vertices numbered in the order the triangles first use them (as most surface
        // extractors write them) are grouped in their own order: their rows are appended
        // as made, without counting them first and placing them after.
        // On one thread, such rows go straight into the frame's arrays.
        let mut sink = match &order {
            // The identity is not kept (each block's vertices are a range), and there is
            // room for every row of a closed or once-bounded star; what is not written is
            // never touched (nor resident).
            None => {
                let nnz = vt.triangles.len() + n;
                if parallel {
                    Sink::Chunks(Columns::reserved(spare.columns, n, nnz, parts))
                } else {
                    Sink::Rows(Rows::in_arrays(spare.columns, n, nnz, parts))
                }
            }
            Some(order) => {
                let offsets = row_offsets(mesh, &vt, order);
                Sink::Chunks(Columns::sized(spare.columns, offsets, parts))
            }
        };
        // A sparse set: `ids[local[t]] == t` says that triangle t is in this block's list,
        // so the map needs no clearing between blocks.
        let mut local = spare.local;
        local.clear();
        local.resize(mesh.triangles.len(), 0);
        let mut ids: Vec<u32> = Vec::new();
        for w in starts.windows(2) {
            let (lo, count) = (w[0], w[1] - w[0]);
            // The block's k-th vertex: of the grouping, or of the range it is in order.
            let vertex = |k: usize| order.as_ref().map_or(lo + k, |o| o[lo + k] as usize);
            ids.clear();
            let mut note = |t: u32| {
                if ids.get(local[t as usize] as usize) != Some(&t) {
                    local[t as usize] = ids.len() as u32;
                    ids.push(t);
                }
            };
            match &order {
                // A range of vertices: their incident triangles are one run of the
                // incidence, read as one slice (a `flat_map` over the rows cost three
                // times the instructions a corner).
                None => {
                    let (a, b) = (vt.offsets[lo] as usize, vt.offsets[lo + count] as usize);
                    vt.triangles[a..b].iter().for_each(|&t| note(t));
                }
                Some(o) => {
                    for &v in &o[lo..w[1]] {
                        vt.of(v as usize).iter().for_each(|&t| note(t));
                    }
                }
            }
            tg.fill(mesh, ids.len(), |k| ids[k] as usize, split(ids.len()));
            let at = |t: u32| &tg.triangles[local[t as usize] as usize];
            match &mut sink {
                Sink::Rows(rows) => {
                    let vs = (0..count).map(vertex);
                    gather_rows(&vt, &at, vs, key, parts, MERGE, rows);
                }
                Sink::Chunks(out) => {
                    let rows = block_rows(&vt, &at, count, vertex, key, parts, parallel);
                    match &order {
                        Some(o) => out.place(&o[lo..w[1]], rows),
                        None => out.append(rows),
                    }
                }
            }
        }
        let out = match sink {
            Sink::Rows(rows) => Columns::of_rows(rows),
            Sink::Chunks(out) => out,
        };
        buffers.incidence = vt;
        buffers.local = local;
        buffers.quantities = tg.triangles;
        out.into_geometry()
    }
}

/// Where a large frame's rows go as its blocks make them.
enum Sink {
    /// Straight into the frame's arrays, on this thread.
    Rows(Rows),
    /// Made by chunks in parallel and appended, or placed where a grouping puts them.
    Chunks(Columns),
}

/// The columns of a [`FrameGeometry`] being assembled.
#[derive(Debug, Default)]
struct Columns {
    offsets: Vec<u32>,
    neighbors: Vec<u32>,
    weights: Vec<f32>,
    diffusion_weights: Vec<f32>,
    areas: Vec<f32>,
    normals: Vec<Vec3>,
    closed_star: Vec<bool>,
    curvature: Vec<f32>,
}

impl Columns {
    /// No rows yet, room for `n` vertices' and `nnz` entries (of the `parts` gathered),
    /// in the arrays of `spare`.
    fn reserved(spare: Self, n: usize, nnz: usize, parts: Parts<'_>) -> Self {
        // Grown as a `Vec` grows (at least doubled), not to the exact room: the frames of
        // a sequence grow a little from one to the next, and arrays grown to the exact
        // room were new memory, which the kernel zeroes, at every frame (D24). What is
        // not written is not resident.
        fn emptied<T>(mut v: Vec<T>, room: usize) -> Vec<T> {
            v.clear();
            v.reserve(room);
            v
        }
        let mut offsets = emptied(spare.offsets, n + 1);
        offsets.push(0);
        Columns {
            offsets,
            // The fan's lanes past the last row (`gather_rows_as_built`).
            neighbors: emptied(spare.neighbors, nnz + FAN_MAX),
            weights: emptied(spare.weights, len_if(parts.weights, nnz)),
            diffusion_weights: emptied(spare.diffusion_weights, nnz),
            areas: emptied(spare.areas, n),
            normals: emptied(spare.normals, len_if(parts.normals, n)),
            closed_star: emptied(spare.closed_star, n),
            curvature: emptied(spare.curvature, len_if(parts.curvature.is_some(), n)),
        }
    }

    /// The columns of rows made [`Rows::in_arrays`], in those arrays.
    fn of_rows(rows: Rows) -> Self {
        let mut offsets = rows.lens;
        for i in 1..offsets.len() {
            offsets[i] += offsets[i - 1];
        }
        Columns {
            offsets,
            neighbors: rows.nbrs,
            weights: rows.weights,
            diffusion_weights: rows.diffusion,
            areas: rows.areas,
            normals: rows.normals,
            closed_star: rows.closed,
            curvature: rows.curvature,
        }
    }

    /// Appends the rows `chunks` of the vertices after the last one appended.
    fn append(&mut self, chunks: Vec<Rows>) {
        let mut acc = self.offsets.last().copied().unwrap_or(0);
        for c in chunks {
            for l in c.lens {
                acc += l;
                self.offsets.push(acc);
            }
            self.neighbors.extend_from_slice(&c.nbrs);
            self.weights.extend_from_slice(&c.weights);
            self.diffusion_weights.extend_from_slice(&c.diffusion);
            self.areas.extend_from_slice(&c.areas);
            self.normals.extend_from_slice(&c.normals);
            self.closed_star.extend_from_slice(&c.closed);
            self.curvature.extend_from_slice(&c.curvature);
        }
    }

    /// Zeroed columns for the rows at `offsets` (of the `parts` gathered), to be
    /// [`Columns::place`]d in any order, in the arrays of `spare`.
    fn sized(spare: Self, offsets: Vec<u32>, parts: Parts<'_>) -> Self {
        use crate::kept::zeroed;
        let n = offsets.len().saturating_sub(1);
        let nnz = offsets.last().map_or(0, |&e| e as usize);
        Columns {
            offsets,
            neighbors: zeroed(spare.neighbors, nnz),
            weights: zeroed(spare.weights, len_if(parts.weights, nnz)),
            diffusion_weights: zeroed(spare.diffusion_weights, nnz),
            areas: zeroed(spare.areas, n),
            normals: zeroed(spare.normals, len_if(parts.normals, n)),
            closed_star: zeroed(spare.closed_star, n),
            curvature: zeroed(spare.curvature, len_if(parts.curvature.is_some(), n)),
        }
    }

    /// The columns of `geometry`, for another frame's.
    fn of(geometry: FrameGeometry) -> Self {
        let l = geometry.laplacian;
        Columns {
            offsets: l.adjacency.offsets,
            neighbors: l.adjacency.neighbors,
            weights: l.weights,
            diffusion_weights: l.diffusion_weights,
            areas: l.areas,
            normals: geometry.normals,
            closed_star: geometry.closed_star,
            curvature: geometry.curvature,
        }
    }

    /// Writes the rows `chunks` of the vertices `vs` (in that order) to their places.
    fn place(&mut self, vs: &[u32], chunks: Vec<Rows>) {
        let mut vs = vs.iter();
        for c in chunks {
            let mut e = 0;
            for (i, (&l, &v)) in c.lens.iter().zip(vs.by_ref()).enumerate() {
                let (v, l) = (v as usize, l as usize);
                let o = self.offsets[v] as usize;
                debug_assert_eq!(self.offsets[v + 1] as usize - o, l);
                self.neighbors[o..o + l].copy_from_slice(&c.nbrs[e..e + l]);
                if let (Some(to), Some(from)) =
                    (self.weights.get_mut(o..o + l), c.weights.get(e..e + l))
                {
                    to.copy_from_slice(from);
                }
                self.diffusion_weights[o..o + l].copy_from_slice(&c.diffusion[e..e + l]);
                self.areas[v] = c.areas[i];
                if let (Some(to), Some(&from)) = (self.normals.get_mut(v), c.normals.get(i)) {
                    *to = from;
                }
                self.closed_star[v] = c.closed[i];
                if let (Some(to), Some(&from)) = (self.curvature.get_mut(v), c.curvature.get(i)) {
                    *to = from;
                }
                e += l;
            }
        }
    }

    fn into_geometry(self) -> FrameGeometry {
        FrameGeometry {
            laplacian: CotanLaplacian {
                adjacency: VertexAdjacency {
                    offsets: self.offsets,
                    neighbors: self.neighbors,
                },
                weights: self.weights,
                areas: self.areas,
                diffusion_weights: self.diffusion_weights,
            },
            normals: self.normals,
            closed_star: self.closed_star,
            curvature: self.curvature,
        }
    }
}

/// The row starts of every vertex (distinct neighbours counted first, so that rows made
/// in any order go straight to their place); `n + 1` entries. Vertices are counted in
/// `order` (a permutation of them), the order rows are made in: neighbouring triangles
/// are then read together instead of across the whole mesh.
fn row_offsets(mesh: &TriMesh, vt: &VertexTriangles, order: &[u32]) -> Vec<u32> {
    let n = mesh.positions.len();
    let mut lens = vec![0u32; order.len()];
    for_chunks_mut(&mut lens, |c, chunk| {
        let mut ids = Vec::new();
        let mut stack = StackRow::new();
        for (k, o) in chunk.iter_mut().enumerate() {
            let v = order[c * CHUNK + k] as usize;
            let ts = vt.of(v);
            if ts.len() <= STACK_ROW_MAX {
                // As the row will be gathered, without its weights.
                stack.start();
                for &t in ts {
                    let tri = mesh.triangles[t as usize];
                    let (_, a, b) = corners_from(tri, v);
                    stack.add(tri[b], 0.0);
                    stack.add(tri[a], 0.0);
                }
                *o = stack.len as u32;
                continue;
            }
            ids.clear();
            for &t in ts {
                let tri = mesh.triangles[t as usize];
                let (_, a, b) = corners_from(tri, v);
                ids.extend([tri[a], tri[b]]);
            }
            ids.sort_unstable();
            ids.dedup();
            *o = ids.len() as u32;
        }
    });
    let mut offsets = vec![0u32; n + 1];
    for (&v, &l) in order.iter().zip(&lens) {
        offsets[v as usize + 1] = l;
    }
    for v in 0..n {
        offsets[v + 1] += offsets[v];
    }
    offsets
}

/// The vertices grouped by their first triangle's block of `tblock` triangles (ascending
/// within a group), and the groups' starts; no grouping (`None`) where it is the vertices'
/// own order, as in a mesh numbered by first use. By first triangle, not by index: a
/// subdivided mesh numbers its new vertices after the old ones, so that with blocks of
/// consecutive indices a triangle's corners fall in several blocks and it is computed in
/// each.
fn by_first_triangle(vt: &VertexTriangles, tblock: usize) -> (Option<Vec<u32>>, Vec<usize>) {
    let n = vt.offsets.len().saturating_sub(1);
    // A vertex of no triangle goes in the last group, where a mesh numbered by first use
    // has them (crate::mesh::order), so that such a mesh stays in its own order.
    let used = |v: usize| vt.of(v).first().map(|&t| t as usize / tblock);
    let groups = (0..n).filter_map(used).max().map_or(1, |k| k + 1);
    let key = |v: usize| used(v).unwrap_or(groups - 1);
    let mut starts = vec![0usize; groups + 1];
    let mut ascending = true;
    let mut last = 0;
    for v in 0..n {
        let g = key(v);
        ascending &= last <= g;
        last = g;
        starts[g + 1] += 1;
    }
    for g in 0..groups {
        starts[g + 1] += starts[g];
    }
    if ascending {
        return (None, starts);
    }
    let mut next = starts.clone();
    let mut order = vec![0u32; n];
    for v in 0..n {
        let g = key(v);
        order[next[g]] = v as u32;
        next[g] += 1;
    }
    (Some(order), starts)
}

/// The rows of the `count` vertices `vertex(0..count)`, by chunks, the quantities of
/// triangle `t` at `quantities(t)`, each ascending by `key`.
fn block_rows<'q>(
    vt: &VertexTriangles,
    quantities: &(impl Fn(u32) -> &'q TriangleQuantities + Sync),
    count: usize,
    vertex: impl Fn(usize) -> usize + Sync,
    key: &(impl Fn(u32) -> u32 + Sync),
    parts: Parts<'_>,
    parallel: bool,
) -> Vec<Rows> {
    let k = count.div_ceil(CHUNK);
    let one = |c: usize| {
        let lo = c * CHUNK;
        let vs = lo..(lo + CHUNK).min(count);
        let mut out = Rows::with_room(vs.len(), parts);
        gather_rows(vt, quantities, vs.map(&vertex), key, parts, MERGE, &mut out);
        out
    };
    if parallel {
        (0..k).into_par_iter().map(one).collect()
    } else {
        (0..k).map(one).collect()
    }
}

/// Incident triangles up to which a row's neighbours are merged in a [`StackRow`] (at
/// most twice as many entries), when gathered and when counted by [`row_offsets`];
/// above, by a sort, so that a vertex of thousands of faces costs `k log k`, not `k²`.
const STACK_ROW_MAX: usize = 16;

/// One entry of a row being gathered: neighbour, summed weight, faces on the edge.
type RowEntry = (u32, f64, u32);

/// A row of at most `2 * STACK_ROW_MAX` distinct neighbours being gathered, in
/// parallel arrays on the stack, its entries found by neighbour in a small open-addressing
/// table (a linear search of the row cost about 22 instructions per contribution).
struct StackRow {
    len: usize,
    /// Each neighbour's key, found once for its sort: in a frame numbered again the key
    /// is a lookup in a table of a whole frame's size.
    keys: [u32; 2 * STACK_ROW_MAX],
    nbrs: [u32; 2 * STACK_ROW_MAX],
    weights: [f64; 2 * STACK_ROW_MAX],
    faces: [u32; 2 * STACK_ROW_MAX],
    /// `row << ROW_SHIFT | entry` where the entry of a neighbour hashing there is; a slot
    /// of another row is free, so that starting a row clears nothing.
    slots: [u32; SLOTS],
    /// The row being gathered (from 1, so that the zeroed table is free).
    row: u32,
}

/// Slots of a [`StackRow`]'s table: at most half full.
const SLOTS: usize = 4 * STACK_ROW_MAX;
/// Bits of a slot that hold the entry.
const ROW_SHIFT: u32 = (2 * STACK_ROW_MAX).trailing_zeros();
const _: () = assert!(1 << ROW_SHIFT == 2 * STACK_ROW_MAX && SLOTS.is_power_of_two());

impl StackRow {
    fn new() -> Self {
        StackRow {
            len: 0,
            keys: [0; 2 * STACK_ROW_MAX],
            nbrs: [0; 2 * STACK_ROW_MAX],
            weights: [0.0; 2 * STACK_ROW_MAX],
            faces: [0; 2 * STACK_ROW_MAX],
            slots: [0; SLOTS],
            row: 0,
        }
    }

    /// Empties the row.
    #[inline(always)]
    fn start(&mut self) {
        self.len = 0;
        self.row += 1;
        if self.row >= u32::MAX >> ROW_SHIFT {
            // The tags would wrap: clear the table once every 134M rows.
            self.slots = [0; SLOTS];
            self.row = 1;
        }
    }

    /// Adds the contribution `w` of one face to the entry of neighbour `j`. Contributions
    /// to one entry are summed in the order of the vertex's incident triangles.
    #[inline(always)]
    fn add(&mut self, j: u32, w: f64) {
        let row = self.row;
        let mut h = (j.wrapping_mul(0x9E37_79B1) >> (32 - SLOTS.trailing_zeros())) as usize;
        // At most `2 * STACK_ROW_MAX` of the slots are taken: a free one is always found.
        loop {
            h &= SLOTS - 1;
            let slot = self.slots[h];
            if slot >> ROW_SHIFT != row {
                let len = self.len;
                if len < self.nbrs.len() {
                    self.slots[h] = row << ROW_SHIFT | len as u32;
                    self.nbrs[len] = j;
                    self.weights[len] = w;
                    self.faces[len] = 1;
                    self.len = len + 1;
                }
                return;
            }
            let k = (slot as usize) & (self.nbrs.len() - 1);
            if self.nbrs[k] == j {
                self.weights[k] += w;
                self.faces[k] += 1;
                return;
            }
            h += 1;
        }
    }

    /// Sorts the entries by `key` of their neighbour (one-to-one, so the order is unique).
    #[inline(always)]
    fn sort(&mut self, key: impl Fn(u32) -> u32) {
        let len = self.len.min(self.nbrs.len());
        for k in 0..len {
            self.keys[k] = key(self.nbrs[k]);
        }
        for k in 1..len {
            let (kj, j, w, c) = (self.keys[k], self.nbrs[k], self.weights[k], self.faces[k]);
            let mut m = k;
            while m > 0 && self.keys[m - 1] > kj {
                self.keys[m] = self.keys[m - 1];
                self.nbrs[m] = self.nbrs[m - 1];
                self.weights[m] = self.weights[m - 1];
                self.faces[m] = self.faces[m - 1];
                m -= 1;
            }
            self.keys[m] = kj;
            self.nbrs[m] = j;
            self.weights[m] = w;
            self.faces[m] = c;
        }
    }
}

/// Incident triangles up to which a row is first tried as a closed fan ([`Fan`]).
const FAN_MAX: usize = 8;

/// How many incident triangles a row may have to be merged in a [`Fan`] and in a
/// [`StackRow`]; rows of more are merged by a sort. Tests lower them to compare the three.
#[derive(Debug, Clone, Copy)]
struct MergeLimits {
    fan: usize,
    stack: usize,
}

/// The limits rows are gathered with: the fan where its comparisons are SSE2's (x86-64);
/// elsewhere its loop is slower than the [`StackRow`]'s table (+2.2M instructions on
/// `drop`'s frame 30 when measured on x86-64), so that rows go straight to the table.
const MERGE: MergeLimits = MergeLimits {
    fan: if cfg!(all(target_arch = "x86_64", target_feature = "sse2")) {
        FAN_MAX
    } else {
        0
    },
    stack: STACK_ROW_MAX,
};

/// The star of a vertex of at most [`FAN_MAX`] triangles, as a closed, consistently
/// oriented fan (ARCHITECTURE.md D27): each neighbour is once the corner before the vertex
/// in one triangle and once the corner after it in another, and its entry is the sum of
/// those two contributions. The pairs are found by comparing each neighbour with the eight
/// corners after at once, and each entry's place in the row by counting the keys below
/// its own, instead of through a [`StackRow`]'s table and insertion sort. A star that is
/// not such a fan (a boundary, a non-manifold edge, a flipped face) is said so, and merged
/// by the table after.
struct Fan<L> {
    len: usize,
    /// Each triangle's corner before the vertex, and half the cotangent opposite it.
    first: [u32; FAN_MAX],
    first_w: [f64; FAN_MAX],
    /// Each triangle's corner after the vertex, the last one in lane 0, `u32::MAX - 1`
    /// in the lanes past `len` (so that a neighbour of that index matches a lane past the
    /// star, and the star is merged by the table); built in registers, not stored and
    /// loaded back (a vector load of lanes just stored one by one waits on the stores).
    second: L,
    second_w: [f64; FAN_MAX],
    /// The row, ascending by key, once matched.
    nbrs: [u32; FAN_MAX],
    weights: [f64; FAN_MAX],
}

impl<L: EightLanes> Fan<L> {
    fn new() -> Self {
        Fan {
            len: 0,
            first: [0; FAN_MAX],
            first_w: [0.0; FAN_MAX],
            second: L::filled(u32::MAX - 1),
            second_w: [0.0; FAN_MAX],
            nbrs: [0; FAN_MAX],
            weights: [0.0; FAN_MAX],
        }
    }

    /// Empties the star.
    #[inline(always)]
    fn clear(&mut self) {
        self.second = L::filled(u32::MAX - 1);
        self.len = 0;
    }

    /// Adds one triangle's two corners and their cotangents (as [`CornerView`] has them),
    /// of at most [`FAN_MAX`] in all (`gather_rows` tries no larger star).
    #[inline(always)]
    fn push(&mut self, first: (u32, f64), second: (u32, f64)) {
        debug_assert!(self.len < FAN_MAX);
        let k = self.len & (FAN_MAX - 1);
        self.first[k] = first.0;
        self.first_w[k] = 0.5 * first.1;
        self.second.push(second.0);
        self.second_w[k] = 0.5 * second.1;
        self.len += 1;
    }

    /// The row's length, its entries in `nbrs` and `weights` ascending by `key`, where
    /// the star is a closed fan; `None` where it is not.
    ///
    /// Its loops are indexed: written with zipped iterators they took 0.44M more
    /// instructions on `drop`'s frame 30.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    fn matched_sorted(&mut self, key: impl Fn(u32) -> u32) -> Option<usize> {
        let len = self.len.min(FAN_MAX);
        // Each first neighbour is some triangle's second one, a different one for each.
        let (mut covered, mut sum, mut found) = (0u32, 0u32, true);
        let mut partner = [0u32; FAN_MAX];
        let mut keys = L::filled(u32::MAX);
        for k in 0..len {
            let m = self.second.equal(self.first[k]);
            found &= m != 0;
            covered |= m;
            sum += m;
            partner[k] = m.trailing_zeros();
            keys.push(key(self.first[k]));
        }
        if !found || sum != covered || covered != (1u32 << len) - 1 {
            return None;
        }
        // Keys are distinct (the neighbours are, and `key` is one-to-one): an entry's
        // place is the count of keys below its own (`u32::MAX` past `len`, below none).
        // Each key found again, not kept in an array: with the identity for a key, LLVM
        // made that array a `memcpy` call, around which the vectors were spilled (1.2M
        // instructions on frame 30); a renumbered frame's lookup is in the cache by now.
        for k in 0..len {
            let r = keys.below(key(self.first[k])) as usize & (FAN_MAX - 1);
            // Lane i holds the corner after the vertex of triangle len - 1 - i.
            let m = (len - 1).wrapping_sub(partner[k] as usize) & (FAN_MAX - 1);
            self.nbrs[r] = self.first[k];
            // Two terms: the sum does not depend on their order.
            self.weights[r] = self.first_w[k] + self.second_w[m];
        }
        Some(len)
    }
}

/// Eight `u32` compared with one at a time. Values are pushed in at lane 0, the others
/// moving up a lane and the one in lane 7 dropped.
trait EightLanes: Copy {
    /// Every lane `x`.
    fn filled(x: u32) -> Self;
    /// `x` into lane 0, the others up a lane.
    fn push(&mut self, x: u32);
    /// Bit i set where lane i is `x`.
    fn equal(&self, x: u32) -> u32;
    /// The lanes below `x`.
    fn below(&self, x: u32) -> u32;
}

/// [`EightLanes`] in two SSE2 vectors on x86-64 (part of its baseline), in an array
/// elsewhere.
#[derive(Clone, Copy)]
struct Lanes {
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    v: [std::arch::x86_64::__m128i; 2],
    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    v: [u32; FAN_MAX],
}

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
impl EightLanes for Lanes {
    #[inline(always)]
    fn filled(x: u32) -> Lanes {
        use std::arch::x86_64::_mm_set1_epi32;
        // SAFETY: the intrinsics of `Lanes` need SSE2 alone, which this build enables.
        let v = unsafe { _mm_set1_epi32(x as i32) };
        Lanes { v: [v, v] }
    }

    #[inline(always)]
    fn push(&mut self, x: u32) {
        use std::arch::x86_64::*;
        let [lo, hi] = self.v;
        // SAFETY: as in `Lanes::filled`.
        self.v = unsafe {
            [
                _mm_or_si128(_mm_slli_si128::<4>(lo), _mm_cvtsi32_si128(x as i32)),
                _mm_or_si128(_mm_slli_si128::<4>(hi), _mm_srli_si128::<12>(lo)),
            ]
        };
    }

    #[inline(always)]
    fn equal(&self, x: u32) -> u32 {
        use std::arch::x86_64::*;
        // SAFETY: as in `Lanes::filled`.
        let (lo, hi) = unsafe {
            let x = _mm_set1_epi32(x as i32);
            (
                _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(self.v[0], x))),
                _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(self.v[1], x))),
            )
        };
        (lo | hi << 4) as u32
    }

    #[inline(always)]
    fn below(&self, x: u32) -> u32 {
        use std::arch::x86_64::*;
        // Unsigned order through the signed comparison: both sides' top bit flipped.
        // SAFETY: as in `Lanes::filled`.
        let m = unsafe {
            let bias = _mm_set1_epi32(i32::MIN);
            let x = _mm_set1_epi32((x ^ 0x8000_0000) as i32);
            let lo = _mm_cmpgt_epi32(x, _mm_xor_si128(self.v[0], bias));
            let hi = _mm_cmpgt_epi32(x, _mm_xor_si128(self.v[1], bias));
            _mm_movemask_ps(_mm_castsi128_ps(lo)) | _mm_movemask_ps(_mm_castsi128_ps(hi)) << 4
        };
        u32::from(BITS_SET[(m & 0xff) as usize])
    }
}

/// Bits set in each byte: one load, where x86-64's baseline has no `popcnt`.
#[cfg(target_arch = "x86_64")]
const BITS_SET: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        t[i] = (i as u32).count_ones() as u8;
        i += 1;
    }
    t
};

/// [`EightLanes`] in one AVX2 vector, each lane's top bit flipped (so that AVX2's signed
/// comparison orders them as unsigned), for the gather compiled for AVX2 (ARCHITECTURE.md
/// D29). Only [`gather_rows_avx2`], which runs where the processor has AVX2, makes one.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Lanes256 {
    v: std::arch::x86_64::__m256i,
}

#[cfg(target_arch = "x86_64")]
impl EightLanes for Lanes256 {
    #[inline(always)]
    fn filled(x: u32) -> Lanes256 {
        use std::arch::x86_64::_mm256_set1_epi32;
        // SAFETY: a `Lanes256` is made only where the processor has AVX2 (its docs).
        let v = unsafe { _mm256_set1_epi32((x ^ 0x8000_0000) as i32) };
        Lanes256 { v }
    }

    #[inline(always)]
    fn push(&mut self, x: u32) {
        use std::arch::x86_64::*;
        // SAFETY: as in `Lanes256::filled`.
        self.v = unsafe {
            let up = _mm256_permutevar8x32_epi32(self.v, _mm256_setr_epi32(0, 0, 1, 2, 3, 4, 5, 6));
            let x = _mm256_castsi128_si256(_mm_cvtsi32_si128((x ^ 0x8000_0000) as i32));
            _mm256_blend_epi32::<1>(up, x)
        };
    }

    #[inline(always)]
    fn equal(&self, x: u32) -> u32 {
        use std::arch::x86_64::*;
        // SAFETY: as in `Lanes256::filled`.
        let m = unsafe {
            let x = _mm256_set1_epi32((x ^ 0x8000_0000) as i32);
            _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(self.v, x)))
        };
        m as u32
    }

    #[inline(always)]
    fn below(&self, x: u32) -> u32 {
        use std::arch::x86_64::*;
        // SAFETY: as in `Lanes256::filled`.
        let m = unsafe {
            let x = _mm256_set1_epi32((x ^ 0x8000_0000) as i32);
            _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(x, self.v)))
        };
        u32::from(BITS_SET[(m & 0xff) as usize])
    }
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
impl EightLanes for Lanes {
    #[inline(always)]
    fn filled(x: u32) -> Lanes {
        Lanes { v: [x; FAN_MAX] }
    }

    #[inline(always)]
    fn push(&mut self, x: u32) {
        self.v.copy_within(0..FAN_MAX - 1, 1);
        self.v[0] = x;
    }

    #[inline(always)]
    fn equal(&self, x: u32) -> u32 {
        let mut m = 0u32;
        for (i, &y) in self.v.iter().enumerate() {
            m |= u32::from(y == x) << i;
        }
        m
    }

    #[inline(always)]
    fn below(&self, x: u32) -> u32 {
        self.v.iter().map(|&y| u32::from(y < x)).sum()
    }
}

/// What one incident triangle gives the row of its corner `v`.
struct CornerView {
    /// The neighbour after the next one and the cotangent of the next corner: the edge
    /// v–b is opposite corner a.
    first: (u32, f64),
    /// The next neighbour and the cotangent of the corner after it.
    second: (u32, f64),
    /// The corner's share of the area.
    area: f64,
}

impl TriangleQuantities {
    /// The triangle as its corner `v` sees it (as [`corners_from`] orders the corners),
    /// chosen by comparisons instead of indices into the record.
    #[inline(always)]
    fn seen_from(&self, v: usize) -> CornerView {
        let [x, y, z] = self.vertices;
        let (c, a) = (self.cot, self.area);
        if y as usize == v {
            CornerView {
                first: (x, c[2]),
                second: (z, c[0]),
                area: a[1],
            }
        } else if z as usize == v {
            CornerView {
                first: (y, c[0]),
                second: (x, c[1]),
                area: a[2],
            }
        } else {
            CornerView {
                first: (z, c[1]),
                second: (y, c[2]),
                area: a[0],
            }
        }
    }
}

/// The corner of `tri` that is `v` and the two after it, in order: corner 1 or 2 where
/// it is `v`, else corner 0 (also where none is: a mesh that passed validation has none
/// such). A triangle that repeats `v` (which validation drops) gives the same two
/// neighbours whichever of its corners is taken, and no weight (it has no area).
#[inline(always)]
fn corners_from(tri: [u32; 3], v: usize) -> (usize, usize, usize) {
    if tri[1] as usize == v {
        (1, 2, 0)
    } else if tri[2] as usize == v {
        (2, 0, 1)
    } else {
        (0, 1, 2)
    }
}

/// Appends one finished row of vertex `v` (in its neighbours' key order) to `out`, its
/// neighbours already appended (by the caller, which knows their array). Its sums first,
/// then each column at once: pushed one entry at a time, the running sum waited on its
/// own store and reload at every entry.
#[inline(always)]
fn push_row(
    out: &mut Rows,
    v: usize,
    row: impl Iterator<Item = RowEntry> + Clone,
    area: f64,
    normal: Vec3,
    parts: Parts<'_>,
) {
    let mut closed = true;
    let mut positive = 0f64;
    let mut len = 0u32;
    for (_, w, count) in row.clone() {
        closed &= count == 2;
        positive += w.max(0.0);
        len += 1;
    }
    if parts.weights {
        out.weights.extend(row.clone().map(|e| e.1 as f32));
    }
    let normal = unit_or_zero(normal);
    if let Some(p) = parts.curvature {
        // As CotanLaplacian::row_apply on the stored (f32) weight and area, then Eq. 1.
        let a = area as f32 as f64;
        let d = if a.is_nan() || a <= 0.0 {
            DVec3::ZERO
        } else {
            let pv = p[v].as_dvec3();
            let mut s = DVec3::ZERO;
            for (j, w, _) in row.clone() {
                s += w as f32 as f64 * (pv - p[j as usize].as_dvec3());
            }
            s / a
        };
        let c = normal.dot(d.as_vec3());
        out.curvature.push(if c.is_finite() { c } else { 0.0 });
    }
    if positive_and_finite(positive) {
        out.diffusion
            .extend(row.map(|e| ((e.1 as f32).max(0.0) as f64 / positive) as f32));
    } else {
        let u = 1.0 / len.max(1) as f32;
        out.diffusion.extend(row.map(|_| u));
    }
    out.lens.push(len);
    out.areas.push(area as f32);
    if parts.normals {
        out.normals.push(normal);
    }
    out.closed.push(closed && len > 0);
}

/// `v.normalize_or_zero()`, bit for bit, its test of the reciprocal length (finite and
/// positive) made on its bits ([`positive_and_finite`]).
#[inline(always)]
fn unit_or_zero(v: Vec3) -> Vec3 {
    let rcp = 1.0 / v.length();
    // As `positive_and_finite`: the positive finite `f32` are the bits 1 to `f32::MAX`'s.
    if rcp.to_bits().wrapping_sub(1) < f32::MAX.to_bits() {
        v * rcp
    } else {
        Vec3::ZERO
    }
}

/// `x > 0 && x < ∞` in one comparison of its bits: the positive finite `f64` are those
/// whose bits are 1 (the least subnormal) to `f64::MAX`'s, and 0, the negatives (sign bit
/// set), ∞ and the NaNs are all outside. Written as two comparisons of floats, LLVM made
/// them an `is_finite` of a dozen integer instructions and a sign test.
#[inline(always)]
fn positive_and_finite(x: f64) -> bool {
    x.to_bits().wrapping_sub(1) < f64::MAX.to_bits()
}

/// The rows of the vertices `vs`, ascending by `key` of the neighbour, their triangles'
/// quantities at `quantities(t)`, appended to `out`; rows of at most `limits.fan`
/// triangles (capped at [`FAN_MAX`]) are first tried as a [`Fan`], rows of at most
/// `limits.stack` (capped at [`STACK_ROW_MAX`]) merged in a [`StackRow`], the others by a
/// sort. Every path gives the same rows, bit for bit.
///
/// Where the processor has AVX2, the gather runs compiled for it (ARCHITECTURE.md D29).
fn gather_rows<'q>(
    vt: &VertexTriangles,
    quantities: &impl Fn(u32) -> &'q TriangleQuantities,
    vs: impl Iterator<Item = usize>,
    key: &impl Fn(u32) -> u32,
    parts: Parts<'_>,
    limits: MergeLimits,
    out: &mut Rows,
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 was detected just above.
        unsafe { gather_rows_avx2(vt, quantities, vs, key, parts, limits, out) };
        return;
    }
    gather_rows_as_built::<Lanes>(vt, quantities, vs, key, parts, limits, out)
}

/// [`gather_rows_as_built`] compiled for AVX2 (ARCHITECTURE.md D29): the same operations in
/// the same order, so the same rows bit for bit, in VEX's three-operand encoding. Its
/// arguments are [`gather_rows`]' one by one, not in a struct, whose references LLVM
/// would not know to be unaliased (+0.41M instructions on frame 30).
///
/// # Safety
/// The processor has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gather_rows_avx2<'q>(
    vt: &VertexTriangles,
    quantities: &impl Fn(u32) -> &'q TriangleQuantities,
    vs: impl Iterator<Item = usize>,
    key: &impl Fn(u32) -> u32,
    parts: Parts<'_>,
    limits: MergeLimits,
    out: &mut Rows,
) {
    gather_rows_as_built::<Lanes256>(vt, quantities, vs, key, parts, limits, out)
}

/// [`gather_rows`] as the build targets it (x86-64's baseline there), its fans' corners in
/// lanes `L`, inlined into each of its two compilations.
#[inline(always)]
fn gather_rows_as_built<'q, L: EightLanes>(
    vt: &VertexTriangles,
    quantities: &impl Fn(u32) -> &'q TriangleQuantities,
    vs: impl Iterator<Item = usize>,
    key: &impl Fn(u32) -> u32,
    parts: Parts<'_>,
    limits: MergeLimits,
    out: &mut Rows,
) {
    let fan_max = limits.fan.min(FAN_MAX);
    let stack_max = limits.stack.min(STACK_ROW_MAX);
    let mut stack = StackRow::new();
    let mut fan = Fan::<L>::new();
    let mut row: Vec<RowEntry> = Vec::new();
    let mut faces: Vec<RowEntry> = Vec::new();
    for v in vs {
        let ts = vt.of(v);
        let mut area = 0.0f64;
        let mut normal = Vec3::ZERO;
        if ts.len() <= fan_max {
            fan.clear();
            for &t in ts {
                let q = quantities(t);
                let s = q.seen_from(v);
                fan.push(s.first, s.second);
                area += s.area;
                normal += q.cross;
            }
            if let Some(len) = fan.matched_sorted(key) {
                // All eight lanes copied, in a copy of known size, the ones past the row
                // then cut: a copy of the row's length was a call of `memcpy` (0.3M
                // instructions on frame 30). Room for the lanes past the last row is
                // reserved (`Columns::reserved`).
                let end = out.nbrs.len() + len;
                out.nbrs.extend_from_slice(&fan.nbrs);
                out.nbrs.truncate(end);
                // Every entry of a closed fan has two faces.
                let entries = fan.nbrs[..len]
                    .iter()
                    .zip(&fan.weights[..len])
                    .map(|(&j, &w)| (j, w, 2));
                push_row(out, v, entries, area, normal, parts);
                continue;
            }
            // Summed again, in the same order, by the path that merges this row.
            area = 0.0;
            normal = Vec3::ZERO;
        }
        if ts.len() <= stack_max {
            stack.start();
            for &t in ts {
                let q = quantities(t);
                let s = q.seen_from(v);
                stack.add(s.first.0, 0.5 * s.first.1);
                stack.add(s.second.0, 0.5 * s.second.1);
                area += s.area;
                normal += q.cross;
            }
            stack.sort(key);
            let len = stack.len.min(stack.nbrs.len());
            let entries = stack.nbrs[..len]
                .iter()
                .zip(&stack.weights[..len])
                .zip(&stack.faces[..len])
                .map(|((&j, &w), &c)| (j, w, c));
            out.nbrs.extend(entries.clone().map(|e| e.0));
            push_row(out, v, entries, area, normal, parts);
            continue;
        }
        faces.clear();
        for &t in ts {
            let q = quantities(t);
            let s = q.seen_from(v);
            faces.push((s.first.0, 0.5 * s.first.1, 1));
            faces.push((s.second.0, 0.5 * s.second.1, 1));
            area += s.area;
            normal += q.cross;
        }
        // Stable: equal neighbours keep the incidence order of their contributions.
        faces.sort_by_key(|e| key(e.0));
        row.clear();
        for &(j, w, _) in &faces {
            match row.last_mut() {
                Some(e) if e.0 == j => {
                    e.1 += w;
                    e.2 += 1;
                }
                _ => row.push((j, w, 1)),
            }
        }
        out.nbrs.extend(row.iter().map(|e| e.0));
        push_row(out, v, row.iter().copied(), area, normal, parts);
    }
}

impl CotanLaplacian {
    /// The Laplacian of `mesh` (the [`FrameGeometry`] built and its other parts dropped).
    pub fn from_mesh(mesh: &TriMesh) -> Self {
        let parts = Parts {
            weights: true,
            normals: false,
            curvature: None,
        };
        FrameGeometry::build_by_blocks(mesh, BLOCK, &|j| j, parts, &mut Default::default())
            .laplacian
    }

    /// `Δpos` at every vertex (the mean-curvature normal, `2H n` for outward `n`).
    pub fn apply_positions(&self, positions: &[Vec3]) -> Vec<Vec3> {
        self.map_positions(positions, |_, d| d)
    }

    /// `f(i, Δpos_i)` at every vertex `i`, as [`CotanLaplacian::apply_positions`] gives
    /// `Δpos_i`.
    pub(crate) fn map_positions<T: Copy + Default + Send>(
        &self,
        positions: &[Vec3],
        f: impl Fn(usize, Vec3) -> T + Sync,
    ) -> Vec<T> {
        let mut out = vec![T::default(); positions.len()];
        for_chunks_mut(&mut out, |c, chunk| {
            for (k, o) in chunk.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                *o = f(i, self.row_apply(i, |j| positions[j].as_dvec3()).as_vec3());
            }
        });
        out
    }

    /// `Δf` at every vertex for a scalar field.
    pub fn apply(&self, f: &[f32]) -> Vec<f32> {
        let mut out = vec![0f32; f.len()];
        for_chunks_mut(&mut out, |c, chunk| {
            for (k, o) in chunk.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                *o = self.row_apply(i, |j| DVec3::splat(f[j] as f64)).x as f32;
            }
        });
        out
    }

    #[inline]
    fn row_apply(&self, i: usize, value: impl Fn(usize) -> DVec3) -> DVec3 {
        let a = self.areas[i] as f64;
        if a.is_nan() || a <= 0.0 {
            return DVec3::ZERO;
        }
        let fi = value(i);
        let r = self.adjacency.range(i);
        let mut s = DVec3::ZERO;
        for (&j, &w) in self.adjacency.neighbors[r.clone()]
            .iter()
            .zip(&self.weights[r])
        {
            s += w as f64 * (fi - value(j as usize));
        }
        s / a
    }

    /// The normalised, clamped operator used for diffusion (see the module docs).
    pub fn diffusion_operator(&self) -> DiffusionOperator<'_> {
        DiffusionOperator {
            adjacency: &self.adjacency,
            weights: &self.diffusion_weights,
        }
    }
}

/// The two fields that β steps of Eq. 2 go back and forth between
/// ([`DiffusionOperator::diffuse_in`]), kept from one diffusion to the next: at 1.35M
/// vertices they are 11 MB that the kernel would otherwise map and zero again for every
/// frame of an extraction (ARCHITECTURE.md D24).
#[derive(Debug, Default)]
pub struct DiffusionFields {
    fields: [Vec<f32>; 2],
}

/// Row-stochastic averaging operator: `avg_i(f) = Σ_j ŵ_ij f_j`.
#[derive(Debug, Clone)]
pub struct DiffusionOperator<'a> {
    /// The one-ring of each vertex.
    pub adjacency: &'a VertexAdjacency,
    /// `ŵ_ij`, aligned with `adjacency.neighbors`; every non-empty row sums to 1.
    pub weights: &'a [f32],
}

impl DiffusionOperator<'_> {
    /// One step of Eq. 2: `out_i = f_i − λ Δ̂f_i = (1 − λ) f_i + λ avg_i(f)`.
    ///
    /// Rows that do not fit `f` (offsets descending or past the arrays, a neighbour past
    /// `f`) are read with every index checked, which panics there.
    pub fn step(&self, f: &[f32], lambda: f32, out: &mut [f32]) {
        self.step_with(self.checked_rows(f.len()).as_ref(), f, lambda, out);
    }

    /// β steps of Eq. 2, ping-ponging two buffers (no second one for β = 0); the rows
    /// are checked once for all the steps.
    pub fn diffuse(&self, f: &[f32], beta: usize, lambda: f32) -> Vec<f32> {
        let mut fields = DiffusionFields::default();
        self.diffuse_in(f, beta, lambda, &mut fields);
        let [a, _] = fields.fields;
        a
    }

    /// [`DiffusionOperator::diffuse`] in the arrays of `fields` (another diffusion's,
    /// whatever its size), which hold the result after. The same result.
    pub fn diffuse_in<'f>(
        &self,
        f: &[f32],
        beta: usize,
        lambda: f32,
        fields: &'f mut DiffusionFields,
    ) -> &'f [f32] {
        let [a, b] = &mut fields.fields;
        a.clear();
        a.extend_from_slice(f);
        if beta == 0 {
            return a;
        }
        crate::kept::zeroed_in(b, f.len());
        let rows = self.checked_rows(f.len());
        for _ in 0..beta {
            self.step_with(rows.as_ref(), a, lambda, b);
            std::mem::swap(a, b);
        }
        a
    }

    /// A step by the rows checked for `f` where they were, else with every index checked.
    fn step_with(&self, rows: Option<&CheckedRows<'_>>, f: &[f32], lambda: f32, out: &mut [f32]) {
        match rows {
            Some(rows) => rows.step(f, lambda, out),
            None => self.step_indexed(f, lambda, out),
        }
    }

    /// The rows, once checked to fit vectors of `n` values (ARCHITECTURE.md D26).
    fn checked_rows(&self, n: usize) -> Option<CheckedRows<'_>> {
        let offsets = &self.adjacency.offsets;
        if offsets.len() != n + 1 {
            return None;
        }
        let ascending = offsets.windows(2).all(|w| w[0] <= w[1]);
        let nnz = offsets.last().map_or(0, |&o| o as usize);
        if !ascending || nnz > self.adjacency.neighbors.len() || nnz > self.weights.len() {
            return None;
        }
        // The largest neighbour, not a search for one past n (D30).
        if nnz > 0 && crate::scan::largest(&self.adjacency.neighbors[..nnz]) as usize >= n {
            return None;
        }
        Some(CheckedRows {
            n,
            offsets,
            neighbors: &self.adjacency.neighbors[..nnz],
            weights: &self.weights[..nnz],
        })
    }

    /// [`DiffusionOperator::step`] with every index checked where it is read. The loop
    /// over rows is [`CheckedRows::step`]'s: one loop for both, a closure summing the row,
    /// cost 0.9M more instructions on `drop`'s frame 30.
    fn step_indexed(&self, f: &[f32], lambda: f32, out: &mut [f32]) {
        let adj = self.adjacency;
        for_chunks_mut(out, |c, chunk| {
            let lo = c * CHUNK;
            let offs = &adj.offsets[lo..lo + chunk.len() + 1];
            for ((o, w), &fi) in chunk.iter_mut().zip(offs.windows(2)).zip(&f[lo..]) {
                let (s, e) = (w[0] as usize, w[1] as usize);
                if s == e {
                    *o = fi;
                    continue;
                }
                let mut avg = 0f32;
                for (&j, &wj) in adj.neighbors[s..e].iter().zip(&self.weights[s..e]) {
                    avg += wj * f[j as usize];
                }
                *o = fi + lambda * (avg - fi);
            }
        });
    }
}

/// The rows of a [`DiffusionOperator`] checked to fit vectors of `n` values: `n + 1`
/// `offsets` that ascend, and every neighbour of the first `offsets[n]` entries (the
/// length of `neighbors` and `weights`) below `n`. Only
/// [`DiffusionOperator::checked_rows`] makes one.
struct CheckedRows<'a> {
    n: usize,
    offsets: &'a [u32],
    neighbors: &'a [u32],
    weights: &'a [f32],
}

impl CheckedRows<'_> {
    /// [`DiffusionOperator::step`], each row's sum in the same order, without a bounds
    /// check per entry (ARCHITECTURE.md D26), for `f` of `n` values (a shorter `f`, or an
    /// `out` of more rows, panics at the checked slicing).
    fn step(&self, f: &[f32], lambda: f32, out: &mut [f32]) {
        let (offsets, neighbors, weights) = (self.offsets, self.neighbors, self.weights);
        let f = &f[..self.n];
        for_chunks_mut(out, |c, chunk| {
            let lo = c * CHUNK;
            let offs = &offsets[lo..lo + chunk.len() + 1];
            for ((o, w), &fi) in chunk.iter_mut().zip(offs.windows(2)).zip(&f[lo..]) {
                let (s, e) = (w[0] as usize, w[1] as usize);
                if s == e {
                    *o = fi;
                    continue;
                }
                // SAFETY: `offsets` ascend to at most `neighbors.len()` (which is
                // `weights.len()`), so s ≤ k < e ≤ that length for every k read here, and
                // every neighbour is below n = f.len() (both checked in `checked_rows`,
                // f sliced to n above). The weight is read as volatile only so that LLVM
                // does not pair the loads of a six-entry row into vectors (12 more
                // instructions a row).
                let term = |k: usize| unsafe {
                    let j = *neighbors.get_unchecked(k) as usize;
                    std::ptr::read_volatile(weights.as_ptr().add(k)) * *f.get_unchecked(j)
                };
                let mut avg = 0f32;
                if e - s == 6 {
                    // Most rows of a surface mesh: a loop of known length, unrolled.
                    for k in s..s + 6 {
                        avg += term(k);
                    }
                } else {
                    for k in s..e {
                        avg += term(k);
                    }
                }
                *o = fi + lambda * (avg - fi);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::VertexAdjacency;
    use crate::synth::{grid_plane, icosphere};

    #[test]
    fn linear_precision_on_an_irregular_flat_grid() {
        // Jittered grid: the cotangent Laplacian of a linear function vanishes at interior
        // vertices, whatever the triangle shapes.
        let m = grid_plane(24, 24, 1.0, 0.35, 7);
        let lap = CotanLaplacian::from_mesh(&m);
        let f: Vec<f32> = m
            .positions
            .iter()
            .map(|p| 3.0 * p.x - 2.0 * p.y + 0.5)
            .collect();
        let lf = lap.apply(&f);
        let lp = lap.apply_positions(&m.positions);
        let boundary = crate::synth::grid_boundary(24, 24);
        let mut checked = 0;
        for i in 0..m.positions.len() {
            if boundary[i] {
                continue;
            }
            assert!(lf[i].abs() < 2e-3, "vertex {i}: Δf = {}", lf[i]);
            assert!(lp[i].length() < 2e-3, "vertex {i}: Δp = {}", lp[i]);
            checked += 1;
        }
        assert!(checked > 400);
    }

    #[test]
    fn areas_sum_to_the_surface_area() {
        let m = icosphere(0.5, 3);
        let lap = CotanLaplacian::from_mesh(&m);
        let total: f64 = lap.areas.iter().map(|&a| a as f64).sum();
        let exact = crate::mesh::measures::surface_area(&m);
        assert!((total - exact).abs() < 1e-4 * exact);
    }

    #[test]
    fn diffusion_is_a_convex_average_and_preserves_constants() {
        let m = grid_plane(10, 10, 1.0, 0.3, 3);
        let lap = CotanLaplacian::from_mesh(&m);
        let d = lap.diffusion_operator();
        for i in 0..m.positions.len() {
            let s: f32 = d.weights[lap.adjacency.range(i)].iter().sum();
            assert!((s - 1.0).abs() < 1e-5);
            assert!(d.weights[lap.adjacency.range(i)].iter().all(|&w| w >= 0.0));
        }
        let c = vec![4.25f32; m.positions.len()];
        let out = d.diffuse(&c, 20, 1.0);
        assert!(out.iter().all(|&x| (x - 4.25).abs() < 1e-5));
        // A spike never overshoots its range.
        let mut spike = vec![0f32; m.positions.len()];
        spike[55] = 1.0;
        let out = d.diffuse(&spike, 50, 1.0);
        assert!(out.iter().all(|&x| (0.0..=1.0).contains(&x)));
    }

    /// Diffused in the fields of another diffusion, of more and of fewer vertices, the
    /// bits of fresh fields, for β = 0 (a copy), odd and even.
    #[test]
    fn diffusion_in_another_s_fields_has_the_bits_of_fresh_ones() {
        let (small, large) = (icosphere(1.0, 2), grid_plane(30, 20, 1.0, 0.3, 5));
        let field = |m: &TriMesh| -> Vec<f32> {
            m.positions
                .iter()
                .map(|p| (3.0 * p.x).sin() + p.y * p.z)
                .collect()
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (m, other) in [(&small, &large), (&large, &small)] {
            let (lap, other_lap) = (
                CotanLaplacian::from_mesh(m),
                CotanLaplacian::from_mesh(other),
            );
            let d = lap.diffusion_operator();
            let f = field(m);
            for beta in [0, 3, 4] {
                let fresh = d.diffuse(&f, beta, 0.7);
                assert_ne!(beta > 0, bits(&fresh) == bits(&f), "β {beta}");
                let mut fields = DiffusionFields::default();
                other_lap
                    .diffusion_operator()
                    .diffuse_in(&field(other), 5, 0.5, &mut fields);
                let kept = d.diffuse_in(&f, beta, 0.7, &mut fields);
                assert_eq!(bits(kept), bits(&fresh), "β {beta}");
            }
        }
    }

    #[test]
    fn checked_rows_step_as_every_index_checked_does_bit_for_bit() {
        // Rows of 3 to 8 entries (a bounded, jittered grid and a sphere's 5s and 6s), so
        // the six-entry path and the general one both run, over several steps.
        for m in [grid_plane(12, 9, 1.0, 0.3, 5), icosphere(0.7, 2)] {
            let lap = CotanLaplacian::from_mesh(&m);
            let d = lap.diffusion_operator();
            let n = m.positions.len();
            let lens: std::collections::BTreeSet<usize> =
                (0..n).map(|i| lap.adjacency.range(i).len()).collect();
            assert!(lens.contains(&6) && lens.len() > 1, "{lens:?}");
            let mut rng = crate::synth::SplitMix64(99);
            let f: Vec<f32> = (0..n)
                .map(|_| (rng.next_u64() % 2001) as f32 / 1000.0 - 1.0)
                .collect();
            let rows = d.checked_rows(n).expect("a Laplacian's rows fit its mesh");
            let (mut a, mut b) = (f.clone(), f.clone());
            for _ in 0..7 {
                let (mut fast, mut slow) = (vec![0f32; n], vec![0f32; n]);
                rows.step(&a, 0.6, &mut fast);
                d.step_indexed(&b, 0.6, &mut slow);
                assert!(fast
                    .iter()
                    .zip(&slow)
                    .all(|(x, y)| x.to_bits() == y.to_bits()));
                (a, b) = (fast, slow);
            }
            let diffused = d.diffuse(&f, 7, 0.6);
            assert!(diffused
                .iter()
                .zip(&a)
                .all(|(x, y)| x.to_bits() == y.to_bits()));
        }
    }

    #[test]
    fn rows_that_do_not_fit_are_not_read_unchecked() {
        let m = grid_plane(4, 4, 1.0, 0.0, 1);
        let lap = CotanLaplacian::from_mesh(&m);
        let n = m.positions.len();
        let weights = lap.diffusion_weights.clone();
        let check = |adjacency: &VertexAdjacency, weights: &[f32], len: usize| {
            DiffusionOperator { adjacency, weights }
                .checked_rows(len)
                .is_some()
        };
        assert!(check(&lap.adjacency, &weights, n));
        // A neighbour past the values, descending offsets, offsets past the arrays, too
        // few weights, values of another length: each is refused.
        let mut past = lap.adjacency.clone();
        past.neighbors[3] = n as u32;
        assert!(!check(&past, &weights, n));
        let mut descending = lap.adjacency.clone();
        descending.offsets.swap(2, 3);
        assert!(!check(&descending, &weights, n));
        let mut long = lap.adjacency.clone();
        *long.offsets.last_mut().expect("rows") += 1;
        assert!(!check(&long, &weights, n));
        assert!(!check(&lap.adjacency, &weights[..weights.len() - 1], n));
        assert!(!check(&lap.adjacency, &weights, n - 1));
        // Such an operator is read with its indices checked: a neighbour past the values
        // panics there, as indexing does, instead of reading past them.
        let step = std::panic::catch_unwind(|| {
            let d = DiffusionOperator {
                adjacency: &past,
                weights: &weights,
            };
            d.diffuse(&vec![1.0; n], 2, 0.5)
        });
        assert!(step.is_err());
    }

    #[test]
    fn a_stack_row_is_what_a_linear_search_of_the_row_gives() {
        // Rows of up to 40 contributions (past the 32 entries a row holds) to neighbours
        // that often share a slot, and a row after the tags wrap, whose tag is that of a
        // first row of the same neighbours: each entry is its neighbour's contributions
        // summed in order, the entries in first-contribution order.
        let slot = |j: u32| j.wrapping_mul(0x9E37_79B1) >> (32 - SLOTS.trailing_zeros());
        let same_slot: Vec<u32> = (0..100_000).filter(|&j| slot(j) == 5).take(40).collect();
        assert_eq!(same_slot.len(), 40);
        let mut rng = crate::synth::SplitMix64(12345);
        let mut next = |m: u64| rng.next_u64() % m;
        let check = |stack: &mut StackRow, adds: &[(u32, f64)], what: &str| {
            stack.start();
            let mut oracle: Vec<RowEntry> = Vec::new();
            for &(j, w) in adds {
                stack.add(j, w);
                let full = oracle.len() == 2 * STACK_ROW_MAX;
                match oracle.iter_mut().find(|e| e.0 == j) {
                    Some(e) => {
                        e.1 += w;
                        e.2 += 1;
                    }
                    None if !full => oracle.push((j, w, 1)),
                    None => {}
                }
            }
            let got: Vec<RowEntry> = (0..stack.len)
                .map(|k| (stack.nbrs[k], stack.weights[k], stack.faces[k]))
                .collect();
            let same = |a: &RowEntry, b: &RowEntry| {
                a.0 == b.0 && a.1.to_bits() == b.1.to_bits() && a.2 == b.2
            };
            assert!(
                got.len() == oracle.len() && got.iter().zip(&oracle).all(|(a, b)| same(a, b)),
                "{what}: {got:?} != {oracle:?}"
            );
        };
        let mut stack = StackRow::new();
        for r in 0..3000 {
            let adds: Vec<(u32, f64)> = (0..next(41))
                .map(|_| {
                    let j = match next(3) {
                        0 => same_slot[next(40) as usize],
                        1 => next(12) as u32,
                        _ => next(1 << 20) as u32,
                    };
                    (j, next(1000) as f64 / 7.0 - 50.0)
                })
                .collect();
            check(&mut stack, &adds, &format!("row {r}"));
        }
        let mut stack = StackRow::new();
        let first: Vec<(u32, f64)> = (0..32).map(|k| (1000 + k, k as f64)).collect();
        check(&mut stack, &first, "first row");
        stack.row = (u32::MAX >> ROW_SHIFT) - 1;
        let again: Vec<(u32, f64)> = first.iter().rev().map(|&(j, w)| (j, w + 0.5)).collect();
        check(&mut stack, &again, "the row after the wrap");
        assert_eq!(stack.row, 1, "the tags started again");
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn a_quad_of_triangles_gets_each_one_s_quantities_bit_for_bit() {
        // Corners drawn from every kind of triangle `quantities` tells apart: acute,
        // obtuse, right (a cotangent of exactly 0), flat (collinear or a repeated corner,
        // the early return), of tiny and huge extents, and with infinite or NaN
        // coordinates (which validation refuses, but the lanes must still agree); each
        // quad's four records equal the scalar ones in every bit.
        if !quad::available() {
            eprintln!("skipped the quads of triangles: this processor has no AVX");
            return;
        }
        let mut rng = crate::synth::SplitMix64(2028);
        let mut next = |m: u64| rng.next_u64() % m;
        let mut positions = vec![
            Vec3::ZERO,
            Vec3::X,
            Vec3::Y,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.5, 0.01, 0.0),
            Vec3::new(f32::INFINITY, 0.0, 0.0),
            Vec3::new(0.0, f32::NAN, 1.0),
            Vec3::new(f32::MAX, -f32::MAX, f32::MAX),
            Vec3::new(1e-30, 2e-30, 0.0),
            Vec3::new(f32::MIN_POSITIVE, 0.0, f32::MIN_POSITIVE),
        ];
        for _ in 0..300 {
            let scale = [1e-20f32, 1e-3, 1.0, 1e3, 1e18][next(5) as usize];
            let c = |x: u64| (x as f32 / 500.0 - 1.0) * scale;
            positions.push(Vec3::new(c(next(1000)), c(next(1000)), c(next(1000))));
        }
        // Heights about the flat test's threshold (twice the area 1e-12 of the longest
        // edge's squared length), on both sides of it.
        let mut triangles = Vec::new();
        for k in 0..200 {
            let h = 1e-12 * (0.5 + k as f32 / 200.0);
            let v = positions.len() as u32;
            positions.extend([Vec3::ZERO, Vec3::X, Vec3::new(0.5, h, 0.0)]);
            triangles.push([v, v + 1, v + 2]);
        }
        let n = positions.len() as u64;
        for _ in 0..20_000 {
            let mut t = [next(n) as u32, next(n) as u32, next(n) as u32];
            if next(8) == 0 {
                t[2] = t[next(2) as usize]; // a repeated corner
            }
            triangles.push(t);
        }
        let mesh = TriMesh {
            positions,
            triangles,
        };
        // Every bit, but a NaN's sign and payload: LLVM's arithmetic does not fix which
        // operand's NaN an operation returns, and NaN corners never pass validation.
        let bits = |q: &TriangleQuantities| {
            let f64_bits = |x: f64| if x.is_nan() { u64::MAX } else { x.to_bits() };
            let f32_bits = |x: f32| if x.is_nan() { u32::MAX } else { x.to_bits() };
            (
                q.vertices,
                q.cot.map(f64_bits),
                q.area.map(f64_bits),
                q.cross.to_array().map(f32_bits),
            )
        };
        let (mut kept, mut flat) = (0, 0);
        for p in mesh.triangles.chunks_exact(4) {
            let t = [p[0], p[1], p[2], p[3]];
            // SAFETY: AVX, checked at the test's start.
            let quad = unsafe { quad::quantities_quad(&mesh, t) };
            for (q, &t) in quad.iter().zip(p) {
                let one = quantities(&mesh, t);
                assert_eq!(bits(q), bits(&one), "triangle {t:?}");
                if one.cot == [0.0; 3] {
                    flat += 1;
                } else {
                    kept += 1;
                }
            }
        }
        assert!(kept > 5_000 && flat > 1_000, "{kept} kept, {flat} flat");
        let swept = |k: usize| quantities(&mesh, mesh.triangles[k]).cot == [0.0; 3];
        assert!(swept(0) && !swept(199), "the sweep crosses the flat test");
        // The mesh's records, made four at a time, are those made one at a time (the
        // last `m % 4` one at a time too).
        let mut tg = TriangleGeometry {
            triangles: Vec::new(),
        };
        for m in [0, 1, 2, 3, 4, 5, 7, 8, mesh.triangles.len()] {
            tg.fill(&mesh, m, |k| k, false);
            let each: Vec<_> = mesh.triangles[..m]
                .iter()
                .map(|&t| bits(&quantities(&mesh, t)))
                .collect();
            assert_eq!(tg.triangles.iter().map(bits).collect::<Vec<_>>(), each);
        }
    }

    /// Runs `check` of [`Lanes256`] where the processor has AVX2, and says it did not
    /// where it has not.
    #[cfg(target_arch = "x86_64")]
    fn where_avx2(check: impl FnOnce()) {
        if std::is_x86_feature_detected!("avx2") {
            check();
        } else {
            eprintln!("skipped the AVX2 lanes: this processor has no AVX2");
        }
    }

    /// Each kind of [`EightLanes`] holds what an array shifted by hand holds, and finds
    /// the same lanes equal to and below a value, on values around the top bit (which
    /// [`Lanes256`] flips) and the ends of `u32`.
    #[test]
    fn eight_lanes_are_an_array_shifted_by_hand() {
        fn check<L: EightLanes>() {
            let mut rng = crate::synth::SplitMix64(77);
            let edges = [
                0,
                1,
                0x7fff_ffff,
                0x8000_0000,
                0x8000_0001,
                u32::MAX - 1,
                u32::MAX,
            ];
            let value = |r: &mut crate::synth::SplitMix64| match r.next_u64() % 3 {
                0 => edges[(r.next_u64() % 7) as usize],
                1 => (r.next_u64() % 10) as u32,
                _ => r.next_u64() as u32,
            };
            for round in 0..2000 {
                let fill = value(&mut rng);
                let (mut lanes, mut model) = (L::filled(fill), [fill; FAN_MAX]);
                for _ in 0..rng.next_u64() % 12 {
                    let x = value(&mut rng);
                    lanes.push(x);
                    model.copy_within(0..FAN_MAX - 1, 1);
                    model[0] = x;
                }
                for _ in 0..8 {
                    let x = match rng.next_u64() % 2 {
                        0 => model[(rng.next_u64() % 8) as usize],
                        _ => value(&mut rng),
                    };
                    let equal = (0..FAN_MAX).fold(0, |m, i| m | u32::from(model[i] == x) << i);
                    let below = model.iter().filter(|&&y| y < x).count() as u32;
                    assert_eq!(lanes.equal(x), equal, "round {round}, {model:?} = {x}");
                    assert_eq!(lanes.below(x), below, "round {round}, {model:?} < {x}");
                }
            }
        }
        check::<Lanes>();
        #[cfg(target_arch = "x86_64")]
        where_avx2(check::<Lanes256>);
    }

    #[test]
    fn a_fan_is_matched_exactly_where_it_is_closed_and_gives_the_table_s_row() {
        // Random stars of up to 8 triangles over few neighbours (so that corners repeat,
        // are missing or are paired wrongly), among them closed fans (a cyclic order of
        // distinct neighbours, shuffled), some with the neighbour u32::MAX - 1 that the
        // fan keeps past its stars: a fan is matched exactly where every corner before the
        // vertex is the corner after it of one other triangle (and is not that neighbour
        // in a star of fewer than 8), and then its row is the table's, sorted, with two
        // faces to each entry.
        // With the lanes of each build, and those of the gather compiled for AVX2 where
        // the processor has it.
        fans_are_matched_where_closed::<Lanes>();
        #[cfg(target_arch = "x86_64")]
        where_avx2(fans_are_matched_where_closed::<Lanes256>);
    }

    fn fans_are_matched_where_closed<L: EightLanes>() {
        let mut rng = crate::synth::SplitMix64(2027);
        let mut next = |m: u64| rng.next_u64() % m;
        let mut fan = Fan::<L>::new();
        let mut stack = StackRow::new();
        let key = |j: u32| j.wrapping_mul(2_654_435_761) ^ 0x5555;
        let (mut matched, mut refused) = (0, 0);
        for r in 0..20_000 {
            let k = 1 + next(FAN_MAX as u64) as usize;
            let corners: Vec<(u32, u32)> = if next(2) == 0 {
                let mut ring: Vec<u32> = Vec::new();
                while ring.len() < k {
                    let j = match next(20) {
                        0 => u32::MAX - 1,
                        _ => next(50) as u32,
                    };
                    if !ring.contains(&j) {
                        ring.push(j);
                    }
                }
                let mut c: Vec<(u32, u32)> = (0..k).map(|i| (ring[i], ring[(i + 1) % k])).collect();
                for i in (1..k).rev() {
                    c.swap(i, next(i as u64 + 1) as usize);
                }
                c
            } else {
                (0..k).map(|_| (next(6) as u32, next(6) as u32)).collect()
            };
            let ws: Vec<(f64, f64)> = (0..k)
                .map(|_| {
                    (
                        next(1000) as f64 / 7.0 - 50.0,
                        next(1000) as f64 / 3.0 - 90.0,
                    )
                })
                .collect();
            fan.clear();
            stack.start();
            for (&(a, b), &(wa, wb)) in corners.iter().zip(&ws) {
                fan.push((a, wa), (b, wb));
                stack.add(a, 0.5 * wa);
                stack.add(b, 0.5 * wb);
            }
            let closed = corners.iter().all(|&(a, _)| {
                corners.iter().filter(|&&(_, b)| b == a).count() == 1
                    && corners.iter().filter(|&&(x, _)| x == a).count() == 1
            });
            // A neighbour u32::MAX - 1 matches the lanes past a star of fewer than 8.
            let padded = k < FAN_MAX && corners.iter().any(|&(a, _)| a == u32::MAX - 1);
            let got = fan.matched_sorted(key);
            assert_eq!(got.is_some(), closed && !padded, "star {r}: {corners:?}");
            let Some(len) = got else {
                refused += 1;
                continue;
            };
            matched += 1;
            stack.sort(key);
            assert_eq!(len, stack.len, "star {r}");
            for e in 0..len {
                assert_eq!(fan.nbrs[e], stack.nbrs[e], "star {r}, entry {e}");
                assert_eq!(
                    fan.weights[e].to_bits(),
                    stack.weights[e].to_bits(),
                    "star {r}"
                );
                assert_eq!(stack.faces[e], 2, "star {r}");
            }
        }
        assert!(
            matched > 5000 && refused > 5000,
            "{matched} matched, {refused} refused"
        );
    }

    #[test]
    fn unit_or_zero_is_normalize_or_zero_bit_for_bit() {
        let special = [
            0.0,
            -0.0,
            1e-30,
            -1e-40,
            f32::MIN_POSITIVE,
            1.0,
            -3.5,
            1e19,
            3e38,
            f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let mut rng = crate::synth::SplitMix64(7);
        let mut pick = || special[(rng.next_u64() % special.len() as u64) as usize];
        for _ in 0..20_000 {
            let v = Vec3::new(pick(), pick(), pick());
            let (a, b) = (unit_or_zero(v), v.normalize_or_zero());
            assert_eq!(
                a.to_array().map(f32::to_bits),
                b.to_array().map(f32::to_bits),
                "{v}"
            );
        }
    }

    /// The test on the bits is `x > 0 && x < ∞` on every kind of `f64`: zeros, subnormals,
    /// the ends of the normal range, infinities and NaNs of either sign, and random bits.
    #[test]
    fn positive_and_finite_is_the_two_comparisons() {
        let special = [
            0.0,
            -0.0,
            f64::from_bits(1),
            -f64::from_bits(1),
            f64::MIN_POSITIVE,
            1.0,
            -1.0,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
            f64::from_bits(u64::MAX),
        ];
        let mut rng = crate::synth::SplitMix64(11);
        let random = (0..100_000).map(|_| f64::from_bits(rng.next_u64()));
        for x in special.into_iter().chain(random) {
            assert_eq!(
                positive_and_finite(x),
                x > 0.0 && x < f64::INFINITY,
                "{x:e}"
            );
        }
    }

    #[test]
    fn high_valence_closed_stars() {
        // A closed double cone: two fans of 70 triangles around two apexes.
        let k = 70u32;
        let mut positions = vec![Vec3::Z, -Vec3::Z];
        for i in 0..k {
            let a = i as f32 / k as f32 * std::f32::consts::TAU;
            positions.push(Vec3::new(a.cos(), a.sin(), 0.0));
        }
        let mut triangles = Vec::new();
        for i in 0..k {
            let (p, q) = (2 + i, 2 + (i + 1) % k);
            triangles.push([0, p, q]);
            triangles.push([1, q, p]);
        }
        let m = TriMesh {
            positions,
            triangles,
        };
        let g = FrameGeometry::build(&m);
        let reference = VertexAdjacency::from_mesh(&m);
        assert_eq!(g.laplacian.adjacency.offsets, reference.offsets);
        assert_eq!(g.laplacian.adjacency.neighbors, reference.neighbors);
        assert!(g.closed_star.iter().all(|&c| c));
        assert_eq!(g.laplacian.adjacency.of(0).len(), k as usize);
        let d = g.laplacian.diffusion_operator();
        let s: f32 = d.weights[g.laplacian.adjacency.range(0)].iter().sum();
        assert!((s - 1.0).abs() < 1e-5);
        // The apexes are symmetric: equal weights to every rim vertex.
        let w0 = &g.laplacian.weights[g.laplacian.adjacency.range(0)];
        assert!(w0.iter().all(|&w| (w - w0[0]).abs() < 1e-4 * w0[0].abs()));
    }

    #[test]
    fn degenerate_triangles_give_finite_values() {
        let mut m = grid_plane(6, 6, 1.0, 0.0, 0);
        // Collapse one vertex onto its neighbour and add a zero-area sliver.
        m.positions[8] = m.positions[9];
        let n = m.positions.len() as u32;
        m.positions.push(m.positions[3]);
        m.triangles.push([3, 4, n]);
        let lap = CotanLaplacian::from_mesh(&m);
        assert!(lap.weights.iter().all(|w| w.is_finite()));
        assert!(lap.areas.iter().all(|a| a.is_finite() && *a >= 0.0));
        let lp = lap.apply_positions(&m.positions);
        assert!(lp.iter().all(|p| p.is_finite()));
    }

    /// A jittered 150 × 100 grid with waves (15k vertices).
    fn wavy_grid() -> TriMesh {
        let mut grid = grid_plane(150, 100, 1.0, 0.3, 5);
        for p in grid.positions.iter_mut() {
            p.z = 0.05 * (9.0 * p.x).sin() * (7.0 * p.y).cos();
        }
        grid
    }

    /// A flat grid with a repeated point, a sliver, a third face on an edge and an
    /// isolated vertex.
    fn odd_plane() -> TriMesh {
        let mut odd = grid_plane(100, 90, 1.0, 0.0, 0);
        odd.positions[8] = odd.positions[9];
        let k = odd.positions.len() as u32;
        odd.positions.push(odd.positions[3]);
        odd.positions.push(glam::Vec3::splat(5.0));
        odd.triangles.push([3, 4, k]);
        odd.triangles.push([0, 1, k]);
        odd
    }

    /// Bitwise equality of two frame geometries.
    fn same_bits(a: &FrameGeometry, b: &FrameGeometry) -> bool {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (la, lb) = (&a.laplacian, &b.laplacian);
        la.adjacency.offsets == lb.adjacency.offsets
            && la.adjacency.neighbors == lb.adjacency.neighbors
            && bits(&la.weights) == bits(&lb.weights)
            && bits(&la.diffusion_weights) == bits(&lb.diffusion_weights)
            && bits(&la.areas) == bits(&lb.areas)
            && a.normals
                .iter()
                .map(|n| n.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
                == b.normals
                    .iter()
                    .map(|n| n.to_array().map(f32::to_bits))
                    .collect::<Vec<_>>()
            && a.closed_star == b.closed_star
            && bits(&a.curvature) == bits(&b.curvature)
    }

    /// Rows `a` equal `b` entry for entry and bit for bit, `what` naming them if not.
    fn assert_same_rows(a: &Rows, b: &Rows, what: &str) {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let vec_bits = |v: &[Vec3]| {
            v.iter()
                .map(|x| x.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(a.lens, b.lens, "{what}");
        assert_eq!(a.nbrs, b.nbrs, "{what}");
        assert_eq!(bits(&a.weights), bits(&b.weights), "{what}");
        assert_eq!(bits(&a.diffusion), bits(&b.diffusion), "{what}");
        assert_eq!(bits(&a.curvature), bits(&b.curvature), "{what}");
        assert_eq!(bits(&a.areas), bits(&b.areas), "{what}");
        assert_eq!(vec_bits(&a.normals), vec_bits(&b.normals), "{what}");
        assert_eq!(a.closed, b.closed, "{what}");
    }

    #[test]
    fn merging_as_a_fan_by_search_and_by_sort_give_the_same_rows() {
        // A sphere with a third and a fourth face on one edge (summed in incidence order
        // by every path, a fan refused there) and an apex of 40 faces (sorted by all: the
        // fan is for rows of at most 8 faces, the search for rows of at most 16).
        let mut m = icosphere(1.0, 2);
        let [a, b, _] = m.triangles[0];
        let n = m.positions.len() as u32;
        m.positions.push(Vec3::splat(2.0));
        m.positions.push(Vec3::new(2.0, -1.0, 0.5));
        m.triangles.push([a, b, n]);
        m.triangles.push([b, a, n + 1]);
        let apex = m.positions.len() as u32;
        m.positions.push(Vec3::new(0.0, 0.0, 3.0));
        let rim: Vec<u32> = (0..40)
            .map(|i| {
                let t = i as f32 / 40.0 * std::f32::consts::TAU;
                m.positions
                    .push(Vec3::new(t.cos(), t.sin(), 2.5 + 0.1 * (3.0 * t).sin()));
                apex + 1 + i
            })
            .collect();
        for i in 0..40 {
            m.triangles.push([apex, rim[i], rim[(i + 1) % 40]]);
        }
        let vt = VertexTriangles::build(&m);
        let tg = TriangleGeometry::build(&m);
        let n = m.positions.len();
        let at = |t: u32| &tg.triangles[t as usize];
        let rows = |fan, stack| {
            let mut out = Rows::with_room(n, Parts::all(&m));
            let limits = MergeLimits { fan, stack };
            gather_rows(&vt, &at, 0..n, &|j| j, Parts::all(&m), limits, &mut out);
            out
        };
        let (fan, search, sort) = (rows(FAN_MAX, 0), rows(0, usize::MAX), rows(0, 0));
        for (other, what) in [(&fan, "fan"), (&search, "table")] {
            assert_same_rows(other, &sort, what);
        }
        // Compiled for AVX2 where the processor has it (D29), the gather gives the rows
        // of the gather as built, on each path.
        for (fan, stack) in [
            (FAN_MAX, 0),
            (0, usize::MAX),
            (0, 0),
            (FAN_MAX, STACK_ROW_MAX),
        ] {
            let mut built = Rows::with_room(n, Parts::all(&m));
            let limits = MergeLimits { fan, stack };
            let (vs, key) = (0..n, &|j| j);
            gather_rows_as_built::<Lanes>(&vt, &at, vs, key, Parts::all(&m), limits, &mut built);
            assert_same_rows(
                &rows(fan, stack),
                &built,
                &format!("fan {fan}, stack {stack}"),
            );
        }
        assert!(!search.closed[a as usize] && search.closed[m.triangles[5][2] as usize]);
        // Rows ascend by neighbour, and the apex's has its 40 rim vertices.
        let mut e = 0;
        for &l in &search.lens {
            let r = &search.nbrs[e..e + l as usize];
            assert!(r.windows(2).all(|w| w[0] < w[1]));
            e += l as usize;
        }
        assert_eq!(search.lens[apex as usize], 40);
    }

    /// The rows of a mesh numbered again, in its former indices' order, are the rows of
    /// the mesh as it was numbered, entry for entry and bit for bit.
    #[test]
    fn rows_of_a_renumbered_mesh_are_the_rows_as_numbered() {
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut grid = wavy_grid();
        // A fin, so that one row is merged by the sort, and a star of 40 faces.
        let [a, b, _] = grid.triangles[77];
        grid.positions.push(glam::Vec3::new(0.5, 0.5, 0.4));
        grid.triangles.push([a, b, grid.positions.len() as u32 - 1]);
        for mesh in [grid, icosphere(1.0, 2)] {
            let before = FrameGeometry::build(&mesh);
            // Blocks of the renumbered mesh: one block and several.
            let n = mesh.positions.len() as u32;
            let new_of: Vec<u32> = (0..n).map(|v| (v * 7919) % n).collect();
            let (r, old_of) = crate::mesh::order::renumbered(mesh.clone(), &new_of);
            for block in [usize::MAX, CHUNK] {
                let key = |j: u32| old_of[j as usize];
                let after = FrameGeometry::build_by_blocks(
                    &r,
                    block,
                    &key,
                    Parts::all(&r),
                    &mut Default::default(),
                );
                let (lb, la) = (&before.laplacian, &after.laplacian);
                for (new, &old) in old_of.iter().enumerate() {
                    let (ro, rn) = (lb.adjacency.range(old as usize), la.adjacency.range(new));
                    let mapped: Vec<u32> = la.adjacency.neighbors[rn.clone()]
                        .iter()
                        .map(|&j| old_of[j as usize])
                        .collect();
                    assert_eq!(mapped, lb.adjacency.neighbors[ro.clone()], "vertex {old}");
                    assert_eq!(bits(&la.weights[rn.clone()]), bits(&lb.weights[ro.clone()]));
                    assert_eq!(
                        bits(&la.diffusion_weights[rn]),
                        bits(&lb.diffusion_weights[ro])
                    );
                    assert_eq!(la.areas[new].to_bits(), lb.areas[old as usize].to_bits());
                    let (na, nb) = (after.normals[new], before.normals[old as usize]);
                    assert_eq!(
                        na.to_array().map(f32::to_bits),
                        nb.to_array().map(f32::to_bits)
                    );
                    assert_eq!(after.closed_star[new], before.closed_star[old as usize]);
                    assert_eq!(
                        after.curvature[new].to_bits(),
                        before.curvature[old as usize].to_bits()
                    );
                }
            }
        }
    }

    #[test]
    fn blocks_of_vertices_give_the_bits_of_one_pass() {
        // A wavy grid with its vertices shuffled (so triangles straddle blocks), a sphere,
        // and the degenerate additions of the test above: a repeated point, a sliver, a
        // third face on an edge and an isolated vertex.
        let grid = wavy_grid();
        let shuffled = crate::mesh::order::shuffled(grid.clone(), 7919);
        let odd = odd_plane();
        // The shuffled grid numbered again in the order its triangles first use its
        // vertices: its rows are appended as made, the others' counted and placed.
        let first_use = crate::mesh::order::first_use_order(&shuffled).unwrap();
        let (in_order, _) = crate::mesh::order::renumbered(shuffled.clone(), &first_use);
        let identity = |m: &TriMesh, block: usize| {
            by_first_triangle(&VertexTriangles::build(m), 2 * block)
                .0
                .is_none()
        };
        assert!(identity(&in_order, CHUNK) && !identity(&shuffled, CHUNK));
        for mesh in [grid, shuffled, in_order, icosphere(1.0, 5), odd] {
            let whole = FrameGeometry::build_by_blocks(
                &mesh,
                usize::MAX,
                &|j| j,
                Parts::all(&mesh),
                &mut Default::default(),
            );
            // Blocks are whole chunks: every mesh here spans two blocks or more.
            for block in [CHUNK, 2 * CHUNK] {
                assert!(mesh.vertex_count() > block);
                let by = FrameGeometry::build_by_blocks(
                    &mesh,
                    block,
                    &|j| j,
                    Parts::all(&mesh),
                    &mut Default::default(),
                );
                assert!(
                    same_bits(&whole, &by),
                    "{} vertices, block {block}",
                    mesh.vertex_count()
                );
            }
        }
    }

    /// Geometry built in the arrays of other frames' (larger, smaller, of the other path)
    /// has the bits of geometry built in fresh ones, and those arrays are used.
    #[test]
    fn geometry_built_in_another_frames_arrays_has_the_same_bits() {
        let grid = wavy_grid();
        let shuffled = crate::mesh::order::shuffled(grid.clone(), 7919);
        let first_use = crate::mesh::order::first_use_order(&shuffled).unwrap();
        let (in_order, old_of) = crate::mesh::order::renumbered(shuffled.clone(), &first_use);
        let small = icosphere(1.0, 3);
        let odd = odd_plane();
        let mut carried = GeometryBuffers::default();
        // Large after large, small after large, large after small, each path; and the
        // degenerate additions (a repeated point, a sliver, a third face on an edge, an
        // isolated vertex).
        for (mesh, renumbered) in [
            (&in_order, true),
            (&shuffled, false),
            (&small, false),
            (&in_order, true),
            (&grid, false),
            (&small, false),
            (&odd, false),
        ] {
            let key = |j: u32| if renumbered { old_of[j as usize] } else { j };
            for block in [CHUNK, usize::MAX] {
                let build = |buffers: &mut GeometryBuffers| {
                    FrameGeometry::build_by_blocks(mesh, block, &key, Parts::all(mesh), buffers)
                };
                let fresh = build(&mut Default::default());
                let room = carried.columns.neighbors.capacity();
                let records = carried.quantities.capacity();
                // Straight into the arrays on one thread, or by chunks in parallel.
                carried.threads = Threads::All;
                let chunked = build(&mut carried);
                let n = mesh.vertex_count();
                assert!(same_bits(&fresh, &chunked), "{n} vertices");
                carried.keep(chunked);
                carried.threads = Threads::One;
                let reused = build(&mut carried);
                assert!(
                    same_bits(&fresh, &reused),
                    "{} vertices, block {block}",
                    mesh.vertex_count()
                );
                let kept = reused.laplacian.adjacency.neighbors.capacity();
                assert!(kept >= room, "{kept} entries' room, {room} before");
                let held = carried.quantities.capacity();
                assert!(
                    held >= records && held > 0,
                    "{held} records' room, {records} before"
                );
                assert_eq!(
                    carried.incidence.offsets,
                    VertexTriangles::build(mesh).offsets
                );
                carried.keep(reused);
            }
        }
    }

    /// A frame's triangle records are kept for the next, unless there are more than
    /// [`KEPT_RECORDS_MAX`] (a frame of few vertices and very many triangles).
    #[test]
    fn too_many_triangle_records_are_not_kept() {
        let small = icosphere(1.0, 2);
        for (room, kept) in [(1000, true), (KEPT_RECORDS_MAX + 1, false)] {
            let mut buffers = GeometryBuffers {
                quantities: Vec::with_capacity(room),
                ..Default::default()
            };
            buffers.keep(FrameGeometry::build(&small));
            assert_eq!(buffers.quantities.capacity() >= room, kept, "room {room}");
        }
    }

    /// The curvature gathered with the rows is Eq. 1 of the Laplacian built, bit for bit
    /// (in one block and in several, on degenerate and non-manifold meshes), and geometry
    /// built without the weights, or without the weights and the normals, is the same in
    /// all else.
    #[test]
    fn curvature_gathered_with_the_rows_is_eq_1_of_the_laplacian() {
        let grid = wavy_grid();
        let shuffled = crate::mesh::order::shuffled(grid.clone(), 7919);
        let odd = odd_plane();
        let mut bumpy = icosphere(1.0, 4);
        for p in bumpy.positions.iter_mut() {
            *p *= 1.0 + 0.2 * (5.0 * p.x).sin() * (3.0 * p.y).cos();
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (mesh, curved) in [(grid, true), (shuffled, true), (odd, false), (bumpy, true)] {
            for block in [CHUNK, usize::MAX] {
                let all = Parts::all(&mesh);
                let g = FrameGeometry::build_by_blocks(
                    &mesh,
                    block,
                    &|j| j,
                    all,
                    &mut Default::default(),
                );
                let eq1 =
                    crate::detect::curvature::signed_curvature(&mesh, &g.laplacian, &g.normals);
                assert_eq!(
                    bits(&g.curvature),
                    bits(&eq1),
                    "{} vertices",
                    mesh.vertex_count()
                );
                assert_eq!(g.curvature.iter().any(|&c| c != 0.0), curved);
                // Without the weights, and without the normals too (the extraction's).
                for normals in [true, false] {
                    let fewer = Parts {
                        weights: false,
                        normals,
                        ..all
                    };
                    let mut h = FrameGeometry::build_by_blocks(
                        &mesh,
                        block,
                        &|j| j,
                        fewer,
                        &mut Default::default(),
                    );
                    assert!(h.laplacian.weights.is_empty());
                    assert_eq!(h.normals.is_empty(), !normals);
                    h.laplacian.weights = g.laplacian.weights.clone();
                    h.normals = g.normals.clone();
                    assert!(same_bits(&g, &h), "{} vertices", mesh.vertex_count());
                }
            }
        }
    }
}
