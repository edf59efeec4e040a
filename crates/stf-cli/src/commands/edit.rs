//! `stf copy`, `clip-info`, `cut`, `paste` and `apply`: each builds a project (one operation
//! or many) and runs it through an edit session, the code the editor runs.

use super::*;
use stf_core::io::output::DEFAULT_FPS;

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
    /// Frame number of --pick, as the sequence numbers its frames.
    #[arg(long, allow_negative_numbers = true)]
    frame: Option<i64>,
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
            ([], Some(p), Some(n)) => {
                let t = target_index(session, n).context("--frame")?;
                let p = vec3_arg("pick", p)?;
                let (mesh, _) = session.target().load(t)?;
                set.check_frame(t, &mesh).map_err(|e| e.with_frame(n))?;
                let i = stf_core::feature::pick(
                    &set.features,
                    &mesh,
                    t,
                    stf_core::feature::PickQuery::Point(p),
                    f32::INFINITY,
                )
                .with_context(|| format!("no feature at frame {n}"))?;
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
                set.check_frame(t, &session.target().load(t)?.0)
                    .map_err(|e| e.with_frame(target_number(session, t)))?;
            }
        }
        Ok((set, ids))
    }
}

/// The features `ids` of `set`.
pub(crate) fn features_of(
    set: &FeatureSet,
    ids: &[FeatureId],
) -> Result<Vec<stf_core::SpaceTimeFeature>> {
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
        target_number(&session, clip.start()),
        target_number(&session, clip.start() + clip.len() - 1),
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

pub(crate) fn part_json(frame: usize, p: &stf_core::clip::ClipPart) -> serde_json::Value {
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

pub(crate) fn clip_json(clip: &stf_core::clip::FeatureClip) -> serde_json::Value {
    json!({
        "source": clip.source.0,
        "source_characteristic_length": clip.source_characteristic_length,
        "source_features": clip.features,
        "start": clip.start(),
        "anchor": clip.anchor().to_array(),
        "parts": clip.parts().map(|(f, p)| part_json(f.source_frame, p)).collect::<Vec<_>>(),
    })
}

pub(crate) fn print_clip(clip: &stf_core::clip::FeatureClip) -> Result<()> {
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
    /// Where the edited frames go: a directory (named as the input's files are, else
    /// frame_0000...), a pattern such as out/splash.####.ply (also %04d or $F4), or one
    /// .usda file for the whole sequence. Must not exist unless --force.
    #[arg(short, long)]
    output: PathBuf,
    /// ply, obj, glb or usda; default: the pattern's or file's extension, else ply (for
    /// apply, the project's).
    #[arg(long)]
    format: Option<String>,
    /// Frames per second: USD's timeCodesPerSecond, and the rate of velocities (default
    /// 24; for apply, the project's).
    #[arg(long)]
    fps: Option<f64>,
    /// Replace an earlier output: its frames of the same naming are removed, other files
    /// are kept.
    #[arg(long)]
    force: bool,
    /// Give frames without velocities ones from the surface's motion between neighbouring
    /// frames (PLY and USD write them; every frame is then written, none copied).
    #[arg(long)]
    velocities: bool,
    #[command(flatten)]
    limit: OutputLimit,
}

/// `--fps`, checked: in (0, 1000].
fn fps_arg(fps: f64) -> Result<f64> {
    if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
        bail!("--fps must be in (0, 1000], got {fps}");
    }
    Ok(fps)
}

/// `--format`'s value as a format.
pub(crate) fn format_arg(f: &str) -> Result<MeshFormat> {
    MeshFormat::parse(f).with_context(|| format!("--format: '{f}' is not ply, obj, glb or usda"))
}

/// An output path as a place for frames: a directory, a file-name pattern (its directory
/// and naming; its extension, when it names a format, the default format), or a `.usda`
/// file. `format` overrides the default; `project` is the format otherwise.
pub(crate) fn frames_output(
    path: &Path,
    format: Option<&str>,
    fallback: MeshFormat,
) -> Result<FramesOutput> {
    use stf_core::io::output::FrameNaming;
    use stf_core::io::FramePattern;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = Path::new(&name)
        .extension()
        .and_then(|e| e.to_str())
        .and_then(MeshFormat::parse);
    let explicit = format.map(format_arg).transpose()?;
    if let Some(pattern) = FramePattern::parse(&name) {
        let pattern = pattern?;
        let format = explicit.or(ext).unwrap_or(fallback);
        if format.is_one_file() {
            bail!(
                "-o {}: a pattern names one file per frame; write USD to one .usda file",
                path.display()
            );
        }
        let dir = match path.parent().filter(|p| !p.as_os_str().is_empty()) {
            Some(p) => p.to_path_buf(),
            None => PathBuf::from("."),
        };
        return Ok(FramesOutput {
            naming: Some(FrameNaming::of_pattern(&pattern)),
            ..FramesOutput::new(dir, format)
        });
    }
    let format = match (explicit, ext) {
        (Some(f), _) => f,
        (None, Some(MeshFormat::Usda)) => MeshFormat::Usda,
        _ => fallback,
    };
    if format.is_one_file() && ext != Some(MeshFormat::Usda) {
        bail!(
            "-o {}: USD output is one file; name it NAME.usda",
            path.display()
        );
    }
    Ok(FramesOutput::new(path, format))
}

impl FramesOut {
    /// The output of `session`'s edited frames with `up` as its axis (the input's --up),
    /// its format checked and its size estimated against --max-output-gb before any work.
    fn output(
        &self,
        session: &EditSession,
        up: Option<stf_core::io::UpAxis>,
    ) -> Result<FramesOutput> {
        let fps = fps_arg(self.fps.unwrap_or(DEFAULT_FPS))?;
        let output = frames_output(&self.output, self.format.as_deref(), MeshFormat::Ply)?;
        self.limit
            .check_project(session.project(), session.base(), output.format)?;
        Ok(FramesOutput {
            force: self.force,
            up,
            fps,
            velocities: self.velocities,
            ..output
        })
    }
}

/// Frame number `n` of the session's target as an index, or an error naming its range.
pub(crate) fn target_index(session: &EditSession, n: i64) -> Result<usize> {
    let target = session.target();
    Ok(stf_core::io::index_of_number(
        n,
        target.frame_number(0),
        target.frame_count(),
    )?)
}

/// Index `t` of the session's target as its frame number.
pub(crate) fn target_number(session: &EditSession, t: usize) -> i64 {
    session.target().frame_number(0) + t as i64
}

pub fn cut(a: CutArgs) -> Result<()> {
    let mut session = a.choice.session(&a.seq)?;
    let output = a.out.output(&session, a.seq.up)?;
    let extra = a.choice.inputs();
    session.check_output(&output, &extra)?;
    let (set, ids) = a.choice.chosen(&mut session)?;
    let mut project = session.project().clone();
    project.output.fps = Some(a.out.fps.unwrap_or(DEFAULT_FPS));
    project.operations = vec![Operation::Cut {
        features: ids.clone(),
    }];
    session.set_project(project)?;
    let frames = write_edited(&mut session, output, &extra)?;
    for f in features_of(&set, &ids)? {
        outln!(
            "cut feature {} (frames {}..={}, {} closed)",
            f.id,
            target_number(&session, f.start()),
            target_number(&session, f.end()),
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
    /// The target's frame number where the clip's first frame plays; default: the target's
    /// first frame. It may lie before or after the target (the clip then plays in part).
    #[arg(long, allow_negative_numbers = true)]
    frame: Option<i64>,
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
pub(crate) fn opt_vec3(flag: &str, s: &Option<String>) -> Result<Option<glam::Vec3>> {
    s.as_deref().map(|s| vec3_arg(flag, s)).transpose()
}

/// An optional JSON file flag; absent gives the default.
pub(crate) fn opt_json<T: serde::de::DeserializeOwned + Default>(
    path: &Option<PathBuf>,
) -> Result<T> {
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
        frame: a.frame.unwrap_or(0),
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
    let mut edit = edit;
    edit.validate()?;
    let at = edit.at;
    let clip_ref = ClipRef::File(a.clip.clone());
    let mut project = Project::on_target(a.target.spec());
    let mut session = EditSession::open(project.clone(), Path::new(""))?;
    let first = session.target().frame_number(0);
    let last = first + session.target().frame_count() as i64 - 1;
    edit.frame = a.frame.unwrap_or(first);
    let timing = edit.timing();
    project.output.fps = Some(a.out.fps.unwrap_or(DEFAULT_FPS));
    project.operations = vec![Operation::Paste {
        clip: clip_ref.clone(),
        edit: Box::new(edit),
    }];
    session.set_project(project)?;
    let output = a.out.output(&session, a.target.up)?;
    let mut extra: Vec<&Path> = Vec::new();
    extra.extend(a.trajectory.as_deref());
    extra.extend(a.keyframes.as_deref());
    session.check_output(&output, &extra)?;
    let clip = session.clip(&clip_ref, &stf_core::Run::on(kernels()?))?;
    // Before any work: a paste that plays in no frame is a mistake, not an edit.
    let shown = (first..=last)
        .filter(|&n| timing.clip_time_at(clip.len(), n).is_some())
        .count();
    if shown == 0 {
        bail!(
            "--frame {}: the {}-frame clip plays in none of the target's frames {first}..={last}",
            timing.t0,
            clip.len()
        );
    }
    let frames = write_edited(&mut session, output, &extra)?;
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
    /// The output's up axis instead of the project's, y or z.
    #[arg(long, value_name = "AXIS")]
    up: Option<stf_core::io::UpAxis>,
    #[command(flatten)]
    out: FramesOut,
}

pub fn apply(a: ApplyArgs) -> Result<()> {
    let mut project = Project::read(&a.project)?;
    let out = &a.out;
    if out.fps.is_some() {
        // Also the rate of pasted parts' velocities.
        project.output.fps = out.fps;
    }
    let mut output = frames_output(&out.output, out.format.as_deref(), project.format())?;
    let format = output.format;
    let fps = fps_arg(out.fps.or(project.output.fps).unwrap_or(DEFAULT_FPS))?;
    output.up = a.up.or(project.output.up);
    output.fps = fps;
    output.force = out.force;
    output.velocities = out.velocities;
    let base = a
        .project
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let in_project = |e: stf_core::Error| anyhow::anyhow!("{}: {e}", a.project.display());
    // Before any work: a small project must not be able to ask for terabytes.
    out.limit
        .check_project(&project, &base, format)
        .map_err(|e| anyhow::anyhow!("{}: {e:#}", a.project.display()))?;
    let mut session = EditSession::open(project, &base).map_err(in_project)?;
    let extra = [a.project.as_path()];
    session.check_output(&output, &extra)?;
    let frames = write_edited(&mut session, output, &extra)
        .map_err(|e| anyhow::anyhow!("{}: {e:#}", a.project.display()))?;
    outln!(
        "applied {} operations to {frames} frames; wrote {}",
        session.project().operations.len(),
        out.output.display()
    );
    Ok(())
}
