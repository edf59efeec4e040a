//! The scene of the paste benchmark and of `examples/paste_frame.rs`: the crown splash of
//! `drop` with its droplets (features 1, 3, 11, 13, 16, 19, 20, 21, 24 and 29 at the
//! default parameters), copied as one clip and pasted, 2× slower, beside where it was.

use glam::Vec3;
use stf_core::clip::{FeatureClip, StampOptions};
use stf_core::edit::ClipEdit;
use stf_core::extract::{extract, DiskSource, ExtractParams, FeatureSet};
use stf_core::io::{ReadOptions, Sequence};
use stf_core::mesh::TriMesh;
use stf_core::{CpuKernels, FeatureId, Result, Run};

/// The crown's features at the default parameters.
const CROWN: [usize; 10] = [1, 3, 11, 13, 16, 19, 20, 21, 24, 29];

/// `drop`'s frames and features, from which the crown is copied.
pub struct CrownScene {
    pub frames: Vec<TriMesh>,
    set: FeatureSet,
}

impl CrownScene {
    /// Extracts the `drop` sequence in `dir` at the default parameters and reads its frames.
    pub fn open(dir: &std::path::Path) -> Result<Self> {
        let sequence = Sequence::open(dir)?;
        let options = ReadOptions::default();
        let source = DiskSource {
            sequence: &sequence,
            options,
        };
        let set = extract(&source, "drop", &ExtractParams::default(), &Run::default())?;
        let frames = (0..sequence.len())
            .map(|t| Ok(sequence.load(t, &options)?.0))
            .collect::<Result<Vec<_>>>()?;
        Ok(CrownScene { frames, set })
    }

    /// The crown copied as one clip.
    pub fn copy(&self) -> Result<FeatureClip> {
        let features: Vec<_> = CROWN
            .iter()
            .filter_map(|&id| self.set.features.iter().find(|f| f.id == FeatureId(id)))
            .collect();
        FeatureClip::from_features(
            &features,
            "drop",
            self.set.characteristic_length,
            &StampOptions::default(),
            &CpuKernels,
            |t| Ok(self.frames[t].clone()),
        )
    }
}

/// The edit the clip is pasted with: on the pool beside where the splash was (the base,
/// its first stamp, lands there), 2× slower; `None` for a clip without stamps.
pub fn beside(clip: &FeatureClip) -> Option<ClipEdit> {
    let base = clip.base()?.origin;
    Some(ClipEdit {
        at: Some(base + Vec3::new(0.2, -0.15, 0.0)),
        time_scale: 2.0,
        ..Default::default()
    })
}
