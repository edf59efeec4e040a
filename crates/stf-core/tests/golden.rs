//! Golden files: the encoded bytes of a small clip and a small feature set. A change to
//! either format (or to what extraction computes) fails here until the files are
//! regenerated on purpose with `STF_BLESS=1 cargo test -p stf-core --test golden` and the
//! format version is bumped if old files no longer decode.

use std::path::PathBuf;

use glam::{DVec3, Vec3};
use stf_core::clip::{FeatureClip, FrameRep, StampOptions};
use stf_core::extract::{extract, ExtractParams, FeatureSet};
use stf_core::feature::{FrameFeature, SpaceTimeFeature};
use stf_core::synth::{demo_drop_sequence, grid_plane, icosphere, DemoDrop};
use stf_core::TriMesh;

fn check(name: &str, bytes: &[u8]) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name);
    if std::env::var_os("STF_BLESS").is_some() {
        std::fs::write(&path, bytes).unwrap();
        return;
    }
    let golden = std::fs::read(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (run with STF_BLESS=1 to create it)",
            path.display()
        )
    });
    assert!(
        golden == bytes,
        "{} changed: the encoding is not what the golden file holds",
        path.display()
    );
}

/// A frame with a bump patch (a stamp) and a ball (a mesh).
fn scene() -> TriMesh {
    let mut m = grid_plane(13, 13, 1.0, 0.2, 4);
    for p in &mut m.positions {
        p.z = 0.05 * (-(*p - Vec3::new(0.5, 0.5, 0.0)).length_squared() / 0.03).exp();
    }
    let mut ball = icosphere(0.1, 1);
    for p in &mut ball.positions {
        *p += Vec3::new(0.5, 0.5, 0.5);
    }
    m.append(&ball);
    m
}

/// The golden clip: a ball frame (a mesh) then a bump frame (a stamp).
fn golden_clip() -> FeatureClip {
    let m = scene();
    let plane: Vec<u32> = (0..169)
        .filter(|&v| {
            let p = m.positions[v as usize];
            (p.x - 0.5).abs() < 0.3 && (p.y - 0.5).abs() < 0.3
        })
        .collect();
    let ball: Vec<u32> = (169..m.vertex_count() as u32).collect();
    let ff = |frame, vertices: Vec<u32>, closed: bool| FrameFeature {
        frame,
        component: 0,
        vertices,
        centroid: DVec3::ZERO,
        area: 1.0,
        volume: closed.then_some(0.004),
        closed,
    };
    let feature = SpaceTimeFeature {
        id: 0,
        frames: vec![ff(0, ball, true), ff(1, plane, false)],
    };
    let opts = StampOptions {
        max_resolution: 12,
        vector: true,
    };
    FeatureClip::from_feature(&feature, "golden", 1.5, &opts, |_| Ok(m.clone())).unwrap()
}

#[test]
fn clip_v2() {
    let clip = golden_clip();
    let bytes = clip.to_bytes().unwrap();
    assert_eq!(FeatureClip::from_bytes(&bytes).unwrap(), clip);
    check("clip_v2.stf", &bytes);
}

/// Version 1 files (one part per frame, stamps without `detail`) still decode, to the same
/// clip apart from the stamp detail, which becomes two texels.
#[test]
fn clip_v1_still_decodes() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/clip_v1.stf");
    let old = FeatureClip::from_bytes(&std::fs::read(path).unwrap()).unwrap();
    let mut now = golden_clip();
    for ((_, a), (_, b)) in old.parts().zip(now.parts()) {
        if let (FrameRep::Stamp(a), FrameRep::Stamp(b)) = (&a.rep, &b.rep) {
            let texel = ((a.extent_max - a.extent_min) / glam::Vec2::new(a.nx as f32, a.ny as f32))
                .min_element();
            assert_eq!(a.detail, 2.0 * texel);
            assert!(b.detail > 0.0);
        }
    }
    for f in &mut now.frames {
        for p in &mut f.parts {
            if let FrameRep::Stamp(s) = &mut p.rep {
                s.detail = match &old.frames[f.source_frame].parts[0].rep {
                    FrameRep::Stamp(o) => o.detail,
                    FrameRep::Mesh(_) => unreachable!(),
                };
            }
        }
    }
    assert_eq!(old, now);
}

#[test]
fn features_v1() {
    let frames = demo_drop_sequence(&DemoDrop {
        frames: 3,
        cell: 0.05,
        ..DemoDrop::default()
    });
    let set = extract(&frames, "golden", &ExtractParams::default(), &|| {}).unwrap();
    let bytes = set.to_bytes().unwrap();
    assert_eq!(FeatureSet::from_bytes(&bytes).unwrap(), set);
    check("features_v1.stfx", &bytes);
}
