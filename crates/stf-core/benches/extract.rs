//! Extraction speed on the real `drop` scene and on a 1.3M-vertex frame.
//!
//! `cargo bench -p stf-core --bench extract`. The real data is found through `STF_DATA` or
//! at `../shared/data` beside the repository; benchmarks that need it are skipped (with a
//! message) when it is absent.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: failures may panic

mod common;

use common::data_dir;
use criterion::{criterion_group, criterion_main, Criterion};
use stf_core::aggregate::{aggregate, AggregateParams, Assignment};
use stf_core::detect::{detect, FrameGeometry};
use stf_core::extract::{analyze_frame, extract, DiskSource, ExtractParams};
use stf_core::io::{read_mesh, ReadOptions, Sequence};
use stf_core::mesh::subdivide::subdivide_midpoint;

fn benches(c: &mut Criterion) {
    // The motion tracker on the mixed spray (40 frames, about 750 droplets in all).
    let spray = stf_core::synth::SprayScene::generate(stf_core::synth::SprayKind::Mixed, 40, 1000);
    let params = ExtractParams::default();
    let spray_frames: Vec<_> = (0..spray.frames)
        .map(|t| {
            analyze_frame(&spray.frame(t), t, &params, &stf_core::Run::default())
                .expect("analyze")
                .1
        })
        .collect();
    let mut g = c.benchmark_group("spray_mixed_40_frames");
    g.bench_function("aggregate_motion", |b| {
        b.iter(|| {
            aggregate(spray_frames.clone(), 4.3, &AggregateParams::default()).expect("aggregate")
        })
    });
    g.bench_function("aggregate_paper", |b| {
        b.iter(|| {
            aggregate(spray_frames.clone(), 4.3, &AggregateParams::paper()).expect("aggregate")
        })
    });
    g.finish();

    let Some(data) = data_dir() else { return };
    let drop = data.join("drop");
    let params = ExtractParams::default();

    let mut g = c.benchmark_group("drop");
    g.sample_size(10);
    let seq = Sequence::open(&drop).expect("drop sequence");
    g.bench_function("extract_72_frames", |b| {
        b.iter(|| {
            let src = DiskSource {
                sequence: &seq,
                options: ReadOptions::default(),
            };
            extract(&src, "drop", &params, &stf_core::Run::default()).expect("extract")
        })
    });
    let frame = drop.join("frame_0030.ply");
    g.bench_function("read_frame_30", |b| {
        b.iter(|| read_mesh(&frame, &ReadOptions::default()).expect("read"))
    });
    let (mesh, _) = read_mesh(&frame, &ReadOptions::default()).expect("read");
    g.bench_function("geometry_frame_30", |b| {
        b.iter(|| FrameGeometry::build(&mesh))
    });
    let geo = FrameGeometry::build(&mesh);
    g.bench_function("detect_frame_30", |b| {
        b.iter(|| {
            detect(&mesh, &geo, 30, &params.detect, &stf_core::Run::default()).expect("detect")
        })
    });
    g.bench_function("analyze_frame_30", |b| {
        b.iter(|| analyze_frame(&mesh, 30, &params, &stf_core::Run::default()).expect("analyze"))
    });

    let mut per_frame = Vec::new();
    for t in 0..seq.len() {
        let (m, _) = seq.load(t, &ReadOptions::default()).expect("load");
        per_frame.push(
            analyze_frame(&m, t, &params, &stf_core::Run::default())
                .expect("analyze")
                .1,
        );
    }
    g.bench_function("aggregate_motion", |b| {
        b.iter(|| {
            aggregate(per_frame.clone(), 1.5589, &AggregateParams::default()).expect("aggregate")
        })
    });
    for a in [Assignment::Greedy, Assignment::Optimal] {
        let p = AggregateParams {
            assignment: a,
            ..AggregateParams::paper()
        };
        g.bench_function(format!("aggregate_paper_{a:?}").to_lowercase(), |b| {
            b.iter(|| aggregate(per_frame.clone(), 1.5589, &p).expect("aggregate"))
        });
    }
    g.finish();

    let mut big = mesh.clone();
    for _ in 0..3 {
        big = subdivide_midpoint(&big);
    }
    let mut g = c.benchmark_group(format!(
        "drop_frame_30_subdivided_{}k_vertices",
        big.vertex_count() / 1000
    ));
    g.sample_size(10);
    g.bench_function("analyze", |b| {
        b.iter(|| analyze_frame(&big, 0, &params, &stf_core::Run::default()).expect("analyze"))
    });
    g.bench_function("geometry", |b| b.iter(|| FrameGeometry::build(&big)));
    g.finish();
}

criterion_group!(extract_benches, benches);
criterion_main!(extract_benches);
