//! Interaction latency of the editor, headless on wgpu (lavapipe without a GPU):
//! - a γ change to the updated current frame: detection of the frame (geometry cached),
//!   its colours, the view's vertex data and one UI pass; then the same with the frame
//!   rendered (egui and the 3D view, read back);
//! - playback: one step of the timeline with its rendering, as frames per second.
//!
//! On the real `drop` scene (20k vertices per frame) when `../shared/data` or `STF_DATA`
//! has it, else the built-in demo. `cargo bench -p stf-editor --bench editor`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // a benchmark: failures may panic

use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use stf_editor::{Command, Options};

#[path = "../../stf-core/benches/common/mod.rs"]
mod common;
#[path = "../tests/common/mod.rs"]
mod editor_support;

fn data() -> Option<PathBuf> {
    common::data_dir()
        .map(|d| d.join("drop"))
        .filter(|d| d.is_dir())
}

fn bench(c: &mut Criterion) {
    if let Err(e) = stf_gpu::GpuContext::shared() {
        eprintln!("skipping the editor benchmarks: {e}");
        return;
    }
    let input = data();
    eprintln!(
        "input: {}",
        input
            .as_ref()
            .map_or("the built-in demo".into(), |p| p.display().to_string())
    );
    let mut h = editor_support::build_harness(Options {
        input,
        frame: Some(30),
        ..Default::default()
    });
    let start = Instant::now();
    while !h.state().is_idle() && start.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(10));
        h.step();
    }
    h.run_steps(2);
    let _ = h.render();

    // The same detection outside the UI, for comparison.
    if let Some(dir) = data() {
        let seq = stf_core::io::Sequence::open(&dir).expect("drop");
        let (m, _) = seq.load(30, &Default::default()).expect("frame 30");
        let g = stf_core::detect::FrameGeometry::build(&m);
        let p = stf_core::extract::ExtractParams::default();
        c.bench_function("detect_frame_20k_alone", |b| {
            b.iter(|| stf_core::detect::detect(&m, &g, 30, &p.detect, &stf_core::Run::default()))
        });
    }
    eprintln!("idle before the γ benchmark: {}", h.state().is_idle());
    // A new γ every iteration: the session keeps recent detections, so a value seen
    // before would be a cache hit, not a detection.
    let mut k = 0u32;
    let mut next_gamma = move || {
        k += 1;
        12.0 + (k % 4000) as f32 * 1e-4
    };
    for (name, render) in [
        ("gamma_change_to_updated_frame", false),
        ("gamma_change_to_rendered_frame", true),
    ] {
        c.bench_function(name, |b| {
            b.iter(|| {
                let mut d = h.state().state.doc.project.extract.detect.clone();
                d.gamma = next_gamma();
                let _ = h.state_mut().state.apply(Command::SetDetection(d));
                h.step();
                if render {
                    let _ = h.render();
                }
            })
        });
    }
    eprintln!(
        "detection of the current frame alone: {:.2} ms",
        h.state().state.last_detect_ms()
    );

    h.state_mut().view.playing = true;
    h.state_mut().view.fps = 120.0;
    let mut g = c.benchmark_group("playback");
    g.sample_size(20);
    g.bench_function("step_and_render", |b| {
        b.iter(|| {
            // Advance one frame per iteration whatever the wall clock says.
            let _ = h
                .state_mut()
                .state
                .apply(Command::Step { by: 1, wrap: true });
            h.step();
            let _ = h.render();
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
