//! Golden files: the encoded bytes of a small clip and a small feature set. A change to
//! either format (or to what extraction computes) fails here until the files are
//! regenerated on purpose with `STF_BLESS=1 cargo test -p stf-core --test golden` and the
//! format version is bumped if old files no longer decode.
//!
//! Re-blessing alone cannot hide a regression: each golden file, decoded from disk, is
//! also checked against an expectation computed without stf's encoder (the clip's mesh is
//! the source ball, its stamp reproduces the source patch; the feature file's ball has the
//! volume and height of the analytic ball).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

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
        id: stf_core::FeatureId(0),
        frames: vec![ff(0, ball, true), ff(1, plane, false)],
    };
    let opts = StampOptions {
        max_resolution: 12,
        vector: true,
        auto_vector: true,
    };
    FeatureClip::from_features(
        &[&feature],
        "golden",
        1.5,
        &opts,
        &stf_core::CpuKernels,
        |_| Ok(m.clone()),
    )
    .unwrap()
}

#[test]
fn clip_v2() {
    let clip = golden_clip();
    let bytes = clip.to_bytes().unwrap();
    assert_eq!(FeatureClip::from_bytes(&bytes).unwrap(), clip);
    check("clip_v2.stf", &bytes);
}

fn golden_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name)
}

/// Distance from `p` to triangle `abc` (closest point by projection and edges).
fn distance_to_triangle(p: Vec3, [a, b, c]: [Vec3; 3]) -> f32 {
    let n = (b - a).cross(c - a);
    if n.length() > 0.0 {
        let n = n.normalize();
        let q = p - n * n.dot(p - a);
        let inside = [(a, b), (b, c), (c, a)]
            .iter()
            .all(|&(u, v)| (v - u).cross(q - u).dot(n) >= -1e-9);
        if inside {
            return (p - q).length();
        }
    }
    [(a, b), (b, c), (c, a)]
        .iter()
        .map(|&(u, v)| {
            let t = ((p - u).dot(v - u) / (v - u).length_squared().max(1e-30)).clamp(0.0, 1.0);
            (p - (u + t * (v - u))).length()
        })
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn golden_clip_reproduces_its_sources() {
    let clip =
        FeatureClip::from_bytes(&std::fs::read(golden_path("clip_v2.stf")).unwrap()).unwrap();
    let m = scene();
    // Frame 0: the ball, vertex for vertex, as the icosphere it was made from.
    let FrameRep::Mesh(ball) = &clip.frames[0].parts[0].rep else {
        panic!("frame 0 is not a mesh");
    };
    let source = icosphere(0.1, 1);
    assert_eq!(ball.triangles, source.triangles);
    for (p, q) in ball.positions.iter().zip(&source.positions) {
        assert!((*p - (*q + Vec3::splat(0.5))).length() < 1e-6);
    }
    // Frame 1: the bump patch. The vector values give back each source vertex, and every
    // covered texel's displaced point lies on the source surface (both maps are linear
    // over each triangle of S', so S' + τ_d is S's own triangle).
    let FrameRep::Stamp(st) = &clip.frames[1].parts[0].rep else {
        panic!("frame 1 is not a stamp");
    };
    let plane: Vec<usize> = (0..169)
        .filter(|&v| {
            let p = m.positions[v];
            (p.x - 0.5).abs() < 0.3 && (p.y - 0.5).abs() < 0.3
        })
        .collect();
    let v = st.vector.as_ref().expect("vector values");
    for (k, &src) in plane.iter().enumerate() {
        let back = st.world_from_stamp(v.base[k] + v.displacement[k]);
        assert!((back - m.positions[src]).length() < 1e-5, "vertex {src}");
    }
    let patch: Vec<[Vec3; 3]> = m.triangles[..]
        .iter()
        .filter(|t| t.iter().all(|i| plane.contains(&(*i as usize))))
        .map(|t| t.map(|i| m.positions[i as usize]))
        .collect();
    let g = st.grid();
    let mut covered = 0;
    for j in 0..g.ny {
        for i in 0..g.nx {
            let k = j * g.nx + i;
            if !st.coverage[k] {
                continue;
            }
            covered += 1;
            let c = g.center(i, j);
            let d = st.displacement[k];
            let p = st.world_from_stamp(Vec3::new(c.x + d[0], c.y + d[1], st.height[k] + d[2]));
            let e = patch
                .iter()
                .map(|&t| distance_to_triangle(p, t))
                .fold(f32::INFINITY, f32::min);
            assert!(
                e < 1e-4 * st.amplitude.max(1e-3) + 1e-6,
                "texel ({i}, {j}): {e}"
            );
        }
    }
    assert!(
        covered as f32 > 0.5 * (g.nx * g.ny) as f32,
        "{covered} covered"
    );
}

#[test]
fn golden_features_hold_the_analytic_ball() {
    let set =
        FeatureSet::from_bytes(&std::fs::read(golden_path("features_v1.stfx")).unwrap()).unwrap();
    assert_eq!(set.frames.len(), 3);
    // The demo ball: radius 0.075 m, centre at 0.55 m at frame 0, falling at 1 m/s.
    let ball = set
        .features
        .iter()
        .find(|f| f.start() == 0 && f.frames[0].centroid.z > 0.4)
        .expect("the ball");
    // At a 5 cm cell the ball is 1.5 cells in radius: the polygonised ball holds between
    // half and all of the analytic volume.
    let volume = 4.0 / 3.0 * std::f64::consts::PI * 0.075f64.powi(3);
    for ff in &ball.frames {
        assert!(ff.closed);
        let v = ff.volume.unwrap();
        assert!(
            (0.5 * volume..=volume).contains(&v),
            "frame {}: {v}",
            ff.frame
        );
        let z = 0.55 - ff.frame as f64 / 30.0 - 0.5 * 9.81 * (ff.frame as f64 / 30.0).powi(2);
        assert!(
            (ff.centroid.z - z).abs() < 0.02,
            "frame {}: {}",
            ff.frame,
            ff.centroid.z
        );
    }
    // L(M) is the diagonal of the 1 m tank and its contents.
    let l = set.characteristic_length;
    assert!((1.4..1.8).contains(&l), "{l}");
}

/// Version 1 files (one part per frame, stamps without `detail`) still decode, to the same
/// clip apart from the stamp detail, which becomes two texels, and the normal map, which
/// stf now smooths over a quarter of the stamp's extent when it copies (both are unit
/// normals; ARCHITECTURE.md D6).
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
    // The membrane S' is solved to a relative residual of 1e-7, by a solver that has
    // changed since version 1 (Jacobi-preconditioned): S − S' and S' agree to far below a
    // micrometre on this 1 m scene, not bit for bit. Close values are checked, then
    // taken from the old file so that the rest compares exactly.
    let mut worst = 0.0f32;
    let pairs = old
        .frames
        .iter()
        .zip(&mut now.frames)
        .flat_map(|(fa, fb)| fa.parts.iter().zip(&mut fb.parts));
    for (a, b) in pairs {
        if let (FrameRep::Stamp(a), FrameRep::Stamp(b)) = (&a.rep, &mut b.rep) {
            let mut close = |x: &mut [f32], y: &[f32]| {
                assert_eq!(x.len(), y.len());
                for (x, y) in x.iter_mut().zip(y) {
                    worst = worst.max((*x - *y).abs());
                    *x = *y;
                }
            };
            close(b.origin.as_mut(), a.origin.as_ref());
            close(b.tangent_u.as_mut(), a.tangent_u.as_ref());
            close(b.tangent_v.as_mut(), a.tangent_v.as_ref());
            close(b.normal.as_mut(), a.normal.as_ref());
            close(b.extent_min.as_mut(), a.extent_min.as_ref());
            close(b.extent_max.as_mut(), a.extent_max.as_ref());
            close(
                b.displacement.as_flattened_mut(),
                a.displacement.as_flattened(),
            );
            close(&mut b.height, &a.height);
            close(std::slice::from_mut(&mut b.amplitude), &[a.amplitude]);
            if let (Some(va), Some(vb)) = (&a.vector, &mut b.vector) {
                assert_eq!(vb.base.len(), va.base.len());
                for (x, y) in vb.base.iter_mut().zip(&va.base) {
                    close(x.as_mut(), y.as_ref());
                }
                for (x, y) in vb.displacement.iter_mut().zip(&va.displacement) {
                    close(x.as_mut(), y.as_ref());
                }
            }
        }
    }
    assert!(worst < 1e-6, "stamps moved by {worst}");
    let mut old = old;
    for clip in [&mut old, &mut now] {
        for f in &mut clip.frames {
            for p in &mut f.parts {
                if let FrameRep::Stamp(s) = &mut p.rep {
                    for (n, &c) in s.normal_map.iter_mut().zip(&s.coverage) {
                        if c {
                            assert!((glam::Vec3::from(*n).length() - 1.0).abs() < 1e-4);
                        }
                        *n = [0.0; 3];
                    }
                    if let Some(v) = &mut s.vector {
                        for n in &mut v.normal {
                            assert!((n.length() - 1.0).abs() < 1e-4);
                            *n = glam::Vec3::ZERO;
                        }
                    }
                }
            }
        }
    }
    assert_eq!(old, now);
}

fn golden_frames() -> Vec<TriMesh> {
    demo_drop_sequence(&DemoDrop {
        frames: 3,
        cell: 0.05,
        ..DemoDrop::default()
    })
}

#[test]
fn features_v2() {
    let set = extract(
        &golden_frames(),
        "golden",
        &ExtractParams::default(),
        &stf_core::Run::default(),
    )
    .unwrap();
    let bytes = set.to_bytes().unwrap();
    assert_eq!(FeatureSet::from_bytes(&bytes).unwrap(), set);
    check("features_v2.stfx", &bytes);
}

/// Version 1 feature files (the paper's tracker only) still decode, to what the paper's
/// tracker extracts today.
#[test]
fn features_v1_still_decode() {
    let old =
        FeatureSet::from_bytes(&std::fs::read(golden_path("features_v1.stfx")).unwrap()).unwrap();
    let params = ExtractParams {
        aggregate: stf_core::aggregate::AggregateParams::paper(),
        ..ExtractParams::default()
    };
    let now = extract(
        &golden_frames(),
        "golden",
        &params,
        &stf_core::Run::default(),
    )
    .unwrap();
    assert_eq!(old, now);
}
