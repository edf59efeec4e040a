//! The subcommands.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use std::sync::Arc;
use stf_core::detect::Region;

use stf_core::extract::{FeatureSet, FrameSource};
use stf_core::io::output::{write_frames, FrameNaming, Inputs};
use stf_core::io::{MeshFormat, ReadOptions};
use stf_core::mesh::subdivide::subdivide_midpoint;
use stf_core::project::{ClipRef, Operation, Project, SequenceSpec};
use stf_core::segment::frame_features;
use stf_core::session::{EditSession, FramesOutput, SequenceId, SharedSource};
use stf_core::synth::{demo_drop_sequence, DemoDrop};
use stf_core::FeatureId;
use stf_core::TriMesh;

use crate::params::{ExtractOptions, SequenceArgs};

fn progress(len: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "{msg:>10} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// The output directory, checked and created under the one output policy of
/// `stf_core::io::output`: never an input, new unless `force`.
fn prepare_out_dir(dir: &Path, force: bool, inputs: &Inputs) -> Result<()> {
    stf_core::io::output::prepare_output_dir(dir, force, inputs)?;
    Ok(())
}

/// One output file under the same policy, written atomically.
fn write_file(path: &Path, bytes: &[u8], force: bool, inputs: &Inputs) -> Result<()> {
    stf_core::io::output::write_output_file(path, bytes, force, inputs)?;
    Ok(())
}

/// `--max-output-gb`: the output size a command may write before it refuses to start.
#[derive(Args, Clone, Copy)]
pub struct OutputLimit {
    /// Refuse to start when the output is estimated above this many gigabytes.
    #[arg(long, value_name = "GB", default_value_t = 100.0)]
    max_output_gb: f64,
}

impl OutputLimit {
    fn limits(&self) -> Result<stf_core::project::WorkLimits> {
        if !(self.max_output_gb.is_finite() && self.max_output_gb > 0.0) {
            bail!("--max-output-gb must be a positive number");
        }
        Ok(stf_core::project::WorkLimits {
            max_output_bytes: (self.max_output_gb * 1e9).min(u64::MAX as f64) as u64,
        })
    }

    /// Checks a project's output in `format`, estimated from the target's generator or its
    /// first file's size.
    fn check_project(&self, project: &Project, base: &Path, format: MeshFormat) -> Result<()> {
        project
            .validate()
            .and_then(|()| project.target.estimate(base, format))?
            .check(&self.limits()?)?;
        Ok(())
    }
}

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
struct FrameInfo {
    file: String,
    vertices: usize,
    faces: usize,
    bbox: stf_core::mesh::Aabb,
    components: usize,
    closed_components: usize,
    volume: f64,
    repairs: stf_core::mesh::Repairs,
}

impl FrameInfo {
    fn json(&self, t: usize) -> serde_json::Value {
        json!({
            "frame": t,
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
    let (seq, opts) = a.seq.open()?;
    let pb = progress(seq.len(), "reading");
    let frames: Vec<FrameInfo> = (0..seq.len())
        .into_par_iter()
        .map(|t| {
            let (m, repairs) = seq.load(t, &opts)?;
            let geo = stf_core::detect::FrameGeometry::build(&m);
            let comps = frame_features(&m, &geo, &Region::full(m.vertex_count()), t);
            pb.inc(1);
            Ok(FrameInfo {
                file: seq.frames[t].display().to_string(),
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
                "per_frame": frames.iter().enumerate().map(|(t, f)| f.json(t)).collect::<Vec<_>>(),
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
    for (t, f) in frames.iter().enumerate() {
        outln!(
            "{:>6} {:>9} {:>9} {:>6} {:>6} {:>10.6}  {}",
            t,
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

#[derive(Args)]
pub struct ExtractArgs {
    #[command(flatten)]
    seq: SequenceArgs,
    #[command(flatten)]
    params: ExtractOptions,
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

pub fn extract(a: ExtractArgs) -> Result<()> {
    let mut project = Project::on_target(a.seq.spec());
    project.extract = a.params.to_params()?;
    let mut session = EditSession::open(project, Path::new(""))?;
    if let Some(o) = &a.output {
        stf_core::io::output::check_output_file(o, a.force, &session.inputs()?)?;
    }
    let set = session_features(&mut session, &SequenceId::Target)?;
    if let Some(o) = &a.output {
        write_file(o, &set.to_bytes()?, a.force, &session.inputs()?)?;
    }
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&features_json(&set))?);
    } else {
        print_table(&set, a.min_frames)?;
        if let Some(o) = &a.output {
            outln!("wrote {}", o.display());
        }
    }
    Ok(())
}

/// The features of `seq` in `session`: cached, or extracted now with a progress bar.
fn session_features(session: &mut EditSession, seq: &SequenceId) -> Result<Arc<FeatureSet>> {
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
fn write_edited(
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
    Ok(files?.len())
}

static BACKEND: std::sync::OnceLock<stf_gpu::Backend> = std::sync::OnceLock::new();
static KERNELS: std::sync::OnceLock<Result<Box<dyn stf_core::Kernels>, stf_gpu::GpuError>> =
    std::sync::OnceLock::new();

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

pub fn features_json(set: &FeatureSet) -> serde_json::Value {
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
            "start": f.start(),
            "end": f.end(),
            "frames": f.frames.iter().map(|ff| json!({
                "frame": ff.frame,
                "vertices": ff.vertices.len(),
                "centroid": ff.centroid.to_array(),
                "area": ff.area,
                "volume": ff.volume,
                "closed": ff.closed,
            })).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    })
}

pub fn print_table(set: &FeatureSet, min_frames: usize) -> Result<()> {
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
            f.start(),
            f.end(),
            f.len(),
            closed,
            mean,
            c(f.frames[0].centroid),
            c(f.frames[f.len() - 1].centroid)
        );
    }
    Ok(())
}

// ---------------------------------------------------------------- demo data

#[derive(Args)]
pub struct DemoSequenceArgs {
    /// Output directory (must not exist unless --force).
    out_dir: PathBuf,
    /// drop: the demo splash; plane: a static flat sheet; ocean: a Tessendorf FFT ocean.
    #[arg(long, value_parser = ["drop", "plane", "ocean"], default_value = "drop")]
    kind: String,
    /// Number of frames (30 per second).
    #[arg(long, default_value_t = DemoDrop::default().frames)]
    frames: usize,
    /// drop: grid cell of the polygonisation, metres (smaller: more vertices).
    #[arg(long, default_value_t = DemoDrop::default().cell)]
    cell: f32,
    /// plane and ocean: vertices per side (a power of two for the ocean).
    #[arg(long, default_value_t = 128)]
    resolution: usize,
    /// plane and ocean: side of the square, metres.
    #[arg(long, default_value_t = 2.0)]
    size: f32,
    /// plane and ocean: corner of the square (its height is the water level).
    #[arg(
        long,
        value_name = "X,Y,Z",
        default_value = "0,0,0.08",
        allow_hyphen_values = true
    )]
    origin: String,
    /// ocean: RMS wave height, metres.
    #[arg(long, default_value_t = stf_core::synth::Ocean::default().rms_height)]
    rms_height: f32,
    /// ocean: wind velocity X,Y in m/s (sets the wavelength and direction).
    #[arg(
        long,
        value_name = "X,Y",
        default_value = "1.5,0.5",
        allow_hyphen_values = true
    )]
    wind: String,
    /// ocean: random seed of the spectrum.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// ply, obj or glb.
    #[arg(long, default_value = "ply")]
    format: String,
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    limit: OutputLimit,
}

fn demo_params(frames: usize, cell: f32) -> Result<DemoDrop> {
    if !(0.002..=0.1).contains(&cell) {
        bail!("--cell must be in [0.002, 0.1] metres, got {cell}");
    }
    if frames == 0 || frames > 10_000 {
        bail!("--frames must be in 1..=10000, got {frames}");
    }
    Ok(DemoDrop {
        frames,
        cell,
        ..DemoDrop::default()
    })
}

fn write_sequence(source: &dyn FrameSource, dir: &Path, format: MeshFormat) -> Result<()> {
    let pb = progress(source.frame_count(), "writing");
    write_frames(source, dir, format, &FrameNaming::default(), &|| pb.inc(1))?;
    pb.finish_and_clear();
    Ok(())
}

pub fn demo_sequence(a: DemoSequenceArgs) -> Result<()> {
    let format = MeshFormat::parse(&a.format)
        .with_context(|| format!("--format: '{}' is not ply, obj or glb", a.format))?;
    if a.frames == 0 || a.frames > 10_000 {
        bail!("--frames must be in 1..=10000, got {}", a.frames);
    }
    let origin = vec3_arg("origin", &a.origin)?;
    if !(a.size.is_finite() && a.size > 0.0) {
        bail!("--size must be a positive number of metres");
    }
    use stf_core::project::Procedural;
    let kind = match a.kind.as_str() {
        "plane" => Procedural::Plane {
            resolution: a.resolution,
            size: a.size,
            origin,
            frames: a.frames,
        },
        "ocean" => {
            let w: Vec<f32> = a
                .wind
                .split(',')
                .map(|x| x.trim().parse::<f32>())
                .collect::<Result<_, _>>()
                .map_err(|_| anyhow::anyhow!("--wind: expected X,Y"))?;
            let [wx, wy] = w[..] else {
                bail!("--wind: expected X,Y");
            };
            Procedural::Ocean {
                resolution: a.resolution,
                size: a.size,
                origin,
                wind: glam::Vec2::new(wx, wy),
                rms_height: a.rms_height,
                choppiness: stf_core::synth::Ocean::default().choppiness,
                frames: a.frames,
                seed: a.seed,
            }
        }
        _ => {
            let p = demo_params(a.frames, a.cell)?;
            Procedural::Drop {
                frames: p.frames,
                cell: p.cell,
            }
        }
    };
    let (frames, v, t) = kind.size();
    stf_core::project::WorkEstimate {
        frames,
        vertices_per_frame: Some(v),
        output_bytes: (frames as u64).saturating_mul(format.estimated_size(v, t)),
    }
    .check(&a.limit.limits()?)?;
    let source = kind.source()?;
    prepare_out_dir(&a.out_dir, a.force, &Inputs::default())?;
    write_sequence(source.as_ref(), &a.out_dir, format)?;
    outln!(
        "wrote {} {} frames to {}",
        source.frame_count(),
        a.kind,
        a.out_dir.display()
    );
    Ok(())
}

#[derive(Args)]
pub struct DemoArgs {
    /// Output directory for the demo's results.
    #[arg(default_value = "stf-demo")]
    out_dir: PathBuf,
    #[command(flatten)]
    params: ExtractOptions,
    /// Number of demo frames.
    #[arg(long, default_value_t = DemoDrop::default().frames)]
    frames: usize,
}

/// The main job on built-in data: generate the demo animation, extract its features, write
/// the frames, the feature file and the feature table.
pub fn demo(a: DemoArgs) -> Result<()> {
    let p = demo_params(a.frames, DemoDrop::default().cell)?;
    let params = a.params.to_params()?;
    // A directory made by an earlier demo run may be reused; anything else is refused.
    let marker = a.out_dir.join(".stf-demo");
    let reuse = marker.exists();
    let none = Inputs::default();
    prepare_out_dir(&a.out_dir, reuse, &none)?;
    write_file(&marker, b"made by stf demo\n", true, &none)?;
    // Made once: the frames are written, extracted, copied from and pasted into.
    let source: Vec<TriMesh> = demo_drop_sequence(&p);
    let frames_dir = a.out_dir.join("frames");
    std::fs::create_dir_all(&frames_dir)?;
    write_sequence(&source, &frames_dir, MeshFormat::Ply)?;
    // One edit session over the frames in memory; the project it runs is saved as
    // project.json, which `stf apply` and the editor reproduce from frames/.
    let target: SharedSource = Arc::new(source);
    let mut project = Project::on_target(SequenceSpec::files("frames"));
    project.extract = params;
    let mut session = EditSession::with_target(project, target.clone(), &a.out_dir)?;
    let set = session_features(&mut session, &SequenceId::Target)?;
    write_file(
        &a.out_dir.join("features.stfx"),
        &set.to_bytes()?,
        true,
        &none,
    )?;
    write_file(
        &a.out_dir.join("features.json"),
        serde_json::to_string_pretty(&features_json(&set))?.as_bytes(),
        true,
        &none,
    )?;
    print_table(&set, 2)?;

    // Copy the falling ball, then paste it again: moved, slowed down 1.5× and faded out,
    // starting four frames later.
    let ball = set
        .features
        .iter()
        .filter(|f| f.start() == 0)
        .max_by(|x, y| x.frames[0].centroid.z.total_cmp(&y.frames[0].centroid.z))
        .context("the demo has no feature at frame 0")?;
    let clip_ref = ClipRef::Features {
        sequence: None,
        features: vec![ball.id],
        stamp: Default::default(),
    };
    let clip = session.clip(&clip_ref, &stf_core::Run::on(kernels()?))?;
    write_file(&a.out_dir.join("ball.stf"), &clip.to_bytes()?, true, &none)?;
    let edit = stf_core::edit::ClipEdit {
        at: Some(clip.anchor() + glam::Vec3::new(0.25, 0.2, 0.0)),
        frame: 4,
        time_scale: 1.5,
        fade_out: 3,
        ..Default::default()
    };
    let mut project = session.project().clone();
    project.operations = vec![Operation::Paste {
        clip: clip_ref,
        edit: Box::new(edit),
    }];
    session.set_project(project)?;
    write_file(
        &a.out_dir.join("project.json"),
        session.project().to_json()?.as_bytes(),
        true,
        &none,
    )?;
    let output = FramesOutput {
        force: true,
        ..FramesOutput::new(a.out_dir.join("edited"), MeshFormat::Ply)
    };
    write_edited(&mut session, output, &[])?;
    let edited = session
        .prepared_from_cache()
        .context("the edited project is not at hand")?;
    // Before (top row) and after (bottom row), every fourth frame from the paste on.
    let shown: Vec<usize> = (4..p.frames).step_by(4).take(6).collect();
    let sheet = crate::render::sheet_of(
        &[target.as_ref(), &edited],
        &shown,
        &crate::render::ViewArgs {
            azimuth: -60.0,
            elevation: 30.0,
            tile: 240,
            zoom: 1.0,
            columns: None,
            z_scale: 1.0,
        },
    )?;
    stf_core::io::images::write_png(&a.out_dir.join("contact_sheet.png"), &sheet)?;
    let count = |mesh: bool| {
        clip.parts()
            .filter(|(_, p)| matches!(p.rep, stf_core::clip::FrameRep::Mesh(_)) == mesh)
            .count()
    };
    outln!(
        "copied feature {} (frames {}..={}: {} meshes, {} stamps) to ball.stf and pasted it again \
         0.25 m along x, 0.2 m along y, from frame 4, 1.5× slower, fading out",
        ball.id,
        ball.start(),
        ball.end(),
        count(true),
        count(false),
    );
    outln!(
        "wrote {}: frames/ ({} PLY frames), features.stfx, features.json, ball.stf, project.json (the edit, \
         for stf apply and the editor), edited/ (the edited frames), contact_sheet.png (before above, after below)",
        a.out_dir.display(),
        p.frames
    );
    Ok(())
}

// ---------------------------------------------------------------- subdivide

#[derive(Args)]
pub struct SubdivideArgs {
    input: PathBuf,
    output: PathBuf,
    /// Subdivision levels.
    #[arg(long, default_value_t = 1)]
    levels: u32,
    #[arg(long)]
    force: bool,
}

pub fn subdivide(a: SubdivideArgs) -> Result<()> {
    if a.levels > 6 {
        bail!(
            "--levels {} would multiply the faces by {}",
            a.levels,
            4u64.pow(a.levels)
        );
    }
    let inputs = Inputs::new([&a.input]);
    stf_core::io::output::check_output_file(&a.output, a.force, &inputs)?;
    let (mut m, _) = stf_core::io::read_mesh(&a.input, &ReadOptions::default())?;
    for _ in 0..a.levels {
        m = subdivide_midpoint(&m);
    }
    let ext = a
        .output
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("ply");
    let format = MeshFormat::parse(ext)
        .with_context(|| format!("{}: unknown output format", a.output.display()))?;
    m.validate()?;
    write_file(&a.output, &format.encode(&m), a.force, &inputs)?;
    outln!(
        "wrote {} ({} vertices, {} faces)",
        a.output.display(),
        m.vertex_count(),
        m.triangle_count()
    );
    Ok(())
}

// ---------------------------------------------------------------- copy

/// Which feature a command acts on, and where the features come from.
#[derive(Args)]
pub struct FeatureChoice {
    #[command(flatten)]
    params: ExtractOptions,
    /// The feature, by id (as `stf extract` lists them); several ids (8,10,13) make a
    /// group, copied or cut together.
    #[arg(long, conflicts_with = "pick", value_delimiter = ',', num_args = 1..)]
    feature: Vec<stf_core::FeatureId>,
    /// Or the feature whose selected vertex is nearest to this point at --frame.
    #[arg(long, value_name = "X,Y,Z", requires = "frame")]
    pick: Option<String>,
    /// Frame of --pick.
    #[arg(long)]
    frame: Option<usize>,
    /// Reuse features written by `stf extract -o` for this sequence instead of extracting.
    #[arg(long, value_name = "FEATURES.stfx")]
    features: Option<PathBuf>,
}

impl FeatureChoice {
    /// An edit session on `seq` with these extraction parameters; with --features, the
    /// features read from that file stand for the sequence's (and their parameters for
    /// these).
    fn session(&self, seq: &SequenceArgs) -> Result<EditSession> {
        let mut project = Project::on_target(seq.spec());
        project.extract = self.params.to_params()?;
        let known = match &self.features {
            Some(f) => {
                let set = FeatureSet::read(f)?;
                project.extract = set.params.clone();
                Some(set)
            }
            None => None,
        };
        let mut session = EditSession::open(project, Path::new(""))?;
        if let (Some(set), Some(f)) = (known, &self.features) {
            let n = session.target().frame_count();
            if set.frames.len() != n {
                bail!(
                    "{}: holds {} frames, the sequence has {n}",
                    f.display(),
                    set.frames.len(),
                );
            }
            let key = session.features_key(&SequenceId::Target)?;
            session.store_features(key, Arc::new(set));
        }
        Ok(session)
    }

    /// The extra files the command reads.
    fn inputs(&self) -> Vec<&Path> {
        self.features.iter().map(PathBuf::as_path).collect()
    }

    /// The target's features and the ids chosen by `--feature ID,...` or `--pick X,Y,Z
    /// --frame T`.
    fn chosen(&self, session: &mut EditSession) -> Result<(Arc<FeatureSet>, Vec<FeatureId>)> {
        let set = session_features(session, &SequenceId::Target)?;
        let ids = match (&self.feature[..], self.pick.as_deref(), self.frame) {
            ([_, ..], _, _) => {
                for &id in &self.feature {
                    if set.features.iter().all(|f| f.id != id) {
                        bail!("no feature {id} (there are {})", set.features.len());
                    }
                }
                self.feature.clone()
            }
            ([], Some(p), Some(t)) => {
                let p = vec3_arg("pick", p)?;
                let (mesh, _) = session.target().load(t)?;
                set.check_frame(t, &mesh)?;
                let i = stf_core::feature::pick(
                    &set.features,
                    &mesh,
                    t,
                    stf_core::feature::PickQuery::Point(p),
                    f32::INFINITY,
                )
                .with_context(|| format!("no feature at frame {t}"))?;
                vec![set.features[i].id]
            }
            _ => bail!("give --feature ID, or --pick X,Y,Z with --frame T"),
        };
        // A feature file made for another sequence is caught before anything is written:
        // the first frame of the first chosen feature must match (every frame read later
        // is checked too).
        if self.features.is_some() {
            let first = ids
                .iter()
                .filter_map(|&id| set.position_of(id).ok())
                .map(|i| set.features[i].start())
                .min();
            if let Some(t) = first {
                set.check_frame(t, &session.target().load(t)?.0)?;
            }
        }
        Ok((set, ids))
    }
}

/// The features `ids` of `set`.
fn features_of(set: &FeatureSet, ids: &[FeatureId]) -> Result<Vec<stf_core::SpaceTimeFeature>> {
    ids.iter()
        .map(|&id| Ok(set.features[set.position_of(id)?].clone()))
        .collect()
}

#[derive(Args)]
pub struct CopyArgs {
    #[command(flatten)]
    seq: SequenceArgs,
    #[command(flatten)]
    choice: FeatureChoice,
    /// Also keep exact per-vertex values (vector stamps) for every stamp; by default only
    /// patches that fold over their base (a jet, a crown's wall) keep them.
    #[arg(long, conflicts_with = "maps_only")]
    vector: bool,
    /// Keep maps only, even for patches that fold over their base.
    #[arg(long)]
    maps_only: bool,
    /// Largest stamp resolution per axis.
    #[arg(long, default_value_t = stf_core::clip::StampOptions::default().max_resolution)]
    max_resolution: usize,
    /// Output clip file.
    #[arg(short, long)]
    output: PathBuf,
    #[arg(long)]
    force: bool,
}

pub fn copy(a: CopyArgs) -> Result<()> {
    use stf_core::clip::StampOptions;
    let mut session = a.choice.session(&a.seq)?;
    let mut inputs = session.inputs()?;
    for p in a.choice.inputs() {
        inputs.add(p);
    }
    stf_core::io::output::check_output_file(&a.output, a.force, &inputs)?;
    let (set, ids) = a.choice.chosen(&mut session)?;
    let features = features_of(&set, &ids)?;
    let stamp = StampOptions {
        max_resolution: a.max_resolution,
        vector: a.vector,
        auto_vector: !a.maps_only,
    };
    let span = features.iter().map(|f| f.end()).max().unwrap_or(0) + 1
        - features.iter().map(|f| f.start()).min().unwrap_or(0);
    let pb = progress(span, "copying");
    let tick = || pb.inc(1);
    let clip = session.clip(
        &ClipRef::Features {
            sequence: None,
            features: ids,
            stamp,
        },
        &stf_core::Run::on(kernels()?).with_progress(&tick),
    );
    pb.finish_and_clear();
    let clip = clip?;
    write_file(&a.output, &clip.to_bytes()?, a.force, &inputs)?;
    outln!(
        "copied feature{} {} (frames {}..={}) to {}",
        if features.len() > 1 { "s" } else { "" },
        features
            .iter()
            .map(|f| f.id.to_string())
            .collect::<Vec<_>>()
            .join(","),
        clip.start(),
        clip.start() + clip.len() - 1,
        a.output.display()
    );
    print_clip(&clip)?;
    Ok(())
}

#[derive(Args)]
pub struct ClipInfoArgs {
    clip: PathBuf,
    /// Print JSON to stdout.
    #[arg(long)]
    json: bool,
}

fn part_json(frame: usize, p: &stf_core::clip::ClipPart) -> serde_json::Value {
    use stf_core::clip::FrameRep;
    match &p.rep {
        FrameRep::Mesh(m) => json!({"frame": frame, "feature": p.feature, "kind": "mesh",
            "vertices": m.vertex_count(), "triangles": m.triangle_count()}),
        FrameRep::Stamp(s) => json!({"frame": frame, "feature": p.feature, "kind": "stamp",
            "resolution": [s.nx, s.ny], "origin": s.origin.to_array(), "normal": s.normal.to_array(),
            "extent": (s.extent_max - s.extent_min).to_array(), "amplitude": s.amplitude,
            "coverage": s.coverage_fraction(), "vector": s.vector.is_some()}),
    }
}

fn clip_json(clip: &stf_core::clip::FeatureClip) -> serde_json::Value {
    json!({
        "source": clip.source.0,
        "source_characteristic_length": clip.source_characteristic_length,
        "source_features": clip.features,
        "start": clip.start(),
        "anchor": clip.anchor().to_array(),
        "parts": clip.parts().map(|(f, p)| part_json(f.source_frame, p)).collect::<Vec<_>>(),
    })
}

fn print_clip(clip: &stf_core::clip::FeatureClip) -> Result<()> {
    use stf_core::clip::FrameRep;
    outln!("{:>6} {:>8}  {:<6} details", "frame", "feature", "kind");
    for (f, p) in clip.parts() {
        let id = clip
            .features
            .get(p.feature.index())
            .copied()
            .unwrap_or_default();
        match &p.rep {
            FrameRep::Mesh(m) => outln!(
                "{:>6} {:>8}  {:<6} {} vertices, {} triangles",
                f.source_frame,
                id,
                "mesh",
                m.vertex_count(),
                m.triangle_count()
            ),
            FrameRep::Stamp(s) => outln!(
                "{:>6} {:>8}  {:<6} {}×{} texels over {:.3}×{:.3}, amplitude {:.4}, {:.0}% covered{}",
                f.source_frame,
                id,
                "stamp",
                s.nx,
                s.ny,
                s.extent_max.x - s.extent_min.x,
                s.extent_max.y - s.extent_min.y,
                s.amplitude,
                100.0 * s.coverage_fraction(),
                if s.vector.is_some() { ", vector" } else { "" }
            ),
        }
    }
    Ok(())
}

pub fn clip_info(a: ClipInfoArgs) -> Result<()> {
    let clip = stf_core::clip::FeatureClip::read(&a.clip)?;
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&clip_json(&clip))?);
    } else {
        outln!(
            "clip of {} frames from {} (source frames {}..={})",
            clip.len(),
            clip.source.0,
            clip.start(),
            clip.start() + clip.len() - 1
        );
        print_clip(&clip)?;
    }
    Ok(())
}

// ---------------------------------------------------------------- cut

#[derive(Args)]
pub struct CutArgs {
    #[command(flatten)]
    seq: SequenceArgs,
    #[command(flatten)]
    choice: FeatureChoice,
    #[command(flatten)]
    out: FramesOut,
}

/// Where a command writes edited frames.
#[derive(Args)]
pub struct FramesOut {
    /// Output directory for the edited frames (must not exist unless --force).
    #[arg(short, long)]
    output: PathBuf,
    /// ply, obj or glb.
    #[arg(long, default_value = "ply")]
    format: String,
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    limit: OutputLimit,
}

impl FramesOut {
    /// The output of `session`'s edited frames, its format checked and its size estimated
    /// against --max-output-gb before any work.
    fn output(&self, session: &EditSession) -> Result<FramesOutput> {
        let format = MeshFormat::parse(&self.format)
            .with_context(|| format!("--format: '{}' is not ply, obj or glb", self.format))?;
        self.limit
            .check_project(session.project(), session.base(), format)?;
        Ok(FramesOutput {
            force: self.force,
            ..FramesOutput::new(&self.output, format)
        })
    }
}

pub fn cut(a: CutArgs) -> Result<()> {
    let mut session = a.choice.session(&a.seq)?;
    let output = a.out.output(&session)?;
    let extra = a.choice.inputs();
    session.check_output(&output, &extra)?;
    let (set, ids) = a.choice.chosen(&mut session)?;
    let mut project = session.project().clone();
    project.operations = vec![Operation::Cut {
        features: ids.clone(),
    }];
    session.set_project(project)?;
    let frames = write_edited(&mut session, output, &extra)?;
    for f in features_of(&set, &ids)? {
        outln!(
            "cut feature {} (frames {}..={}, {} closed)",
            f.id,
            f.start(),
            f.end(),
            f.frames.iter().filter(|f| f.closed).count(),
        );
    }
    outln!("wrote {frames} frames to {}", a.out.output.display());
    Ok(())
}

// ---------------------------------------------------------------- paste

#[derive(Args)]
pub struct PasteArgs {
    #[command(flatten)]
    target: SequenceArgs,
    /// The clip (.stf) to paste.
    clip: PathBuf,
    /// A point on or near the target: the clip's base (its first stamp) lands on the
    /// surface there, its normal turned to the surface's; default: where it was copied.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    at: Option<String>,
    /// With --at: keep the clip's own orientation and move its anchor (its first frame's
    /// centre) to the point; stamps project along their own normal.
    #[arg(long)]
    no_align: bool,
    /// add: displace the target under a stamp, keeping its own detail (§5.2); replace:
    /// relax it to its membrane first, replacing its detail (pasting over a feature).
    #[arg(long, value_parser = ["add", "replace"], default_value = "add")]
    mode: String,
    /// Target frame of the clip's first frame.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    frame: i64,
    /// Rotation in the clip's frame, degrees about x, then y, then z (with --at, z is the
    /// surface normal: AZ turns the clip about it).
    #[arg(long, value_name = "AX,AY,AZ", allow_hyphen_values = true)]
    rotate_deg: Option<String>,
    /// Non-uniform scale about the anchor.
    #[arg(long, value_name = "SX,SY,SZ", allow_hyphen_values = true)]
    scale: Option<String>,
    /// Playback speed factor: 2 shows each clip frame for two target frames (slower).
    #[arg(long, default_value_t = 1.0)]
    time_scale: f32,
    /// Fade the displacement in over N target frames.
    #[arg(long, default_value_t = 0)]
    fade_in: u32,
    /// Fade the displacement out over the last N target frames.
    #[arg(long, default_value_t = 0)]
    fade_out: u32,
    /// Per-frame path offsets: JSON [{"frame": K, "offset": [X,Y,Z]}, ...] (clip frames,
    /// linear in between).
    #[arg(long, value_name = "FILE")]
    trajectory: Option<PathBuf>,
    /// Keyframes: JSON {"translation"|"rotate_deg"|"scale"|"fade": [{"time": K, "value": V,
    /// "interpolation": "linear"|"smooth"|"step"}, ...]}.
    #[arg(long, value_name = "FILE")]
    keyframes: Option<PathBuf>,
    /// Do not refine coarse targets under stamps.
    #[arg(long)]
    no_refine: bool,
    #[command(flatten)]
    out: FramesOut,
}

pub(crate) fn vec3_arg(flag: &str, s: &str) -> Result<glam::Vec3> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("--{flag}: expected three numbers X,Y,Z"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(glam::Vec3::new(*x, *y, *z)),
        _ => bail!("--{flag}: expected three finite numbers X,Y,Z"),
    }
}

/// An optional X,Y,Z flag.
fn opt_vec3(flag: &str, s: &Option<String>) -> Result<Option<glam::Vec3>> {
    s.as_deref().map(|s| vec3_arg(flag, s)).transpose()
}

/// An optional JSON file flag; absent gives the default.
fn opt_json<T: serde::de::DeserializeOwned + Default>(path: &Option<PathBuf>) -> Result<T> {
    let Some(path) = path else {
        return Ok(T::default());
    };
    let text = stf_core::io::file::read_document(path)?;
    serde_json::from_str(&text).map_err(|e| {
        anyhow::Error::from(
            stf_core::Error::malformed("JSON", e.to_string()).with_path(path.as_path()),
        )
    })
}

pub fn paste(a: PasteArgs) -> Result<()> {
    use stf_core::edit::{ClipEdit, PasteOptions};
    let edit = ClipEdit {
        at: opt_vec3("at", &a.at)?,
        align: !a.no_align,
        rotate_deg: opt_vec3("rotate-deg", &a.rotate_deg)?.unwrap_or(glam::Vec3::ZERO),
        scale: opt_vec3("scale", &a.scale)?.unwrap_or(glam::Vec3::ONE),
        frame: a.frame,
        time_scale: a.time_scale,
        fade_in: a.fade_in,
        fade_out: a.fade_out,
        trajectory: opt_json(&a.trajectory)?,
        keyframes: opt_json(&a.keyframes)?,
        paste: PasteOptions {
            refine: !a.no_refine,
            mode: if a.mode == "replace" {
                stf_core::edit::PasteMode::Replace
            } else {
                stf_core::edit::PasteMode::Add
            },
            ..Default::default()
        },
    };
    edit.validate()?;
    let timing = edit.timing();
    let at = edit.at;
    let mut project = Project::on_target(a.target.spec());
    let clip_ref = ClipRef::File(a.clip.clone());
    project.operations = vec![Operation::Paste {
        clip: clip_ref.clone(),
        edit: Box::new(edit),
    }];
    let mut session = EditSession::open(project, Path::new(""))?;
    let output = a.out.output(&session)?;
    let mut extra: Vec<&Path> = Vec::new();
    extra.extend(a.trajectory.as_deref());
    extra.extend(a.keyframes.as_deref());
    let frames = write_edited(&mut session, output, &extra)?;
    let clip = session
        .cached_clip(&clip_ref)
        .context("the pasted clip is not at hand")?;
    let shown = (0..frames)
        .filter(|&t| timing.clip_time_at(clip.len(), t as i64).is_some())
        .count();
    outln!(
        "pasted a {}-frame clip into {} of {} target frames at {:?}; wrote {}",
        clip.len(),
        shown,
        frames,
        at.unwrap_or(clip.anchor()).to_array(),
        a.out.output.display()
    );
    Ok(())
}

// ---------------------------------------------------------------- apply

#[derive(Args)]
pub struct ApplyArgs {
    /// The edit project (JSON).
    project: PathBuf,
    /// Output format instead of the project's.
    #[arg(long)]
    format: Option<String>,
    /// Output directory (must not exist unless --force).
    #[arg(short, long)]
    output: PathBuf,
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    limit: OutputLimit,
}

pub fn apply(a: ApplyArgs) -> Result<()> {
    let project = Project::read(&a.project)?;
    let format = match &a.format {
        Some(f) => MeshFormat::parse(f)
            .with_context(|| format!("--format: '{f}' is not ply, obj or glb"))?,
        None => project.format(),
    };
    let base = a
        .project
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let in_project = |e: stf_core::Error| anyhow::anyhow!("{}: {e}", a.project.display());
    // Before any work: a small project must not be able to ask for terabytes.
    a.limit
        .check_project(&project, &base, format)
        .map_err(|e| anyhow::anyhow!("{}: {e:#}", a.project.display()))?;
    let mut session = EditSession::open(project, &base).map_err(in_project)?;
    let output = FramesOutput {
        force: a.force,
        ..FramesOutput::new(&a.output, format)
    };
    let extra = [a.project.as_path()];
    session.check_output(&output, &extra)?;
    let frames = write_edited(&mut session, output, &extra)
        .map_err(|e| anyhow::anyhow!("{}: {e:#}", a.project.display()))?;
    outln!(
        "applied {} operations to {frames} frames; wrote {}",
        session.project().operations.len(),
        a.output.display()
    );
    Ok(())
}
