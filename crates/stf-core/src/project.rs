//! Edit projects: the input sequences, detection parameters, ordered operations and output
//! settings of an edit, as one JSON document that `stf apply` runs and the editor saves.
//!
//! ```json
//! {
//!   "version": 2,
//!   "target": { "generate": { "plane": { "resolution": 176, "size": 2.0,
//!                "origin": [0.0, 0.0, 0.1], "frames": 80 } } },
//!   "sources": { "drop": { "path": "../shared/data/drop" } },
//!   "extract": { "detect": { "gamma": 12.0 } },
//!   "operations": [
//!     { "cut": { "features": [1] } },
//!     { "paste": { "clip": { "features": { "sequence": "drop", "features": [8, 10] } },
//!                  "edit": { "at": [0.5, 0.5, 0.0], "frame": 4, "time_scale": 2.0 } } },
//!     { "paste": { "clip": { "file": "ball.stf" } } }
//!   ],
//!   "output": { "format": "ply" }
//! }
//! ```
//!
//! Rules: relative paths are relative to the project file's directory. A cut names
//! features of the target as extracted from the unedited target (with `extract`), so cuts
//! come before every paste; the cuts of a frame are applied together
//! ([`crate::edit::cut::cut_features`]). Pastes then apply in order, each to the result of
//! the previous one (so overlapping stamps compose). Every field but `target` and
//! `operations` may be left out.
//!
//! Frames are named by their numbers (ARCHITECTURE.md D16): in version 2, a paste's
//! `edit.frame`, a brush stroke's `frame` and a sequence's `frames` range are frame numbers
//! of their sequence (`fluid.1001.ply` is frame 1001; generated and repeated sequences
//! number from their `start`, default 0). Version 1 projects, whose frames were 0-based
//! indices, are read as they were meant.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::clip::{FeatureClip, StampOptions};
use crate::detect::PaintStroke;
use crate::edit::clip_edit::paste_clip_frame_with_parts;
use crate::edit::{cut::cut_features, ClipEdit};
use crate::error::{Error, Result};
use crate::extract::{ExtractParams, FeatureSet, FrameSource};
use crate::feature::FeatureId;
use crate::io::{FrameRange, MeshFormat, ReadOptions, Sequence};
use crate::kernels::Run;
use crate::mesh::attributes::{PastedPart, VertexAttributes};
use crate::mesh::{Repairs, TriMesh};

/// The version this build writes: version 2 names frames by their numbers (ARCHITECTURE.md
/// D16).
pub const PROJECT_VERSION: u32 = 2;

/// The oldest version read: version 1 named frames by 0-based index.
pub const OLDEST_PROJECT_VERSION: u32 = 1;

/// A built-in animation, so that a project needs no files for its target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Procedural {
    /// A static flat square sheet of `resolution²` vertices, corner at `origin`.
    Plane {
        /// Vertices per side (2..=4096).
        resolution: usize,
        /// Side of the square, metres (positive).
        size: f32,
        /// The corner of least x and y; the sheet lies in the plane z = `origin.z`.
        origin: glam::Vec3,
        /// Number of frames (1..=10000), all the same sheet.
        frames: usize,
    },
    /// A Tessendorf FFT ocean ([`crate::synth::Ocean`]).
    Ocean {
        /// Grid points per side: a power of two in 4..=1024.
        resolution: usize,
        /// Side of the square periodic patch, metres (positive).
        size: f32,
        /// The patch's corner (least x and y) at the mean water level, metres.
        origin: glam::Vec3,
        /// Wind velocity in the xy plane, m/s (not about zero): the dominant wavelength and
        /// direction.
        wind: glam::Vec2,
        /// RMS height of the surface at the first frame, metres (≥ 0).
        rms_height: f32,
        /// Horizontal (choppy) displacement factor λ; 0 (default) gives a pure height field.
        #[serde(default)]
        choppiness: f32,
        /// Number of frames (1..=10000), at 30 frames per second of ocean time.
        frames: usize,
        /// Seed of the random spectrum (default 0): the same seed gives the same ocean.
        #[serde(default)]
        seed: u64,
    },
    /// The demo splash ([`crate::synth::DemoDrop`]).
    Drop {
        /// Number of frames (1..=10000).
        frames: usize,
        /// Grid cell of the polygonisation, metres, in [0.002, 0.1]: the vertex count grows
        /// as 1 / cell².
        cell: f32,
    },
}

impl Procedural {
    /// Checks the sizes (bounded, so a project cannot ask for absurd work).
    pub fn validate(&self) -> Result<()> {
        let bad = |d: &str| Err(Error::invalid_parameter(format!("generated target: {d}")));
        let frames = match self {
            Procedural::Plane { frames, .. }
            | Procedural::Ocean { frames, .. }
            | Procedural::Drop { frames, .. } => *frames,
        };
        if frames == 0 || frames > 10_000 {
            return bad("frames must be in 1..=10000");
        }
        match self {
            Procedural::Plane {
                resolution,
                size,
                origin,
                ..
            } => {
                let ok = (2..=4096).contains(resolution)
                    && size.is_finite()
                    && *size > 0.0
                    && origin.is_finite();
                if !ok {
                    return bad(
                        "plane resolution must be in 2..=4096, size positive, origin finite",
                    );
                }
            }
            Procedural::Ocean {
                resolution,
                size,
                origin,
                wind,
                rms_height,
                choppiness,
                ..
            } => {
                let ok = resolution.is_power_of_two()
                    && (4..=1024).contains(resolution)
                    && size.is_finite()
                    && *size > 0.0
                    && origin.is_finite()
                    && wind.is_finite()
                    && wind.length() > 1e-3
                    && rms_height.is_finite()
                    && *rms_height >= 0.0
                    && choppiness.is_finite();
                if !ok {
                    return bad("ocean resolution must be a power of two in 4..=1024, size positive, wind non-zero, values finite");
                }
            }
            Procedural::Drop { cell, .. } => {
                if !(0.002..=0.1).contains(cell) {
                    return bad("drop cell must be in [0.002, 0.1] m");
                }
            }
        }
        Ok(())
    }

    /// The generated frames (made on demand, frame by frame).
    pub fn source(&self) -> Result<Box<dyn FrameSource + Send + Sync>> {
        self.validate()?;
        Ok(match self {
            Procedural::Plane {
                resolution,
                size,
                origin,
                frames,
            } => {
                let mut mesh = crate::synth::grid_plane(*resolution, *resolution, *size, 0.0, 0);
                for p in &mut mesh.positions {
                    *p += *origin;
                }
                Box::new(Generated::new(*frames, move |_| mesh.clone()))
            }
            Procedural::Ocean {
                resolution,
                size,
                origin,
                wind,
                rms_height,
                choppiness,
                frames,
                seed,
            } => {
                let ocean = crate::synth::Ocean {
                    n: *resolution,
                    size: *size,
                    origin: *origin,
                    wind: *wind,
                    rms_height: *rms_height,
                    choppiness: *choppiness,
                    frames: *frames,
                    fps: 30.0,
                    seed: *seed,
                };
                Box::new(Generated::new(*frames, move |t| ocean.frame(t)))
            }
            Procedural::Drop { frames, cell } => {
                let drop = crate::synth::DemoDrop {
                    frames: *frames,
                    cell: *cell,
                    ..Default::default()
                };
                Box::new(Generated::new(*frames, move |t| {
                    crate::synth::demo_drop_frame(&drop, t)
                }))
            }
        })
    }
}

impl Procedural {
    /// Frames, and vertices and triangles per frame, without generating anything (the
    /// demo splash's count is its surface area over the cell area, within a few percent).
    pub fn size(&self) -> (usize, u64, u64) {
        match self {
            Procedural::Plane {
                resolution, frames, ..
            }
            | Procedural::Ocean {
                resolution, frames, ..
            } => {
                let n = *resolution as u64;
                (*frames, n * n, 2 * (n - 1).pow(2))
            }
            Procedural::Drop { frames, cell } => {
                let v = (2.4 / (cell * cell)) as u64;
                (*frames, v, 2 * v)
            }
        }
    }
}

/// How much a run would write, estimated before any frame is made or read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkEstimate {
    /// Frames the run writes (1 for a USD input, whose frames are not counted before it is
    /// parsed).
    pub frames: usize,
    /// Vertices per frame, when known without reading (generated targets).
    pub vertices_per_frame: Option<u64>,
    /// Bytes of output for all frames: from the generator's sizes, else the frames times the
    /// first input file's size (a USD input: the file's size).
    pub output_bytes: u64,
}

/// Bounds on the work a run may ask for; a user raises them on purpose (`stf apply
/// --max-output-gb`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkLimits {
    /// The largest estimated output accepted, in bytes (default 100 GB).
    pub max_output_bytes: u64,
}

impl Default for WorkLimits {
    fn default() -> Self {
        Self {
            max_output_bytes: 100_000_000_000,
        }
    }
}

impl WorkEstimate {
    /// An error naming the estimate when it exceeds `limits`.
    pub fn check(&self, limits: &WorkLimits) -> Result<()> {
        if self.output_bytes <= limits.max_output_bytes {
            return Ok(());
        }
        let per_frame = match self.vertices_per_frame {
            Some(v) => format!(" of {v} vertices"),
            None => String::new(),
        };
        Err(Error::invalid_parameter(format!(
            "the output would be about {:.1} GB ({} frames{per_frame}), more than the limit of \
             {:.1} GB; raise the limit (--max-output-gb) if that is meant",
            self.output_bytes as f64 / 1e9,
            self.frames,
            limits.max_output_bytes as f64 / 1e9
        )))
    }
}

/// Frames made on demand by a function of the frame index.
pub struct Generated {
    frames: usize,
    make: Box<dyn Fn(usize) -> TriMesh + Send + Sync>,
}

impl Generated {
    /// `frames` frames, frame index `t` (0-based) made by `make(t)` each time it is loaded;
    /// loading an index past the last is an error.
    pub fn new(frames: usize, make: impl Fn(usize) -> TriMesh + Send + Sync + 'static) -> Self {
        Self {
            frames,
            make: Box::new(make),
        }
    }
}

impl FrameSource for Generated {
    fn frame_count(&self) -> usize {
        self.frames
    }
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        if t >= self.frames {
            return Err(Error::invalid_parameter(format!("no frame {t}")));
        }
        Ok(((self.make)(t), Repairs::default()))
    }
}

/// A mesh sequence: on disk (`path`) or generated (`generate`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SequenceSpec {
    /// A directory of numbered frames, a `%04d` pattern, or one mesh file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    /// A built-in animation instead of files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generate: Option<Procedural>,
    /// Frame numbers to use, as `stf --frames` takes them: `A..B`, `A..=B`, `A..`, `A`
    /// (for a sequence numbered from 0, as stf's own are, the same as indices).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<String>,
    /// Weld vertices closer than this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weld: Option<f32>,
    /// Repeat a one-file sequence (a static mesh) this many frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub repeat: Option<usize>,
    /// Brush strokes on this sequence's regions, applied after detection (§4.1
    /// painting): for a source, what a user erased or added before copying from it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub paint: Vec<PaintStroke>,
    /// The files' up axis; absent: the format's (PLY and the Mantaflow cache z, OBJ and
    /// glTF y, USD its stage's `upAxis`). Frames are turned z up as they are read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up: Option<crate::io::UpAxis>,
    /// The number of the first frame of a generated or repeated sequence or of one
    /// unnumbered file (default 0); numbered files keep their own numbers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<u64>,
    /// `frames` counts 0-based indices (a version 1 project's ranges), not frame
    /// numbers; set when such a project is read, never written.
    #[serde(skip)]
    pub frames_by_index: bool,
}

/// Where a pasted clip comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ClipRef {
    /// A `.stf` file.
    File(PathBuf),
    /// Features of the target (`sequence` absent) or of a named source, copied as one
    /// clip (a group: a crown with its droplets).
    Features {
        /// The name of a source in [`Project::sources`]; absent: the target.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sequence: Option<String>,
        /// Ids of the features to copy, as extracted from that (unedited) sequence with the
        /// project's `extract` parameters.
        features: Vec<FeatureId>,
        /// How the features' open patches are copied as stamps.
        #[serde(default)]
        stamp: StampOptions,
    },
}

/// One step of a project's `operations`: every cut comes before every paste.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Operation {
    /// Removes features (ids of the unedited target's features).
    Cut {
        /// Ids of the target's features, as extracted from the unedited target with the
        /// project's `extract` parameters; a frame's cuts are applied together.
        features: Vec<FeatureId>,
    },
    /// Pastes a clip with its edits.
    Paste {
        /// Where the clip comes from.
        clip: ClipRef,
        /// Where, when and how it is pasted (default: where it was copied from, its first
        /// frame at target frame 0, at normal speed).
        #[serde(default)]
        edit: Box<ClipEdit>,
    },
}

/// How the edited frames are written (a project's `output`; every field may be left out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSettings {
    /// `ply`, `obj`, `glb` or `usda`.
    pub format: String,
    /// The files' up axis; absent: the format's own (z for PLY and USD, y for OBJ and glTF).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub up: Option<crate::io::UpAxis>,
    /// Frames per second, for USD's `timeCodesPerSecond`; absent: 24.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fps: Option<f64>,
}

impl Default for OutputSettings {
    fn default() -> Self {
        Self {
            format: "ply".into(),
            up: None,
            fps: None,
        }
    }
}

/// An edit project (module docs): the target, the sources clips are copied from, the
/// detection parameters, the operations and the output settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Project {
    /// The format version: 2 names frames by number, 1 by 0-based index
    /// ([`OLDEST_PROJECT_VERSION`]..=[`PROJECT_VERSION`]).
    pub version: u32,
    /// The sequence that is edited: cuts name its features, pastes land on it, and the
    /// output has its frames.
    pub target: SequenceSpec,
    /// Named sequences that clips are copied from ([`ClipRef::Features`]).
    #[serde(default)]
    pub sources: BTreeMap<String, SequenceSpec>,
    /// Feature detection and extraction parameters, for the target and every source.
    #[serde(default)]
    pub extract: ExtractParams,
    /// The cuts, then the pastes, applied in this order to every target frame.
    pub operations: Vec<Operation>,
    /// How the edited frames are written.
    #[serde(default)]
    pub output: OutputSettings,
    /// Brush strokes on the target's regions (§4.1 painting), applied after detection.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub paint: Vec<PaintStroke>,
}

impl Project {
    /// A project on `target` with default parameters and no operations.
    pub fn on_target(target: SequenceSpec) -> Self {
        Self {
            version: PROJECT_VERSION,
            target,
            sources: BTreeMap::new(),
            extract: ExtractParams::default(),
            operations: Vec::new(),
            output: OutputSettings::default(),
            paint: Vec::new(),
        }
    }

    /// Reads a project from JSON text and validates it.
    pub fn from_json(text: &str) -> Result<Self> {
        let p: Project = serde_json::from_str(text).map_err(|e| {
            Error::new(crate::error::ErrorKind::Malformed {
                format: "project JSON",
                detail: e.to_string(),
            })
        })?;
        p.validate()?;
        let mut p = p;
        if !p.names_frames_by_number() {
            // Version 1 ranges were indices, taken before `repeat`.
            p.target.frames_by_index = true;
            for s in p.sources.values_mut() {
                s.frames_by_index = true;
            }
        }
        Ok(p)
    }

    /// The project as pretty-printed JSON, as [`Project::from_json`] reads it.
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self)
            .map_err(|e| Error::invalid_parameter(format!("cannot encode the project: {e}")))
    }

    /// Reads a project file; errors name it.
    pub fn read(path: &Path) -> Result<Self> {
        let text = crate::io::file::read_document(path)?;
        Self::from_json(&text).map_err(|e| e.with_path(path))
    }

    /// Checks the version, the sequences, the detection parameters, the paint strokes
    /// (finite, radius ≥ 0), the output format and fps, and the operations: cuts before
    /// every paste, valid edits, and sources that exist.
    pub fn validate(&self) -> Result<()> {
        if !(OLDEST_PROJECT_VERSION..=PROJECT_VERSION).contains(&self.version) {
            return Err(Error::invalid_parameter(format!(
                "project version {} is not supported (this build reads \
                 {OLDEST_PROJECT_VERSION} to {PROJECT_VERSION})",
                self.version
            )));
        }
        self.target.validate()?;
        for (name, s) in &self.sources {
            s.validate()
                .map_err(|e| Error::invalid_parameter(format!("source '{name}': {}", e.kind)))?;
        }
        self.extract.detect.validate()?;
        self.extract.aggregate.validate()?;
        if let Some(s) = self
            .paint
            .iter()
            .find(|s| !(s.center.is_finite() && s.radius.is_finite() && s.radius >= 0.0))
        {
            return Err(Error::invalid_parameter(format!(
                "paint stroke at frame {}: centre and radius must be finite, radius ≥ 0",
                s.frame
            )));
        }
        if MeshFormat::parse(&self.output.format).is_none() {
            return Err(Error::invalid_parameter(format!(
                "output format '{}' is not ply, obj, glb or usda",
                self.output.format
            )));
        }
        if self
            .output
            .fps
            .is_some_and(|f| !(f.is_finite() && f > 0.0 && f <= 1e4))
        {
            return Err(Error::invalid_parameter(
                "output fps must be a positive number of frames per second",
            ));
        }
        let mut pasted = false;
        for (i, op) in self.operations.iter().enumerate() {
            let at = |e: Error| Error::invalid_parameter(format!("operation {i}: {}", e.kind));
            match op {
                Operation::Cut { .. } if pasted => {
                    return Err(Error::invalid_parameter(format!(
                        "operation {i}: a cut must come before every paste (cuts name \
                         features of the unedited target)"
                    )))
                }
                Operation::Cut { .. } => {}
                Operation::Paste { clip, edit } => {
                    pasted = true;
                    edit.validate().map_err(at)?;
                    if let ClipRef::Features {
                        sequence: Some(name),
                        ..
                    } = clip
                    {
                        if !self.sources.contains_key(name) {
                            return Err(Error::invalid_parameter(format!(
                                "operation {i}: no source named '{name}'"
                            )));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// The output format (PLY where `output.format` names none, which
    /// [`Project::validate`] refuses).
    pub fn format(&self) -> MeshFormat {
        MeshFormat::parse(&self.output.format).unwrap_or(MeshFormat::Ply)
    }

    /// The clips the pastes paste, in order.
    pub fn pasted_clips(&self) -> Vec<ClipRef> {
        self.operations
            .iter()
            .filter_map(|op| match op {
                Operation::Paste { clip, .. } => Some(clip.clone()),
                Operation::Cut { .. } => None,
            })
            .collect()
    }

    /// Whether `frame` fields are frame numbers (version 2) rather than 0-based indices.
    pub fn names_frames_by_number(&self) -> bool {
        self.version >= 2
    }

    /// Every file the project reads: the target's and sources' frames and the clip files,
    /// relative paths resolved against `base`. Outputs must not be any of them.
    pub fn input_files(&self, base: &Path) -> Result<Vec<PathBuf>> {
        let mut files = self.target.input_files(base)?;
        for spec in self.sources.values() {
            files.extend(spec.input_files(base)?);
        }
        for op in &self.operations {
            if let Operation::Paste {
                clip: ClipRef::File(path),
                ..
            } = op
            {
                files.push(base.join(path));
            }
        }
        Ok(files)
    }
}

/// A sequence on disk that owns its file list.
pub struct SequenceFrames {
    /// The frame files and their numbers, after `repeat`, `start` and `frames` are applied.
    pub sequence: Sequence,
    /// How each frame is read (welding, up axis).
    pub options: ReadOptions,
}

impl SequenceSpec {
    /// A built-in animation.
    pub fn generated(g: Procedural) -> Self {
        Self {
            generate: Some(g),
            ..Self::default()
        }
    }

    /// A sequence of files.
    pub fn files(path: impl Into<PathBuf>) -> Self {
        Self {
            path: Some(path.into()),
            ..Self::default()
        }
    }

    /// Whether the path names a USD file (one file holding every frame).
    pub fn is_usd(&self) -> bool {
        self.generate.is_none()
            && self.path.as_ref().is_some_and(|p| {
                p.extension().is_some_and(|e| {
                    ["usda", "usdc", "usd"]
                        .iter()
                        .any(|x| e.eq_ignore_ascii_case(x))
                })
            })
    }

    /// What it is called in messages and feature files.
    pub fn name(&self) -> String {
        match (&self.path, &self.generate) {
            (Some(p), _) => p.display().to_string(),
            (None, Some(g)) => format!("generated {g:?}"),
            (None, None) => "nothing".into(),
        }
    }

    /// Checks that exactly one of `path` and `generate` is given, the generator's sizes,
    /// and the paint strokes (finite, radius ≥ 0). Files are not opened.
    pub fn validate(&self) -> Result<()> {
        if self.start.is_some_and(|s| s > 1 << 40) {
            return Err(Error::invalid_parameter(
                "start: a first frame number above 2^40 is not a frame number",
            ));
        }
        if let Some(s) = self
            .paint
            .iter()
            .find(|s| !(s.center.is_finite() && s.radius.is_finite() && s.radius >= 0.0))
        {
            return Err(Error::invalid_parameter(format!(
                "paint stroke at frame {}: centre and radius must be finite, radius ≥ 0",
                s.frame
            )));
        }
        match (&self.path, &self.generate) {
            (Some(_), None) => Ok(()),
            (None, Some(g)) => g.validate(),
            _ => Err(Error::invalid_parameter(
                "a sequence needs exactly one of path and generate",
            )),
        }
    }

    /// The frames, with a relative path resolved against `base`.
    pub fn open(&self, base: &Path) -> Result<Box<dyn FrameSource + Send + Sync>> {
        self.validate()?;
        match &self.generate {
            Some(g) => Ok(Box::new(Renumbered {
                inner: g.source()?,
                first: self.start.unwrap_or(0) as i64,
            })),
            None if self.is_usd() => Ok(Box::new(UsdFrames::open(self, base)?)),
            None => Ok(Box::new(SequenceFrames::open(self, base)?)),
        }
    }

    /// The path, resolved against `base`.
    fn resolved(&self, base: &Path) -> Result<PathBuf> {
        let Some(p) = &self.path else {
            return Err(Error::invalid_parameter("the sequence has no path"));
        };
        Ok(if p.is_absolute() {
            p.clone()
        } else {
            base.join(p)
        })
    }

    /// The output size of this sequence's frames in `format`, from the generator's sizes or
    /// from the input files' sizes (the first frame's size for every frame), reading no
    /// frame.
    pub fn estimate(&self, base: &Path, format: MeshFormat) -> Result<WorkEstimate> {
        if let Some(g) = &self.generate {
            g.validate()?;
            let (frames, v, t) = g.size();
            return Ok(WorkEstimate {
                frames,
                vertices_per_frame: Some(v),
                output_bytes: (frames as u64).saturating_mul(format.estimated_size(v, t)),
            });
        }
        if self.is_usd() {
            // Frames are known once the file is parsed; its size bounds the output.
            let size = crate::io::file::regular_file_size(&self.resolved(base)?)?;
            return Ok(WorkEstimate {
                frames: 1,
                vertices_per_frame: None,
                output_bytes: size,
            });
        }
        let opened = SequenceFrames::open(self, base)?;
        let frames = opened.sequence.len();
        let first = opened
            .sequence
            .frames
            .first()
            .map_or(Ok(0), |p| crate::io::file::regular_file_size(p))?;
        Ok(WorkEstimate {
            frames,
            vertices_per_frame: None,
            output_bytes: (frames as u64).saturating_mul(first),
        })
    }

    /// The files it reads (none when generated).
    ///
    /// Every file of the sequence, not only the frames `frames` selects: outputs must keep
    /// off the frames left out too (an output pattern may match their names).
    pub fn input_files(&self, base: &Path) -> Result<Vec<PathBuf>> {
        Ok(match &self.generate {
            Some(_) => Vec::new(),
            None if self.is_usd() => vec![self.resolved(base)?],
            None => Sequence::open(&self.resolved(base)?)?.frames,
        })
    }

    /// The file of each frame it reads, in frame order (one file for USD; none when
    /// generated).
    pub fn frame_files(&self, base: &Path) -> Result<Vec<PathBuf>> {
        Ok(match &self.generate {
            Some(_) => Vec::new(),
            None if self.is_usd() => vec![self.resolved(base)?],
            None => SequenceFrames::open(self, base)?.sequence.frames,
        })
    }
}

/// A project ready to produce edited frames: its sequences opened, features extracted
/// where operations need them, clips built ([`crate::session::EditSession::prepare`]).
pub struct PreparedProject {
    /// The project, validated.
    pub project: Project,
    /// The target's frames, unedited.
    pub target: crate::session::SharedSource,
    /// Features of the unedited target, when an operation names them.
    pub target_features: Option<Arc<FeatureSet>>,
    /// Per cut operation, the cut features.
    cuts: Vec<usize>,
    /// Per paste operation, its clip and edit.
    pub pastes: Vec<(Arc<FeatureClip>, ClipEdit)>,
}

impl PreparedProject {
    /// Opens a project whose relative paths are relative to `base` and prepares it with
    /// `run` (an [`crate::session::EditSession`] of one use; `stage` names each long step).
    pub fn prepare(project: Project, base: &Path, run: &Run, stage: &dyn Fn(&str)) -> Result<Self> {
        crate::session::EditSession::open(project, base)?.prepare(run, stage)
    }

    /// Assembles a prepared project from work already done: the target's features (when
    /// an operation needs them) and one clip per paste operation, in order. The editor
    /// keeps these across edits, so changing an edit does not extract or copy again.
    pub fn from_parts(
        project: Project,
        target: crate::session::SharedSource,
        target_features: Option<Arc<FeatureSet>>,
        clips: Vec<Arc<FeatureClip>>,
    ) -> Result<Self> {
        project.validate()?;
        let mut cuts = Vec::new();
        let mut pastes = Vec::new();
        let mut clips = clips.into_iter();
        for op in &project.operations {
            match op {
                Operation::Cut { features } => {
                    let set = target_features.as_ref().ok_or_else(|| {
                        Error::invalid_parameter("a cut needs the target's features")
                    })?;
                    for &id in features {
                        cuts.push(set.position_of(id)?);
                    }
                    crate::edit::cut::check_cut_leaves_frames(set, &cuts)?;
                }
                Operation::Paste { edit, .. } => {
                    let clip = clips.next().ok_or_else(|| {
                        Error::invalid_parameter("fewer clips than paste operations")
                    })?;
                    pastes.push((clip, (**edit).clone()));
                }
            }
        }
        if clips.next().is_some() {
            return Err(Error::invalid_parameter("more clips than paste operations"));
        }
        Ok(Self {
            project,
            target,
            target_features,
            cuts,
            pastes,
        })
    }
}

impl PreparedProject {
    /// The time pastes see at frame `t`: its number (version 2 projects) or its index.
    fn paste_time(&self, t: usize) -> i64 {
        if self.project.names_frames_by_number() {
            self.target.frame_number(t)
        } else {
            t as i64
        }
    }

    /// Whether some operation changes frame `t`: a cut feature is there, or a clip plays.
    pub fn edits_frame(&self, t: usize) -> bool {
        let cut = self
            .target_features
            .as_ref()
            .is_some_and(|set| self.cuts.iter().any(|&i| set.features[i].at(t).is_some()));
        let time = self.paste_time(t);
        cut || self
            .pastes
            .iter()
            .any(|(clip, edit)| edit.timing().clip_time_at(clip.len(), time).is_some())
    }

    /// How many target frames paste `k` plays in.
    pub fn frames_shown(&self, k: usize) -> usize {
        let Some((clip, edit)) = self.pastes.get(k) else {
            return 0;
        };
        let timing = edit.timing();
        (0..self.frame_count())
            .filter(|&t| {
                timing
                    .clip_time_at(clip.len(), self.paste_time(t))
                    .is_some()
            })
            .count()
    }
}

impl FrameSource for PreparedProject {
    fn frame_count(&self) -> usize {
        self.target.frame_count()
    }

    /// The edited frame `t`: the target's frame with the cuts, then the pastes, applied.
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        let (mesh, repairs) = self.target.load(t)?;
        Ok((self.edited(t, mesh, 0)?.0, repairs))
    }

    /// The edited frame with the target's per-vertex attributes carried to it
    /// ([`crate::mesh::attributes::transfer`]), pasted mesh parts moving with their clip
    /// (velocities per second at the output's frame rate).
    fn load_attributed(&self, t: usize) -> Result<(TriMesh, Repairs, VertexAttributes)> {
        let (input, repairs, attrs) = self.target.load_attributed(t)?;
        if attrs.is_empty() || !self.edits_frame(t) {
            return Ok((self.edited(t, input, 0)?.0, repairs, attrs));
        }
        let (mesh, parts, kept) = self.edited(t, input.clone(), 0)?;
        let fps = self
            .project
            .output
            .fps
            .unwrap_or(crate::io::output::DEFAULT_FPS) as f32;
        let mut attrs = crate::mesh::attributes::transfer(&input, &attrs, &mesh, &parts, fps);
        if attrs.velocity_columns().is_some() && !self.pastes.is_empty() {
            // Stamps move the target's vertices over time: the same frame pasted one
            // frame later gives the time derivative of their displacement; at a paste's
            // last frame, one frame earlier (a forward step would see it vanish).
            let time = self.paste_time(t);
            let plays_next = self.pastes.iter().any(|(c, e)| {
                e.timing()
                    .clip_time_at(c.len(), time.saturating_add(1))
                    .is_some()
            });
            let (other, _, _) = self.edited(t, input.clone(), if plays_next { 1 } else { -1 })?;
            let rate = if plays_next { fps } else { -fps };
            crate::mesh::attributes::add_displacement_motion(
                &mut attrs, &input, &mesh, &other, kept, &parts, rate,
            );
        }
        Ok((mesh, repairs, attrs))
    }

    fn frame_number(&self, t: usize) -> i64 {
        self.target.frame_number(t)
    }

    fn naming(&self) -> Option<crate::io::output::FrameNaming> {
        self.target.naming()
    }

    /// An unedited frame is the target's file, when that is unchanged.
    fn unchanged_file(&self, t: usize) -> Option<(PathBuf, crate::io::MeshKind)> {
        if self.edits_frame(t) {
            None
        } else {
            self.target.unchanged_file(t)
        }
    }
}

impl PreparedProject {
    /// Target frame `t` (as `mesh`) with the cuts, then the pastes as they are `ahead`
    /// frames later, applied; the mesh parts the pastes appended; and how many vertices
    /// the cut frame has (pastes keep those in place and append theirs).
    fn edited(
        &self,
        t: usize,
        mut mesh: TriMesh,
        ahead: i64,
    ) -> Result<(TriMesh, Vec<PastedPart>, usize)> {
        let number = self.target.frame_number(t);
        if let Some(set) = &self.target_features {
            let here: Vec<_> = self
                .cuts
                .iter()
                .filter_map(|&i| set.features[i].at(t))
                .collect();
            if !here.is_empty() {
                // Features made for another sequence are refused, not cut at random.
                set.check_frame(t, &mesh)
                    .map_err(|e| e.with_frame(number))?;
                mesh = cut_features(&mesh, &here).map_err(|e| e.with_frame(number))?;
            }
        }
        let kept = mesh.positions.len();
        let time = self.paste_time(t) + ahead;
        let mut parts = Vec::new();
        for (clip, edit) in &self.pastes {
            let (m, p) = paste_clip_frame_with_parts(&mesh, clip, edit, time)
                .map_err(|e| e.with_frame(number))?;
            mesh = m;
            parts.extend(p);
        }
        Ok((mesh, parts, kept))
    }
}

#[path = "project_frames.rs"]
mod frames;
use frames::Renumbered;
pub use frames::UsdFrames;

#[cfg(test)]
#[path = "project_tests.rs"]
mod tests;
