//! # stf-gpu: backend selection for stf's heavy kernels
//!
//! The GPU kernels (curvature diffusion over the CSR adjacency, stamp rasterisation) are
//! not built yet: this crate currently offers the backend switch that callers program
//! against, and the CPU reference path behind it. `Backend::Gpu` reports that no GPU path is
//! available instead of silently running on the CPU; `Backend::Auto` falls back to the CPU
//! and says so once.

use std::sync::Once;

use stf_core::detect::{diffuse_curvature, signed_curvature, FrameGeometry};
use stf_core::TriMesh;

/// Which implementation runs the heavy kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// The GPU when one is usable, else the CPU (with one log line).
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

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("unknown backend '{0}' (expected auto, cpu or gpu)")]
    UnknownBackend(String),
    #[error("no GPU path in this build: the wgpu kernels are not implemented yet")]
    Unavailable,
}

/// The backend that will actually run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resolved {
    Cpu,
}

static FALLBACK_NOTICE: Once = Once::new();

pub fn resolve(backend: Backend) -> Result<Resolved, GpuError> {
    match backend {
        Backend::Cpu => Ok(Resolved::Cpu),
        Backend::Gpu => Err(GpuError::Unavailable),
        Backend::Auto => {
            FALLBACK_NOTICE
                .call_once(|| eprintln!("stf-gpu: no GPU path in this build, using the CPU"));
            Ok(Resolved::Cpu)
        }
    }
}

/// Eq. 1 then β steps of Eq. 2 on the chosen backend.
pub fn diffused_curvature(
    backend: Backend,
    mesh: &TriMesh,
    geometry: &FrameGeometry,
    beta: usize,
    lambda: f32,
) -> Result<Vec<f32>, GpuError> {
    match resolve(backend)? {
        Resolved::Cpu => {
            let c = signed_curvature(mesh, &geometry.laplacian, &geometry.normals);
            Ok(diffuse_curvature(&geometry.laplacian, &c, beta, lambda))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backends_parse_and_resolve() {
        assert_eq!("cpu".parse::<Backend>().unwrap(), Backend::Cpu);
        assert!("tpu".parse::<Backend>().is_err());
        assert_eq!(resolve(Backend::Auto).unwrap(), Resolved::Cpu);
        assert!(matches!(resolve(Backend::Gpu), Err(GpuError::Unavailable)));
    }

    #[test]
    fn auto_equals_the_cpu_reference() {
        let m = stf_core::synth::icosphere(1.0, 3);
        let g = FrameGeometry::build(&m);
        let a = diffused_curvature(Backend::Auto, &m, &g, 5, 1.0).unwrap();
        let c = diffuse_curvature(
            &g.laplacian,
            &signed_curvature(&m, &g.laplacian, &g.normals),
            5,
            1.0,
        );
        assert_eq!(a, c);
    }
}
