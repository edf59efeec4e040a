//! Pasting on surfaces that are not flat, horizontal or featureless (§5.2, ARCHITECTURE.md
//! D7): a Gaussian bump stamp on tilted planes, a wall and a sphere keeps its height
//! profile along the local normal and lands on the paste point; rotation about the normal
//! and non-uniform scale act as they should; the target's own ripple survives under it.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use glam::{Quat, Vec2, Vec3};
use stf_core::clip::{sub_mesh, ClipFrame, ClipPart, FeatureClip, FrameRep, Stamp, StampOptions};
use stf_core::edit::{paste_clip_frame, ClipEdit, PasteOptions};
use stf_core::format::Text;
use stf_core::synth::{grid_plane, icosphere};
use stf_core::TriMesh;

const AMP: f32 = 0.1;
const SIGMA2: f32 = 0.01;

/// The bump's height at tangential offset (x, y) from its centre, stretched by `sx` along x.
fn bump(x: f32, y: f32, sx: f32) -> f32 {
    AMP * (-((x / sx).powi(2) + y * y) / SIGMA2).exp()
}

/// A one-frame clip holding the stamp of a Gaussian bump (height 0.1, σ² = 0.01, elongated
/// by `sx` along x) copied from a flat 2 m sheet.
fn bump_clip(sx: f32) -> FeatureClip {
    let mut src = grid_plane(61, 61, 2.0, 0.0, 0);
    let c = Vec3::new(1.0, 1.0, 0.0);
    for p in &mut src.positions {
        let d = *p - c;
        p.z = bump(d.x, d.y, sx);
    }
    let patch: Vec<u32> = (0..src.vertex_count() as u32)
        .filter(|&v| {
            let d = src.positions[v as usize] - c;
            (d.x / sx).powi(2) + d.y * d.y < 0.45f32.powi(2)
        })
        .collect();
    let (s, _) = sub_mesh(&src, &patch);
    let stamp = Stamp::build(
        &s,
        3.0,
        &StampOptions {
            max_resolution: 256,
            ..StampOptions::default()
        },
        &stf_core::CpuKernels,
    )
    .unwrap();
    FeatureClip {
        source: Text("bump".into()),
        source_characteristic_length: 3.0,
        features: vec![stf_core::FeatureId(0)],
        frames: vec![ClipFrame {
            source_frame: 0,
            parts: vec![ClipPart {
                feature: stf_core::clip::ClipFeatureIndex(0),
                rep: FrameRep::Stamp(Box::new(stamp)),
            }],
        }],
    }
}

fn texel(clip: &FeatureClip) -> f32 {
    match &clip.frames[0].parts[0].rep {
        FrameRep::Stamp(s) => {
            ((s.extent_max - s.extent_min) / Vec2::new(s.nx as f32, s.ny as f32)).max_element()
        }
        FrameRep::Mesh(_) => unreachable!(),
    }
}

fn paste(target: &TriMesh, clip: &FeatureClip, at: Vec3, rotate_z: f32, scale: Vec3) -> TriMesh {
    let edit = ClipEdit {
        at: Some(at),
        rotate_deg: Vec3::new(0.0, 0.0, rotate_z),
        scale,
        paste: PasteOptions {
            refine: false,
            ..PasteOptions::default()
        },
        ..ClipEdit::default()
    };
    paste_clip_frame(target, clip, &edit, 0).unwrap()
}

/// A 2 m sheet centred on `centre` with normal `normal` (a fine jittered grid, turned).
fn plane(centre: Vec3, normal: Vec3) -> TriMesh {
    let mut m = grid_plane(101, 101, 2.0, 0.3, 5);
    let turn = Quat::from_rotation_arc(Vec3::Z, normal);
    for p in &mut m.positions {
        *p = centre + turn * (*p - Vec3::new(1.0, 1.0, 0.0));
    }
    m
}

/// RMS over the vertices within 0.4 of the paste point of (normal displacement − expected
/// height), over the amplitude; and the displacement-weighted centre of the bump.
fn profile_error(
    before: &TriMesh,
    after: &TriMesh,
    normal_at: &dyn Fn(Vec3) -> Vec3,
    tangential: &dyn Fn(Vec3) -> Vec2,
    expected: &dyn Fn(Vec2) -> f32,
) -> (f32, Vec3) {
    let (mut se, mut n) = (0.0, 0);
    let (mut wsum, mut centre) = (0.0, Vec3::ZERO);
    for (p, q) in before.positions.iter().zip(&after.positions) {
        let t = tangential(*p);
        let h = (*q - *p).dot(normal_at(*p));
        if h > 0.5 * AMP {
            wsum += h;
            centre += h * *p;
        }
        if t.length() < 0.4 {
            se += (h - expected(t)).powi(2);
            n += 1;
        }
    }
    assert!(n > 100, "{n} vertices in the footprint");
    ((se / n as f32).sqrt() / AMP, centre / wsum.max(1e-12))
}

#[test]
fn a_bump_keeps_its_profile_on_tilted_planes_and_a_wall() {
    let clip = bump_clip(1.0);
    for tilt in [0.0f32, 30.0, 60.0, 90.0] {
        let normal = Quat::from_rotation_y(tilt.to_radians()) * Vec3::Z;
        let centre = Vec3::new(0.3, -0.2, 0.5);
        let target = plane(centre, normal);
        // The paste point a little off the surface: it snaps onto it.
        let out = paste(&target, &clip, centre + 0.05 * normal, 0.0, Vec3::ONE);
        let u = Quat::from_rotation_arc(Vec3::Z, normal) * Vec3::X;
        let v = normal.cross(u);
        let (rms, at) = profile_error(
            &target,
            &out,
            &|_| normal,
            &|p| Vec2::new((p - centre).dot(u), (p - centre).dot(v)),
            &|t| bump(t.x, t.y, 1.0),
        );
        assert!(rms < 0.05, "tilt {tilt}°: RMS {rms}");
        let miss = (at - centre).length();
        assert!(
            miss < texel(&clip),
            "tilt {tilt}°: landed {miss} from the point"
        );
        eprintln!(
            "tilt {tilt}°: profile RMS {:.2} %, landed {miss:.4} from the point",
            100.0 * rms
        );
    }
}

#[test]
fn a_bump_wraps_a_sphere_along_its_normal() {
    let clip = bump_clip(1.0);
    let r = 1.0;
    let target = icosphere(r, 6);
    for dir in [
        Vec3::Z,
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.3, -0.5, -0.8).normalize(),
    ] {
        let point = dir * r;
        let out = paste(&target, &clip, point * 1.03, 0.0, Vec3::ONE);
        // Geodesic offsets on the unit sphere in the tangent frame at the point.
        let u = dir.any_orthonormal_vector();
        let v = dir.cross(u);
        let tangential = |p: Vec3| {
            let q = p.normalize();
            let angle = dir.angle_between(q);
            let w = q - q.dot(dir) * dir;
            if w.length() < 1e-9 {
                return Vec2::ZERO;
            }
            let w = w.normalize();
            r * angle * Vec2::new(w.dot(u), w.dot(v))
        };
        let (rms, at) = profile_error(&target, &out, &|p| p.normalize(), &tangential, &|t| {
            bump(t.x, t.y, 1.0)
        });
        assert!(rms < 0.05, "{dir:?}: RMS {rms}");
        let miss = (at.normalize() * r - point).length();
        assert!(miss < texel(&clip), "{dir:?}: landed {miss} from the point");
        // Nothing moves on the far side: the footprint does not project through.
        let far = target
            .positions
            .iter()
            .zip(&out.positions)
            .filter(|(p, _)| p.dot(dir) < 0.0)
            .map(|(p, q)| (*q - *p).length())
            .fold(0.0, f32::max);
        assert_eq!(far, 0.0, "{dir:?}: the far side moved by {far}");
        eprintln!(
            "sphere at {dir:?}: profile RMS {:.2} %, landed {miss:.4} from the point",
            100.0 * rms
        );
    }
}

#[test]
fn rotation_about_the_normal_and_non_uniform_scale_act_in_the_plane() {
    // An elliptic bump (1.6× longer along x) turned 90° about the normal lies along y; the
    // round bump scaled (2, 1, 1) is twice as long along x.
    let centre = Vec3::new(0.0, 0.0, 0.2);
    let target = plane(centre, Vec3::Z);
    let flat = |p: Vec3| (p - centre).truncate();
    let long = bump_clip(1.6);
    let out = paste(&target, &long, centre, 90.0, Vec3::ONE);
    let (rms, _) = profile_error(&target, &out, &|_| Vec3::Z, &flat, &|t| {
        bump(-t.y, t.x, 1.6)
    });
    assert!(rms < 0.05, "rotated: RMS {rms}");
    let (wrong, _) = profile_error(&target, &out, &|_| Vec3::Z, &flat, &|t| bump(t.x, t.y, 1.6));
    assert!(
        wrong > 4.0 * rms,
        "the unrotated profile fits as well ({wrong} vs {rms})"
    );
    let round = bump_clip(1.0);
    let out = paste(&target, &round, centre, 0.0, Vec3::new(2.0, 1.0, 1.0));
    let (rms, _) = profile_error(&target, &out, &|_| Vec3::Z, &flat, &|t| bump(t.x, t.y, 2.0));
    assert!(rms < 0.05, "scaled: RMS {rms}");
}

#[test]
fn the_targets_own_ripple_survives_under_the_stamp() {
    // The same grid flat and with a 4 mm ripple of 5 cm wavelength: per vertex, what the
    // paste adds is the same on both (the ripple is displaced, not erased).
    let clip = bump_clip(1.0);
    let centre = Vec3::new(1.0, 1.0, 0.0);
    let flat = grid_plane(101, 101, 2.0, 0.0, 0);
    let mut rippled = flat.clone();
    let k = std::f32::consts::TAU / 0.05;
    for p in &mut rippled.positions {
        p.z += 0.004 * (k * p.x).sin() * (k * p.y).cos();
    }
    let a = paste(&flat, &clip, centre, 0.0, Vec3::ONE);
    let b = paste(&rippled, &clip, centre, 0.0, Vec3::ONE);
    let (mut se, mut ripple, mut n) = (0.0, 0.0, 0);
    for i in 0..flat.vertex_count() {
        if (flat.positions[i] - centre).truncate().length() > 0.4 {
            continue;
        }
        let d = (b.positions[i] - rippled.positions[i]) - (a.positions[i] - flat.positions[i]);
        se += d.length_squared();
        ripple += (rippled.positions[i].z - flat.positions[i].z).powi(2);
        n += 1;
    }
    let rel = (se / ripple).sqrt();
    assert!(n > 1000);
    assert!(rel < 0.1, "relative RMS {rel} (1 means the ripple is gone)");
    eprintln!("ripple kept: relative RMS difference {rel:.3}");
}
