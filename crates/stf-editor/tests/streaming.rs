//! The editor streams its frames (issue 15): opening and scrubbing a sequence of 200
//! frames takes no more memory than one of 50, counted by this test binary's allocator,
//! and the frame cache stays within its budget. With every frame in memory (as before),
//! the 150 more frames would add about 14 MB.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use stf_core::io::MeshFormat;
use stf_core::project::SequenceSpec;
use stf_editor::{Command, Document, EditorState};

mod common;
use common::{settle_state, tmp};

#[path = "../../stf-core/tests/support/counting_alloc.rs"]
mod counting_alloc;

/// `n` PLY frames of a sphere of 2,562 vertices (92 kB in memory) drifting along x.
fn spheres(dir: &Path, n: usize) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let sphere = stf_core::synth::icosphere(0.5, 4);
    for t in 0..n {
        let mut m = sphere.clone();
        for p in &mut m.positions {
            p.x += 0.01 * t as f32;
        }
        stf_core::io::write_mesh(&dir.join(format!("frame_{t:04}.ply")), &m, MeshFormat::Ply)
            .unwrap();
    }
    dir.to_path_buf()
}

fn settle(s: &mut EditorState, budget: usize) {
    settle_state(s, Duration::from_secs(300), |s| {
        let c = s.cache_stats().unwrap_or_default();
        assert!(c.bytes <= budget, "{c:?}");
    });
}

/// Opens `seq` under `budget`, waits for the extraction, then plays it through every
/// third frame and scrubs back: the peak of live heap bytes over all of it.
fn peak_while_scrubbing(seq: &Path, n: usize, budget: usize) -> usize {
    let baseline = counting_alloc::start();
    {
        let spec = SequenceSpec {
            path: Some(seq.to_path_buf()),
            ..Default::default()
        };
        let mut s = EditorState::new(
            Document::on_target(spec.clone(), PathBuf::from(".")),
            Arc::new(stf_core::CpuKernels),
            Arc::new(|| {}),
        );
        s.set_cache_budget(budget);
        s.load(Document::on_target(spec, PathBuf::from(".")), None);
        settle(&mut s, budget);
        assert_eq!(s.frame_count(), n);
        assert!(s.features_are_current());
        for t in (0..n).step_by(3).chain((0..n).rev().step_by(11)) {
            s.apply(Command::SetFrame(t)).unwrap();
            settle(&mut s, budget);
            let f = s.source_frame(t).expect("the shown frame is read");
            assert_eq!(f.mesh.vertex_count(), 2562);
            assert!(s.detection_is_current());
        }
    }
    counting_alloc::peak_since(baseline)
}

#[test]
fn scrubbing_200_frames_takes_the_memory_of_50() {
    let dir = tmp("streaming");
    let frame = 2562 * 12 + 5120 * 12;
    let budget = 10 * frame;
    let short = peak_while_scrubbing(&spheres(&dir.join("short"), 50), 50, budget);
    let long = peak_while_scrubbing(&spheres(&dir.join("long"), 200), 200, budget);
    eprintln!(
        "peak live heap: {short} B with 50 frames, {long} B with 200 (budget {budget} B, \
         one frame {frame} B)"
    );
    // What grows with the length is the extraction's per-frame summaries (about 100 B a
    // frame here): 150 frames more may add 1 MB, where frames kept in memory would add 14.
    assert!(
        long <= short + (1 << 20),
        "{long} B for 200 frames against {short} B for 50"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
