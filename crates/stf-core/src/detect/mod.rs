//! Detection (§4.1): from a frame mesh to a region of interest `R^t`, a set of vertices.
//!
//! curvature (Eq. 1) → β diffusion steps with factor λ (Eq. 2) → threshold γ (Eq. 3) →
//! morphology (Appendix B) → painting. [`detect`] runs the whole chain for one frame.

pub mod curvature;
pub mod morphology;
pub mod paint;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::mesh::TriMesh;

pub use curvature::{diffuse_curvature, signed_curvature};
pub use morphology::MorphOp;
pub use paint::{paint, PaintMode, PaintStroke};

/// A mesh part: a subset of the vertices of one frame mesh (the paper's `R ⊂ N_X`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Region {
    mask: Vec<bool>,
}

impl Region {
    /// No vertex of a mesh with `vertex_count` vertices.
    pub fn empty(vertex_count: usize) -> Self {
        Self {
            mask: vec![false; vertex_count],
        }
    }

    /// Every vertex of a mesh with `vertex_count` vertices.
    pub fn full(vertex_count: usize) -> Self {
        Self {
            mask: vec![true; vertex_count],
        }
    }

    /// The vertices `v` with `mask[v]`; the mesh has `mask.len()` vertices.
    pub fn from_mask(mask: Vec<bool>) -> Self {
        Self { mask }
    }

    /// The listed vertices of a mesh with `vertex_count` vertices; indices out of range
    /// are ignored.
    pub fn from_vertices(vertex_count: usize, vertices: impl IntoIterator<Item = u32>) -> Self {
        let mut r = Self::empty(vertex_count);
        for v in vertices {
            if let Some(m) = r.mask.get_mut(v as usize) {
                *m = true;
            }
        }
        r
    }

    /// Whether vertex `v` is in the region; `false` when `v` is out of range.
    #[inline]
    pub fn contains(&self, v: usize) -> bool {
        self.mask.get(v).copied().unwrap_or(false)
    }

    /// Adds vertex `v`; does nothing when `v` is out of range.
    pub fn insert(&mut self, v: usize) {
        if let Some(m) = self.mask.get_mut(v) {
            *m = true;
        }
    }

    /// Removes vertex `v`; does nothing when `v` is out of range.
    pub fn remove(&mut self, v: usize) {
        if let Some(m) = self.mask.get_mut(v) {
            *m = false;
        }
    }

    /// One flag per vertex of the mesh, `true` for the region's.
    pub fn mask(&self) -> &[bool] {
        &self.mask
    }

    /// The number of vertices of the mesh (not of the region: see [`len`](Self::len)).
    pub fn vertex_count(&self) -> usize {
        self.mask.len()
    }

    /// Number of vertices in the region.
    pub fn len(&self) -> usize {
        self.mask.iter().filter(|&&b| b).count()
    }

    /// Whether the region has no vertex.
    pub fn is_empty(&self) -> bool {
        !self.mask.iter().any(|&b| b)
    }

    /// The region's vertex indices, ascending.
    pub fn vertices(&self) -> impl Iterator<Item = u32> + '_ {
        self.mask
            .iter()
            .enumerate()
            .filter(|(_, &b)| b)
            .map(|(i, _)| i as u32)
    }

    /// `self ⊆ other`; `false` when the two are of meshes with different vertex counts.
    pub fn is_subset_of(&self, other: &Region) -> bool {
        self.mask.len() == other.mask.len()
            && self.mask.iter().zip(&other.mask).all(|(&a, &b)| !a || b)
    }

    /// The mesh's other vertices, `N_X \ R`.
    pub fn complement(&self) -> Region {
        Region {
            mask: self.mask.iter().map(|&b| !b).collect(),
        }
    }
}

/// Which value of the diffused curvature Eq. 3 compares with γ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ThresholdMode {
    /// `curv > γ`: crests (convex parts) only, as in the paper.
    #[default]
    Signed,
    /// `|curv| > γ`: crests and troughs.
    Magnitude,
}

/// Eq. 3: the vertices whose (diffused) curvature is above γ.
pub fn threshold(curvature: &[f32], gamma: f32, mode: ThresholdMode) -> Region {
    Region::from_mask(
        curvature
            .iter()
            .map(|&c| match mode {
                ThresholdMode::Signed => c > gamma,
                ThresholdMode::Magnitude => c.abs() > gamma,
            })
            .collect(),
    )
}

/// Parameters of detection. Curvature is in inverse length units of the input (1/m for
/// the real data), so γ is too.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectParams {
    /// β: number of diffusion steps.
    pub beta: usize,
    /// λ ∈ [0, 1]: diffusion factor (1 = neighbourhood average).
    pub lambda: f32,
    /// γ: threshold on the diffused curvature.
    pub gamma: f32,
    /// Whether Eq. 3 compares the signed curvature or its magnitude with γ.
    pub mode: ThresholdMode,
    /// Morphology applied in order after thresholding.
    pub morphology: Vec<MorphOp>,
}

impl Default for DetectParams {
    fn default() -> Self {
        Self {
            beta: 10,
            lambda: 1.0,
            gamma: 12.0,
            mode: ThresholdMode::Signed,
            morphology: vec![MorphOp::Close(2)],
        }
    }
}

impl DetectParams {
    /// Checks λ ∈ [0, 1], β ≤ 100 000, morphology orders ≤ 10 000 and γ finite.
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.lambda) {
            return Err(Error::invalid_parameter(format!(
                "lambda must be in [0, 1] (a larger factor makes Eq. 2 diverge), got {}",
                self.lambda
            )));
        }
        if self.beta > 100_000 {
            return Err(Error::invalid_parameter(format!(
                "beta must be at most 100000, got {}",
                self.beta
            )));
        }
        if let Some(op) = self.morphology.iter().find(|op| op.order() > 10_000) {
            return Err(Error::invalid_parameter(format!(
                "morphology order must be at most 10000, got {op}"
            )));
        }
        // Each order is a pass over the frame: the whole list is bounded as one order is.
        let passes: u64 = self.morphology.iter().map(|op| op.order() as u64).sum();
        if passes > 10_000 {
            return Err(Error::invalid_parameter(format!(
                "the morphology steps' orders must add up to at most 10000, got {passes}"
            )));
        }
        if !self.gamma.is_finite() {
            return Err(Error::invalid_parameter("gamma must be finite"));
        }
        Ok(())
    }
}

/// Everything detection computes for one frame.
#[derive(Debug, Clone)]
pub struct Detection {
    /// Eq. 1 before diffusion.
    pub curvature: Vec<f32>,
    /// After β steps of Eq. 2.
    pub diffused: Vec<f32>,
    /// The region `R^t`. From [`detect`]: after morphology and painting; from
    /// [`Kernels::detect_region`](crate::Kernels::detect_region): Eq. 3 only.
    pub region: Region,
}

pub use crate::laplacian::FrameGeometry;

/// Detection of one frame t (§4.1): Eq. 1–3 by `run`'s kernels, the morphology steps of
/// `params` in order (Appendix B), then `run`'s brush strokes of frame `t` applied to the
/// region (painting corrects the detected region by hand, after morphology).
pub fn detect(
    mesh: &TriMesh,
    geometry: &FrameGeometry,
    t: usize,
    params: &DetectParams,
    run: &crate::kernels::Run,
) -> Result<Detection> {
    params.validate()?;
    let mut det = run.kernels.detect_region(mesh, geometry, params)?;
    det.region = corrected(det.region, mesh, geometry, t, params, run);
    Ok(det)
}

/// The region of [`detect`] without the fields: what the extraction needs, so that device
/// kernels read back one bit per vertex ([`Kernels::select_region`](crate::Kernels::select_region)).
pub fn select_region(
    mesh: &TriMesh,
    geometry: &FrameGeometry,
    t: usize,
    params: &DetectParams,
    run: &crate::kernels::Run,
) -> Result<Region> {
    select_region_in(mesh, geometry, t, params, run, &mut Default::default())
}

/// [`select_region`] with the kernels' fields in the arrays of `fields`
/// ([`crate::Kernels::select_region_in`]).
pub(crate) fn select_region_in(
    mesh: &TriMesh,
    geometry: &FrameGeometry,
    t: usize,
    params: &DetectParams,
    run: &crate::kernels::Run,
    fields: &mut crate::laplacian::DiffusionFields,
) -> Result<Region> {
    params.validate()?;
    let region = run
        .kernels
        .select_region_in(mesh, geometry, params, fields)?;
    Ok(corrected(region, mesh, geometry, t, params, run))
}

/// Morphology, then the brush strokes of frame `t`.
fn corrected(
    mut region: Region,
    mesh: &TriMesh,
    geometry: &FrameGeometry,
    t: usize,
    params: &DetectParams,
    run: &crate::kernels::Run,
) -> Region {
    for op in &params.morphology {
        region = op.apply(&geometry.laplacian.adjacency, &region);
    }
    for s in run.paint.iter().filter(|s| s.frame == t) {
        paint::paint(mesh, &mut region, s.center, s.radius, s.mode);
    }
    region
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_signed_and_magnitude() {
        let c = [-3.0, -1.0, 0.0, 1.0, 3.0];
        let s = threshold(&c, 2.0, ThresholdMode::Signed);
        assert_eq!(s.vertices().collect::<Vec<_>>(), vec![4]);
        let m = threshold(&c, 2.0, ThresholdMode::Magnitude);
        assert_eq!(m.vertices().collect::<Vec<_>>(), vec![0, 4]);
    }

    /// Each morphology order is a pass over the frame: many steps are bounded as one is.
    #[test]
    fn morphology_passes_are_bounded_in_all() {
        let steps = |k: usize, n: usize| DetectParams {
            morphology: vec![morphology::MorphOp::Dilate(k); n],
            ..DetectParams::default()
        };
        assert!(steps(10_000, 1).validate().is_ok());
        assert!(steps(100, 100).validate().is_ok());
        let e = steps(10_000, 2).validate().unwrap_err();
        assert!(e.to_string().contains("add up"), "{e}");
        assert!(steps(1, 1_000_000).validate().is_err());
    }

    #[test]
    fn lambda_out_of_range_is_rejected() {
        let p = DetectParams {
            lambda: 1.5,
            ..DetectParams::default()
        };
        assert!(p.validate().is_err());
    }
}
