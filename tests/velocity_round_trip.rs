//! Per-vertex attributes through cut and paste (ARCHITECTURE.md D17): a PLY sequence with
//! `velocity_x/y/z` and another float property, its ball cut and pasted elsewhere, keeps
//! the target's values bit for bit wherever the edit did not touch a vertex, and the
//! pasted ball carries its own velocity, from its motion in the clip.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::collections::HashMap;
use std::path::Path;

use glam::Vec3;
use stf::core::extract::FramesInMemory;
use stf::core::io::output::{write_frames, FrameNaming, FramesOutput};
use stf::core::io::{read_mesh_attributed, MeshFormat, ReadOptions};
use stf::core::mesh::attributes::VertexAttributes;
use stf::core::project::{ClipRef, Operation, Procedural, Project, SequenceSpec};
use stf::core::session::{EditSession, SequenceId};
use stf::core::TriMesh;

/// The target's made-up flow: a swirl with a "temperature" that is the vertex index.
fn flow(m: &TriMesh) -> VertexAttributes {
    VertexAttributes {
        names: ["velocity_x", "velocity_y", "velocity_z", "temperature"]
            .map(String::from)
            .to_vec(),
        columns: vec![
            m.positions.iter().map(|p| -p.y).collect(),
            m.positions.iter().map(|p| p.x).collect(),
            m.positions.iter().map(|p| 0.1 * p.z).collect(),
            (0..m.positions.len()).map(|i| i as f32).collect(),
        ],
    }
}

fn tmp(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("stf-velocity-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The demo splash of `frames` frames with [`flow`] written as PLY into `dir/fluid`: as
/// `fluid.NNNN.ply` numbered from `first`, or as the demo's own `frame_0000.ply ...`.
fn demo_with_flow(dir: &Path, frames: usize, first: Option<i64>) -> std::path::PathBuf {
    let demo = SequenceSpec::generated(Procedural::Drop {
        frames,
        cell: 0.025,
    })
    .open(Path::new(""))
    .unwrap();
    let meshes: Vec<(TriMesh, VertexAttributes)> = (0..frames)
        .map(|t| {
            let m = demo.load(t).unwrap().0;
            let a = flow(&m);
            (m, a)
        })
        .collect();
    let input = dir.join("fluid");
    std::fs::create_dir_all(&input).unwrap();
    let mut numbered = FramesInMemory::of_source(demo.as_ref(), meshes);
    let mut out = FramesOutput::new(&input, MeshFormat::Ply);
    if let Some(first) = first {
        numbered.first_number = first;
        out.naming = Some(FrameNaming {
            prefix: "fluid.".into(),
            ..FrameNaming::default()
        });
    }
    write_frames(&numbered, &out, &|| {}).unwrap();
    input
}

#[test]
fn velocities_survive_cut_and_paste_and_pasted_parts_carry_their_own() {
    let dir = tmp("round-trip");
    // The demo splash as fluid.1001.ply ... fluid.1010.ply with velocities.
    let input = demo_with_flow(&dir, 10, Some(1001));
    let read = |p: &Path| read_mesh_attributed(p, &ReadOptions::default()).unwrap();
    let (m, _, a) = read(&input.join("fluid.1001.ply"));
    assert_eq!(a, flow(&m), "PLY keeps every column bit for bit");

    // Cut the falling ball and paste it again, shifted, from frame 1004 on.
    let mut project = Project::on_target(SequenceSpec::files("fluid"));
    project.output.fps = Some(30.0);
    let mut session = EditSession::open(project.clone(), &dir).unwrap();
    let set = session
        .features(&SequenceId::Target, &stf::core::Run::default())
        .unwrap();
    let ball = set
        .features
        .iter()
        .filter(|f| f.start() == 0)
        .max_by(|a, b| a.frames[0].centroid.z.total_cmp(&b.frames[0].centroid.z))
        .unwrap()
        .id;
    project.operations = vec![
        Operation::Cut {
            features: vec![ball],
        },
        Operation::Paste {
            clip: ClipRef::Features {
                sequence: None,
                features: vec![ball],
                stamp: Default::default(),
            },
            edit: Box::new(stf::core::edit::ClipEdit {
                at: None,
                frame: 1004,
                ..Default::default()
            }),
        },
    ];
    // Moved sideways so that the pasted ball is not where the cut one was.
    if let Operation::Paste { edit, .. } = &mut project.operations[1] {
        edit.at = Some(Vec3::new(0.25, 0.2, 0.0) + ball_anchor(&set, ball));
        edit.align = false;
    }
    session.set_project(project).unwrap();
    let edited = dir.join("edited");
    export(&mut session, &edited, MeshFormat::Ply);

    let mut untouched = 0;
    let mut pasted = Vec::new();
    for n in 1001..=1010 {
        let name = format!("fluid.{n}.ply");
        let (src, _, src_attrs) = read(&input.join(&name));
        let (got, _, got_attrs) = read(&edited.join(&name));
        assert!(got_attrs.fits(got.positions.len()), "{name}");
        assert_eq!(got_attrs.names, src_attrs.names, "{name}");
        let at: HashMap<[u32; 3], usize> = src
            .positions
            .iter()
            .enumerate()
            .map(|(i, p)| (p.to_array().map(f32::to_bits), i))
            .collect();
        let v_src = src_attrs.velocities().unwrap();
        let v_got = got_attrs.velocities().unwrap();
        for (k, p) in got.positions.iter().enumerate() {
            match at.get(&p.to_array().map(f32::to_bits)) {
                Some(&i) => {
                    // Untouched: every column bit for bit.
                    for c in 0..4 {
                        assert_eq!(
                            got_attrs.columns[c][k].to_bits(),
                            src_attrs.columns[c][i].to_bits(),
                            "{name} vertex {k}"
                        );
                    }
                    untouched += 1;
                }
                None if n >= 1004 && v_got[k] != v_src[0] => pasted.push((n, *p, v_got[k])),
                None => {}
            }
        }
    }
    assert!(untouched > 10_000, "{untouched} untouched vertices");
    // The pasted ball falls: its own velocity points down, about as fast as the demo's
    // ball falls at 30 frames per second, and unlike the target's swirl there.
    let falling: Vec<_> = pasted
        .iter()
        .filter(|(n, p, _)| (1004..=1006).contains(n) && p.z > 0.3)
        .collect();
    assert!(
        falling.len() > 100,
        "{} pasted ball vertices",
        falling.len()
    );
    for (n, p, v) in &falling {
        assert!(v.z < -0.5, "frame {n}: pasted vertex at {p} moves {v}");
        assert!((v.x.abs() + v.y.abs()) < 0.2 * v.z.abs(), "frame {n}: {v}");
    }
    let mean = falling.iter().map(|(_, _, v)| *v).sum::<Vec3>() / falling.len() as f32;
    eprintln!(
        "{untouched} untouched vertices bit for bit; the pasted ball falls at {mean} per second"
    );

    // USD output carries the same velocities, one per point, per sample.
    let usda = dir.join("edited.usda");
    export(&mut session, &usda, MeshFormat::Usda);
    let seq = stf::core::io::usd::parse_usda(&std::fs::read_to_string(&usda).unwrap()).unwrap();
    assert_eq!(seq.frames.len(), 10);
    for f in &seq.frames {
        let v = f.velocities.as_ref().expect("velocities in every sample");
        assert_eq!(v.len(), f.positions.len());
    }
    // Read back as a sequence, the USD's velocities are the PLY output's, bit for bit.
    let back = SequenceSpec::files(&usda).open(Path::new("")).unwrap();
    for t in 0..10 {
        let (_, _, a) = back.load_attributed(t).unwrap();
        let (_, _, b) = read(&edited.join(format!("fluid.{}.ply", 1001 + t)));
        assert_eq!(a.velocities(), b.velocities(), "frame {}", 1001 + t);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Writes `session`'s edited frames to `path` in `format`, as `stf apply` does.
fn export(session: &mut EditSession, path: &Path, format: MeshFormat) {
    session
        .write_frames(
            FramesOutput::new(path, format),
            &[],
            &stf::core::Run::default(),
            &|_| {},
        )
        .unwrap();
}

/// Where the clip of `ball` is anchored (its first frame's centroid).
fn ball_anchor(set: &stf::core::FeatureSet, ball: stf::core::FeatureId) -> Vec3 {
    let f = &set.features[set.position_of(ball).unwrap()];
    f.frames[0].centroid.as_vec3()
}

#[test]
fn a_pasted_stamp_adds_the_motion_of_its_displacement() {
    let dir = tmp("stamp");
    let input = demo_with_flow(&dir, 16, None);

    // An open feature after the impact (a rim, copied as stamps), pasted one frame later
    // over the pool beside it.
    let mut project = Project::on_target(SequenceSpec::files("fluid"));
    let mut session = EditSession::open(project.clone(), &dir).unwrap();
    let set = session
        .features(&SequenceId::Target, &stf::core::Run::default())
        .unwrap();
    let rim = set
        .features
        .iter()
        .filter(|f| f.start() >= 5 && f.frames.iter().all(|x| !x.closed) && f.len() >= 4)
        .max_by_key(|f| f.frames.iter().map(|x| x.vertices.len()).sum::<usize>())
        .expect("an open feature after the impact");
    project.operations = vec![Operation::Paste {
        clip: ClipRef::Features {
            sequence: None,
            features: vec![rim.id],
            stamp: Default::default(),
        },
        edit: Box::new(stf::core::edit::ClipEdit {
            frame: rim.start() as i64 + 1,
            ..Default::default()
        }),
    }];
    session.set_project(project).unwrap();
    let edited = dir.join("edited");
    export(&mut session, &edited, MeshFormat::Ply);
    let read = |p: &Path| read_mesh_attributed(p, &ReadOptions::default()).unwrap();
    let mut moved = 0;
    let mut fastest = 0f32;
    for t in rim.start() + 1..16 {
        let name = format!("frame_{t:04}.ply");
        let (src, _, a) = read(&input.join(&name));
        let (got, _, b) = read(&edited.join(&name));
        let (va, vb) = (a.velocities().unwrap(), b.velocities().unwrap());
        // A stamp keeps the target's vertices in place, in order, moved by at most its
        // amplitude; refinement appends.
        assert!(got.positions.len() >= src.positions.len());
        for i in 0..src.positions.len() {
            let d = got.positions[i].distance(src.positions[i]);
            assert!(d < 0.3, "{name} vertex {i} moved {d}");
            if d == 0.0 {
                assert_eq!(vb[i], va[i], "{name} vertex {i}: untouched");
            } else {
                moved += 1;
                fastest = fastest.max((vb[i] - va[i]).length());
            }
        }
    }
    assert!(moved > 100, "{moved} displaced vertices");
    // The rim grows and falls back: its displacement moves at a liquid's speeds.
    assert!(
        fastest > 0.05 && fastest < 20.0,
        "fastest displacement motion {fastest}"
    );
    eprintln!("{moved} displaced vertex-frames; fastest displacement motion {fastest} per second");
    let _ = std::fs::remove_dir_all(&dir);
}
