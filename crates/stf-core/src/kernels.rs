//! The heavy per-frame kernels behind one trait, so that another crate (stf-gpu) can run
//! them on other hardware while the rest of the pipeline stays on the CPU.
//!
//! Two kernels, the heavy ones (ARCHITECTURE.md D14):
//! - Eq. 1–3 of §4.1: signed curvature, β steps of diffusion, threshold into a region
//!   (morphology stays with the caller: it is cheap and order-dependent);
//! - the stamp raster of §5.1: triangles of S' projected in the stamp frame, seven
//!   attributes interpolated at texel centres, the greatest depth winning.
//!
//! [`CpuKernels`] is the reference every other implementation is measured against.

use crate::clip::raster::{rasterize, Grid};
use crate::detect::{curvature, threshold, DetectParams, Detection, FrameGeometry};
use crate::error::Result;
use crate::mesh::TriMesh;
use glam::Vec2;

/// Attributes per stamp texel: displacement (3), normal of S' (3), height of S' (1).
pub const STAMP_ATTRIBUTES: usize = 7;

/// The texels of one stamp raster and their coverage, row-major (x fastest).
pub type StampRaster = (Vec<[f32; STAMP_ATTRIBUTES]>, Vec<bool>);

pub trait Kernels: Send + Sync {
    /// Eq. 1, β steps of Eq. 2 and Eq. 3 for one frame. `params.morphology` is ignored.
    fn detect_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> Result<Detection>;

    /// The stamp raster over `grid`, with the semantics of [`rasterize`].
    fn rasterize_stamp(
        &self,
        grid: &Grid,
        points: &[Vec2],
        depth: &[f32],
        attributes: &[[f32; STAMP_ATTRIBUTES]],
        triangles: &[[u32; 3]],
    ) -> Result<StampRaster>;
}

/// The CPU reference implementation.
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuKernels;

impl Kernels for CpuKernels {
    fn detect_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> Result<Detection> {
        params.validate()?;
        let raw = curvature::signed_curvature(mesh, &geometry.laplacian, &geometry.normals);
        let diffused =
            curvature::diffuse_curvature(&geometry.laplacian, &raw, params.beta, params.lambda);
        let region = threshold(&diffused, params.gamma, params.mode);
        Ok(Detection {
            curvature: raw,
            diffused,
            region,
        })
    }

    fn rasterize_stamp(
        &self,
        grid: &Grid,
        points: &[Vec2],
        depth: &[f32],
        attributes: &[[f32; STAMP_ATTRIBUTES]],
        triangles: &[[u32; 3]],
    ) -> Result<StampRaster> {
        Ok(rasterize(grid, points, depth, attributes, triangles))
    }
}
