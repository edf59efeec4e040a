//! Using stf as a library: extract the space-time features of the built-in demo animation
//! and pick the feature under a click.
//!
//! `cargo run --release --example extract_demo`
#![allow(clippy::unwrap_used, clippy::expect_used)] // an example: failures may panic

use stf::core::extract::{extract, ExtractParams};
use stf::core::feature::{pick, PickQuery};
use stf::core::synth::{demo_drop_sequence, DemoDrop};

fn main() -> stf::Result<()> {
    let frames = demo_drop_sequence(&DemoDrop {
        frames: 24,
        ..DemoDrop::default()
    });
    let set = extract(
        &frames,
        "demo",
        &ExtractParams::default(),
        &stf::core::Run::default(),
    )?;
    println!(
        "{} frames, L(M) = {:.3}, {} features",
        set.frames.len(),
        set.characteristic_length,
        set.features.len()
    );
    for f in set.long_features(2) {
        println!(
            "feature {:>2}: frames {:>2}..={:>2}, {} closed",
            f.id,
            f.start(),
            f.end(),
            f.frames.iter().filter(|x| x.closed).count()
        );
    }
    // A click from above onto the centre at frame 2 hits the falling ball.
    let ray = PickQuery::Ray {
        origin: glam::Vec3::new(0.0, 0.0, 2.0),
        direction: -glam::Vec3::Z,
    };
    if let Some(i) = pick(&set.features, &frames[2], 2, ray, 0.05) {
        let f = &set.features[i];
        println!(
            "picked feature {} spanning frames {}..={}",
            f.id,
            f.start(),
            f.end()
        );
    }
    Ok(())
}
