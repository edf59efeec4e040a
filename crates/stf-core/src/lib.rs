//! # stf-core: space-time sculpting of liquid animation, the geometry
//!
//! Pure functions over plain data implementing Manteaux, Vimont, Wojtan, Rohmer, Cani,
//! "Space-time sculpting of liquid animation" (MIG 2016). The input is a sequence of
//! triangle meshes with no vertex correspondence between frames.
//!
//! | paper | module |
//! |---|---|
//! | §4 notation: meshes, L(M), measures | [`mesh`], [`mesh::measures`] |
//! | Laplace–Beltrami (cotangent) | [`laplacian`] |
//! | §4.1 Eq. 1 curvature, Eq. 2 diffusion | [`detect::curvature`] |
//! | §4.1 Eq. 3 threshold, region R | [`detect`] |
//! | App. B morphology (Eq. 8–15) | [`detect::morphology`] |
//! | §4.1 painting | [`mod@detect::paint`] |
//! | §4.2 Eq. 4 segmentation | [`segment`] |
//! | §4.3 Eq. 5 edge cost | [`aggregate::graph`] |
//! | §4.3 Alg. 1 path cover (greedy, optimal) | [`aggregate::cover`] |
//! | §6 selection (picking) | [`feature`] |
//! | the whole of §4 over a sequence | [`mod@extract`] |
//! | the heavy kernels (CPU reference; GPU in stf-gpu) | [`kernels`] |
//! | §5.1 feature representation (copy): meshes, stamps | [`clip`], [`clip::stamp`] |
//! | §5.1 the membrane S' (Δx = 0 inside a fixed border) | [`clip::membrane`] |
//! | §6 cut | [`edit::cut`] |
//! | file container | [`mod@format`] |
//! | input and output | [`io`] |
//! | built-in demo data | [`synth`] |
//!
//! Library code never panics on input: errors are [`Error`]s naming the file, frame and
//! element.
// Every public item says what it is (checked by clippy -D warnings in CI).
#![warn(missing_docs)]

pub mod aggregate;
pub mod clip;
pub mod detect;
pub mod edit;
pub mod error;
pub mod extract;
pub mod feature;
mod fnv;
pub mod format;
pub mod frame_cache;
pub mod io;
mod kept;
pub mod kernels;
pub mod laplacian;
pub mod mesh;
pub mod notice;
pub mod partial;
pub mod preview;
pub mod project;
mod scan;
#[cfg(test)]
#[path = "../tests/support/scratch.rs"]
mod scratch;
pub mod segment;
pub mod session;
pub mod synth;

pub use error::{Element, Error, ErrorKind, Result};
pub use extract::{extract, ExtractParams, FeatureSet};
pub use feature::{FeatureId, FrameFeature, SpaceTimeFeature};
pub use kernels::{CpuKernels, Kernels, Run};
pub use mesh::TriMesh;
