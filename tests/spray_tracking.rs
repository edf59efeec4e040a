//! The default tracker on generated sprays with exact identities (`synth::spray`): the
//! issue's bars (IDF1 ≥ 0.95 on mixed and fast-jet scenes, ≥ 0.99 on sparse and
//! spawn/land) on seeds the README's table does not use, the full pipeline from meshes,
//! and the same scenes turned y-up at 24 fps (gravity estimated whatever its axis).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use stf::core::aggregate::metrics::{tracking_scores, TrackingScores};
use stf::core::extract::{extract, ExtractParams};
use stf::core::synth::spray::SprayOptions;
use stf::core::synth::{SprayKind, SprayScene};

fn score(scene: &SprayScene) -> TrackingScores {
    let set = extract(
        scene,
        scene.kind.name(),
        &ExtractParams::default(),
        &stf::core::Run::default(),
    )
    .unwrap();
    // Every droplet was detected as one closed frame feature in every frame it lives.
    let detected: usize = set
        .features
        .iter()
        .flat_map(|f| &f.frames)
        .filter(|ff| ff.closed)
        .count();
    let alive: usize = (0..scene.frames)
        .map(|t| scene.droplets_at(t).count())
        .sum();
    assert_eq!(
        detected,
        alive,
        "{}: detection missed droplets",
        scene.kind.name()
    );
    let g = set.gravity.expect("the motion tracker reports its gravity");
    let truth = scene.gravity_per_frame();
    assert!(
        (g - truth).length() < 0.05 * truth.length(),
        "{}: gravity {g:?}, true {truth:?}",
        scene.kind.name()
    );
    tracking_scores(&set.features, &|t, f, k| {
        scene.identify(t, set.features[f].frames[k].centroid)
    })
}

fn bar(kind: SprayKind) -> f64 {
    match kind {
        SprayKind::Sparse | SprayKind::SpawnLand => 0.99,
        _ => 0.95,
    }
}

#[test]
fn default_tracker_meets_the_bars_on_unseen_sprays() {
    for kind in SprayKind::ALL {
        for seed in [7001, 7002] {
            let s = score(&SprayScene::generate(kind, 36, seed));
            eprintln!("{} seed {seed}: {s:?}", kind.name());
            assert!(s.idf1 >= bar(kind), "{} seed {seed}: {s:?}", kind.name());
        }
    }
}

#[test]
fn y_up_caches_at_24_fps_track_as_well() {
    let options = SprayOptions {
        fps: 24.0,
        orientation: glam::DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2),
    };
    for kind in [SprayKind::Jets, SprayKind::Mixed] {
        let s = score(&SprayScene::generate_with(kind, 30, 7003, options));
        eprintln!("{} y-up 24 fps: {s:?}", kind.name());
        assert!(s.idf1 >= bar(kind), "{}: {s:?}", kind.name());
    }
}
