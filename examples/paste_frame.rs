//! One frame of the paste benchmark, alone, for timing or profiling: the crown splash of
//! `drop` (its features 1, 3, 11, 13, 16, 19, 20, 21, 24 and 29 at the default
//! parameters) copied as one clip and pasted, 2× slower, beside where it was, into target
//! frame T of the same sequence, N times; prints the fastest and the median paste.
//! Frames 24, 44 and 60 take one stamp per feature (crown, jet, droplets), 25 and 45 blend
//! two.
//!
//! `cargo run --release --example paste_frame -- ../shared/data/drop 45 [N]`; under
//! callgrind, the paste alone: `RAYON_NUM_THREADS=1 valgrind --tool=callgrind
//! --toggle-collect='stf_core::edit::clip_edit::pasted_frame' target/release/examples/paste_frame ../shared/data/drop 45 1`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // an example: failures may panic

use glam::Vec3;
use stf::core::clip::{FeatureClip, StampOptions};
use stf::core::edit::{paste_clip_frame, ClipEdit};
use stf::core::extract::{extract, DiskSource, ExtractParams};
use stf::core::io::{ReadOptions, Sequence};

const CROWN: [usize; 10] = [1, 3, 11, 13, 16, 19, 20, 21, 24, 29];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: paste_frame DROP_DIR T [N]";
    let dir = args.next().ok_or(usage)?;
    let t: usize = args.next().ok_or(usage)?.parse()?;
    let n: usize = args.next().map_or(Ok(20), |s| s.parse())?;
    let seq = Sequence::open(dir.as_ref())?;
    let options = ReadOptions::default();
    let source = DiskSource {
        sequence: &seq,
        options,
    };
    let set = extract(
        &source,
        "drop",
        &ExtractParams::default(),
        &stf::core::Run::default(),
    )?;
    let features: Vec<_> = CROWN
        .iter()
        .filter_map(|&id| {
            set.features
                .iter()
                .find(|f| f.id == stf::core::FeatureId(id))
        })
        .collect();
    let frames = (0..seq.len())
        .map(|k| Ok(seq.load(k, &options)?.0))
        .collect::<Result<Vec<_>, stf::core::Error>>()?;
    let target = frames.get(t).ok_or("no such target frame")?;
    let clip = FeatureClip::from_features(
        &features,
        "drop",
        set.characteristic_length,
        &StampOptions::default(),
        &stf::core::CpuKernels,
        |k| Ok(frames[k].clone()),
    )?;
    let base = clip.base().ok_or("the crown has no stamps")?.origin;
    let edit = ClipEdit {
        at: Some(base + Vec3::new(0.2, -0.15, 0.0)),
        time_scale: 2.0,
        ..Default::default()
    };
    let mut ms = Vec::with_capacity(n);
    let mut vertices = 0;
    for _ in 0..n.max(1) {
        let start = std::time::Instant::now();
        let out = paste_clip_frame(target, &clip, &edit, t as i64)?;
        ms.push(start.elapsed().as_secs_f64() * 1e3);
        vertices = out.vertex_count();
    }
    ms.sort_by(f64::total_cmp);
    println!(
        "frame {t}: {vertices} vertices, fastest {:.2} ms, median {:.2} ms ({} pastes)",
        ms[0],
        ms[ms.len() / 2],
        ms.len()
    );
    Ok(())
}
