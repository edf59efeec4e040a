//! Blender's own liquid cache as a sequence: the Mantaflow `.bobj.gz` mesh cache of
//! `shared/data/mantaflow_cache` (30 frames) read in Blender's world space, numbered as
//! Blender numbers them, and extracted.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

mod common;

use stf::core::extract::{extract, ExtractParams};
use stf::core::project::SequenceSpec;

#[test]
fn mantaflow_cache_reads_as_blenders_frames_1_to_30_and_extracts() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = data.join("mantaflow_cache");
    // The cache folder as Blender names it; its mesh/ subfolder is the same sequence.
    for path in [dir.join("cache"), dir.join("cache/mesh")] {
        let src = SequenceSpec::files(&path)
            .open(std::path::Path::new(""))
            .unwrap();
        assert_eq!(src.frame_count(), 30, "{}", path.display());
        let numbers: Vec<i64> = (0..30).map(|t| src.frame_number(t)).collect();
        assert_eq!(numbers, (1..=30).collect::<Vec<_>>());
    }
    let src = SequenceSpec::files(dir.join("cache"))
        .open(std::path::Path::new(""))
        .unwrap();
    // Blender's evaluated world-space mesh of frames 1, 16 and 30 (frame_0000 is frame 1).
    for (number, ply) in [
        (1, "frame_0000.ply"),
        (16, "frame_0015.ply"),
        (30, "frame_0029.ply"),
    ] {
        let (ours, _) = src.load(number - 1).unwrap();
        let (theirs, _) =
            stf::core::io::read_mesh(&dir.join("blender_world").join(ply), &Default::default())
                .unwrap();
        assert_eq!(ours.vertex_count(), theirs.vertex_count(), "frame {number}");
        assert_eq!(
            ours.triangle_count(),
            theirs.triangle_count(),
            "frame {number}"
        );
        let (a, b) = (ours.bounding_box(), theirs.bounding_box());
        let d = (a.min - b.min)
            .abs()
            .max((a.max - b.max).abs())
            .max_element();
        assert!(d < 1e-4, "frame {number}: boxes differ by {d}");
    }
    let set = extract(
        src.as_ref(),
        "mantaflow_cache",
        &ExtractParams::default(),
        &stf::core::Run::default(),
    )
    .unwrap();
    assert_eq!(set.frames.len(), 30);
    assert!(!set.features.is_empty());
    eprintln!(
        "mantaflow_cache: {} space-time features over 30 frames",
        set.features.len()
    );
}
