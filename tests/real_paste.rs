//! Paste of real features on targets that are not flat planes (§5.2, ARCHITECTURE.md D7):
//! the crown of `drop` on a rippled grid keeps the ripple; Figure 1 (the crown splash on
//! Blender's Suzanne, a static non-fluid object) lands around its paste points along the
//! head's normal without flipping triangles; cutting the ball and pasting it back restores
//! every frame's volume.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

mod common;

use std::path::{Path, PathBuf};

use glam::Vec3;
use stf::core::clip::{FeatureClip, StampOptions};
use stf::core::edit::{paste_clip_frame, paste_clip_frame_with_stats, ClipEdit, PasteOptions};
use stf::core::extract::{extract, DiskSource, ExtractParams, FeatureSet, FrameSource};
use stf::core::io::{read_mesh, ReadOptions, Sequence};
use stf::core::mesh::measures::signed_volume;
use stf::core::project::{Operation, PreparedProject, Project};
use stf::core::synth::grid_plane;

fn drop_features(data: &Path) -> (Sequence, FeatureSet) {
    let seq = Sequence::open(&data.join("drop")).unwrap();
    let src = DiskSource {
        sequence: &seq,
        options: ReadOptions::default(),
    };
    let set = extract(
        &src,
        "drop",
        &ExtractParams::default(),
        &stf::core::Run::default(),
    )
    .unwrap();
    (seq, set)
}

fn clip_of(
    seq: &Sequence,
    set: &FeatureSet,
    ids: &[usize],
    frames: Option<(usize, usize)>,
) -> FeatureClip {
    let chosen: Vec<_> = ids
        .iter()
        .map(|&id| &set.features[set.position_of(stf::core::FeatureId(id)).unwrap()])
        .collect();
    let clip = FeatureClip::from_features(
        &chosen,
        "drop",
        set.characteristic_length,
        &StampOptions::default(),
        &stf::core::CpuKernels,
        |t| Ok(seq.load(t, &ReadOptions::default())?.0),
    )
    .unwrap();
    match frames {
        Some((a, b)) => FeatureClip {
            frames: clip
                .frames
                .into_iter()
                .filter(|f| (a..=b).contains(&f.source_frame))
                .collect(),
            ..clip
        },
        None => clip,
    }
}

/// The crown of `drop` (feature 3) at frame 12 pasted at the same place on the same 101²
/// grid flat and with a 4 mm ripple of 5 cm wavelength, without refinement: per vertex,
/// (result − target) on the rippled grid minus the same on the flat grid, RMS over the
/// footprint, relative to the ripple's RMS. 1 would mean the ripple is gone.
#[test]
fn the_crown_keeps_the_ripple_under_it() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let (seq, set) = drop_features(&data);
    let clip = clip_of(&seq, &set, &[3], Some((12, 12)));
    let origin = clip.base().unwrap().origin;
    let mut flat = grid_plane(101, 101, 1.0, 0.0, 0);
    for p in &mut flat.positions {
        *p += Vec3::new(origin.x - 0.5, origin.y - 0.5, 0.1);
    }
    let mut rippled = flat.clone();
    let k = std::f32::consts::TAU / 0.05;
    for p in &mut rippled.positions {
        p.z += 0.004 * (k * p.x).sin() * (k * p.y).cos();
    }
    let edit = ClipEdit {
        at: Some(Vec3::new(origin.x, origin.y, 0.1)),
        paste: PasteOptions {
            refine: false,
            ..PasteOptions::default()
        },
        ..ClipEdit::default()
    };
    let (a, sa) = paste_clip_frame_with_stats(&flat, &clip, &edit, 0).unwrap();
    let (b, _) = paste_clip_frame_with_stats(&rippled, &clip, &edit, 0).unwrap();
    assert!(sa.displaced > 200, "{sa:?}");
    let (mut se, mut ripple) = (0.0f64, 0.0f64);
    for i in 0..flat.vertex_count() {
        let moved = (a.positions[i] - flat.positions[i]).length() > 1e-6;
        if !moved {
            continue;
        }
        let d = (b.positions[i] - rippled.positions[i]) - (a.positions[i] - flat.positions[i]);
        se += d.length_squared() as f64;
        ripple += ((rippled.positions[i].z - flat.positions[i].z) as f64).powi(2);
    }
    let rel = (se / ripple).sqrt();
    eprintln!(
        "crown on the ripple: relative RMS {rel:.3} over {} displaced vertices",
        sa.displaced
    );
    assert!(rel <= 0.1, "relative RMS {rel}");
}

fn figure1(data: &Path) -> Project {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut p = Project::read(&root.join("examples/figure1/project.json")).unwrap();
    p.sources.get_mut("drop").unwrap().path = Some(data.join("drop"));
    p.target.path = Some(data.join("static/suzanne.ply"));
    p
}

/// Figure 1: the crown splash on the top of Suzanne's head and on her cheek. In the frames
/// where the crowns are stamps, every displaced vertex lies within the placed stamps' reach
/// of a paste point and the displacement is mostly along the head's normal there. The
/// crown's walls overhang (in the source, part of the patch faces against its base S'), so
/// some triangles turn over as they do on a flat plane; the curved head adds none (no more
/// than the same pastes on a plane), no triangle degenerates, and a stamp that does not
/// overhang (a smooth bump) turns no triangle at all on the head.
#[test]
fn figure1_splashes_land_on_the_head_along_its_normal() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let project = figure1(&data);
    let head = read_mesh(&data.join("static/suzanne.ply"), &ReadOptions::default())
        .unwrap()
        .0;
    let points: Vec<Vec3> = project
        .operations
        .iter()
        .filter_map(|op| match op {
            Operation::Paste { edit, .. } => edit.at,
            Operation::Cut { .. } => None,
        })
        .collect();
    let prepared =
        PreparedProject::prepare(project, Path::new("."), &stf_core::Run::default(), &|_| {})
            .unwrap();
    let vt = stf::core::mesh::VertexTriangles::build(&head);
    let normals = stf::core::mesh::measures::vertex_normals(&head, &vt);
    let (mut flipped, mut degenerate, mut displaced) = (0, 0, 0);
    let (mut along, mut total) = (0.0f64, 0.0f64);
    let mut farthest = 0f32;
    for t in [9usize, 11, 13, 15, 17, 19] {
        let (out, _) = prepared.load(t).unwrap();
        for (clip, edit) in &prepared.pastes {
            let (_, stats) = paste_clip_frame_with_stats(&head, clip, edit, t as i64).unwrap();
            flipped += stats.flipped;
            degenerate += stats.degenerate;
        }
        // Vertices of the head (the first ones; refinement and meshes append).
        for (i, p) in head.positions.iter().enumerate() {
            let d = out.positions[i] - *p;
            if d.length() < 1e-6 {
                continue;
            }
            displaced += 1;
            let near = points
                .iter()
                .map(|c| (*c - *p).length())
                .fold(f32::INFINITY, f32::min);
            farthest = farthest.max(near);
            along += d.dot(normals[i]).abs() as f64;
            total += d.length() as f64;
        }
    }
    let share = along / total;
    eprintln!(
        "figure 1: {displaced} displaced head vertices, farthest {farthest:.3} m from a paste \
         point, {:.0} % of the displacement along the normal, {flipped} flipped and \
         {degenerate} degenerate triangles",
        100.0 * share
    );
    assert!(displaced > 200);
    // The crowns are 0.45 and 0.35 of the source crown (about 0.5 m across).
    assert!(
        farthest < 0.16,
        "a vertex {farthest} m from both paste points moved"
    );
    assert!(
        share > 0.7,
        "only {share} of the displacement along the normal"
    );
    // The same pastes on a flat plane of the head's resolution: the flips that the
    // crown's own overhanging walls make there.
    let mut plane = grid_plane(120, 120, 0.6, 0.3, 3);
    for p in &mut plane.positions {
        *p += Vec3::new(-0.3, -0.3, 0.54);
    }
    let mut flat_flips = 0;
    for t in [9usize, 11, 13, 15, 17, 19] {
        for (clip, edit) in &prepared.pastes {
            let edit = ClipEdit {
                at: edit.at.map(|a| Vec3::new(a.x, a.y, 0.54)),
                rotate_deg: Vec3::ZERO,
                ..edit.clone()
            };
            let (_, s) = paste_clip_frame_with_stats(&plane, clip, &edit, t as i64).unwrap();
            flat_flips += s.flipped;
        }
    }
    eprintln!("the same on a flat plane: {flat_flips} flipped");
    assert!(
        flipped <= flat_flips,
        "{flipped} flips on the head, {flat_flips} on a plane"
    );
    assert_eq!(degenerate, 0);
    // A bump of 1.5 cm over 12 cm, on the top and on the cheek: not one triangle turns.
    let mut src = grid_plane(61, 61, 0.3, 0.0, 0);
    for p in &mut src.positions {
        let d = p.truncate() - glam::Vec2::splat(0.15);
        p.z = 0.015 * (-d.length_squared() / 0.0008).exp();
    }
    let patch: Vec<u32> = (0..src.vertex_count() as u32)
        .filter(|&v| {
            (src.positions[v as usize].truncate() - glam::Vec2::splat(0.15)).length() < 0.06
        })
        .collect();
    let (s_mesh, _) = stf::core::clip::sub_mesh(&src, &patch);
    let stamp = stf::core::clip::Stamp::build(
        &s_mesh,
        1.0,
        &StampOptions::default(),
        &stf::core::CpuKernels,
    )
    .unwrap();
    let bump = FeatureClip {
        source: stf::core::format::Text("bump".into()),
        source_characteristic_length: 1.0,
        features: vec![stf::core::FeatureId(0)],
        frames: vec![stf::core::clip::ClipFrame {
            source_frame: 0,
            parts: vec![stf::core::clip::ClipPart {
                feature: stf::core::clip::ClipFeatureIndex(0),
                rep: stf::core::clip::FrameRep::Stamp(Box::new(stamp)),
            }],
        }],
    };
    for at in &points {
        let edit = ClipEdit {
            at: Some(*at),
            ..ClipEdit::default()
        };
        let (_, s) = paste_clip_frame_with_stats(&head, &bump, &edit, 0).unwrap();
        eprintln!("bump at {at:?}: {s:?}");
        assert!(s.displaced > 20);
        assert_eq!((s.flipped, s.degenerate), (0, 0), "bump at {at:?}");
    }
}

/// Cutting the falling ball (feature 1) and pasting its clip back where and when it was:
/// in the frames where it is a closed mesh, every frame's volume is the source's again.
#[test]
fn the_ball_cut_and_pasted_back_restores_the_volume() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let (seq, set) = drop_features(&data);
    let ball = &set.features[set.position_of(stf::core::FeatureId(1)).unwrap()];
    let clip = clip_of(&seq, &set, &[1], None);
    let edit = ClipEdit::default();
    let mut worst = 0f64;
    for ff in ball.frames.iter().filter(|f| f.closed) {
        let t = ff.frame;
        let (source, _) = seq.load(t, &ReadOptions::default()).unwrap();
        let cut = stf::core::edit::cut_frame(&source, ff).unwrap();
        assert!(signed_volume(&cut) < signed_volume(&source) - 1e-3);
        let back = paste_clip_frame(&cut, &clip, &edit, t as i64).unwrap();
        let e = (signed_volume(&back) - signed_volume(&source)).abs();
        worst = worst.max(e);
    }
    eprintln!("ball cut and pasted back: worst volume difference {worst:.1e} m³");
    assert!(worst < 1e-9, "volume differs by {worst}");
}

/// A tall feature keeps its height: the Worthington jet of `drop` (feature 11) copied with
/// the default options (its column folds over its base, so it is kept as a vector stamp)
/// and pasted back where it was on the frame with its features cut reaches at least 90 %
/// of its source height at every frame where it stands taller than 10 cm.
#[test]
fn the_jet_keeps_its_height() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let (seq, set) = drop_features(&data);
    let jet = &set.features[set.position_of(stf::core::FeatureId(11)).unwrap()];
    let clip = clip_of(&seq, &set, &[11], None);
    let mut worst = f32::INFINITY;
    for ff in jet.frames.iter().filter(|f| !f.closed) {
        let t = ff.frame;
        let (source, _) = seq.load(t, &ReadOptions::default()).unwrap();
        let top = ff
            .vertices
            .iter()
            .map(|&v| source.positions[v as usize].z)
            .fold(f32::MIN, f32::max);
        let cut = stf::core::edit::cut_frame(&source, ff).unwrap();
        let base = ff
            .vertices
            .iter()
            .map(|&v| cut.positions[v as usize].z)
            .fold(f32::MAX, f32::min);
        if top - base < 0.1 {
            continue;
        }
        let when = ClipEdit {
            frame: clip.start() as i64,
            ..ClipEdit::default()
        };
        let (back, stats) = paste_clip_frame_with_stats(&cut, &clip, &when, t as i64).unwrap();
        // The top of what the paste moved or added.
        let pasted = back
            .positions
            .iter()
            .enumerate()
            .filter(|&(i, p)| {
                cut.positions
                    .get(i)
                    .is_none_or(|q| (*p - *q).length() > 1e-6)
            })
            .map(|(_, p)| p.z)
            .fold(f32::MIN, f32::max);
        let vector = clip
            .frames
            .iter()
            .find(|f| f.source_frame == t)
            .is_some_and(|f| {
                f.parts.iter().any(
                    |p| matches!(&p.rep, stf::core::clip::FrameRep::Stamp(s) if s.vector.is_some()),
                )
            });
        eprintln!("frame {t}: vector {vector}, {stats:?}");
        let share = (pasted - base) / (top - base);
        eprintln!(
            "jet at frame {t}: source top {top:.3}, pasted {pasted:.3} ({:.0} %)",
            100.0 * share
        );
        worst = worst.min(share);
    }
    assert!(worst.is_finite(), "no tall jet frame");
    assert!(worst >= 0.9, "the jet keeps only {worst} of its height");
    // On Figure 9's plane (176² vertices over 2 m) at source frame 22, heights along the
    // stamp's normal from its origin (the stamp lands with its origin on the plane): the
    // source jet's top against the pasted one's.
    let mut plane = grid_plane(176, 176, 2.0, 0.0, 0);
    for p in &mut plane.positions {
        p.z = 0.15;
    }
    let edit = ClipEdit {
        at: Some(Vec3::new(1.0, 1.0, 0.15)),
        ..ClipEdit::default()
    };
    let k = 22 - clip.start();
    let (out, stats) = paste_clip_frame_with_stats(&plane, &clip, &edit, k as i64).unwrap();
    let top = out.positions.iter().map(|p| p.z).fold(f32::MIN, f32::max) - 0.15;
    let stf::core::clip::FrameRep::Stamp(stamp) = &clip.frames[k].parts[0].rep else {
        panic!("the jet is a stamp at frame 22");
    };
    let (source, _) = seq.load(22, &ReadOptions::default()).unwrap();
    let src_top = jet
        .at(22)
        .unwrap()
        .vertices
        .iter()
        .map(|&v| (source.positions[v as usize] - stamp.origin).dot(stamp.normal))
        .fold(f32::MIN, f32::max);
    eprintln!("jet on the plane at source frame 22: {top:.3} of {src_top:.3} m, {stats:?}");
    assert!(top >= 0.9 * src_top, "{top} of {src_top}");
}
