//! # stf: space-time sculpting of liquid animation
//!
//! The facade of the stf workspace: [`core`] is the geometry of the method (detection,
//! segmentation, aggregation, formats), [`gpu`] the backend selection for its heavy kernels.
//! See the README for the command-line tool and the editor.

pub use stf_core as core;
pub use stf_gpu as gpu;

pub use stf_core::{
    extract, Error, ExtractParams, FeatureSet, FrameFeature, Result, SpaceTimeFeature, TriMesh,
};
