//! # stf-gpu: stf's heavy kernels on the GPU with wgpu
//!
//! Two kernels (ARCHITECTURE.md D14), written in WGSL under `shaders/` and run through wgpu:
//! - Eq. 1–3 of §4.1 as compute shaders: signed curvature from the cotangent weights,
//!   β diffusion steps ping-ponging two storage buffers over the CSR adjacency, and the
//!   threshold into a one-bit-per-vertex mask ([`GpuContext::detect_region`]; the
//!   extraction reads back that mask alone, [`GpuContext::select_region`]);
//! - the stamp raster of §5.1 as a render pipeline into float targets
//!   ([`GpuContext::rasterize_stamp`]).
//!
//! Both implement [`stf_core::Kernels`] through [`GpuKernels`], so
//! [`stf_core::extract()`] (with `stf_core::Run::on`) and [`stf_core::clip::FeatureClip::from_features`] run
//! on the device unchanged. [`kernels`] picks the implementation from a [`Backend`]:
//! `Auto` takes the GPU when an adapter opens and otherwise the CPU reference, saying so
//! once on stderr; `Gpu` is an error without an adapter.
//!
//! Tolerances against the CPU reference (the parity tests): diffused curvature within a
//! relative 1e-4 of the frame's largest |curvature| (the CPU sums Eq. 1 in f64, the
//! shader in f32; Eq. 2 is f32 on both), selections equal except for vertices whose
//! value lies within that tolerance of γ; stamp texels equal in coverage except where a
//! texel centre lies on a triangle's edge (see [`raster`]) and in value within 2e-4 of the
//! attribute's range with 32-bit targets (2e-3 of its magnitude with the 16-bit targets
//! of the GL backend).

use std::sync::{Arc, Once};

use stf_core::clip::raster::Grid;
use stf_core::detect::{DetectParams, Detection, FrameGeometry};
use stf_core::kernels::{CpuKernels, Kernels, StampProjection, StampRaster};
use stf_core::{ErrorKind, TriMesh};

pub mod context;
pub mod detect;
pub mod pipeline;
pub mod raster;

pub use context::GpuContext;
pub use detect::{PendingDetection, Readback};

/// Which implementation runs the heavy kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// The GPU when an adapter opens, else the CPU (with one log line).
    #[default]
    Auto,
    Cpu,
    Gpu,
}

impl std::str::FromStr for Backend {
    type Err = GpuError;
    fn from_str(s: &str) -> Result<Self, GpuError> {
        match s {
            "auto" => Ok(Backend::Auto),
            "cpu" => Ok(Backend::Cpu),
            "gpu" => Ok(Backend::Gpu),
            other => Err(GpuError::UnknownBackend(other.to_string())),
        }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Backend::Auto => "auto",
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
        })
    }
}

#[derive(Debug, Clone, thiserror::Error)]
pub enum GpuError {
    #[error("unknown backend '{0}' (expected auto, cpu or gpu)")]
    UnknownBackend(String),
    #[error("no usable GPU adapter: {0}")]
    NoAdapter(String),
    #[error("GPU device error: {0}")]
    Device(String),
    #[error("too large for the GPU: {0}")]
    TooLarge(String),
    #[error("invalid kernel input: {0}")]
    Input(String),
}

impl From<GpuError> for stf_core::Error {
    fn from(e: GpuError) -> Self {
        stf_core::Error::new(ErrorKind::Kernel(e.to_string()))
    }
}

/// The kernels on one GPU context.
#[derive(Debug, Clone)]
pub struct GpuKernels {
    pub context: Arc<GpuContext>,
}

impl Kernels for GpuKernels {
    fn detect_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> stf_core::Result<Detection> {
        Ok(self.context.detect_region(mesh, geometry, params)?)
    }

    fn select_region(
        &self,
        mesh: &TriMesh,
        geometry: &FrameGeometry,
        params: &DetectParams,
    ) -> stf_core::Result<stf_core::detect::Region> {
        Ok(self.context.select_region(mesh, geometry, params)?)
    }

    fn rasterize_stamp(
        &self,
        grid: &Grid,
        mesh: &StampProjection<'_>,
    ) -> stf_core::Result<StampRaster> {
        Ok(self.context.rasterize_stamp(grid, mesh)?)
    }
}

/// The backend that will actually run.
#[derive(Debug, Clone)]
pub enum Resolved {
    Cpu,
    Gpu(Arc<GpuContext>),
}

impl Resolved {
    pub fn name(&self) -> String {
        match self {
            Resolved::Cpu => "cpu".into(),
            Resolved::Gpu(c) => format!("gpu: {}", c.describe()),
        }
    }
}

static FALLBACK_NOTICE: Once = Once::new();

/// Resolves `backend` against the machine. `Auto` becomes the GPU when the shared context
/// opens on a hardware adapter, else the CPU, with one notice (`log::warn!`): a software adapter
/// (lavapipe, WARP) runs on the same cores as the CPU path and is slower, so only `Gpu`
/// takes it.
pub fn resolve(backend: Backend) -> Result<Resolved, GpuError> {
    match backend {
        Backend::Cpu => Ok(Resolved::Cpu),
        Backend::Gpu => Ok(Resolved::Gpu(GpuContext::shared()?)),
        Backend::Auto => match GpuContext::shared() {
            Ok(c) if c.info.device_type != wgpu::DeviceType::Cpu => Ok(Resolved::Gpu(c)),
            Ok(c) => {
                FALLBACK_NOTICE.call_once(|| {
                    log::warn!(
                        "only a software adapter ({}); using the CPU (--backend gpu takes it)",
                        c.info.name
                    )
                });
                Ok(Resolved::Cpu)
            }
            Err(e) => {
                FALLBACK_NOTICE.call_once(|| log::warn!("{e}; using the CPU"));
                Ok(Resolved::Cpu)
            }
        },
    }
}

/// The kernels for `backend`, for a [`stf_core::Run`] and the other calls that take kernels.
pub fn kernels(backend: Backend) -> Result<Box<dyn Kernels>, GpuError> {
    Ok(match resolve(backend)? {
        Resolved::Cpu => Box::new(CpuKernels),
        Resolved::Gpu(context) => Box::new(GpuKernels { context }),
    })
}

/// For tests: the shared context, or `None` after printing why the test is skipped.
/// With `STF_REQUIRE_GPU=1` a missing adapter is a panic instead, so CI cannot skip.
pub fn test_context(test: &str) -> Option<Arc<GpuContext>> {
    match GpuContext::shared() {
        Ok(c) => Some(c),
        Err(e) => {
            if std::env::var("STF_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("{test}: STF_REQUIRE_GPU=1 but {e}");
            }
            eprintln!("{test}: skipped, {e} (set STF_REQUIRE_GPU=1 to fail instead)");
            None
        }
    }
}

#[cfg(test)]
mod tests;
