//! The extraction pipeline (§4): a mesh sequence in, space-time features out.
//!
//! Frames are independent until aggregation, so they are read and analysed in parallel and
//! dropped at once: only per-frame summaries (counts, bounding box and the frame features'
//! vertex sets) are kept, so memory grows with the selected vertices, not with the meshes.
//! Aggregation then needs L(M), the diagonal of the whole sequence's bounding box, which is
//! known only after every frame has been seen.

use serde::{Deserialize, Serialize};

use crate::aggregate::{aggregate, AggregateParams};
use crate::detect::{select_region_in, DetectParams, FrameGeometry};
use crate::error::{Error, Result};
use crate::feature::{FeatureId, FrameFeature, SpaceTimeFeature};
use crate::format::{self, Text};
use crate::io::{ReadOptions, Sequence};
use crate::kernels::Run;
use crate::laplacian::{DiffusionFields, GeometryBuffers, Threads};
use crate::mesh::attributes::VertexAttributes;
use crate::mesh::order::{renumbered_by_first_use_in, Renumbering};
use crate::mesh::{Aabb, Repairs, TriMesh};
use crate::segment::frame_features_renumbered;

/// Every parameter of extraction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExtractParams {
    /// Region detection per frame (§4.1).
    pub detect: DetectParams,
    /// Aggregation of frame features into space-time features (§4.3).
    pub aggregate: AggregateParams,
    /// Frame features with fewer vertices are dropped before aggregation (noise).
    pub min_vertices: usize,
}

impl Default for ExtractParams {
    fn default() -> Self {
        Self {
            detect: DetectParams::default(),
            aggregate: AggregateParams::default(),
            min_vertices: 10,
        }
    }
}

/// Anything that yields frame meshes by index.
pub trait FrameSource: Sync {
    /// The number of frames.
    fn frame_count(&self) -> usize;
    /// Frame `t` (0-based) and the repairs made while reading it; an error past the end.
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)>;
    /// [`FrameSource::load`] into the arrays of `spare`, a mesh no longer needed (whatever
    /// its size), where the source can: an extraction hands each worker's last frame back
    /// (ARCHITECTURE.md D24). The default drops `spare`.
    fn load_into(&self, t: usize, spare: TriMesh) -> Result<(TriMesh, Repairs)> {
        drop(spare);
        self.load(t)
    }
    /// The number of frame `t` in its sequence (`fluid.1001.ply` is 1001): what users and
    /// projects name frames by. Frames are numbered without gaps; the default is `t`.
    fn frame_number(&self, t: usize) -> i64 {
        t as i64
    }
    /// How the frames' files are named, for outputs named after them (`None`: not files,
    /// or unnumbered).
    fn naming(&self) -> Option<crate::io::output::FrameNaming> {
        None
    }
    /// The file frame `t` is, byte for byte, when it can be copied instead of written
    /// again (an unedited frame read without changes): its path and kind.
    fn unchanged_file(&self, _t: usize) -> Option<(std::path::PathBuf, crate::io::MeshKind)> {
        None
    }
    /// A digest of what the frames are read from (their files' names, sizes and three
    /// windows of their bytes, the last file's bytes, and the read options), so that
    /// chunks of a farm job ([`crate::partial`]) from different sequences are told apart;
    /// `None` where the frames are not files.
    fn fingerprint(&self) -> Option<u64> {
        None
    }
    /// Frame `t` with its per-vertex attributes (a PLY's velocities; none by default).
    fn load_attributed(&self, t: usize) -> Result<(TriMesh, Repairs, VertexAttributes)> {
        let (m, r) = self.load(t)?;
        Ok((m, r, VertexAttributes::default()))
    }
}

/// A sequence on disk with its read options.
pub struct DiskSource<'a> {
    /// The frame files.
    pub sequence: &'a Sequence,
    /// How each frame is read.
    pub options: ReadOptions,
}

impl FrameSource for DiskSource<'_> {
    fn frame_count(&self) -> usize {
        self.sequence.len()
    }
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        self.sequence.load(t, &self.options)
    }
    fn load_into(&self, t: usize, spare: TriMesh) -> Result<(TriMesh, Repairs)> {
        self.sequence.load_into(t, &self.options, spare)
    }
    fn frame_number(&self, t: usize) -> i64 {
        self.sequence.number(t)
    }
    fn naming(&self) -> Option<crate::io::output::FrameNaming> {
        self.sequence.naming()
    }
    fn load_attributed(&self, t: usize) -> Result<(TriMesh, Repairs, VertexAttributes)> {
        self.sequence.load_attributed(t, &self.options)
    }
}

/// Frames read into memory that keep what their sequence knew: the frame numbers, the
/// file naming, and which file each frame is unchanged (so that an export of unedited
/// frames copies them as `stf apply` does).
#[derive(Debug, Clone, Default)]
pub struct FramesInMemory {
    /// The frames, by 0-based index.
    pub frames: Vec<TriMesh>,
    /// The first frame's number; the others follow it.
    pub first_number: i64,
    /// How the source's files were named, for outputs that keep it (`None`: generated or
    /// unknown).
    pub naming: Option<crate::io::output::FrameNaming>,
    /// Per frame, the file it is byte for byte ([`FrameSource::unchanged_file`]).
    pub files: Vec<Option<(std::path::PathBuf, crate::io::MeshKind)>>,
    /// Per frame, its per-vertex attributes (empty where it has none).
    pub attributes: Vec<VertexAttributes>,
}

impl FramesInMemory {
    /// `frames`, numbered from 0 with no files (generated in memory).
    pub fn generated(frames: Vec<TriMesh>) -> Self {
        Self {
            frames,
            ..Default::default()
        }
    }

    /// The frames of `source`, loaded by the caller in order (`frames`, with their
    /// attributes), and what `source` says of them.
    pub fn of_source(source: &dyn FrameSource, frames: Vec<(TriMesh, VertexAttributes)>) -> Self {
        let files = (0..frames.len())
            .map(|t| source.unchanged_file(t))
            .collect();
        let (frames, attributes) = frames.into_iter().unzip();
        Self {
            first_number: source.frame_number(0),
            naming: source.naming(),
            files,
            frames,
            attributes,
        }
    }
}

impl FrameSource for FramesInMemory {
    fn frame_count(&self) -> usize {
        self.frames.len()
    }
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        self.frames.load(t)
    }
    fn frame_number(&self, t: usize) -> i64 {
        // `first_number` is public: saturating, as the numbers of files are bounded.
        self.first_number.saturating_add(t as i64)
    }
    fn naming(&self) -> Option<crate::io::output::FrameNaming> {
        self.naming.clone()
    }
    fn unchanged_file(&self, t: usize) -> Option<(std::path::PathBuf, crate::io::MeshKind)> {
        self.files.get(t).cloned().flatten()
    }
    fn load_attributed(&self, t: usize) -> Result<(TriMesh, Repairs, VertexAttributes)> {
        let (m, r) = self.load(t)?;
        Ok((m, r, self.attributes.get(t).cloned().unwrap_or_default()))
    }
}

impl FrameSource for Vec<TriMesh> {
    fn frame_count(&self) -> usize {
        self.len()
    }
    fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
        self.get(t)
            .cloned()
            .map(|m| (m, Repairs::default()))
            .ok_or_else(|| Error::invalid_parameter(format!("no frame {t}")))
    }
}

/// What is kept of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameSummary {
    /// The frame mesh's vertex count (checked against the mesh by
    /// [`FeatureSet::check_frame`]).
    pub vertices: usize,
    /// The frame mesh's triangle count.
    pub triangles: usize,
    /// Bounding box of the frame's vertices.
    pub bbox: Aabb,
    /// What reading the frame repaired (ARCHITECTURE.md D2).
    pub repairs: Repairs,
    /// |R^t| after morphology.
    pub region_vertices: usize,
}

/// The result of extraction, as stored in a `.stfx` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureSet {
    /// The name of the source sequence, as given to [`extract`].
    pub source: Text,
    /// The parameters the set was extracted with.
    pub params: ExtractParams,
    /// One summary per frame of the sequence, indexed by frame.
    pub frames: Vec<FrameSummary>,
    /// Bounding box of the whole sequence.
    pub bbox: Aabb,
    /// L(M), the diagonal of [`bbox`](Self::bbox), in length units.
    pub characteristic_length: f64,
    /// The space-time features (§4.3), numbered as [`FeatureId`] describes.
    pub features: Vec<SpaceTimeFeature>,
    /// The gravity the motion tracker used, length units per frame² (given or estimated);
    /// `None` with the paper's tracker.
    pub gravity: Option<glam::DVec3>,
}

/// The container kind of a `.stfx` feature file (see [`crate::format`]).
pub const FEATURES_KIND: [u8; 4] = *b"FEAT";
/// Version 2 added the tracker and gravity; version 1 files decode as the paper's tracker.
pub const FEATURES_VERSION: u32 = 2;

/// Version 1 of the feature file: the paper's tracker only.
#[derive(Deserialize)]
struct FeatureSetV1 {
    source: Text,
    params: ExtractParamsV1,
    frames: Vec<FrameSummary>,
    bbox: Aabb,
    characteristic_length: f64,
    features: Vec<SpaceTimeFeature>,
}

#[derive(Deserialize)]
struct ExtractParamsV1 {
    detect: DetectParams,
    aggregate: AggregateParamsV1,
    min_vertices: usize,
}

#[derive(Deserialize)]
struct AggregateParamsV1 {
    weights: crate::aggregate::CostWeights,
    epsilon: f64,
    assignment: crate::aggregate::Assignment,
    predict: bool,
}

impl From<FeatureSetV1> for FeatureSet {
    fn from(v: FeatureSetV1) -> Self {
        let a = v.params.aggregate;
        FeatureSet {
            source: v.source,
            params: ExtractParams {
                detect: v.params.detect,
                aggregate: AggregateParams {
                    tracker: crate::aggregate::Tracker::Paper,
                    gravity: None,
                    weights: a.weights,
                    epsilon: a.epsilon,
                    assignment: a.assignment,
                    predict: a.predict,
                },
                min_vertices: v.params.min_vertices,
            },
            frames: v.frames,
            bbox: v.bbox,
            characteristic_length: v.characteristic_length,
            features: v.features,
            gravity: None,
        }
    }
}

/// Detection (with `run`'s kernels and brush strokes) and segmentation of frame `t`: the
/// frame's summary and its frame features with at least `params.min_vertices` vertices.
pub fn analyze_frame(
    mesh: &TriMesh,
    t: usize,
    params: &ExtractParams,
    run: &Run,
) -> Result<(FrameSummary, Vec<FrameFeature>)> {
    mesh.validate()?;
    let bbox = mesh.bounding_box();
    analyze_valid_frame(
        mesh,
        None,
        bbox,
        t,
        params,
        run,
        &mut FrameBuffers::default(),
    )
}

/// Vertices above which a frame read for extraction is numbered again by first use
/// before its analysis (ARCHITECTURE.md D23): below, a frame's arrays stay in cache.
const RENUMBER_MIN: usize = 1 << 16;

/// [`analyze_frame`] of a frame that is not needed after: a large one numbered otherwise
/// than by first use is numbered so first, for memory locality, with the same result bit
/// for bit.
pub fn analyze_owned_frame(
    mesh: TriMesh,
    t: usize,
    params: &ExtractParams,
    run: &Run,
) -> Result<(FrameSummary, Vec<FrameFeature>)> {
    analyze_owned_frame_in(mesh, t, params, run, &mut FrameBuffers::default())
}

/// What a worker of [`analyze_frames`] keeps of its last frame to read and analyse the
/// next in (ARCHITECTURE.md D24).
#[derive(Debug, Default)]
struct FrameBuffers {
    /// The last frame's mesh, its arrays to read the next into.
    mesh: TriMesh,
    geometry: GeometryBuffers,
    /// The renumbering's arrays but its new indices (made in `geometry`'s scratch).
    renumbering: Renumbering,
    /// The diffusion's two fields.
    fields: DiffusionFields,
}

/// [`analyze_owned_frame`] with its geometry built in the arrays of `buffers`, which keep
/// them and the mesh's after for the next frame (ARCHITECTURE.md D24). The same result.
fn analyze_owned_frame_in(
    mesh: TriMesh,
    t: usize,
    params: &ExtractParams,
    run: &Run,
    buffers: &mut FrameBuffers,
) -> Result<(FrameSummary, Vec<FrameFeature>)> {
    mesh.validate()?;
    // The box in the former order: of equal coordinates −0 and +0, the last wins.
    let bbox = mesh.bounding_box();
    let (mesh, old_of) = if mesh.vertex_count() > RENUMBER_MIN {
        renumbered_by_first_use_in(mesh, buffers.geometry.scratch(), &mut buffers.renumbering)
    } else {
        (mesh, None)
    };
    let analysed = analyze_valid_frame(&mesh, old_of.as_deref(), bbox, t, params, run, buffers);
    buffers.mesh = mesh;
    if let Some(old_of) = old_of {
        buffers.renumbering.old_of = old_of;
    }
    analysed
}

/// The analysis of a validated frame, numbered again from `old_of` when given, whose box
/// as numbered is `bbox`, its geometry built in and then kept in `buffers`.
fn analyze_valid_frame(
    mesh: &TriMesh,
    old_of: Option<&[u32]>,
    bbox: Aabb,
    t: usize,
    params: &ExtractParams,
    run: &Run,
    buffers: &mut FrameBuffers,
) -> Result<(FrameSummary, Vec<FrameFeature>)> {
    let whole = !run.kernels.selects_from_curvature();
    let geometry = FrameGeometry::build_for_analysis(mesh, old_of, whole, &mut buffers.geometry);
    let fields = &mut buffers.fields;
    let region = select_region_in(mesh, &geometry, t, &params.detect, run, fields)?;
    let labels = buffers.geometry.scratch();
    let mut feats = frame_features_renumbered(mesh, &geometry, &region, t, old_of, labels);
    buffers.geometry.keep(geometry);
    feats.retain(|f| f.vertices.len() >= params.min_vertices);
    for (k, f) in feats.iter_mut().enumerate() {
        f.component = k;
    }
    let summary = FrameSummary {
        vertices: mesh.vertex_count(),
        triangles: mesh.triangle_count(),
        bbox,
        repairs: Repairs::default(),
        region_vertices: region.len(),
    };
    Ok((summary, feats))
}

/// Detection, segmentation and aggregation over a whole sequence (§4). Frames are
/// analysed in parallel (so `run.kernels` may be called from several threads at once);
/// `run.progress` is called once per analysed frame, from worker threads; `run.cancel`
/// stops the work between frames with [`crate::ErrorKind::Cancelled`].
///
/// ```
/// use stf_core::synth::{demo_drop_sequence, DemoDrop};
/// use stf_core::{extract, ExtractParams, Run};
///
/// // The built-in splash: a ball falls into a pool (10 frames, 2.5 cm cells).
/// let frames = demo_drop_sequence(&DemoDrop { frames: 10, cell: 0.025, ..DemoDrop::default() });
/// let set = extract(&frames, "demo", &ExtractParams::default(), &Run::default())?;
/// // The falling ball is a closed feature from the first frame on.
/// let ball = set.features.iter().find(|f| f.start() == 0 && f.frames[0].closed);
/// assert!(ball.is_some());
/// assert_eq!(set.frames.len(), 10);
/// # Ok::<(), stf_core::Error>(())
/// ```
pub fn extract(
    source: &dyn FrameSource,
    source_name: &str,
    params: &ExtractParams,
    run: &Run,
) -> Result<FeatureSet> {
    let n = checked_frame_count(source, params)?;
    let (frames, per_frame) = analyze_frames(source, 0..n, params, run)?;
    assemble(source_name, params, frames, per_frame)
}

/// The parameters checked, and the number of frames of `source` (none is an error).
pub(crate) fn checked_frame_count(
    source: &dyn FrameSource,
    params: &ExtractParams,
) -> Result<usize> {
    params.detect.validate()?;
    params.aggregate.validate()?;
    match source.frame_count() {
        0 => Err(Error::new(crate::error::ErrorKind::NoFrames)),
        n => Ok(n),
    }
}

/// Detection and segmentation of frames `range` of `source` in parallel: their summaries
/// (with the repairs of reading) and frame features, in frame order. Frames are numbered
/// by their index in the whole sequence, so that a chunk of a farm job
/// ([`crate::partial`]) gives the same frame features as the whole run.
pub(crate) fn analyze_frames(
    source: &dyn FrameSource,
    range: std::ops::Range<usize>,
    params: &ExtractParams,
    run: &Run,
) -> Result<(Vec<FrameSummary>, Vec<Vec<FrameFeature>>)> {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use std::sync::{Mutex, PoisonError};
    // Every thread of the pool runs one loop that takes the next frame until none is left,
    // each frame in the arrays of its loop's last (ARCHITECTURE.md D24). A thread waiting
    // in a frame's own parallel pass steals only parts of passes, never another loop of
    // this call (a broadcast gives each thread its own), so frames in flight are the
    // threads, each with one set of arrays. The call returns when every thread has run
    // its loop: one busy with other work joins late and finds the frames taken. After a
    // failure no frame is started; those before it all finish, so the error is the first
    // in frame order, as when every frame is analysed.
    type Analysed = Result<(FrameSummary, Vec<FrameFeature>)>;
    let next = AtomicUsize::new(range.start);
    let failed = AtomicBool::new(false);
    let done: Mutex<Vec<(usize, Analysed)>> = Mutex::new(Vec::with_capacity(range.len()));
    let worker = || {
        let mut buffers = FrameBuffers::default();
        while !failed.load(Ordering::Relaxed) {
            let t = next.fetch_add(1, Ordering::Relaxed);
            if t >= range.end {
                break;
            }
            // While frames are left for the other threads, this one builds its frame
            // alone; the last frames of the range are built in parallel.
            let left = range.end - (t + 1);
            buffers.geometry.threads = if left + 1 >= rayon::current_num_threads() {
                Threads::One
            } else {
                Threads::Auto
            };
            let frame = (|| {
                run.check()?;
                let (mesh, repairs) = source.load_into(t, std::mem::take(&mut buffers.mesh))?;
                let (mut s, f) = analyze_owned_frame_in(mesh, t, params, run, &mut buffers)
                    .map_err(|e| e.with_frame(source.frame_number(t)))?;
                s.repairs = repairs;
                (run.progress)();
                Ok((s, f))
            })();
            failed.fetch_or(frame.is_err(), Ordering::Relaxed);
            done.lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push((t, frame));
        }
    };
    rayon::broadcast(|_| worker());
    let mut results = done.into_inner().unwrap_or_else(PoisonError::into_inner);
    results.sort_unstable_by_key(|r| r.0);
    let mut frames = Vec::with_capacity(results.len());
    let mut per_frame = Vec::with_capacity(results.len());
    for (_, r) in results {
        let (s, f) = r?;
        frames.push(s);
        per_frame.push(f);
    }
    Ok((frames, per_frame))
}

/// The feature set of a whole sequence from its frames' summaries and frame features
/// (frame 0 first): L(M) from the union of the frames' boxes, then aggregation (§4.3).
pub(crate) fn assemble(
    source_name: &str,
    params: &ExtractParams,
    frames: Vec<FrameSummary>,
    per_frame: Vec<Vec<FrameFeature>>,
) -> Result<FeatureSet> {
    let bbox = frames.iter().fold(Aabb::EMPTY, |b, f| b.union(f.bbox));
    let l = bbox.diagonal() as f64;
    let agg = aggregate(per_frame, l.max(f64::MIN_POSITIVE), &params.aggregate)?;
    Ok(FeatureSet {
        source: Text(source_name.to_string()),
        params: params.clone(),
        frames,
        bbox,
        characteristic_length: l,
        features: agg.features,
        gravity: agg.gravity,
    })
}

impl FeatureSet {
    /// Encodes the set as a `.stfx` file (version [`FEATURES_VERSION`]).
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        format::encode(FEATURES_KIND, FEATURES_VERSION, self)
    }

    /// Reads a `.stfx` file (a regular file of at most
    /// [`crate::io::file::MAX_CLIP_BYTES`]); errors name it.
    pub fn read(path: &std::path::Path) -> Result<Self> {
        crate::io::file::read_decoded(path, "the feature file", Self::from_bytes)
    }

    /// Decodes and checks a `.stfx` file: frames in range and consecutive, vertex indices
    /// below the frame's vertex count, L(M), centroids, areas and volumes finite.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let s: FeatureSet = if format::version_of(bytes) == Some(1) {
            format::decode::<FeatureSetV1>(bytes, FEATURES_KIND, 1)?.into()
        } else {
            format::decode(bytes, FEATURES_KIND, FEATURES_VERSION)?
        };
        s.validate()?;
        Ok(s)
    }

    /// Checks the parameters, gravity and L(M), and every feature: non-empty, consecutive
    /// frames within the set's frames, vertex indices below the frame's vertex count,
    /// finite measures. Errors name the feature by index.
    pub fn validate(&self) -> Result<()> {
        use crate::error::Element;
        self.params.detect.validate()?;
        self.params.aggregate.validate()?;
        let l = self.characteristic_length;
        if self.gravity.is_some_and(|g| !g.is_finite()) {
            return Err(Error::corrupt("gravity is not a finite vector"));
        }
        if !(l.is_finite() && l > 0.0) {
            return Err(Error::corrupt(format!(
                "characteristic length L(M) = {l} is not a positive number"
            )));
        }
        for (i, f) in self.features.iter().enumerate() {
            let bad = |d: String| Error::corrupt(d).with_element(Element::Feature(i));
            if f.frames.is_empty() {
                return Err(bad("feature has no frames".into()));
            }
            for (k, ff) in f.frames.iter().enumerate() {
                let measures_ok = ff.centroid.is_finite()
                    && ff.area.is_finite()
                    && ff.area >= 0.0
                    && ff.volume.is_none_or(f64::is_finite);
                if !measures_ok {
                    return Err(bad(format!(
                        "frame {}: centroid, area or volume is not a finite number",
                        ff.frame
                    )));
                }
                if ff.frame != f.start() + k {
                    return Err(bad(format!("frames are not consecutive at {}", ff.frame)));
                }
                let Some(fr) = self.frames.get(ff.frame) else {
                    return Err(bad(format!(
                        "frame {} is past the {} frames",
                        ff.frame,
                        self.frames.len()
                    )));
                };
                if ff.vertices.iter().any(|&v| v as usize >= fr.vertices) {
                    return Err(bad(format!(
                        "vertex index past the {} vertices of frame {}",
                        fr.vertices, ff.frame
                    )));
                }
            }
        }
        Ok(())
    }

    /// Checks that `mesh` is frame `t` of the sequence this set was extracted from: the
    /// vertex and triangle counts stored per frame must match, so that a feature file made
    /// for another sequence cannot cut or copy the wrong vertices. The caller names the
    /// frame (by its number).
    pub fn check_frame(&self, t: usize, mesh: &TriMesh) -> Result<()> {
        let Some(f) = self.frames.get(t) else {
            return Err(Error::invalid_parameter(format!(
                "the feature file has {} frames, frame {t} is past its end",
                self.frames.len()
            )));
        };
        if (f.vertices, f.triangles) != (mesh.vertex_count(), mesh.triangle_count()) {
            return Err(Error::invalid_parameter(format!(
                "the features were extracted from another sequence: this frame had {} \
                 vertices and {} triangles there, it has {} and {} here",
                f.vertices,
                f.triangles,
                mesh.vertex_count(),
                mesh.triangle_count()
            )));
        }
        Ok(())
    }

    /// The index of the feature with id `id`.
    pub fn position_of(&self, id: FeatureId) -> Result<usize> {
        self.features
            .iter()
            .position(|f| f.id == id)
            .ok_or_else(|| {
                Error::invalid_parameter(format!(
                    "{}: no feature {id} (there are {})",
                    self.source.0,
                    self.features.len()
                ))
            })
    }

    /// Features that span at least `min_frames` frames.
    pub fn long_features(&self, min_frames: usize) -> impl Iterator<Item = &SpaceTimeFeature> {
        self.features.iter().filter(move |f| f.len() >= min_frames)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::icosphere;
    use glam::Vec3;

    /// Frames of spheres of growing size (every fourth larger than a block of rows), two
    /// of which cannot be read, and a count of those read. With `late`, the first bad
    /// frame fails only once the second has (or after 5 s): a failure recorded first
    /// that is not first in frame order.
    struct TwoBad {
        loaded: AtomicUsize,
        late: bool,
        second_failed: AtomicBool,
    }

    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

    impl FrameSource for TwoBad {
        fn frame_count(&self) -> usize {
            40
        }
        fn load(&self, t: usize) -> Result<(TriMesh, Repairs)> {
            self.loaded.fetch_add(1, Ordering::Relaxed);
            if t == 9 && self.late {
                let start = std::time::Instant::now();
                while !self.second_failed.load(Ordering::Relaxed)
                    && start.elapsed() < std::time::Duration::from_secs(5)
                {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
            }
            if t == 9 || t == 23 {
                self.second_failed.fetch_or(t == 23, Ordering::Relaxed);
                let e = Error::invalid_parameter(format!("frame {t} is bad"));
                return Err(e.with_frame(self.frame_number(t)));
            }
            let levels = if t.is_multiple_of(4) {
                6
            } else {
                1 + (t % 3) as u32
            };
            Ok((icosphere(1.0 + t as f32, levels), Repairs::default()))
        }
        fn frame_number(&self, t: usize) -> i64 {
            1001 + t as i64
        }
    }

    /// With frames analysed on several threads, the error is the first failure in frame
    /// order, also when a later frame failed first; on one thread no frame is read after
    /// it; and without one every frame's summary and features are those of the frame
    /// analysed alone, in order, whatever the thread count.
    #[test]
    fn the_first_failing_frame_is_the_error_and_frames_come_in_order() {
        let params = ExtractParams::default();
        let bad = |late| TwoBad {
            loaded: AtomicUsize::new(0),
            late,
            second_failed: AtomicBool::new(false),
        };
        let alone: Vec<_> = (10..23)
            .map(|t| {
                let (m, _) = bad(false).load(t).unwrap();
                analyze_owned_frame(m, t, &params, &Run::default()).unwrap()
            })
            .collect();
        for threads in [1, 2, 5] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let run = |source: &TwoBad, range| {
                pool.install(|| analyze_frames(source, range, &params, &Run::default()))
            };
            let early = bad(false);
            let e = run(&early, 0..40).unwrap_err();
            assert_eq!(e.frame, Some(1010), "{threads} threads: {e}");
            // Frames 0..=9 are all read; on one thread, none after (on several, how many
            // others start before the failure is seen depends on the scheduler).
            let loaded = early.loaded.load(Ordering::Relaxed);
            assert!(loaded >= 10, "{threads} threads: {loaded} read");
            if threads == 1 {
                assert_eq!(loaded, 10);
            } else {
                let late = bad(true);
                let e = run(&late, 0..40).unwrap_err();
                assert!(late.second_failed.load(Ordering::Relaxed));
                assert_eq!(e.frame, Some(1010), "{threads} threads, late: {e}");
            }
            let (frames, features) = run(&early, 10..23).unwrap();
            let together: Vec<_> = frames.into_iter().zip(features).collect();
            assert!(together == alone, "{threads} threads");
        }
    }

    /// A large frame numbered otherwise than by first use is numbered again before its
    /// analysis: the same summary and frame features, bit for bit, as without.
    #[test]
    fn a_renumbered_frame_gives_the_features_of_the_frame_as_numbered() {
        // A rippled sphere of 164k vertices with its vertices shuffled, two droplets, a
        // fin (a third face on an edge) and an isolated vertex.
        let mut m = icosphere(1.0, 7);
        for p in m.positions.iter_mut() {
            *p *= 1.0 + 0.1 * (23.0 * p.x).sin() * (17.0 * p.y).cos() * (13.0 * p.z).sin();
        }
        for (c, r) in [
            (Vec3::new(2.5, 0.0, 0.0), 0.1),
            (Vec3::new(0.0, 2.5, 0.3), 0.07),
        ] {
            let mut d = icosphere(r, 3);
            for p in d.positions.iter_mut() {
                *p += c;
            }
            m.append(&d);
        }
        let [a, b, _] = m.triangles[100];
        m.positions.push(Vec3::new(0.0, 0.0, 1.4));
        m.triangles.push([a, b, m.positions.len() as u32 - 1]);
        m.positions.push(Vec3::splat(7.0));
        let shuffled = crate::mesh::order::shuffled(m, 104_729);
        assert!(shuffled.vertex_count() > RENUMBER_MIN);
        assert!(crate::mesh::order::first_use_order(&shuffled).is_some());
        let params = ExtractParams {
            min_vertices: 1,
            ..Default::default()
        };
        let run = Run::default();
        let (s0, f0) = analyze_frame(&shuffled, 3, &params, &run).unwrap();
        let (s1, f1) = analyze_owned_frame(shuffled, 3, &params, &run).unwrap();
        assert!(f0.len() >= 3, "{} features", f0.len());
        assert!(f0.iter().any(|f| f.closed), "the droplets are closed");
        assert_eq!(s0, s1);
        assert_eq!(f0, f1);
        // A flat frame at z = ±0, shuffled: the box's −0 and +0 are those of the frame as
        // numbered (equal as numbers, not as bits).
        let mut flat = crate::synth::grid_plane(300, 300, 1.0, 0.0, 0);
        for (k, p) in flat.positions.iter_mut().enumerate() {
            p.z = if k % 3 == 0 { -0.0 } else { 0.0 };
        }
        let flat = crate::mesh::order::shuffled(flat, 7919);
        assert!(crate::mesh::order::first_use_order(&flat).is_some());
        let (s0, _) = analyze_frame(&flat, 0, &params, &run).unwrap();
        let (s1, _) = analyze_owned_frame(flat, 0, &params, &run).unwrap();
        let bits = |b: &crate::mesh::Aabb| [b.min.z.to_bits(), b.max.z.to_bits()];
        assert_eq!(bits(&s0.bbox), bits(&s1.bbox));
    }

    /// Frames analysed one after another in the arrays of the last (D24), renumbered and
    /// not, each larger or smaller than the one before, with closed droplets (whose
    /// volumes label vertices again): each frame's summary and features are those of the
    /// frame analysed alone as it is numbered, on one thread and on two.
    #[test]
    fn frames_analysed_in_the_last_frame_s_arrays_are_those_analysed_alone() {
        let rippled = |levels: u32, droplets: usize, step: usize| {
            let mut m = icosphere(1.0, levels);
            for p in m.positions.iter_mut() {
                *p *= 1.0 + 0.1 * (23.0 * p.x).sin() * (17.0 * p.y).cos();
            }
            for k in 0..droplets {
                let mut d = icosphere(0.1, 3);
                for p in d.positions.iter_mut() {
                    *p += Vec3::new(2.5, k as f32, 0.0);
                }
                m.append(&d);
            }
            crate::mesh::order::shuffled(m, step)
        };
        let frames = vec![
            rippled(7, 2, 104_729),
            rippled(3, 1, 7),
            rippled(7, 3, 7919),
            rippled(7, 1, 104_729),
        ];
        assert!(frames[2].vertex_count() > frames[0].vertex_count());
        assert!(frames[3].vertex_count() < frames[2].vertex_count());
        assert!(frames[1].vertex_count() < RENUMBER_MIN && frames[3].vertex_count() > RENUMBER_MIN);
        let params = ExtractParams {
            min_vertices: 1,
            ..Default::default()
        };
        let run = Run::default();
        let alone: Vec<_> = frames
            .iter()
            .enumerate()
            .map(|(t, m)| analyze_frame(m, t, &params, &run).unwrap())
            .collect();
        assert!(alone.iter().all(|(_, f)| f.iter().any(|f| f.closed)));
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let (summaries, features) = pool
                .install(|| analyze_frames(&frames, 0..frames.len(), &params, &run))
                .unwrap();
            let together: Vec<_> = summaries.into_iter().zip(features).collect();
            assert!(together == alone, "{threads} threads");
        }
    }

    /// Zero-area triangles, a non-manifold edge, duplicate and isolated vertices together:
    /// extraction gives finite measures and no panic.
    #[test]
    fn degenerate_frames_extract_cleanly() {
        let mut m = icosphere(0.1, 3);
        let n = m.positions.len() as u32;
        // Zero-area sliver and a collapsed triangle on top of the sphere.
        m.positions.push(m.positions[0]);
        m.positions.push(m.positions[0] * 1.0000001);
        m.triangles.push([0, n, n + 1]);
        // A fin: a third face on an existing edge (non-manifold).
        let [a, b, _] = m.triangles[5];
        m.positions.push(Vec3::new(0.3, 0.3, 0.3));
        m.triangles.push([a, b, n + 2]);
        // An isolated vertex.
        m.positions.push(Vec3::splat(5.0));
        let params = ExtractParams {
            min_vertices: 1,
            ..Default::default()
        };
        let (s, feats) = analyze_frame(&m, 0, &params, &Run::default()).unwrap();
        assert_eq!(s.vertices, m.positions.len());
        for f in &feats {
            assert!(f.centroid.is_finite() && f.area.is_finite());
            assert!(f.volume.is_none_or(|v| v.is_finite()));
        }
        let frames = vec![m.clone(), m];
        let set = extract(&frames, "degenerate", &params, &Run::default()).unwrap();
        assert!(set.characteristic_length.is_finite());
    }

    #[test]
    fn hand_built_invalid_meshes_are_errors() {
        let mut m = icosphere(1.0, 0);
        m.triangles.push([0, 1, 999]);
        assert!(analyze_frame(&m, 0, &ExtractParams::default(), &Run::default()).is_err());
        let mut m = icosphere(1.0, 0);
        m.positions[3].x = f32::INFINITY;
        assert!(analyze_frame(&m, 0, &ExtractParams::default(), &Run::default()).is_err());
    }

    #[test]
    fn feature_file_round_trip_and_hostile_contents() {
        let frames = crate::synth::demo_drop_sequence(&crate::synth::DemoDrop {
            frames: 3,
            cell: 0.04,
            ..Default::default()
        });
        let set = extract(&frames, "demo", &ExtractParams::default(), &Run::default()).unwrap();
        assert!(!set.features.is_empty());
        let bytes = set.to_bytes().unwrap();
        assert_eq!(FeatureSet::from_bytes(&bytes).unwrap(), set);
        // Well-formed but inconsistent: a vertex index past its frame.
        let mut bad = set.clone();
        bad.features[0].frames[0].vertices.push(u32::MAX);
        assert!(FeatureSet::from_bytes(&bad.to_bytes().unwrap()).is_err());
        let mut bad = set.clone();
        bad.features[0].frames[0].frame = 99;
        assert!(FeatureSet::from_bytes(&bad.to_bytes().unwrap()).is_err());
    }
}
