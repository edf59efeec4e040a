//! `stf demo`, `stf demo-sequence` and `stf subdivide`: the built-in data.

use super::*;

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

pub(crate) fn demo_params(frames: usize, cell: f32) -> Result<DemoDrop> {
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

pub(crate) fn write_sequence(
    source: &dyn FrameSource,
    dir: &Path,
    format: MeshFormat,
) -> Result<()> {
    let pb = progress(source.frame_count(), "writing");
    write_frames(source, &FramesOutput::new(dir, format), &|| pb.inc(1))?;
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
        serde_json::to_string_pretty(&features_json(&set, 0))?.as_bytes(),
        true,
        &none,
    )?;
    print_table(&set, 0, 2)?;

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
    let shown: Vec<i64> = (4..p.frames as i64).step_by(4).take(6).collect();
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
    write_file(&a.output, &format.encode(&m)?, a.force, &inputs)?;
    outln!(
        "wrote {} ({} vertices, {} faces)",
        a.output.display(),
        m.vertex_count(),
        m.triangle_count()
    );
    Ok(())
}
