//! One frame of the paste benchmark (`benches/paste.rs`, its scene `benches/crown`), alone,
//! for timing or profiling: the crown splash of `drop` copied as one clip and pasted, 2×
//! slower, beside where it was, into target frame T of the same sequence, N times; prints
//! the fastest and the median paste. Frames 24, 44 and 60 take one stamp per feature
//! (crown, jet, droplets), 25 and 45 blend two.
//!
//! `cargo run --release -p stf-core --example paste_frame -- ../shared/data/drop 45 [N]`;
//! under callgrind, the paste alone: `RAYON_NUM_THREADS=1 valgrind --tool=callgrind
//! --toggle-collect='stf_core::edit::clip_edit::pasted_frame' target/release/examples/paste_frame ../shared/data/drop 45 1`.

#[path = "../benches/crown/mod.rs"]
mod crown;

use crown::{beside, CrownScene};
use stf_core::edit::paste_clip_frame;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: paste_frame DROP_DIR T [N]";
    let dir = args.next().ok_or(usage)?;
    let t: usize = args.next().ok_or(usage)?.parse()?;
    let n: usize = args.next().map_or(Ok(20), |s| s.parse())?;
    let scene = CrownScene::open(dir.as_ref())?;
    let target = scene.frames.get(t).ok_or("no such target frame")?;
    let clip = scene.copy()?;
    let edit = beside(&clip).ok_or("the crown has no stamps")?;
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
