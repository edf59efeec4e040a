//! Copy and paste speed on the real `drop` scene: copying the crown splash with its
//! droplets (features 1, 3, 11, 13, 16, 19, 20, 21, 24, 29 at the default parameters) as one
//! clip, and pasting it, 2× slower, into the 72-frame `drop` sequence itself at another
//! place (each target frame has about 20k vertices).
//!
//! `cargo bench -p stf-core --bench paste`. Skipped with a message without the data.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: failures may panic

mod common;

use common::data_dir;
use criterion::{criterion_group, criterion_main, Criterion};
use glam::Vec3;
use stf_core::clip::{FeatureClip, StampOptions};
use stf_core::edit::{paste_clip_frame, ClipEdit};
use stf_core::extract::{extract, DiskSource, ExtractParams};
use stf_core::io::{ReadOptions, Sequence};

const CROWN: [usize; 10] = [1, 3, 11, 13, 16, 19, 20, 21, 24, 29];

fn benches(c: &mut Criterion) {
    let Some(data) = data_dir() else { return };
    let seq = Sequence::open(&data.join("drop")).expect("drop sequence");
    let opts = ReadOptions::default();
    let src = DiskSource {
        sequence: &seq,
        options: opts,
    };
    let set = extract(
        &src,
        "drop",
        &ExtractParams::default(),
        &stf_core::Run::default(),
    )
    .expect("extract");
    let features: Vec<_> = CROWN
        .iter()
        .filter_map(|&id| {
            set.features
                .iter()
                .find(|f| f.id == stf_core::FeatureId(id))
        })
        .collect();
    let frames: Vec<_> = (0..seq.len())
        .map(|t| seq.load(t, &opts).expect("frame").0)
        .collect();
    let copy = || {
        FeatureClip::from_features(
            &features,
            "drop",
            set.characteristic_length,
            &StampOptions::default(),
            &stf_core::CpuKernels,
            |t| Ok(frames[t].clone()),
        )
        .expect("copy")
    };
    let mut g = c.benchmark_group("crown");
    g.sample_size(10);
    g.bench_function("copy_clip", |b| b.iter(copy));
    let clip = copy();
    // On the pool beside where the splash was (the base, its first stamp, lands there).
    let base = clip.base().expect("the crown has stamps").origin;
    let edit = ClipEdit {
        at: Some(base + Vec3::new(0.2, -0.15, 0.0)),
        time_scale: 2.0,
        ..Default::default()
    };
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
