//! `stf info` and `stf extract`: what a sequence holds and its features.

use super::*;
use stf_core::io::sequence::FrameRange;
use stf_core::partial::PartialExtraction;

// ---------------------------------------------------------------- info

#[derive(Args)]
pub struct InfoArgs {
    #[command(flatten)]
    seq: SequenceArgs,
    /// Print JSON to stdout.
    #[arg(long)]
    json: bool,
}

/// What `stf info` reports of one frame.
pub(crate) struct FrameInfo {
    file: String,
    vertices: usize,
    faces: usize,
    /// The frame's number in its sequence.
    number: i64,
    bbox: stf_core::mesh::Aabb,
    components: usize,
    closed_components: usize,
    volume: f64,
    repairs: stf_core::mesh::Repairs,
}

impl FrameInfo {
    fn json(&self) -> serde_json::Value {
        json!({
            "frame": self.number,
            "file": self.file,
            "vertices": self.vertices,
            "faces": self.faces,
            "bbox_min": self.bbox.min.to_array(),
            "bbox_max": self.bbox.max.to_array(),
            "components": self.components,
            "closed_components": self.closed_components,
            "closed": self.components == self.closed_components,
            "volume": self.volume,
            "dropped_faces": self.repairs.dropped_repeated_index_faces,
            "welded_vertices": self.repairs.welded_vertices,
        })
    }
}

pub fn info(a: InfoArgs) -> Result<()> {
    use rayon::prelude::*;
    let seq = a.seq.open()?;
    let files = a.seq.spec().frame_files(Path::new(""))?;
    let pb = progress(seq.frame_count(), "reading");
    let frames: Vec<FrameInfo> = (0..seq.frame_count())
        .into_par_iter()
        .map(|t| {
            let (m, repairs) = seq.load(t)?;
            let geo = stf_core::detect::FrameGeometry::build(&m);
            let comps = frame_features(&m, &geo, &Region::full(m.vertex_count()), t);
            pb.inc(1);
            Ok(FrameInfo {
                // One file per frame, or one for all (USD).
                file: files
                    .get(t)
                    .or(files.first())
                    .map_or(String::new(), |f| f.display().to_string()),
                number: seq.frame_number(t),
                vertices: m.vertex_count(),
                faces: m.triangle_count(),
                bbox: m.bounding_box(),
                components: comps.len(),
                closed_components: comps.iter().filter(|c| c.closed).count(),
                volume: stf_core::mesh::measures::signed_volume(&m),
                repairs,
            })
        })
        .collect::<Result<_>>()?;
    pb.finish_and_clear();
    let bbox = frames
        .iter()
        .fold(stf_core::mesh::Aabb::EMPTY, |b, f| b.union(f.bbox));
    // L(M), as extraction computes it: the diagonal of the whole sequence's box.
    let l = bbox.diagonal();
    if a.json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "frames": frames.len(),
                "bbox_min": bbox.min.to_array(),
                "bbox_max": bbox.max.to_array(),
                "characteristic_length": l,
                "per_frame": frames.iter().map(FrameInfo::json).collect::<Vec<_>>(),
            }))?
        );
        return Ok(());
    }
    outln!(
        "{} frames, bounding box {:?} .. {:?}, L(M) = {:.4}",
        frames.len(),
        bbox.min.to_array(),
        bbox.max.to_array(),
        l
    );
    outln!(
        "{:>6} {:>9} {:>9} {:>6} {:>6} {:>10}  file",
        "frame",
        "vertices",
        "faces",
        "comps",
        "closed",
        "volume"
    );
    for f in &frames {
        outln!(
            "{:>6} {:>9} {:>9} {:>6} {:>6} {:>10.6}  {}",
            f.number,
            f.vertices,
            f.faces,
            f.components,
            if f.components == f.closed_components {
                "yes"
            } else {
                "no"
            },
            f.volume,
            f.file
        );
    }
    Ok(())
}

// ---------------------------------------------------------------- extract

/// Where the features of `extract` and `merge` go.
#[derive(Args)]
pub struct FeaturesOutput {
    /// Output feature file (.stfx).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Replace an existing output file.
    #[arg(long)]
    force: bool,
    /// Print the features as JSON to stdout instead of a table.
    #[arg(long)]
    json: bool,
    /// Table only: hide features shorter than this many frames.
    #[arg(long, default_value_t = 1)]
    min_frames: usize,
}

#[derive(Args)]
pub struct ExtractArgs {
    #[command(flatten)]
    seq: SequenceArgs,
    #[command(flatten)]
    params: ExtractOptions,
    #[command(flatten)]
    out: FeaturesOutput,
    /// A farm chunk: analyse only the --frames of the whole sequence and write their
    /// results to -o (.stfp), for `stf merge`.
    #[arg(long, requires = "output")]
    partial: bool,
}

pub fn extract(a: ExtractArgs) -> Result<()> {
    if a.partial {
        return extract_partial(a);
    }
    let mut project = Project::on_target(a.seq.spec());
    project.extract = a.params.to_params()?;
    let mut session = EditSession::open(project, Path::new(""))?;
    if let Some(o) = &a.out.output {
        stf_core::io::output::check_output_file(o, a.out.force, &session.inputs()?)?;
    }
    let set = session_features(&mut session, &SequenceId::Target)?;
    let first = session.target().frame_number(0);
    a.out.write_and_report(&set, first, &session.inputs()?)
}

impl FeaturesOutput {
    /// Writes `set` to the output file, if any (never over one of `inputs`), then prints
    /// it as JSON or as the table (frames numbered from `first`).
    fn write_and_report(&self, set: &FeatureSet, first: i64, inputs: &Inputs) -> Result<()> {
        if let Some(o) = &self.output {
            write_file(o, &set.to_bytes()?, self.force, inputs)?;
        }
        if self.json {
            outln!(
                "{}",
                serde_json::to_string_pretty(&features_json(set, first))?
            );
        } else {
            print_table(set, first, self.min_frames)?;
            if let Some(o) = &self.output {
                outln!("wrote {}", o.display());
            }
        }
        Ok(())
    }
}

/// `stf extract --partial`: frames --frames of the whole sequence, as one farm chunk.
fn extract_partial(a: ExtractArgs) -> Result<()> {
    let Some(output) = &a.out.output else {
        bail!("--partial needs -o PART.stfp");
    };
    let mut spec = a.seq.spec();
    spec.frames = None;
    let mut project = Project::on_target(spec);
    project.extract = a.params.to_params()?;
    let session = EditSession::open(project, Path::new(""))?;
    let inputs = session.inputs()?;
    stf_core::io::output::check_output_file(output, a.out.force, &inputs)?;
    let target = session.target();
    let (first, n) = (target.frame_number(0), target.frame_count());
    let range = match a.seq.frames {
        Some(r) => chunk_indices(r, first, n)?,
        None => 0..n,
    };
    let task = session.features_task(&SequenceId::Target)?;
    let pb = progress(range.len(), "extracting");
    let tick = || pb.inc(1);
    let part = task.run_partial(range, &stf_core::Run::on(kernels()?).with_progress(&tick));
    pb.finish_and_clear();
    let part = part?;
    write_file(output, &part.to_bytes()?, a.out.force, &inputs)?;
    let (lo, hi) = part.numbers();
    let found: usize = part.features.iter().map(Vec::len).sum();
    outln!(
        "frames {lo}..={hi} of {}: {found} frame features; wrote {}",
        part.sequence.frames,
        output.display()
    );
    Ok(())
}

/// The indices of frame numbers `r` in a sequence of `n` frames numbered from `first`;
/// the last chunk of a farm job may run past the sequence's end.
fn chunk_indices(r: FrameRange, first: i64, n: usize) -> Result<std::ops::Range<usize>> {
    let last = first.saturating_add(n as i64).saturating_sub(1);
    let within = (i128::from(first)..=i128::from(last)).contains(&(r.start as i128));
    let cut = if within { r.ending_by(last) } else { r };
    cut.indices(first, n).context(format!("--frames {r}"))
}

#[derive(Args)]
pub struct MergeArgs {
    /// The chunks (.stfp) of `stf extract --partial`, in any order.
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    #[command(flatten)]
    out: FeaturesOutput,
}

/// `stf merge`: the chunks' frames aggregated, as `stf extract` of the whole sequence.
pub fn merge(a: MergeArgs) -> Result<()> {
    let inputs = Inputs::new(&a.parts);
    if let Some(o) = &a.out.output {
        stf_core::io::output::check_output_file(o, a.out.force, &inputs)?;
    }
    let parts = a
        .parts
        .iter()
        .map(|p| Ok((p.display().to_string(), PartialExtraction::read(p)?)))
        .collect::<Result<Vec<_>>>()?;
    let set = stf_core::partial::merge(&parts)?;
    let first = parts[0].1.sequence.first_number;
    a.out.write_and_report(&set, first, &inputs)
}

/// The features of `seq` in `session`: cached, or extracted now with a progress bar.
pub(crate) fn session_features(
    session: &mut EditSession,
    seq: &SequenceId,
) -> Result<Arc<FeatureSet>> {
    if let Some(set) = session.cached_features(seq) {
        return Ok(set);
    }
    let pb = progress(session.features_task(seq)?.frame_count(), "extracting");
    let tick = || pb.inc(1);
    let set = session.features(seq, &stf_core::Run::on(kernels()?).with_progress(&tick));
    pb.finish_and_clear();
    Ok(set?)
}

/// Runs the session's project and writes its edited frames, with progress: the one path
/// of `stf cut`, `stf paste`, `stf apply`, `stf demo` and the editor's export.
pub(crate) fn write_edited(
    session: &mut EditSession,
    output: FramesOutput,
    extra_inputs: &[&Path],
) -> Result<usize> {
    let pb = progress(session.target().frame_count(), "preparing");
    let tick = || pb.inc(1);
    let run = stf_core::Run::on(kernels()?).with_progress(&tick);
    let files = session.write_frames(output, extra_inputs, &run, &|stage| {
        pb.set_position(0);
        pb.set_message(stage.to_string());
    });
    pb.finish_and_clear();
    files?;
    // Frames, not files: USD holds them all in one.
    Ok(session.target().frame_count())
}

pub(crate) static BACKEND: std::sync::OnceLock<stf_gpu::Backend> = std::sync::OnceLock::new();
pub(crate) static KERNELS: std::sync::OnceLock<
    Result<Box<dyn stf_core::Kernels>, stf_gpu::GpuError>,
> = std::sync::OnceLock::new();

/// The `--backend` choice; resolved against the machine on first use only, so commands that
/// run no kernel never probe for a GPU.
pub fn set_backend(b: stf_gpu::Backend) {
    let _ = BACKEND.set(b);
}

/// The kernels of the chosen backend.
pub fn kernels() -> Result<&'static dyn stf_core::Kernels> {
    let k = KERNELS.get_or_init(|| stf_gpu::kernels(BACKEND.get().copied().unwrap_or_default()));
    match k {
        Ok(k) => Ok(k.as_ref()),
        Err(e) => bail!("--backend: {e}"),
    }
}

/// The features as JSON, frames named by their numbers (`first` is the first frame's).
pub fn features_json(set: &FeatureSet, first: i64) -> serde_json::Value {
    let number = |t: usize| first + t as i64;
    json!({
        "frames": set.frames.len(),
        "characteristic_length": set.characteristic_length,
        "gravity": set.gravity.map(|g| g.to_array()),
        "bbox_min": set.bbox.min.to_array(),
        "bbox_max": set.bbox.max.to_array(),
        "params": {
            "beta": set.params.detect.beta,
            "lambda": set.params.detect.lambda,
            "gamma": set.params.detect.gamma,
            "mode": format!("{:?}", set.params.detect.mode),
            "morphology": set.params.detect.morphology.iter().map(|m| m.to_string()).collect::<Vec<_>>(),
            "tracker": format!("{:?}", set.params.aggregate.tracker).to_lowercase(),
            "weights": [set.params.aggregate.weights.distance, set.params.aggregate.weights.area, set.params.aggregate.weights.volume],
            "epsilon": set.params.aggregate.epsilon,
            "assign": format!("{:?}", set.params.aggregate.assignment).to_lowercase(),
            "predict": set.params.aggregate.predict,
            "min_vertices": set.params.min_vertices,
        },
        "features": set.features.iter().map(|f| json!({
            "id": f.id,
            "start": number(f.start()),
            "end": number(f.end()),
            "frames": f.frames.iter().map(|ff| json!({
                "frame": number(ff.frame),
                "vertices": ff.vertices.len(),
                "centroid": ff.centroid.to_array(),
                "area": ff.area,
                "volume": ff.volume,
                "closed": ff.closed,
            })).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    })
}

/// The features as a table, frames named by their numbers (`first` is the first frame's).
pub fn print_table(set: &FeatureSet, first: i64, min_frames: usize) -> Result<()> {
    let shown: Vec<_> = set.long_features(min_frames).collect();
    outln!(
        "{} frames, L(M) = {:.4}, {} space-time features ({} spanning >= {} frames)",
        set.frames.len(),
        set.characteristic_length,
        set.features.len(),
        shown.len(),
        min_frames
    );
    outln!(
        "{:>4} {:>5} {:>5} {:>6} {:>6} {:>8}  {:>26}  {:>26}",
        "id",
        "start",
        "end",
        "frames",
        "closed",
        "mean |C|",
        "first centroid",
        "last centroid"
    );
    for f in shown {
        let closed = f.frames.iter().filter(|x| x.closed).count();
        let mean = f.frames.iter().map(|x| x.vertices.len()).sum::<usize>() / f.len().max(1);
        let c = |x: glam::DVec3| format!("({:7.3},{:7.3},{:7.3})", x.x, x.y, x.z);
        outln!(
            "{:>4} {:>5} {:>5} {:>6} {:>6} {:>8}  {:>26}  {:>26}",
            f.id,
            first + f.start() as i64,
            first + f.end() as i64,
            f.len(),
            closed,
            mean,
            c(f.frames[0].centroid),
            c(f.frames[f.len() - 1].centroid)
        );
    }
    Ok(())
}
