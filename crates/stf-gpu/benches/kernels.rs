//! GPU against CPU per frame: Eq. 1–3 on a real `drop` frame (20k vertices) and on the
//! same frame subdivided three times (1.3M vertices), and the stamp raster of the crown.
//!
//! `cargo bench -p stf-gpu --bench kernels`. The adapter is printed first; on lavapipe
//! (Mesa's software Vulkan) the "GPU" runs on the same CPU cores. After the criterion
//! groups, the per-step cost of Eq. 2 on the 1.3M-vertex frame is estimated from
//! (time at β = 100 − time at β = 0) / 100 and set against the memory traffic of one step.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: failures may panic

#[path = "../../stf-core/benches/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use stf_core::detect::{DetectParams, FrameGeometry};
use stf_core::io::{ReadOptions, Sequence};
use stf_core::kernels::{CpuKernels, Kernels, StampProjection};
use stf_core::mesh::subdivide::subdivide_midpoint;
use stf_core::TriMesh;
use stf_gpu::{GpuContext, GpuKernels};

fn frame() -> TriMesh {
    match common::data_dir() {
        Some(d) => {
            let seq = Sequence::open(&d.join("drop")).expect("open drop");
            // The whole scene, or only frame_0030.ply (scripts/gpu-bench.sh).
            let t = if seq.len() > 30 { 30 } else { 0 };
            seq.load(t, &ReadOptions::default()).expect("frame 30").0
        }
        // Without the data, a sphere of about the same size.
        None => stf_core::synth::icosphere(0.5, 5),
    }
}

fn params(beta: usize) -> DetectParams {
    DetectParams {
        beta,
        morphology: vec![],
        ..DetectParams::default()
    }
}

fn bench(c: &mut Criterion) {
    let context = match GpuContext::shared() {
        Ok(ctx) => ctx,
        Err(e) => {
            eprintln!("skipping the GPU benchmarks: {e}");
            return;
        }
    };
    eprintln!("adapter: {}", context.describe());
    let gpu = GpuKernels {
        context: context.clone(),
    };
    let small = frame();
    // Three midpoint subdivisions of the 20k frame: 1.3M vertices.
    let mut big = small.clone();
    while big.vertex_count() < 1_000_000 {
        big = subdivide_midpoint(&big);
    }
    let gs = FrameGeometry::build(&small);
    let gb = FrameGeometry::build(&big);
    eprintln!(
        "frames: {} and {} vertices ({} adjacency entries)",
        small.vertex_count(),
        big.vertex_count(),
        gb.laplacian.adjacency.neighbors.len()
    );

    let mut g = c.benchmark_group("detect_20k_beta10");
    g.bench_function("cpu", |b| {
        b.iter(|| CpuKernels.detect_region(&small, &gs, &params(10)))
    });
    g.bench_function("gpu", |b| {
        b.iter(|| gpu.detect_region(&small, &gs, &params(10)))
    });
    g.finish();

    let mut g = c.benchmark_group("detect_1.3M_beta100");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("cpu", |b| {
        b.iter(|| CpuKernels.detect_region(&big, &gb, &params(100)))
    });
    g.bench_function("gpu", |b| {
        b.iter(|| gpu.detect_region(&big, &gb, &params(100)))
    });
    g.finish();

    // Batches overlap upload, compute and readback of consecutive frames.
    let frames: Vec<(&TriMesh, &FrameGeometry)> = (0..8).map(|_| (&small, &gs)).collect();
    let mut g = c.benchmark_group("detect_8x20k_batch_beta10");
    g.bench_function("gpu_batch", |b| {
        b.iter(|| context.detect_regions(&frames, &params(10)))
    });
    g.bench_function("gpu_one_by_one", |b| {
        b.iter(|| {
            for (m, geo) in &frames {
                let _ = context.detect_region(m, geo, &params(10));
            }
        })
    });
    g.finish();

    // The stamp raster of a 512 × 512 grid over the frame's top half, projected on z.
    let pts: Vec<glam::Vec2> = small.positions.iter().map(|p| p.truncate()).collect();
    let depth: Vec<f32> = small.positions.iter().map(|p| p.z).collect();
    let attrs: Vec<[f32; 7]> = small
        .positions
        .iter()
        .map(|p| [p.x, p.y, p.z, 0.0, 0.0, 1.0, p.z])
        .collect();
    let bb = small.bounding_box();
    let grid = stf_core::clip::raster::Grid {
        min: bb.min.truncate(),
        max: bb.max.truncate(),
        nx: 512,
        ny: 512,
    };
    let mut g = c.benchmark_group("stamp_raster_512");
    let projected = StampProjection {
        points: &pts,
        depth: &depth,
        attributes: &attrs,
        triangles: &small.triangles,
    };
    g.bench_function("cpu", |b| {
        b.iter(|| CpuKernels.rasterize_stamp(&grid, &projected))
    });
    g.bench_function("gpu", |b| b.iter(|| gpu.rasterize_stamp(&grid, &projected)));
    g.finish();

    // Per-step cost of Eq. 2 on the device, upload and readback cancelling out.
    let time = |beta: usize| {
        let _ = context.detect_region(&big, &gb, &params(beta));
        let reps = 5;
        let t = Instant::now();
        for _ in 0..reps {
            let _ = context.detect_region(&big, &gb, &params(beta));
        }
        t.elapsed().as_secs_f64() / reps as f64
    };
    let (t0, t100) = (time(0), time(100));
    let step = (t100 - t0) / 100.0;
    let n = big.vertex_count() as f64;
    let nnz = gb.laplacian.adjacency.neighbors.len() as f64;
    // Per step: offsets, f_i read and written (4 B each per vertex), neighbour index and
    // weight per entry (8 B), the gathered f_j counted once per vertex.
    let bytes = 16.0 * n + 8.0 * nnz;
    eprintln!(
        "1.3M frame on {}: curvature + 100 steps {:.1} ms (with upload and readback), \
         β = 0 {:.1} ms, one step {:.3} ms, {:.0} MB per step, {:.1} GB/s",
        context.info.name,
        1e3 * t100,
        1e3 * t0,
        1e3 * step,
        bytes / 1e6,
        bytes / step.max(1e-12) / 1e9
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
