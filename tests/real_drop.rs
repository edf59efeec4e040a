//! End-to-end extraction on the real Mantaflow `drop` scene (72 frames, ~20k vertices).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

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
    let set = extract(&src, "drop", params, &stf::core::Run::default()).expect("extract drop");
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
            extract(
                &src,
                "drop",
                &ExtractParams::default(),
                &stf::core::Run::default(),
            )
            .unwrap()
            .to_bytes()
            .unwrap()
        })
    };
    assert_eq!(bytes(1), bytes(3));
}

/// The paper's tracker (`--tracker paper`), greedy and optimal, also holds the falling
/// drop and the static rims.
#[test]
fn paper_tracker_greedy_and_optimal_both_hold_the_drop() {
    use stf::core::aggregate::{AggregateParams, Assignment};
    for assignment in [Assignment::Greedy, Assignment::Optimal] {
        let p = ExtractParams {
            aggregate: AggregateParams {
                assignment,
                ..AggregateParams::paper()
            },
            ..ExtractParams::default()
        };
        let Some((_, set)) = run(&p) else { return };
        assert!(set.gravity.is_none());
        let drop = set
            .features
            .iter()
            .find(|f| f.start() == 0 && f.frames[0].centroid.z > 0.5)
            .unwrap();
        assert!(drop.frames[..5].iter().all(|f| f.closed));
        assert!(set.features.iter().any(|f| f.len() == 72));
    }
}

/// Each droplet of the jet's break-up is one feature for its whole flight. Flights are
/// found here independently of the tracker: closed components above the pool (z > 0.17 m)
/// in frames 25–34 are chained frame to frame when the continuation is unambiguous: within
/// 1.5 cm of the ballistic prediction with the scene's true gravity (9.81 m/s² at 30 fps,
/// from the data's README) and no other candidate within 3 cm (the first link: the nearest
/// within 8 cm, no other within twice that), with the volume changing by less than 35 %.
#[test]
fn jet_droplets_are_one_feature_each_for_their_whole_flight() {
    let Some((_, set)) = run(&ExtractParams::default()) else {
        return;
    };
    let g = glam::DVec3::new(0.0, 0.0, -9.81 / 900.0);
    // (frame, feature index, frame feature)
    let droplets: Vec<Vec<(usize, &stf::core::FrameFeature)>> = (25..=34)
        .map(|t| {
            set.features
                .iter()
                .enumerate()
                .filter_map(|(i, f)| f.at(t).map(|ff| (i, ff)))
                .filter(|(_, ff)| ff.closed && ff.centroid.z > 0.17)
                .collect()
        })
        .collect();
    let mut flights: Vec<Vec<(usize, usize)>> = Vec::new(); // (frame, feature index)
    let mut claimed = std::collections::HashSet::new();
    for (k0, here) in droplets.iter().enumerate() {
        for &(i0, ff0) in here {
            if claimed.contains(&(k0, ff0.component)) {
                continue;
            }
            let mut flight = vec![(25 + k0, i0)];
            let mut chain = vec![ff0];
            let mut k = k0;
            while k + 1 < droplets.len() {
                let last = *chain.last().unwrap();
                let v0 = last.volume.unwrap();
                let mut cands: Vec<(f64, usize, &stf::core::FrameFeature)> = droplets[k + 1]
                    .iter()
                    .filter(|(_, b)| (b.volume.unwrap() / v0 - 1.0).abs() < 0.35)
                    .map(|&(i, b)| {
                        let at = match chain.len() {
                            1 => last.centroid,
                            n => 2.0 * last.centroid - chain[n - 2].centroid + g,
                        };
                        ((b.centroid - at).length(), i, b)
                    })
                    .collect();
                cands.sort_by(|a, b| a.0.total_cmp(&b.0));
                let Some(&(d, i, b)) = cands.first() else {
                    break;
                };
                let second = cands.get(1).map_or(f64::INFINITY, |c| c.0);
                let ok = if chain.len() == 1 {
                    d < 0.08 && second > 2.0 * d
                } else {
                    d < 0.015 && second > 0.03
                };
                if !ok {
                    break;
                }
                k += 1;
                claimed.insert((k, b.component));
                chain.push(b);
                flight.push((25 + k, i));
            }
            if flight.len() >= 3 {
                flights.push(flight);
            }
        }
    }
    assert!(flights.len() >= 5, "only {} flights found", flights.len());
    for f in &flights {
        let ids: std::collections::BTreeSet<stf::core::FeatureId> =
            f.iter().map(|&(_, i)| set.features[i].id).collect();
        assert_eq!(ids.len(), 1, "the flight {f:?} spans features {ids:?}");
    }
    eprintln!("{} jet droplet flights, each one feature", flights.len());
}
