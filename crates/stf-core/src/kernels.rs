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

use crate::clip::raster::{rasterize, Grid, ProjectedMesh};
use crate::detect::{curvature, threshold, DetectParams, Detection, FrameGeometry, Region};
use crate::error::Result;
use crate::laplacian::DiffusionFields;
use crate::mesh::TriMesh;

/// Attributes per stamp texel: displacement (3), normal of S' (3), height of S' (1).
pub const STAMP_ATTRIBUTES: usize = 7;

/// S' projected in a stamp's frame, with its [`STAMP_ATTRIBUTES`] per vertex.
pub type StampProjection<'a> = ProjectedMesh<'a, STAMP_ATTRIBUTES>;

/// The texels of one stamp raster and their coverage, row-major (x fastest).
pub type StampRaster = (Vec<[f32; STAMP_ATTRIBUTES]>, Vec<bool>);

/// The heavy kernels: detection of §4.1 and the stamp raster of §5.1. Implementations
/// may be called from several threads at once.
pub trait Kernels: Send + Sync {
    /// Eq. 1, β steps of Eq. 2 and Eq. 3 for one frame. `params.morphology` is ignored.
    fn detect_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> Result<Detection>;

    /// Eq. 1–3 like [`Kernels::detect_region`], for callers that need only the region (the
    /// extraction): a device implementation then reads back one bit per vertex instead of
    /// the two fields. The default keeps the region of [`Kernels::detect_region`].
    fn select_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> Result<Region> {
        Ok(self.detect_region(mesh, geometry, params)?.region)
    }

    /// [`Kernels::select_region`] with the fields of its work in the arrays of `fields`
    /// (another frame's), which an extraction keeps from frame to frame (ARCHITECTURE.md
    /// D24). The same region. The default leaves `fields` unused.
    fn select_region_in(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
        fields: &mut DiffusionFields,
    ) -> Result<Region> {
        let _unused = fields;
        self.select_region(mesh, geometry, params)
    }

    /// The stamp raster over `grid`, with the semantics of [`rasterize`].
    fn rasterize_stamp(&self, grid: &Grid, mesh: &StampProjection<'_>) -> Result<StampRaster>;

    /// Whether [`Kernels::select_region`] reads, of the geometry it is given, the
    /// curvature, the diffusion weights and the adjacency but neither the Laplacian's
    /// weights nor the normals: an extraction then builds geometry without them
    /// (ARCHITECTURE.md D25). `false` by default.
    fn selects_from_curvature(&self) -> bool {
        false
    }
}

/// Eq. 1 of `mesh`: the curvature `geometry` gathered with its rows, or, where it holds
/// none for this mesh (geometry put together by hand), computed from its Laplacian.
fn eq_1<'g>(mesh: &TriMesh, geometry: &'g FrameGeometry) -> std::borrow::Cow<'g, [f32]> {
    if geometry.curvature.len() == mesh.vertex_count() {
        std::borrow::Cow::Borrowed(&geometry.curvature)
    } else {
        curvature::signed_curvature(mesh, &geometry.laplacian, &geometry.normals).into()
    }
}

/// The CPU reference implementation.
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuKernels;

/// How a computation runs, beside its parameters (which say what it computes): where the
/// kernels run, the user's brush strokes (§4.1 painting), a progress callback called once
/// per unit of work from worker threads, and a cancel flag checked between units. Every
/// long entry point ([`crate::extract::extract`], [`crate::detect::detect`],
/// [`crate::project::PreparedProject::prepare`]) takes one.
#[derive(Clone, Copy)]
pub struct Run<'a> {
    /// Where the heavy kernels run.
    pub kernels: &'a dyn Kernels,
    /// The user's brush strokes, applied after morphology (§4.1 painting).
    pub paint: &'a [crate::detect::PaintStroke],
    /// Called once per unit of work (e.g. a frame), possibly from worker threads.
    pub progress: &'a (dyn Fn() + Sync),
    /// When set to `true`, the work stops at its next check; `None`: never cancelled.
    pub cancel: Option<&'a std::sync::atomic::AtomicBool>,
}

static CPU: CpuKernels = CpuKernels;

fn no_progress() {}

impl Default for Run<'_> {
    /// The CPU kernels, no strokes, no progress, no cancel.
    fn default() -> Self {
        Self {
            kernels: &CPU,
            paint: &[],
            progress: &no_progress,
            cancel: None,
        }
    }
}

impl<'a> Run<'a> {
    /// The default run on other kernels.
    pub fn on(kernels: &'a dyn Kernels) -> Self {
        Self {
            kernels,
            ..Self::default()
        }
    }

    /// This run with the brush strokes `paint`.
    pub fn painted(self, paint: &'a [crate::detect::PaintStroke]) -> Self {
        Self { paint, ..self }
    }

    /// This run with the progress callback `progress`.
    pub fn with_progress(self, progress: &'a (dyn Fn() + Sync)) -> Self {
        Self { progress, ..self }
    }

    /// This run, cancelled once `cancel` is set.
    pub fn cancelled_by(self, cancel: &'a std::sync::atomic::AtomicBool) -> Self {
        Self {
            cancel: Some(cancel),
            ..self
        }
    }

    /// [`crate::ErrorKind::Cancelled`] once the cancel flag is set.
    pub fn check(&self) -> Result<()> {
        match self.cancel {
            Some(c) if c.load(std::sync::atomic::Ordering::Relaxed) => {
                Err(crate::Error::new(crate::ErrorKind::Cancelled))
            }
            _ => Ok(()),
        }
    }
}

impl Kernels for CpuKernels {
    fn detect_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> Result<Detection> {
        params.validate()?;
        let raw = eq_1(mesh, geometry).into_owned();
        let diffused =
            curvature::diffuse_curvature(&geometry.laplacian, &raw, params.beta, params.lambda);
        let region = threshold(&diffused, params.gamma, params.mode);
        Ok(Detection {
            curvature: raw,
            diffused,
            region,
        })
    }

    /// [`Kernels::detect_region`]'s region, without a copy of the curvature to return.
    fn select_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> Result<Region> {
        self.select_region_in(mesh, geometry, params, &mut DiffusionFields::default())
    }

    fn select_region_in(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
        fields: &mut DiffusionFields,
    ) -> Result<Region> {
        params.validate()?;
        let raw = eq_1(mesh, geometry);
        let diffused = geometry.laplacian.diffusion_operator().diffuse_in(
            &raw,
            params.beta,
            params.lambda,
            fields,
        );
        Ok(threshold(diffused, params.gamma, params.mode))
    }

    fn selects_from_curvature(&self) -> bool {
        true
    }

    fn rasterize_stamp(&self, grid: &Grid, mesh: &StampProjection<'_>) -> Result<StampRaster> {
        Ok(rasterize(grid, mesh))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::ThresholdMode;
    use crate::synth::icosphere;

    /// The region of [`CpuKernels::select_region`] is [`CpuKernels::detect_region`]'s,
    /// with and without diffusion, from the curvature the geometry gathered and from
    /// geometry that holds none (Eq. 1 then computed from its Laplacian).
    #[test]
    fn the_cpu_selection_is_the_region_of_the_detection() {
        let mut m = icosphere(1.0, 4);
        for p in m.positions.iter_mut() {
            *p *= 1.0 + 0.2 * (5.0 * p.x).sin() * (3.0 * p.y).cos();
        }
        let g = FrameGeometry::build(&m);
        let bare = FrameGeometry {
            curvature: Vec::new(),
            ..g.clone()
        };
        for (beta, mode) in [
            (0, ThresholdMode::Signed),
            (10, ThresholdMode::Signed),
            (3, ThresholdMode::Magnitude),
        ] {
            let params = DetectParams {
                beta,
                mode,
                gamma: 2.5,
                ..DetectParams::default()
            };
            let detected = CpuKernels.detect_region(&m, &g, &params).unwrap().region;
            let selected = CpuKernels.select_region(&m, &g, &params).unwrap();
            let computed = CpuKernels.select_region(&m, &bare, &params).unwrap();
            assert!(
                !detected.is_empty() && detected.len() < m.vertex_count(),
                "β {beta}"
            );
            let vertices = |r: &Region| r.vertices().collect::<Vec<_>>();
            assert_eq!(vertices(&selected), vertices(&detected), "β {beta}");
            assert_eq!(vertices(&computed), vertices(&detected), "β {beta}");
        }
    }
}
