//! Extraction split by frame range for a render farm (ARCHITECTURE.md D18): each chunk
//! analyses its frames ([`extract_partial`], a `.stfp` file), and [`merge`] aggregates the
//! chunks into the feature set a single run gives.
//!
//! Detection and segmentation are per frame (§4.1–4.2), so a chunk's frame features are
//! those of the whole run: frames are numbered by their index in the whole sequence.
//! Aggregation (§4.3) needs every frame and L(M), the diagonal of the whole sequence's
//! box, so it runs once, in the merge. The merged set equals the single run's, byte for
//! byte once encoded, whatever the chunking and the order of the parts.
//!
//! Boundary rules: the chunks must be of one sequence ([`SequenceIdentity`]) read with the
//! same parameters and brush strokes, and must cover its frames exactly once; anything
//! else is an error naming the parts and frames.

use serde::{Deserialize, Serialize};

use crate::detect::PaintStroke;
use crate::error::{Error, Result};
use crate::extract::FrameSource;
use crate::extract::{analyze_frames, assemble, ExtractParams, FeatureSet, FrameSummary};
use crate::feature::FrameFeature;
use crate::format::{self, Text};
use crate::kernels::Run;

/// The container kind of a `.stfp` chunk file (see [`crate::format`]).
pub const PARTIAL_KIND: [u8; 4] = *b"PART";
/// The chunk file's version.
pub const PARTIAL_VERSION: u32 = 1;

/// What a chunk says of the whole sequence it is part of, so that chunks of different
/// sequences are never merged.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SequenceIdentity {
    /// The sequence's name, as the single run's [`FeatureSet::source`].
    pub name: Text,
    /// The number of frames of the whole sequence.
    pub frames: usize,
    /// The number of its first frame.
    pub first_number: i64,
    /// [`FrameSource::fingerprint`]: the frame files' names, sizes and three windows of
    /// their bytes, the last one's bytes and how they are read (`None` for frames that
    /// are not files).
    pub fingerprint: Option<u64>,
}

impl SequenceIdentity {
    /// The identity of `source`, named `name`.
    pub fn of(source: &dyn FrameSource, name: &str) -> Self {
        Self {
            name: Text(name.to_string()),
            frames: source.frame_count(),
            first_number: source.frame_number(0),
            fingerprint: source.fingerprint(),
        }
    }

    fn describe(&self) -> String {
        // Saturating: a chunk built in memory has not been through `validate`.
        let last = (self.first_number.saturating_add(self.frames as i64)).saturating_sub(1);
        format!(
            "{} ({} frames, {}..={last})",
            self.name.0, self.frames, self.first_number
        )
    }
}

/// One chunk's results: the summaries and frame features of frames
/// `start..start + frames.len()` of a sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialExtraction {
    /// The whole sequence.
    pub sequence: SequenceIdentity,
    /// The parameters of the extraction.
    pub params: ExtractParams,
    /// The brush strokes detection used.
    pub paint: Vec<PaintStroke>,
    /// The index of the chunk's first frame in the sequence.
    pub start: usize,
    /// One summary per frame of the chunk.
    pub frames: Vec<FrameSummary>,
    /// Per frame of the chunk, its frame features (numbered by sequence index).
    pub features: Vec<Vec<FrameFeature>>,
}

/// Detection and segmentation of frames `range` (indices into `source`) with `run`'s
/// kernels, progress and brush strokes (`paint`, recorded so that [`merge`] can check
/// them). `name` is what the merged set's source will be.
pub fn extract_partial(
    source: &dyn FrameSource,
    name: &str,
    range: std::ops::Range<usize>,
    params: &ExtractParams,
    paint: &[PaintStroke],
    run: &Run,
) -> Result<PartialExtraction> {
    let n = crate::extract::checked_frame_count(source, params)?;
    if range.is_empty() || range.end > n {
        return Err(Error::invalid_parameter(format!(
            "the chunk {range:?} is not a non-empty range of the {n} frames"
        )));
    }
    let start = range.start;
    let (frames, features) = analyze_frames(source, range, params, &run.painted(paint))?;
    Ok(PartialExtraction {
        sequence: SequenceIdentity::of(source, name),
        params: params.clone(),
        paint: paint.to_vec(),
        start,
        frames,
        features,
    })
}

impl PartialExtraction {
    /// The frame numbers of the chunk, first and last.
    pub fn numbers(&self) -> (i64, i64) {
        let first = self.sequence.first_number.saturating_add(self.start as i64);
        (
            first,
            first
                .saturating_add(self.frames.len() as i64)
                .saturating_sub(1),
        )
    }

    /// Encodes the chunk as a `.stfp` file.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        format::encode(PARTIAL_KIND, PARTIAL_VERSION, self)
    }

    /// Reads a `.stfp` file (a regular file of at most
    /// [`crate::io::file::MAX_CLIP_BYTES`]); errors name it.
    pub fn read(path: &std::path::Path) -> Result<Self> {
        crate::io::file::read_decoded(path, "the chunk file", Self::from_bytes)
    }

    /// Decodes and checks a chunk: parameters, frames within the sequence, one feature
    /// list per frame numbered by sequence index, vertex indices below the frame's vertex
    /// count, finite measures.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let p: Self = format::decode(bytes, PARTIAL_KIND, PARTIAL_VERSION)?;
        p.validate()?;
        Ok(p)
    }

    fn validate(&self) -> Result<()> {
        self.params.detect.validate()?;
        self.params.aggregate.validate()?;
        let n = self.frames.len();
        if n == 0 || self.features.len() != n {
            return Err(Error::corrupt(format!(
                "{} frame summaries and {} frame feature lists",
                n,
                self.features.len()
            )));
        }
        if self
            .start
            .checked_add(n)
            .is_none_or(|e| e > self.sequence.frames)
        {
            return Err(Error::corrupt(format!(
                "frames {}..{} are past the sequence's {} frames",
                self.start,
                self.start.saturating_add(n),
                self.sequence.frames
            )));
        }
        // Bounded, so that every frame number below is an `i64` sum that cannot overflow.
        let limit = crate::io::sequence::FRAME_NUMBER_LIMIT;
        if self.sequence.first_number.unsigned_abs() > limit.unsigned_abs()
            || self.sequence.frames as u64 > limit as u64
        {
            return Err(Error::corrupt(format!(
                "the sequence's first frame number {} or its {} frames are beyond 2^40",
                self.sequence.first_number, self.sequence.frames
            )));
        }
        for (k, (summary, feats)) in self.frames.iter().zip(&self.features).enumerate() {
            let t = self.start + k;
            for (c, f) in feats.iter().enumerate() {
                let bad = |d: String| {
                    Error::corrupt(format!("component {c}: {d}"))
                        .with_frame(self.sequence.first_number + t as i64)
                };
                if f.frame != t || f.component != c {
                    return Err(bad(format!(
                        "frame feature ({}, {}) is listed as ({t}, {c})",
                        f.frame, f.component
                    )));
                }
                // Within the coordinates every reader accepts, as the frames' meshes were.
                let far = f.centroid.abs().max_element() > f64::from(crate::mesh::COORDINATE_LIMIT);
                if !(f.centroid.is_finite() && f.area.is_finite() && f.area >= 0.0)
                    || f.volume.is_some_and(|v| !v.is_finite())
                    || far
                {
                    return Err(bad(
                        "centroid, area or volume is not a finite number, or the centroid is \
                         beyond the coordinates a mesh may have"
                            .into(),
                    ));
                }
                if f.vertices.iter().any(|&v| v as usize >= summary.vertices) {
                    return Err(bad(format!(
                        "vertex index past the frame's {} vertices",
                        summary.vertices
                    )));
                }
            }
        }
        Ok(())
    }
}

/// Aggregates chunks, given in any order with the names errors call them by, into the
/// feature set of the whole sequence: the single run's, byte for byte once encoded.
///
/// Errors: no chunk; chunks of another sequence, or with other parameters or brush
/// strokes, than the first; frames in two chunks or in none (named by frame number).
pub fn merge(parts: &[(String, PartialExtraction)]) -> Result<FeatureSet> {
    let Some((first_name, first)) = parts.first() else {
        return Err(Error::invalid_parameter("no chunk to merge"));
    };
    for (name, p) in &parts[1..] {
        if p.sequence != first.sequence {
            return Err(Error::invalid_parameter(format!(
                "{name} is a chunk of another sequence: {}, where {first_name} is of {}",
                p.sequence.describe(),
                first.sequence.describe()
            )));
        }
        if p.params != first.params {
            return Err(Error::invalid_parameter(format!(
                "{name} was extracted with other parameters than {first_name}: {}",
                params_difference(&first.params, &p.params)
            )));
        }
        if p.paint != first.paint {
            return Err(Error::invalid_parameter(format!(
                "{name} was extracted with other brush strokes than {first_name}"
            )));
        }
    }
    let mut order: Vec<&(String, PartialExtraction)> = parts.iter().collect();
    order.sort_by_key(|(_, p)| (p.start, p.frames.len()));
    let seq = &first.sequence;
    let number = |t: usize| seq.first_number.saturating_add(t as i64);
    let mut next = 0usize;
    let mut last_name = "";
    for (name, p) in &order {
        if p.start > next {
            return Err(Error::invalid_parameter(format!(
                "frames {}..={} are in no chunk",
                number(next),
                number(p.start - 1)
            )));
        }
        if p.start < next {
            let end = next.min(p.start + p.frames.len()) - 1;
            return Err(Error::invalid_parameter(format!(
                "frames {}..={} are in both {last_name} and {name}",
                number(p.start),
                number(end)
            )));
        }
        next = p.start + p.frames.len();
        last_name = name;
    }
    if next < seq.frames {
        return Err(Error::invalid_parameter(format!(
            "frames {}..={} are in no chunk",
            number(next),
            number(seq.frames - 1)
        )));
    }
    let mut frames = Vec::with_capacity(seq.frames);
    let mut per_frame = Vec::with_capacity(seq.frames);
    for (_, p) in order {
        frames.extend(p.frames.iter().cloned());
        per_frame.extend(p.features.iter().cloned());
    }
    assemble(&seq.name.0, &first.params, frames, per_frame)
}

/// The parameters that differ, as `name: a → b` (JSON values).
fn params_difference(a: &ExtractParams, b: &ExtractParams) -> String {
    let (Ok(a), Ok(b)) = (serde_json::to_value(a), serde_json::to_value(b)) else {
        return "parameters differ".into();
    };
    let mut out = Vec::new();
    diff_values("", &a, &b, &mut out);
    out.join(", ")
}

fn diff_values(path: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
    match (a, b) {
        (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
            for (k, va) in x {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match y.get(k) {
                    Some(vb) => diff_values(&p, va, vb, out),
                    None => out.push(format!("{p}: {va} → (none)")),
                }
            }
        }
        _ if a != b => out.push(format!("{path}: {a} → {b}")),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{demo_drop_sequence, DemoDrop};

    fn demo() -> Vec<crate::TriMesh> {
        demo_drop_sequence(&DemoDrop {
            frames: 9,
            cell: 0.04,
            ..DemoDrop::default()
        })
    }

    fn chunks(frames: &dyn FrameSource, bounds: &[usize]) -> Vec<(String, PartialExtraction)> {
        let p = ExtractParams::default();
        bounds
            .windows(2)
            .map(|w| {
                let part =
                    extract_partial(frames, "demo", w[0]..w[1], &p, &[], &Run::default()).unwrap();
                let bytes = part.to_bytes().unwrap();
                (
                    format!("part{}", w[0]),
                    PartialExtraction::from_bytes(&bytes).unwrap(),
                )
            })
            .collect()
    }

    /// Any chunking, in any order, merges to the single run's bytes.
    #[test]
    fn merged_chunks_equal_the_single_run() {
        let frames = demo();
        let single = crate::extract(&frames, "demo", &ExtractParams::default(), &Run::default())
            .unwrap()
            .to_bytes()
            .unwrap();
        for bounds in [vec![0, 9], vec![0, 4, 9], vec![0, 1, 2, 5, 6, 8, 9]] {
            let mut parts = chunks(&frames, &bounds);
            parts.reverse();
            assert_eq!(
                merge(&parts).unwrap().to_bytes().unwrap(),
                single,
                "{bounds:?}"
            );
        }
    }

    #[test]
    fn gaps_overlaps_and_strangers_are_errors_naming_them() {
        let frames = demo();
        let parts = chunks(&frames, &[0, 4, 9]);
        let gap = merge(&parts[1..]).unwrap_err().to_string();
        assert!(gap.contains("frames 0..=3 are in no chunk"), "{gap}");
        let tail = merge(&parts[..1]).unwrap_err().to_string();
        assert!(tail.contains("frames 4..=8 are in no chunk"), "{tail}");
        let mut both = parts.clone();
        both.extend(chunks(&frames, &[2, 6]));
        let e = merge(&both).unwrap_err().to_string();
        assert!(
            e.contains("frames 2..=3 are in both part0 and part2"),
            "{e}"
        );
        let mut other = parts.clone();
        other[1].1.params.detect.gamma += 1.0;
        let e = merge(&other).unwrap_err().to_string();
        assert!(
            e.contains("other parameters") && e.contains("detect.gamma"),
            "{e}"
        );
        let mut other = parts.clone();
        other[1].1.sequence.frames = 10;
        let e = merge(&other).unwrap_err().to_string();
        assert!(e.contains("another sequence"), "{e}");
        assert!(merge(&[]).is_err());
    }

    #[test]
    fn hostile_chunks_are_refused() {
        let frames = demo();
        let parts = chunks(&frames, &[0, 9]);
        let mut bad = parts[0].1.clone();
        bad.start = 5;
        assert!(PartialExtraction::from_bytes(&bad.to_bytes().unwrap()).is_err());
        let mut bad = parts[0].1.clone();
        if let Some(f) = bad.features.iter_mut().flatten().next() {
            f.vertices.push(u32::MAX);
        }
        assert!(PartialExtraction::from_bytes(&bad.to_bytes().unwrap()).is_err());
        let mut bad = parts[0].1.clone();
        bad.features.pop();
        assert!(PartialExtraction::from_bytes(&bad.to_bytes().unwrap()).is_err());
        let bytes = parts[0].1.to_bytes().unwrap();
        assert!(PartialExtraction::from_bytes(&bytes[..bytes.len() - 3]).is_err());
        // Frame numbers that would overflow an i64 (2^63 frames cast to i64 is negative),
        // and a centroid no mesh could have (the tracker's grid keys would overflow).
        let mut bad = parts[0].1.clone();
        bad.sequence.frames = 1 << 63;
        let e = PartialExtraction::from_bytes(&bad.to_bytes().unwrap()).unwrap_err();
        assert!(e.to_string().contains("2^40"), "{e}");
        let mut bad = parts[0].1.clone();
        bad.sequence.first_number = i64::MAX - 3;
        assert!(PartialExtraction::from_bytes(&bad.to_bytes().unwrap()).is_err());
        let mut bad = parts[0].1.clone();
        let f = bad.features.iter_mut().flatten().next().unwrap();
        f.centroid.x = 1e300;
        let e = PartialExtraction::from_bytes(&bad.to_bytes().unwrap()).unwrap_err();
        assert!(e.to_string().contains("centroid"), "{e}");
        // Built in memory, never validated: described without overflow.
        let mut odd = parts[0].1.clone();
        odd.sequence.first_number = i64::MAX;
        let mut other = parts[0].1.clone();
        other.sequence.frames += 1;
        let e = merge(&[("a".into(), odd), ("b".into(), other)]).unwrap_err();
        assert!(e.to_string().contains("another sequence"), "{e}");
        // An empty range, and one past the sequence's end.
        for range in [3..3, 3..10] {
            let r = extract_partial(
                &frames,
                "demo",
                range.clone(),
                &ExtractParams::default(),
                &[],
                &Run::default(),
            );
            assert!(r.is_err(), "{range:?}");
        }
    }
}
