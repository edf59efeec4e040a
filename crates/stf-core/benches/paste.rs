//! Copy and paste speed on the real `drop` scene: copying the crown splash with its
//! droplets as one clip, and pasting it, 2× slower, into the 72-frame `drop` sequence
//! itself at another place (each target frame has about 20k vertices; the scene is
//! `crown`'s).
//!
//! `cargo bench -p stf-core --bench paste`. Skipped with a message without the data.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: failures may panic

mod common;
mod crown;

use common::data_dir;
use criterion::{criterion_group, criterion_main, Criterion};
use crown::{beside, CrownScene};
use stf_core::edit::paste_clip_frame;

fn benches(c: &mut Criterion) {
    let Some(data) = data_dir() else { return };
    let scene = CrownScene::open(&data.join("drop")).expect("drop sequence");
    let frames = &scene.frames;
    let mut g = c.benchmark_group("crown");
    g.sample_size(10);
    g.bench_function("copy_clip", |b| b.iter(|| scene.copy().expect("copy")));
    let clip = scene.copy().expect("copy");
    let edit = beside(&clip).expect("the crown has stamps");
    // One frame of each kind: crown ring (clip frame 12), jet (22), droplets (30); odd
    // target frames fall between clip frames and blend two stamps.
    for (name, t) in [
        ("paste_frame_crown", 24),
        ("paste_frame_crown_blended", 25),
        ("paste_frame_jet", 44),
        ("paste_frame_jet_blended", 45),
        ("paste_frame_droplets", 60),
    ] {
        // The output's fingerprint: a change meant to keep the output bit for bit keeps it.
        let out = paste_clip_frame(&frames[t], &clip, &edit, t as i64).expect("paste");
        eprintln!(
            "{name}: {} vertices, fingerprint {:016x}",
            out.vertex_count(),
            fingerprint(&out)
        );
        g.bench_function(name, |b| {
            b.iter(|| paste_clip_frame(&frames[t], &clip, &edit, t as i64).expect("paste"))
        });
    }
    g.bench_function("paste_72_frames", |b| {
        b.iter(|| {
            for (t, f) in frames.iter().enumerate() {
                paste_clip_frame(f, &clip, &edit, t as i64).expect("paste");
            }
        })
    });
    g.finish();
}

/// FNV-1a over the positions' bits and the triangles.
fn fingerprint(m: &stf_core::mesh::TriMesh) -> u64 {
    let words = m
        .positions
        .iter()
        .flat_map(|p| p.to_array().map(f32::to_bits))
        .chain(m.triangles.iter().flatten().copied());
    words.fold(0xcbf2_9ce4_8422_2325, |h, w| {
        w.to_le_bytes()
            .iter()
            .fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
    })
}

criterion_group!(paste, benches);
criterion_main!(paste);
