//! Differential stamps (§5.1, ARCHITECTURE.md D6): an open patch S as maps over a local frame.
//!
//! 1. S' is S with its interior relaxed to the membrane spanning its boundary (the solution
//!    of Δ S' = 0 with ∂S fixed, clamped cotangent weights, conjugate gradients). The paper
//!    cancels the Laplacian in a single step; iterating to convergence makes S' the base
//!    surface under the whole feature, so that S − S' holds the wave, not only its finest
//!    ripples.
//! 2. The stamp frame: origin at the area-weighted centroid of S', normal the area-weighted
//!    mean normal of S', tangent u the world x axis projected on the plane (y if x is
//!    almost normal), v = n × u.
//! 3. Maps sampled by rasterising S' projected on the plane ([`super::raster`]): the
//!    displacement S − S', the normal of S' and the height of S' above the plane, all in
//!    the stamp frame, with a coverage mask. Resolution: at least two texels per median edge
//!    of S (Nyquist), never fewer than the paper's 1000 × extent / L(M), capped at
//!    `max_resolution` per axis.
//! 4. Optionally (§8, "vector stamps") the per-vertex values themselves are kept, so that
//!    insertion can sample at exact barycentric points instead of texels.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use super::membrane::membrane_positions;
use super::raster::{Grid, ProjectedMesh};
use crate::error::{Error, ErrorKind, Result};
use crate::mesh::{measures, Aabb, TriMesh, COORDINATE_LIMIT};

/// How open patches are copied as stamps (ARCHITECTURE.md D6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StampOptions {
    /// Largest number of texels along either axis.
    pub max_resolution: usize,
    /// Also keep the exact per-vertex values (a vector stamp).
    pub vector: bool,
    /// Keep them too when the patch is not a height field over its base S' (more than
    /// [`FOLD_LIMIT`] of its area faces against S': a jet's column, a crown's wall), which
    /// maps cannot hold. Where S' itself folds over its plane, paste samples the top layer
    /// of either kind of stamp (ARCHITECTURE.md D6).
    pub auto_vector: bool,
}

/// The share of a patch's area that may face against its base before it is kept as a
/// vector stamp.
pub const FOLD_LIMIT: f64 = 0.01;

impl Default for StampOptions {
    fn default() -> Self {
        Self {
            max_resolution: 512,
            vector: false,
            auto_vector: true,
        }
    }
}

/// The normals of S' averaged over about a quarter of its extent (Jacobi steps over its
/// edges, at most 64): τ_n. Paste compares them with the target's normals smoothed at the
/// same scale (§5.2's rotation), so neither surface's fine relief turns the displacement,
/// and neighbouring points of a squeezed membrane (a jet's base) turn alike instead of
/// shredding a tall feature (ARCHITECTURE.md D6).
fn smoothed_base_normals(base: &TriMesh, raw: &[Vec3]) -> Vec<Vec3> {
    let adj = crate::mesh::VertexAdjacency::from_mesh(base);
    let b = base.bounding_box();
    let rho = 0.25 * (b.max - b.min).length();
    let mut lengths: Vec<f32> = base
        .triangles
        .iter()
        .flat_map(|t| (0..3).map(move |e| (t[e], t[(e + 1) % 3])))
        .map(|(a, c)| (base.positions[a as usize] - base.positions[c as usize]).length())
        .filter(|l| *l > 0.0)
        .collect();
    let steps = if lengths.is_empty() {
        0
    } else {
        let k = lengths.len() / 2;
        let h = *lengths.select_nth_unstable_by(k, f32::total_cmp).1;
        ((rho / h.max(1e-12)).powi(2).ceil() as usize).clamp(1, 64)
    };
    let mut n = raw.to_vec();
    let mut next = n.clone();
    for _ in 0..steps {
        for v in 0..n.len() {
            let mut s = n[v];
            for &w in adj.of(v) {
                s += n[w as usize];
            }
            next[v] = s.normalize_or(raw[v]);
        }
        std::mem::swap(&mut n, &mut next);
    }
    n
}

/// The share of `s`'s area whose triangles face against the same triangles of its base
/// `base` (the map S' → S folds there, so the patch is no height field over S').
pub fn folded_fraction(s: &TriMesh, base: &TriMesh) -> f64 {
    let (mut folded, mut total) = (0.0f64, 0.0f64);
    for t in 0..s.triangle_count() {
        let a = measures::triangle_cross(s.corners(t));
        let b = measures::triangle_cross(base.corners(t));
        let area = a.length() as f64;
        total += area;
        if a.dot(b) < 0.0 {
            folded += area;
        }
    }
    if total > 0.0 {
        folded / total
    } else {
        0.0
    }
}

/// Per-vertex values of a vector stamp, in the stamp frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VectorStamp {
    /// S' positions: (u, v, height).
    pub base: Vec<Vec3>,
    /// τ_d: S − S' per vertex, in (u, v, n) components.
    pub displacement: Vec<Vec3>,
    /// τ_n: normal of S' per vertex, smoothed as in the normal map, in (u, v, n).
    pub normal: Vec<Vec3>,
    /// The patch's triangles (S and S' share them), indexing the vectors above.
    pub triangles: Vec<[u32; 3]>,
    /// What paste builds over `base` and `triangles` to find the triangle under a point,
    /// kept for the next paste of this stamp; never stored in files.
    #[serde(skip)]
    pub(crate) locator: Memo<crate::edit::paste::LocatorTree>,
}

impl VectorStamp {
    /// A vector stamp of these per-vertex values and triangles.
    pub fn new(
        base: Vec<Vec3>,
        displacement: Vec<Vec3>,
        normal: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
    ) -> Self {
        Self {
            base,
            displacement,
            normal,
            triangles,
            locator: Memo::default(),
        }
    }

    /// FNV-1a of the bits of `base` and `triangles` and their lengths: what the locator
    /// kept with the stamp was built from.
    pub(crate) fn fingerprint(&self) -> u64 {
        let mut h = crate::fnv::Fnv1a::default();
        let words = [self.base.len() as u32, self.triangles.len() as u32]
            .into_iter()
            .chain(
                self.base
                    .iter()
                    .flat_map(|p| p.to_array().map(f32::to_bits)),
            )
            .chain(self.triangles.iter().flatten().copied());
        for w in words {
            h.write_word(u64::from(w));
        }
        h.0
    }
}

/// A value derived from fields of the struct that holds it, computed on first use and
/// kept while their fingerprint is the one it was computed from (ARCHITECTURE.md D22): a
/// field changed since gives a new value, never a stale one. Empty when deserialized;
/// clones share the value; it takes no part in comparisons.
pub(crate) struct Memo<T>(std::sync::Mutex<Option<(u64, std::sync::Arc<T>)>>);

impl<T> Memo<T> {
    /// The value kept for `fingerprint`, else `build()`'s, kept (`None`: nothing kept).
    pub(crate) fn get_or_build(
        &self,
        fingerprint: u64,
        build: impl FnOnce() -> Option<T>,
    ) -> Option<std::sync::Arc<T>> {
        // The lock is held while building: a stamp sampled by two layers at once is built
        // once. A panic while it was held leaves nothing half-built, so the poison is
        // cleared.
        let mut kept = self
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some((f, value)) = kept.as_ref() {
            if *f == fingerprint {
                return Some(std::sync::Arc::clone(value));
            }
        }
        let value = std::sync::Arc::new(build()?);
        *kept = Some((fingerprint, std::sync::Arc::clone(&value)));
        Some(value)
    }
}

impl<T> Default for Memo<T> {
    fn default() -> Self {
        Self(std::sync::Mutex::new(None))
    }
}

impl<T> Clone for Memo<T> {
    fn clone(&self) -> Self {
        let kept = self
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        Self(std::sync::Mutex::new(kept.clone()))
    }
}

impl<T> PartialEq for Memo<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl<T> std::fmt::Debug for Memo<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Memo")
    }
}

/// A differential representation `(τ_d, τ_n)` of one frame of a feature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stamp {
    /// World position of the frame's origin.
    pub origin: Vec3,
    /// u: the world x axis projected on the stamp plane (y where x is almost normal), unit.
    pub tangent_u: Vec3,
    /// v = n × u, unit.
    pub tangent_v: Vec3,
    /// n: the area-weighted mean normal of S', unit.
    pub normal: Vec3,
    /// Planar extent of S' in (u, v).
    pub extent_min: Vec2,
    /// Upper corner of that extent: the maps cover `[extent_min, extent_max]`.
    pub extent_max: Vec2,
    /// Texels along u.
    pub nx: u32,
    /// Texels along v.
    pub ny: u32,
    /// τ_d: S − S' per texel, in (u, v, n) components.
    pub displacement: Vec<[f32; 3]>,
    /// τ_n: normal of S' per texel, in (u, v, n) components.
    pub normal_map: Vec<[f32; 3]>,
    /// Height of S' above the stamp plane per texel.
    pub height: Vec<f32>,
    /// Per texel, whether its centre lies on projected S'; other texels carry no data.
    pub coverage: Vec<bool>,
    /// Largest |S − S'| over the patch's vertices.
    pub amplitude: f32,
    /// Median edge length of S: the finest detail the stamp carries (paste refines coarser
    /// targets toward it).
    pub detail: f32,
    /// The exact per-vertex values of a vector stamp (§8); `None`: maps only.
    pub vector: Option<VectorStamp>,
}

/// Version 1 of the clip format: a stamp without `detail`.
#[derive(Deserialize)]
pub(crate) struct StampV1 {
    origin: Vec3,
    tangent_u: Vec3,
    tangent_v: Vec3,
    normal: Vec3,
    extent_min: Vec2,
    extent_max: Vec2,
    nx: u32,
    ny: u32,
    displacement: Vec<[f32; 3]>,
    normal_map: Vec<[f32; 3]>,
    height: Vec<f32>,
    coverage: Vec<bool>,
    amplitude: f32,
    vector: Option<VectorStamp>,
}

impl From<StampV1> for Stamp {
    /// `detail` becomes two texels, the least the resolution rule guarantees.
    fn from(s: StampV1) -> Self {
        let texel = ((s.extent_max - s.extent_min)
            / Vec2::new(s.nx.max(1) as f32, s.ny.max(1) as f32))
        .min_element();
        Stamp {
            origin: s.origin,
            tangent_u: s.tangent_u,
            tangent_v: s.tangent_v,
            normal: s.normal,
            extent_min: s.extent_min,
            extent_max: s.extent_max,
            nx: s.nx,
            ny: s.ny,
            displacement: s.displacement,
            normal_map: s.normal_map,
            height: s.height,
            coverage: s.coverage,
            amplitude: s.amplitude,
            detail: 2.0 * texel,
            vector: s.vector,
        }
    }
}

/// Largest texel count a decoded stamp may claim per axis.
const MAX_AXIS: u32 = 8192;

/// The largest magnitude of a stamp's values: differences of mesh coordinates (each
/// within [`COORDINATE_LIMIT`]) in a turned frame, so at most 2√3 times the limit.
pub const STAMP_LIMIT: f32 = 4.0 * COORDINATE_LIMIT;

/// Whether every value is finite and within [`STAMP_LIMIT`]: one scan without an early
/// exit (a stamp's maps are checked at every paste).
fn all_within(values: &[f32]) -> bool {
    crate::scan::largest_magnitude_bits_f32(values) <= STAMP_LIMIT.to_bits()
}

/// [`all_within`] of points.
fn all_points_within(points: &[Vec3]) -> bool {
    crate::scan::largest_magnitude_bits(points) <= STAMP_LIMIT.to_bits()
}

/// Vertices on an edge with other than two faces (the patch border, or non-manifold).
pub fn boundary_vertices(mesh: &TriMesh) -> Vec<bool> {
    let mut edges: Vec<(u32, u32)> = mesh
        .triangles
        .iter()
        .flat_map(|t| (0..3).map(move |e| (t[e].min(t[(e + 1) % 3]), t[e].max(t[(e + 1) % 3]))))
        .collect();
    edges.sort_unstable();
    let mut out = vec![false; mesh.vertex_count()];
    let mut i = 0;
    while i < edges.len() {
        let mut j = i;
        while j < edges.len() && edges[j] == edges[i] {
            j += 1;
        }
        if j - i != 2 {
            out[edges[i].0 as usize] = true;
            out[edges[i].1 as usize] = true;
        }
        i = j;
    }
    out
}

impl Stamp {
    /// Builds the stamp of patch `s` (a sub-mesh; §5.1) with its raster run by `kernels`;
    /// `l` is L(M) of the source sequence.
    pub fn build(
        s: &TriMesh,
        l: f64,
        options: &StampOptions,
        kernels: &dyn crate::kernels::Kernels,
    ) -> Result<Self> {
        s.validate()?;
        let boundary = boundary_vertices(s);
        let base_positions = membrane_positions(s, &boundary);
        let base = TriMesh {
            positions: base_positions,
            triangles: s.triangles.clone(),
        };
        let vt = crate::mesh::VertexTriangles::build(&base);
        let raw_normals = measures::vertex_normals(&base, &vt);
        let mean: Vec3 = (0..base.triangle_count())
            .map(|t| measures::triangle_cross(base.corners(t)))
            .sum();
        let normal = if mean.length() > 1e-12 {
            mean.normalize()
        } else {
            Vec3::Z
        };
        let axis = if normal.x.abs() < 0.9 {
            Vec3::X
        } else {
            Vec3::Y
        };
        let tangent_u = (axis - axis.dot(normal) * normal).normalize();
        let tangent_v = normal.cross(tangent_u);
        let origin = measures::centroid(&base).as_vec3();
        let to_frame = |w: Vec3| Vec3::new(w.dot(tangent_u), w.dot(tangent_v), w.dot(normal));

        let local: Vec<Vec3> = base
            .positions
            .iter()
            .map(|&p| to_frame(p - origin))
            .collect();
        let disp: Vec<Vec3> = s
            .positions
            .iter()
            .zip(&base.positions)
            .map(|(&a, &b)| to_frame(a - b))
            .collect();
        let normals = smoothed_base_normals(&base, &raw_normals);
        let nrm: Vec<Vec3> = normals.iter().map(|&n| to_frame(n)).collect();
        let amplitude = disp.iter().map(|d| d.length()).fold(0.0, f32::max);

        let pts: Vec<Vec2> = local.iter().map(|p| p.truncate()).collect();
        let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
        for &p in &pts {
            lo = lo.min(p);
            hi = hi.max(p);
        }
        let extent = (hi - lo).max(Vec2::splat(1e-9));
        let mut lengths: Vec<f32> = s
            .triangles
            .iter()
            .flat_map(|t| (0..3).map(move |e| (t[e], t[(e + 1) % 3])))
            .map(|(a, b)| (s.positions[a as usize] - s.positions[b as usize]).length())
            .collect();
        lengths.sort_by(f32::total_cmp);
        let median = lengths
            .get(lengths.len() / 2)
            .copied()
            .unwrap_or(0.0)
            .max(1e-9);
        let cap = options.max_resolution.clamp(2, MAX_AXIS as usize);
        let texels = |e: f32| -> usize {
            let nyquist = (2.0 * e / median).ceil();
            let paper = (1000.0 * e as f64 / l.max(1e-12)).ceil() as f32;
            (nyquist.max(paper) as usize).clamp(2, cap)
        };
        let grid = Grid {
            min: lo,
            max: lo + extent,
            nx: texels(extent.x),
            ny: texels(extent.y),
        };
        let attrs: Vec<[f32; 7]> = (0..local.len())
            .map(|i| {
                [
                    disp[i].x, disp[i].y, disp[i].z, nrm[i].x, nrm[i].y, nrm[i].z, local[i].z,
                ]
            })
            .collect();
        let depth: Vec<f32> = local.iter().map(|p| p.z).collect();
        let (texels, coverage) = kernels.rasterize_stamp(
            &grid,
            &ProjectedMesh {
                points: &pts,
                depth: &depth,
                attributes: &attrs,
                triangles: &base.triangles,
            },
        )?;
        let stamp = Stamp {
            origin,
            tangent_u,
            tangent_v,
            normal,
            extent_min: grid.min,
            extent_max: grid.max,
            nx: grid.nx as u32,
            ny: grid.ny as u32,
            displacement: texels.iter().map(|a| [a[0], a[1], a[2]]).collect(),
            normal_map: texels.iter().map(|a| [a[3], a[4], a[5]]).collect(),
            height: texels.iter().map(|a| a[6]).collect(),
            coverage,
            amplitude,
            detail: median,
            vector: (options.vector
                || (options.auto_vector && folded_fraction(s, &base) > FOLD_LIMIT))
                .then(|| {
                    VectorStamp::new(
                        local.clone(),
                        disp.clone(),
                        nrm.clone(),
                        base.triangles.clone(),
                    )
                }),
        };
        stamp.validate()?;
        Ok(stamp)
    }

    /// The texel grid of the maps, in stamp (u, v) coordinates.
    pub fn grid(&self) -> Grid {
        Grid {
            min: self.extent_min,
            max: self.extent_max,
            nx: self.nx as usize,
            ny: self.ny as usize,
        }
    }

    /// World position of a point given in stamp coordinates (u, v, n).
    pub fn world_from_stamp(&self, p: Vec3) -> Vec3 {
        self.origin + p.x * self.tangent_u + p.y * self.tangent_v + p.z * self.normal
    }

    /// Bounding box of the displaced patch S (from the covered texels).
    pub fn bounding_box(&self) -> Aabb {
        let g = self.grid();
        let mut b = Aabb::EMPTY;
        for j in 0..g.ny {
            for i in 0..g.nx {
                let k = j * g.nx + i;
                if self.coverage[k] {
                    let c = g.center(i, j);
                    let d = self.displacement[k];
                    b = b.including(self.world_from_stamp(Vec3::new(
                        c.x + d[0],
                        c.y + d[1],
                        self.height[k] + d[2],
                    )));
                }
            }
        }
        b
    }

    /// The displaced patch S as a mesh: one vertex per texel centre, displaced, and two
    /// triangles per grid cell whose four texels are covered (for previews; the exact
    /// patch is in the clip's meshes or vector stamp).
    pub fn surface_mesh(&self) -> TriMesh {
        let g = self.grid();
        let mut m = TriMesh::default();
        for j in 0..g.ny {
            for i in 0..g.nx {
                let k = j * g.nx + i;
                let c = g.center(i, j);
                let d = self.displacement.get(k).copied().unwrap_or_default();
                let h = self.height.get(k).copied().unwrap_or_default();
                m.positions.push(self.world_from_stamp(Vec3::new(
                    c.x + d[0],
                    c.y + d[1],
                    h + d[2],
                )));
            }
        }
        let covered =
            |i: usize, j: usize| self.coverage.get(j * g.nx + i).copied().unwrap_or(false);
        let index = |i: usize, j: usize| (j * g.nx + i) as u32;
        for j in 0..g.ny.saturating_sub(1) {
            for i in 0..g.nx.saturating_sub(1) {
                if covered(i, j) && covered(i + 1, j) && covered(i, j + 1) && covered(i + 1, j + 1)
                {
                    m.triangles
                        .push([index(i, j), index(i + 1, j), index(i + 1, j + 1)]);
                    m.triangles
                        .push([index(i, j), index(i + 1, j + 1), index(i, j + 1)]);
                }
            }
        }
        m
    }

    /// Fraction of texels covered by S'.
    pub fn coverage_fraction(&self) -> f32 {
        self.coverage.iter().filter(|&&c| c).count() as f32 / self.coverage.len().max(1) as f32
    }

    /// Checks a decoded stamp: sizes agree, values finite and within [`STAMP_LIMIT`] (so
    /// that what a paste adds to a target stays near its coordinates' range), frame
    /// orthonormal.
    pub fn validate(&self) -> Result<()> {
        let bad = |d: &str| Error::new(ErrorKind::Corrupt(format!("stamp: {d}")));
        if self.nx == 0 || self.ny == 0 || self.nx > MAX_AXIS || self.ny > MAX_AXIS {
            return Err(bad("resolution out of range"));
        }
        let n = self.nx as usize * self.ny as usize;
        if self.displacement.len() != n
            || self.normal_map.len() != n
            || self.height.len() != n
            || self.coverage.len() != n
        {
            return Err(bad("map sizes do not match the resolution"));
        }
        let frame = [self.origin, self.tangent_u, self.tangent_v, self.normal];
        let extent = [self.extent_min, self.extent_max];
        if !all_points_within(&frame) || !all_within(extent.map(|v| v.to_array()).as_flattened()) {
            return Err(bad(&format!(
                "frame or extent not finite or beyond {STAMP_LIMIT:e}"
            )));
        }
        for (a, b) in [
            (self.tangent_u, self.tangent_v),
            (self.tangent_u, self.normal),
            (self.tangent_v, self.normal),
        ] {
            if a.dot(b).abs() > 1e-3 {
                return Err(bad("frame is not orthogonal"));
            }
        }
        if [self.tangent_u, self.tangent_v, self.normal]
            .iter()
            .any(|v| (v.length() - 1.0).abs() > 1e-3)
        {
            return Err(bad("frame axes are not unit length"));
        }
        if !(self.extent_max.cmpgt(self.extent_min).all()) {
            return Err(bad("empty extent"));
        }
        let within = all_within(self.displacement.as_flattened())
            && all_within(self.normal_map.as_flattened())
            && all_within(&self.height)
            && all_within(&[self.amplitude, self.detail])
            && self.detail > 0.0;
        if !within {
            return Err(bad(&format!(
                "map values not finite or beyond {STAMP_LIMIT:e}"
            )));
        }
        if let Some(v) = &self.vector {
            let m = v.base.len();
            if v.displacement.len() != m || v.normal.len() != m {
                return Err(bad("vector stamp sizes differ"));
            }
            if v.triangles.iter().flatten().any(|&i| i as usize >= m) {
                return Err(bad("vector stamp index out of range"));
            }
            if ![&v.base, &v.displacement, &v.normal]
                .iter()
                .all(|xs| all_points_within(xs))
            {
                return Err(bad(&format!(
                    "vector stamp not finite or beyond {STAMP_LIMIT:e}"
                )));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::grid_plane;

    /// The height of the Gaussian bump of `bump(_, amp)` above `p`.
    fn bump_height(p: Vec3, amp: f32) -> f32 {
        let r2 = (p - Vec3::new(0.5, 0.5, 0.0)).truncate().length_squared();
        amp * (-r2 / 0.02).exp()
    }

    /// A Gaussian bump on a jittered square patch.
    fn bump(n: usize, amp: f32) -> TriMesh {
        let mut m = grid_plane(n, n, 1.0, 0.3, 9);
        for p in &mut m.positions {
            p.z = bump_height(*p, amp);
        }
        m
    }

    /// The stamp of `m` at σ = 1.5, built on the CPU.
    fn stamp_of(m: &TriMesh, opts: &StampOptions) -> Stamp {
        Stamp::build(m, 1.5, opts, &crate::kernels::CpuKernels).unwrap()
    }

    #[test]
    fn bump_stamp_holds_the_bump_height_profile() {
        let m = bump(31, 0.1);
        let s = stamp_of(&m, &StampOptions::default());
        // The border is flat, so S' is the plane and the displacement is the bump itself.
        assert!((s.normal - Vec3::Z).length() < 1e-3);
        assert!(
            (s.amplitude - 0.1).abs() < 0.01,
            "amplitude {}",
            s.amplitude
        );
        assert!(s.coverage_fraction() > 0.98);
        // Sample the displacement map at texel centres against the analytic bump.
        let g = s.grid();
        let texels = (0..g.ny).flat_map(|j| (0..g.nx).map(move |i| (i, j)));
        let worst = texels
            .filter(|&(i, j)| s.coverage[j * g.nx + i])
            .map(|(i, j)| {
                let (k, c) = (j * g.nx + i, g.center(i, j));
                let w = s.world_from_stamp(Vec3::new(c.x, c.y, s.height[k]));
                (s.displacement[k][2] - bump_height(w, 0.1)).abs()
            })
            .fold(0f32, f32::max);
        // Linear interpolation over triangles of side 1/30: well under 10 % of the height.
        assert!(worst < 0.01, "worst texel error {worst}");
        // Resolution: at least two texels per median edge.
        assert!(g.nx >= 60 && g.ny >= 60, "{} × {}", g.nx, g.ny);
    }

    #[test]
    fn surface_mesh_lies_on_the_bump_and_covers_the_patch() {
        let m = bump(31, 0.1);
        let s = stamp_of(&m, &StampOptions::default());
        let surface = s.surface_mesh();
        assert_eq!(surface.vertex_count(), s.nx as usize * s.ny as usize);
        // Every vertex of a covered cell is on the analytic bump (to the map's error).
        let used: std::collections::BTreeSet<u32> =
            surface.triangles.iter().flatten().copied().collect();
        for &v in &used {
            let p = surface.positions[v as usize];
            assert!((p.z - bump_height(p, 0.1)).abs() < 0.01, "{p}");
        }
        // Its area is the patch's, less the half-texel rim the cells cannot reach.
        let area = |m: &TriMesh| {
            m.triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| m.positions[i as usize]);
                    0.5 * (b - a).cross(c - a).length()
                })
                .sum::<f32>()
        };
        let (a, b) = (area(&surface), area(&m));
        assert!(a < b && a > 0.95 * b, "surface {a} of {b}");
    }

    #[test]
    fn vector_stamp_keeps_exact_vertex_values() {
        let m = bump(11, 0.05);
        let opts = StampOptions {
            vector: true,
            max_resolution: 16,
            ..StampOptions::default()
        };
        let s = stamp_of(&m, &opts);
        let v = s.vector.as_ref().unwrap();
        for (i, p) in m.positions.iter().enumerate() {
            let w = s.world_from_stamp(v.base[i] + v.displacement[i]);
            assert!((w - *p).length() < 1e-5);
        }
    }

    #[test]
    fn corrupted_stamps_are_rejected() {
        let m = bump(9, 0.05);
        let s = stamp_of(&m, &StampOptions::default());
        let mut b = s.clone();
        b.height.pop();
        assert!(b.validate().is_err());
        let mut b = s.clone();
        b.normal = Vec3::X;
        assert!(b.validate().is_err());
        let mut b = s.clone();
        b.displacement[0][1] = f32::NAN;
        assert!(b.validate().is_err());
        // Every map, every value: the last texel's, infinite of either sign.
        let last = s.height.len() - 1;
        for (k, bad) in [f32::INFINITY, f32::NEG_INFINITY, -f32::NAN]
            .into_iter()
            .enumerate()
        {
            let mut b = s.clone();
            b.height[last] = bad;
            assert!(b.validate().is_err());
            let mut b = s.clone();
            b.normal_map[last][k] = bad;
            assert!(b.validate().is_err());
            let mut b = s.clone();
            b.displacement[last][2 - k] = bad;
            assert!(b.validate().is_err());
        }
        // Finite but far beyond any mesh's coordinates, in each map and the frame; the
        // largest that differences of mesh coordinates can reach is kept.
        for far in [1e12, -1e30, f32::MAX] {
            let mut b = s.clone();
            b.height[last] = far;
            assert!(b.validate().is_err());
            let mut b = s.clone();
            b.displacement[0][0] = far;
            assert!(b.validate().is_err());
            let mut b = s.clone();
            b.origin.z = far;
            assert!(b.validate().is_err());
            let mut b = s.clone();
            b.amplitude = far;
            assert!(b.validate().is_err());
        }
        let mut b = s.clone();
        b.displacement[0][0] = 2.0 * 3f32.sqrt() * COORDINATE_LIMIT;
        assert!(b.validate().is_ok());
        let mut v = stamp_of(
            &m,
            &StampOptions {
                vector: true,
                ..StampOptions::default()
            },
        );
        assert!(v.validate().is_ok());
        if let Some(vs) = v.vector.as_mut() {
            vs.displacement[0].y = 1e30;
        }
        assert!(v.validate().is_err());
        assert!(s.validate().is_ok());
    }
}
