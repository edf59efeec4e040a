//! End-to-end extraction on the real Mantaflow `drop` scene (72 frames, ~20k vertices).

mod common;

use stf::core::detect::{FrameGeometry, Region};
use stf::core::extract::{extract, DiskSource, ExtractParams, FeatureSet};
use stf::core::io::{ReadOptions, Sequence};
use stf::core::segment::components;

fn run(params: &ExtractParams) -> Option<(Sequence, FeatureSet)> {
    let dir = common::data_dir()?.join("drop");
    let seq = Sequence::open(&dir).expect("open drop");
    let src = DiskSource {
        sequence: &seq,
        options: ReadOptions::default(),
    };
    let set = extract(&src, "drop", params, &|| {}).expect("extract drop");
    Some((seq, set))
}

#[test]
fn drop_scene_features_with_default_parameters() {
    let Some((seq, set)) = run(&ExtractParams::default()) else {
        return;
    };
    assert_eq!(set.frames.len(), 72);
    assert!((set.characteristic_length - 1.559).abs() < 0.01);

    // The frame where the ball touches the pool: the first with one mesh component.
    let touch = (0..10)
        .find(|&t| {
            let (m, _) = seq.load(t, &ReadOptions::default()).unwrap();
            let g = FrameGeometry::build(&m);
            components(&g.laplacian.adjacency, &Region::full(m.vertex_count())).len() == 1
        })
        .expect("the drop touches the pool within 10 frames");
    assert!(touch >= 5, "touch at frame {touch}");

    // One feature holds the falling drop from frame 0 until it touches the pool: a closed
    // component in each of those frames, its centroid descending.
    let drop = set
        .features
        .iter()
        .find(|f| f.start() == 0 && f.frames[0].centroid.z > 0.5)
        .expect("a feature starts with the ball at frame 0");
    assert!(drop.end() >= touch - 1);
    for w in drop.frames[..touch].windows(2) {
        assert!(
            w[1].centroid.z < w[0].centroid.z,
            "drop centroid not descending at frame {}",
            w[1].frame
        );
    }
    let v0 = drop.frames[0].volume.expect("closed at frame 0");
    // The simulator's surface sits about a particle radius outside the 0.075 m ball.
    assert!(v0 > 1.767e-3 && v0 < 3.0e-3, "ball volume {v0}");
    for f in &drop.frames[..touch] {
        assert!(f.closed, "drop not closed at frame {}", f.frame);
        let v = f.volume.unwrap();
        assert!(
            (v - v0).abs() < 0.05 * v0,
            "volume {v} at frame {} (frame 0: {v0})",
            f.frame
        );
    }

    // The droplets of the jet (about frames 25–33) are features spanning several frames.
    let droplets: Vec<_> = set
        .features
        .iter()
        .filter(|f| (22..=33).contains(&f.start()) && f.len() >= 3)
        .filter(|f| {
            f.frames
                .iter()
                .filter(|x| x.closed && x.centroid.z > 0.2)
                .count()
                >= 2
        })
        .collect();
    assert!(
        droplets.len() >= 3,
        "only {} jet droplet features",
        droplets.len()
    );

    // The static rounded rims of the pool become long features that do not move.
    let rims: Vec<_> = set
        .features
        .iter()
        .filter(|f| f.len() >= 60)
        .filter(|f| {
            f.frames
                .iter()
                .all(|x| (x.centroid - f.frames[0].centroid).length() < 0.03)
        })
        .collect();
    assert!(!rims.is_empty(), "no long static rim feature");

    // The feature file round-trips.
    let bytes = set.to_bytes().unwrap();
    assert_eq!(FeatureSet::from_bytes(&bytes).unwrap(), set);
}

#[test]
fn extraction_bytes_do_not_depend_on_thread_count() {
    let Some(dir) = common::data_dir() else {
        return;
    };
    let seq = Sequence::open(&dir.join("drop"))
        .unwrap()
        .select("20..32".parse().unwrap())
        .unwrap();
    let src = DiskSource {
        sequence: &seq,
        options: ReadOptions::default(),
    };
    let bytes = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            extract(&src, "drop", &ExtractParams::default(), &|| {})
                .unwrap()
                .to_bytes()
                .unwrap()
        })
    };
    assert_eq!(bytes(1), bytes(3));
}

#[test]
fn greedy_and_optimal_covers_both_hold_the_drop() {
    let mut p = ExtractParams::default();
    p.aggregate.assignment = stf::core::aggregate::Assignment::Optimal;
    let Some((_, set)) = run(&p) else { return };
    let drop = set
        .features
        .iter()
        .find(|f| f.start() == 0 && f.frames[0].centroid.z > 0.5)
        .unwrap();
    assert!(drop.frames[..5].iter().all(|f| f.closed));
}
