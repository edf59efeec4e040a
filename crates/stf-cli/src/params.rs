//! Extraction parameters shared by every command that extracts.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use clap::Args;
use stf_core::aggregate::{AggregateParams, Assignment, CostWeights, Tracker};
use stf_core::detect::{DetectParams, MorphOp, ThresholdMode};
use stf_core::extract::FrameSource;
use stf_core::io::{FrameRange, UpAxis};
use stf_core::project::SequenceSpec;
use stf_core::ExtractParams;

#[derive(Args, Debug, Clone)]
pub struct SequenceArgs {
    /// A directory of numbered frames, a pattern such as frames/frame_%04d.ply, or one file.
    pub seq: PathBuf,
    /// Frame numbers to use, as the file names number them: A..B (B excluded), A..=B, A..,
    /// or A.
    #[arg(long)]
    pub frames: Option<FrameRange>,
    /// Weld vertices closer than EPS (OBJ exporters split vertices at seams).
    #[arg(long, value_name = "EPS")]
    pub weld: Option<f32>,
    /// Repeat a one-file sequence (a static mesh) N frames.
    #[arg(long, value_name = "N")]
    pub repeat: Option<usize>,
    /// The number of the first frame of a --repeat or generated sequence, or of files
    /// without numbers (default 0).
    #[arg(long, value_name = "N")]
    pub start: Option<u64>,
    /// The input files' up axis, y or z (default: each format's own: PLY and Mantaflow z,
    /// OBJ and glTF y, USD its stage's). stf works z up.
    #[arg(long, value_name = "AXIS")]
    pub up: Option<UpAxis>,
}

impl SequenceArgs {
    /// The sequence as a project names it (relative to the working directory).
    pub fn spec(&self) -> SequenceSpec {
        SequenceSpec {
            path: Some(self.seq.clone()),
            generate: None,
            frames: self.frames.map(|r| r.to_string()),
            weld: self.weld,
            repeat: self.repeat,
            paint: Vec::new(),
            up: self.up,
            start: self.start,
            frames_by_index: false,
        }
    }

    /// Only a path, every option at its default.
    pub fn of_path(seq: PathBuf) -> Self {
        Self {
            seq,
            frames: None,
            weld: None,
            repeat: None,
            start: None,
            up: None,
        }
    }

    /// The frames as a project reads them (a relative path from the working directory).
    pub fn open(&self) -> Result<Box<dyn FrameSource + Send + Sync>> {
        Ok(self.spec().open(Path::new(""))?)
    }
}

#[derive(Args, Debug, Clone)]
pub struct ExtractOptions {
    /// β: diffusion steps of the curvature (Eq. 2).
    #[arg(long, default_value_t = DetectParams::default().beta)]
    pub beta: usize,
    /// λ ∈ [0, 1]: diffusion factor (1 = neighbourhood average).
    #[arg(long, default_value_t = DetectParams::default().lambda)]
    pub lambda: f32,
    /// γ: curvature threshold, in 1/(length unit of the input) (Eq. 3).
    #[arg(long, default_value_t = DetectParams::default().gamma)]
    pub gamma: f32,
    /// Threshold |curvature| instead of the signed value (crests and troughs).
    #[arg(long)]
    pub abs: bool,
    /// Morphology steps in order, replacing the default: e.g. open:1,close:2.
    #[arg(long, value_name = "OP:K,...")]
    pub morph: Option<String>,
    /// Erosion of order K (after --morph).
    #[arg(long, value_name = "K")]
    pub erode: Option<usize>,
    /// Dilation of order K (after erosion).
    #[arg(long, value_name = "K")]
    pub dilate: Option<usize>,
    /// Opening of order K (after dilation).
    #[arg(long, value_name = "K")]
    pub open: Option<usize>,
    /// Closing of order K (after opening).
    #[arg(long, value_name = "K")]
    pub close: Option<usize>,
    /// Tracker linking frame features: motion (a motion model per feature, gates scaled by
    /// size and speed) or paper (Eq. 5 and Algorithm 1, with --weights, --epsilon,
    /// --assign and --predict).
    #[arg(long, value_parser = ["motion", "paper"], default_value = "motion")]
    pub tracker: String,
    /// Motion tracker: the acceleration free-flying features share, in length units per
    /// frame² (z-up metres at 30 fps: 0,0,-0.0109); default: estimated from the data.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub gravity: Option<String>,
    /// Paper tracker: Eq. 5 weights of distance, area and volume.
    #[arg(long, value_name = "D,S,V", default_value = "0.6,0.2,0.2")]
    pub weights: String,
    /// Paper tracker: ε, dimensionless cutoff on the edge cost.
    #[arg(long, default_value_t = AggregateParams::default().epsilon)]
    pub epsilon: f64,
    /// Paper tracker: the greedy rule of Algorithm 1 or the optimal matching.
    #[arg(long, value_parser = ["greedy", "optimal"], default_value = "greedy")]
    pub assign: String,
    /// Paper tracker: predict centroids from the previous motion before measuring.
    #[arg(long)]
    pub predict: bool,
    /// Drop frame features with fewer vertices.
    #[arg(long, default_value_t = ExtractParams::default().min_vertices)]
    pub min_vertices: usize,
}

impl ExtractOptions {
    pub fn to_params(&self) -> Result<ExtractParams> {
        let mut morphology = match &self.morph {
            Some(s) if s.trim().is_empty() || s == "none" => vec![],
            Some(s) => s
                .split(',')
                .map(|op| {
                    MorphOp::parse(op).ok_or_else(|| {
                        anyhow::anyhow!(
                            "--morph: '{op}' is not erode:K, dilate:K, open:K or close:K"
                        )
                    })
                })
                .collect::<Result<Vec<_>>>()?,
            None if self.erode.is_some()
                || self.dilate.is_some()
                || self.open.is_some()
                || self.close.is_some() =>
            {
                vec![]
            }
            None => DetectParams::default().morphology,
        };
        morphology.extend(self.erode.map(MorphOp::Erode));
        morphology.extend(self.dilate.map(MorphOp::Dilate));
        morphology.extend(self.open.map(MorphOp::Open));
        morphology.extend(self.close.map(MorphOp::Close));
        let w: Vec<f64> = self
            .weights
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| anyhow::anyhow!("--weights: expected three numbers D,S,V"))?;
        if w.len() != 3 {
            bail!("--weights: expected three numbers D,S,V, got {}", w.len());
        }
        let p = ExtractParams {
            detect: DetectParams {
                beta: self.beta,
                lambda: self.lambda,
                gamma: self.gamma,
                mode: if self.abs {
                    ThresholdMode::Magnitude
                } else {
                    ThresholdMode::Signed
                },
                morphology,
            },
            aggregate: AggregateParams {
                tracker: if self.tracker == "paper" {
                    Tracker::Paper
                } else {
                    Tracker::Motion
                },
                gravity: match &self.gravity {
                    Some(g) => Some(crate::commands::vec3_arg("gravity", g)?.as_dvec3()),
                    None => None,
                },
                weights: CostWeights {
                    distance: w[0],
                    area: w[1],
                    volume: w[2],
                },
                epsilon: self.epsilon,
                assignment: if self.assign == "greedy" {
                    Assignment::Greedy
                } else {
                    Assignment::Optimal
                },
                predict: self.predict,
            },
            min_vertices: self.min_vertices,
        };
        p.detect.validate()?;
        p.aggregate.validate()?;
        Ok(p)
    }
}
