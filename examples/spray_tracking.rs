//! Tracking scores on generated sprays with exact identities (`synth::spray`): IDF1, ID
//! switches, fragmentations and completeness of the default motion tracker and of the
//! paper's Eq. 5 + Algorithm 1, per scene.
//!
//! `cargo run --release --example spray_tracking -- [SEEDS] [FRAMES] [FPS] [y]` (default 5
//! seeds of 40 frames at 30 fps, z up; `y` turns the scenes y-up; the README's table).
#![allow(clippy::unwrap_used, clippy::expect_used)] // an example: failures may panic

use stf::core::aggregate::metrics::{tracking_scores, TrackingScores};
use stf::core::aggregate::AggregateParams;
use stf::core::extract::{extract, ExtractParams};
use stf::core::synth::spray::SprayOptions;
use stf::core::synth::{SprayKind, SprayScene};

fn score(scene: &SprayScene, aggregate: AggregateParams) -> TrackingScores {
    let params = ExtractParams {
        aggregate,
        ..ExtractParams::default()
    };
    let set = extract(
        scene,
        scene.kind.name(),
        &params,
        &stf::core::Run::default(),
    )
    .expect("extract");
    tracking_scores(&set.features, &|t, f, k| {
        scene.identify(t, set.features[f].frames[k].centroid)
    })
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(5);
    let frames: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(40);
    let fps: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(30.0);
    let options = SprayOptions {
        fps,
        orientation: if args.get(4).is_some_and(|a| a == "y") {
            glam::DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2)
        } else {
            glam::DQuat::IDENTITY
        },
    };
    println!(
        "{:<16} {:>8} | {:>6} {:>5} {:>5} {:>6} | {:>6} {:>5} {:>5} {:>6}",
        "scene", "droplets", "IDF1", "IDsw", "frag", "compl", "IDF1", "IDsw", "frag", "compl"
    );
    println!("{:<25} | {:^26} | {:^26}", "", "motion (default)", "paper");
    for kind in SprayKind::ALL {
        let (mut m, mut p) = (Vec::new(), Vec::new());
        let mut droplets = 0;
        for seed in 0..seeds {
            let scene = SprayScene::generate_with(kind, frames, 1000 + seed, options);
            droplets += scene.droplets.len();
            m.push(score(&scene, AggregateParams::default()));
            p.push(score(&scene, AggregateParams::paper()));
        }
        let mean = |v: &[TrackingScores], f: fn(&TrackingScores) -> f64| {
            v.iter().map(f).sum::<f64>() / v.len() as f64
        };
        let sum = |v: &[TrackingScores], f: fn(&TrackingScores) -> usize| -> usize {
            v.iter().map(f).sum()
        };
        println!(
            "{:<16} {:>8} | {:>6.3} {:>5} {:>5} {:>6.3} | {:>6.3} {:>5} {:>5} {:>6.3}",
            kind.name(),
            droplets,
            mean(&m, |s| s.idf1),
            sum(&m, |s| s.id_switches),
            sum(&m, |s| s.fragmentations),
            mean(&m, |s| s.completeness),
            mean(&p, |s| s.idf1),
            sum(&p, |s| s.id_switches),
            sum(&p, |s| s.fragmentations),
            mean(&p, |s| s.completeness),
        );
    }
}
