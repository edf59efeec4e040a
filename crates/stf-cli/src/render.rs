//! Image outputs: contact sheets of sequences and stamp maps.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use glam::Vec3;
use stf_core::extract::FrameSource;
use stf_core::io::images::{write_png, write_stamp_exr};
use stf_core::mesh::Aabb;
use stf_core::preview::{contact_sheet, render, Image, Layer, View};

use crate::params::SequenceArgs;

/// Where contact sheets look from.
#[derive(Args, Clone, Copy)]
pub struct ViewArgs {
    /// Camera azimuth around z, degrees.
    #[arg(long, default_value_t = -60.0, allow_negative_numbers = true)]
    pub azimuth: f32,
    /// Camera elevation above the horizon, degrees.
    #[arg(long, default_value_t = 35.0, allow_negative_numbers = true)]
    pub elevation: f32,
    /// Width of one tile, pixels (height is 3/4 of it).
    #[arg(long, default_value_t = 320)]
    pub tile: usize,
    /// Magnification toward the centre of the shown meshes (1 shows all of them).
    #[arg(long, default_value_t = 1.0)]
    pub zoom: f32,
    /// Frames per row when one sequence is shown (default: all in one row).
    #[arg(long)]
    pub columns: Option<usize>,
    /// Vertical exaggeration for display (small waves on a large surface).
    #[arg(long, default_value_t = 1.0)]
    pub z_scale: f32,
}

const WATER: Vec3 = Vec3::new(0.25, 0.5, 0.85);

/// A sheet with one row per source and one column per frame, all seen by one camera that
/// frames every shown mesh.
/// `frames` are frame numbers of each row's sequence.
pub fn sheet_of(rows: &[&dyn FrameSource], frames: &[i64], view: &ViewArgs) -> Result<Image> {
    if !(16..=2048).contains(&view.tile) {
        bail!("--tile must be in 16..=2048 pixels");
    }
    if !(view.zoom.is_finite() && (0.1..=100.0).contains(&view.zoom)) {
        bail!("--zoom must be in [0.1, 100]");
    }
    let mut meshes = Vec::new();
    let mut bbox = Aabb::EMPTY;
    for src in rows {
        for &n in frames {
            let t = stf_core::io::index_of_number(n, src.frame_number(0), src.frame_count())?;
            let (m, _) = src.load(t)?;
            bbox = bbox.union(m.bounding_box());
            meshes.push(m);
        }
    }
    if !(view.z_scale.is_finite() && (0.1..=100.0).contains(&view.z_scale)) {
        bail!("--z-scale must be in [0.1, 100]");
    }
    if view.z_scale != 1.0 {
        let z0 = bbox.min.z;
        for m in &mut meshes {
            for p in &mut m.positions {
                p.z = z0 + (p.z - z0) * view.z_scale;
            }
        }
        bbox = meshes
            .iter()
            .fold(Aabb::EMPTY, |b, m| b.union(m.bounding_box()));
    }
    let mut cam = View::framing(bbox, view.azimuth, view.elevation);
    cam.eye = cam.target + (cam.eye - cam.target) / view.zoom;
    let (w, h) = (view.tile, view.tile * 3 / 4);
    let tiles: Vec<Image> = {
        use rayon::prelude::*;
        meshes
            .par_iter()
            .map(|m| {
                render(
                    &[Layer {
                        mesh: m,
                        colour: WATER,
                    }],
                    &cam,
                    w,
                    h,
                )
            })
            .collect()
    };
    let columns = match (rows.len(), view.columns) {
        (1, Some(c)) => c,
        _ => frames.len(),
    };
    Ok(contact_sheet(&tiles, columns))
}

#[derive(Args)]
pub struct ContactSheetArgs {
    /// Sequences, one row each (directories, patterns or files).
    #[arg(required = true)]
    seqs: Vec<PathBuf>,
    /// Frame numbers to show, one column each.
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    frames: Vec<i64>,
    #[command(flatten)]
    view: ViewArgs,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    #[arg(long)]
    force: bool,
}

pub fn contact_sheet_cmd(a: ContactSheetArgs) -> Result<()> {
    let mut sources = Vec::new();
    let mut inputs: Vec<PathBuf> = Vec::new();
    for p in &a.seqs {
        let seq = SequenceArgs::of_path(p.clone());
        sources.push(seq.open()?);
        inputs.extend(seq.spec().input_files(Path::new(""))?);
    }
    let rows: Vec<&dyn FrameSource> = sources
        .iter()
        .map(|s| s.as_ref() as &dyn FrameSource)
        .collect();
    check_new(&a.output, a.force, &inputs)?;
    let sheet = sheet_of(&rows, &a.frames, &a.view)?;
    write_png(&a.output, &sheet)?;
    outln!(
        "wrote {} ({}×{} pixels: {} rows × {} frames)",
        a.output.display(),
        sheet.width,
        sheet.height,
        rows.len(),
        a.frames.len()
    );
    Ok(())
}

/// Refuses an existing file without `--force`, and any input path whatever the flags.
fn check_new(out: &Path, force: bool, inputs: &[PathBuf]) -> Result<()> {
    let inputs = stf_core::io::output::Inputs::new(inputs);
    stf_core::io::output::check_output_file(out, force, &inputs)?;
    Ok(())
}

#[derive(Args)]
pub struct StampExportArgs {
    /// The clip (.stf).
    clip: PathBuf,
    /// Source frame of the stamp (as `stf clip-info` lists them).
    #[arg(long)]
    frame: usize,
    /// Which feature of a group clip (by source feature id); default: the first stamp.
    #[arg(long)]
    feature: Option<stf_core::FeatureId>,
    /// Output OpenEXR file.
    #[arg(short, long)]
    output: PathBuf,
    /// Also write a PNG preview of the height of S plus the displacement.
    #[arg(long, value_name = "PNG")]
    preview: Option<PathBuf>,
    #[arg(long)]
    force: bool,
}

pub fn stamp_export(a: StampExportArgs) -> Result<()> {
    use stf_core::clip::{FeatureClip, FrameRep};
    let clip = FeatureClip::read(&a.clip)?;
    let frame = clip
        .frames
        .iter()
        .find(|f| f.source_frame == a.frame)
        .with_context(|| {
            format!(
                "{}: no frame {} (the clip holds {}..={})",
                a.clip.display(),
                a.frame,
                clip.start(),
                clip.start() + clip.len() - 1
            )
        })?;
    let stamp = frame
        .parts
        .iter()
        .filter(|p| {
            a.feature
                .is_none_or(|id| clip.features.get(p.feature.index()) == Some(&id))
        })
        .find_map(|p| match &p.rep {
            FrameRep::Stamp(s) => Some(s),
            FrameRep::Mesh(_) => None,
        })
        .with_context(|| format!("frame {} holds no such stamp (only meshes?)", a.frame))?;
    let inputs = [a.clip.clone()];
    check_new(&a.output, a.force, &inputs)?;
    write_stamp_exr(&a.output, stamp)?;
    outln!(
        "wrote {} ({}×{} texels: disp.u/v/n, normal.u/v/n, height, coverage)",
        a.output.display(),
        stamp.nx,
        stamp.ny
    );
    if let Some(p) = &a.preview {
        check_new(p, a.force, &inputs)?;
        write_png(p, &height_preview(stamp))?;
        outln!("wrote {}", p.display());
    }
    Ok(())
}

/// The stamp's displacement along its normal as a diverging colour map (blue down, red
/// up, white zero, grey uncovered), scaled to the amplitude.
fn height_preview(s: &stf_core::clip::Stamp) -> Image {
    let (w, h) = (s.nx as usize, s.ny as usize);
    let mut img = Image::filled(w, h, [128, 128, 128]);
    let amp = s.amplitude.max(1e-12);
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            if !s.coverage[k] {
                continue;
            }
            let x = (s.displacement[k][2] / amp).clamp(-1.0, 1.0);
            let c = if x >= 0.0 {
                Vec3::ONE.lerp(Vec3::new(0.8, 0.1, 0.1), x)
            } else {
                Vec3::ONE.lerp(Vec3::new(0.1, 0.2, 0.8), -x)
            };
            let px = 3 * ((h - 1 - j) * w + i);
            for (c_out, v) in img.rgb[px..px + 3].iter_mut().zip(c.to_array()) {
                *c_out = (v * 255.0).round() as u8;
            }
        }
    }
    img
}
