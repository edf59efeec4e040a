//! Tests of insertion (§5.2): a stamp on a plane reproduces its profile, refinement keeps
//! detail on coarse targets, vector stamps, mesh parts, timing and fades, far placements.
use super::*;
use crate::clip::stamp::StampOptions;
use crate::synth::{grid_plane, icosphere};

const NO_REFINE: PasteOptions = PasteOptions {
    refine: false,
    refine_factor: 2.0,
    mode: PasteMode::Add,
};

fn bump_on(mut m: TriMesh, c: Vec3, amp: f32) -> TriMesh {
    for p in &mut m.positions {
        p.z += amp * (-(*p - c).truncate().length_squared() / 0.01).exp();
    }
    m
}

fn patch(m: &TriMesh, c: Vec3, r: f32) -> Vec<u32> {
    (0..m.vertex_count() as u32)
        .filter(|&v| (m.positions[v as usize] - c).truncate().length() < r)
        .collect()
}

/// The stamp, built on the CPU at σ = `sigma`, of the patch of radius `r` about a bump of
/// height `amp` in the middle of an `n` × `n` grid plane of side `size`.
fn bump_stamp(n: usize, size: f32, amp: f32, r: f32, sigma: f64, opts: &StampOptions) -> Stamp {
    let c = Vec3::new(0.5 * size, 0.5 * size, 0.0);
    let src = bump_on(grid_plane(n, n, size, 0.0, 0), c, amp);
    let (s_mesh, _) = sub_mesh(&src, &patch(&src, c, r));
    Stamp::build(&s_mesh, sigma, opts, &crate::kernels::CpuKernels).unwrap()
}

/// The stamp of a bump 0.1 high on a 2 m plane of 41² vertices that most tests paste.
fn big_bump_stamp(opts: &StampOptions) -> Stamp {
    bump_stamp(41, 2.0, 0.1, 0.45, 3.0, opts)
}

#[test]
fn stamp_pasted_on_a_flat_plane_reproduces_the_height_profile() {
    let stamp = big_bump_stamp(&StampOptions::default());
    // Paste at another place on a flat, differently triangulated plane.
    let target = grid_plane(45, 45, 2.0, 0.3, 3);
    let place = Placement {
        at: Vec3::new(0.8, 1.1, 0.0),
        ..Placement::identity(stamp.origin)
    };
    let out = paste_frame(
        &target,
        &FrameRep::Stamp(Box::new(stamp)),
        &place,
        1.0,
        &PasteOptions::default(),
    )
    .unwrap();
    let mut se = 0.0;
    let mut n = 0;
    for p in &out.positions {
        let e = 0.1 * (-(*p - Vec3::new(0.8, 1.1, 0.0)).truncate().length_squared() / 0.01).exp();
        let r = (*p - Vec3::new(0.8, 1.1, 0.0)).truncate().length();
        if r < 0.4 {
            se += (p.z - e).powi(2);
            n += 1;
        }
    }
    let rms = (se / n as f32).sqrt();
    assert!(rms < 0.005, "RMS height error {rms} (amplitude 0.1)");
}

/// Height of a z-up sheet at (x, y): barycentric interpolation in the triangle that
/// contains the point seen from above (brute force; small meshes only).
fn height_at(m: &TriMesh, x: f32, y: f32) -> Option<f32> {
    let p = Vec2::new(x, y);
    for t in &m.triangles {
        let [a, b, c] = t.map(|v| m.positions[v as usize]);
        let (a2, b2, c2) = (a.truncate(), b.truncate(), c.truncate());
        let area = (b2 - a2).perp_dot(c2 - a2);
        if area.abs() < 1e-12 {
            continue;
        }
        let wa = (b2 - p).perp_dot(c2 - p) / area;
        let wb = (c2 - p).perp_dot(a2 - p) / area;
        let wc = 1.0 - wa - wb;
        if wa >= -1e-6 && wb >= -1e-6 && wc >= -1e-6 {
            return Some(wa * a.z + wb * b.z + wc * c.z);
        }
    }
    None
}

/// RMS of the pasted surface's height against the bump's, over a fine probe grid.
fn profile_rms(m: &TriMesh, centre: Vec2, amp: f32) -> f32 {
    let mut se = 0.0;
    let mut n = 0;
    for j in 0..40 {
        for i in 0..40 {
            let q = centre + Vec2::new(i as f32 - 19.5, j as f32 - 19.5) * 0.02;
            if (q - centre).length() > 0.35 {
                continue;
            }
            let want = amp * (-(q - centre).length_squared() / 0.01).exp();
            if let Some(h) = height_at(m, q.x, q.y) {
                se += (h - want).powi(2);
                n += 1;
            }
        }
    }
    (se / n.max(1) as f32).sqrt()
}

/// Fidelity (issue 3): a stamp of a bump pasted on a plane of similar resolution and on
/// one 4× coarser, with and without refinement; errors as a fraction of the height.
#[test]
fn refinement_keeps_detail_on_a_coarse_target() {
    let stamp = big_bump_stamp(&StampOptions::default());
    let rep = FrameRep::Stamp(Box::new(stamp.clone()));
    let at = Vec3::new(1.02, 0.97, 0.0);
    let place = Placement {
        at,
        ..Placement::identity(stamp.origin)
    };
    let centre = at.truncate();
    let run = |target: &TriMesh, refine: bool| {
        let out = paste_frame(
            target,
            &rep,
            &place,
            1.0,
            &PasteOptions {
                refine,
                ..Default::default()
            },
        )
        .unwrap();
        (
            profile_rms(&out, centre, 0.1) / 0.1,
            out.vertex_count() - target.vertex_count(),
        )
    };
    let similar = grid_plane(45, 45, 2.0, 0.3, 3);
    let coarse = grid_plane(11, 11, 2.0, 0.3, 3); // edges 0.2 against the source's 0.05
    let (e_similar, _) = run(&similar, true);
    let (e_off, _) = run(&coarse, false);
    let (e_on, added) = run(&coarse, true);
    eprintln!(
            "relative RMS: similar {:.2} %, 4x coarser without refinement {:.2} %, with {:.2} % ({added} vertices added)",
            100.0 * e_similar,
            100.0 * e_off,
            100.0 * e_on
        );
    assert!(e_similar < 0.03, "similar resolution: {e_similar}");
    assert!(
        e_on < 0.5 * e_off,
        "refinement must help: {e_on} vs {e_off}"
    );
    assert!(e_on < 0.06, "coarse with refinement: {e_on}");
}

/// A vector stamp pastes from the exact per-vertex values: on the bump it is at least
/// as faithful as the maps, and its sampling equals the source values at the vertices.
#[test]
fn vector_stamps_paste_from_exact_values() {
    let stamp = big_bump_stamp(&StampOptions {
        vector: true,
        ..Default::default()
    });
    let v = stamp.vector.as_ref().unwrap();
    let loc = VectorLocator::new(v).unwrap();
    for k in (0..v.base.len()).step_by(17) {
        let (cov, d, _) = loc.sample(v.base[k].truncate());
        assert_eq!(cov, 1.0);
        assert!((d - v.displacement[k]).length() < 1e-5, "vertex {k}");
    }
    assert_eq!(loc.sample(Vec2::splat(50.0)).0, 0.0);
    let at = Vec3::new(1.02, 0.97, 0.0);
    let place = Placement {
        at,
        ..Placement::identity(stamp.origin)
    };
    let target = grid_plane(45, 45, 2.0, 0.3, 3);
    let rms = |st: &Stamp| {
        let out = paste_frame(
            &target,
            &FrameRep::Stamp(Box::new(st.clone())),
            &place,
            1.0,
            &PasteOptions::default(),
        )
        .unwrap();
        profile_rms(&out, at.truncate(), 0.1) / 0.1
    };
    let raster = Stamp {
        vector: None,
        ..stamp.clone()
    };
    let (e_vector, e_raster) = (rms(&stamp), rms(&raster));
    eprintln!(
        "relative RMS: vector {:.2} %, maps {:.2} %",
        100.0 * e_vector,
        100.0 * e_raster
    );
    assert!(e_vector < 0.03 && e_vector <= e_raster * 1.1);
}

#[test]
fn mesh_paste_is_the_transformed_mesh_and_fades_out() {
    let ball = icosphere(0.1, 1);
    let target = grid_plane(5, 5, 1.0, 0.0, 0);
    let place = Placement {
        at: Vec3::new(0.5, 0.5, 1.0),
        scale: Vec3::splat(2.0),
        ..Placement::identity(Vec3::ZERO)
    };
    let out = paste_frame(
        &target,
        &FrameRep::Mesh(ball.clone()),
        &place,
        1.0,
        &NO_REFINE,
    )
    .unwrap();
    assert_eq!(
        out.vertex_count(),
        target.vertex_count() + ball.vertex_count()
    );
    let p = out.positions[target.vertex_count()];
    assert!((p - (Vec3::new(0.5, 0.5, 1.0) + 2.0 * ball.positions[0])).length() < 1e-6);
    let faded = paste_frame(&target, &FrameRep::Mesh(ball), &place, 0.2, &NO_REFINE).unwrap();
    assert_eq!(faded, target);
}

#[test]
fn timing_maps_frames_and_fades() {
    let t = Timing {
        t0: 10,
        time_scale: 2.0,
        fade_in: 3,
        fade_out: 0,
    };
    // Clip frame k shows at target frame 10 + 2k; frames between are halfway.
    assert_eq!(t.clip_time_at(4, 9), None);
    assert_eq!(t.clip_time_at(4, 10).map(|x| x.0), Some(0.0));
    assert_eq!(t.clip_time_at(4, 13).map(|x| x.0), Some(1.5));
    assert_eq!(t.clip_time_at(4, 14).map(|x| x.0), Some(2.0));
    assert_eq!(t.clip_time_at(4, 16).map(|x| x.0), Some(3.0));
    assert_eq!(t.clip_time_at(4, 17), None);
    assert_eq!(t.clip_time_at(4, 10).unwrap().1, 0.25);
    assert_eq!(t.clip_time_at(4, 13).unwrap().1, 1.0);
    let out = Timing {
        fade_out: 1,
        ..Timing::default()
    };
    assert_eq!(out.clip_time_at(3, 2).unwrap().1, 0.5);
    assert_eq!(Timing::default().clip_time_at(3, 1), Some((1.0, 1.0)));
    assert!(Timing {
        time_scale: 0.0,
        ..Timing::default()
    }
    .validate()
    .is_err());
    // A first frame beyond ±2^40 is no frame number; one that was never validated plays
    // without overflowing.
    let far = Timing {
        t0: i64::MAX,
        ..Timing::default()
    };
    assert!(far.validate().is_err());
    assert_eq!(far.target_frame_of(5), i64::MAX);
    assert_eq!(far.clip_time_at(3, 0), None);
    let limit = crate::io::sequence::FRAME_NUMBER_LIMIT;
    for t0 in [-limit, limit] {
        assert!(Timing {
            t0,
            ..Timing::default()
        }
        .validate()
        .is_ok());
    }
}

#[test]
fn zero_weight_leaves_the_target_alone_and_far_away_is_an_error() {
    let stamp = bump_stamp(21, 1.0, 0.05, 0.3, 1.5, &StampOptions::default());
    let target = grid_plane(21, 21, 1.0, 0.0, 0);
    let rep = FrameRep::Stamp(Box::new(stamp.clone()));
    let out = paste_frame(
        &target,
        &rep,
        &Placement::identity(stamp.origin),
        0.0,
        &NO_REFINE,
    )
    .unwrap();
    for (a, b) in out.positions.iter().zip(&target.positions) {
        assert!((*a - *b).length() < 1e-5);
    }
    let far = Placement {
        at: Vec3::new(50.0, 0.0, 0.0),
        ..Placement::identity(stamp.origin)
    };
    let e = paste_frame(&target, &rep, &far, 1.0, &PasteOptions::default()).unwrap_err();
    assert!(e.to_string().contains("no target surface"), "{e}");
    assert!(e.to_string().contains("(50.0000, 0.0000, 0.0000)"), "{e}");
    // A blend with one layer far away, over the surface and by projection: the paste is
    // the error naming that point, its preview shows the near layer's footprint alone.
    for on_surface in [true, false] {
        let layer = |placement: Placement, blend: f32| StampLayer {
            stamp: &stamp,
            placement,
            weight: 1.0,
            blend,
            on_surface,
        };
        let near = Placement::identity(stamp.origin);
        let layers = [layer(near, 0.5), layer(far, 0.5)];
        let e = paste_stamps(&target, &layers, &NO_REFINE).unwrap_err();
        assert!(e.to_string().contains("(50.0000, 0.0000, 0.0000)"), "{e}");
        let preview = footprint_vertices(&target, &layers).unwrap();
        let alone = footprint_vertices(&target, &layers[..1]).unwrap();
        assert!(!alone.is_empty());
        assert_eq!(preview, alone, "on surface: {on_surface}");
    }
}

/// A blend refines the union of its layers' footprints once: a stamp blended half and half
/// with itself gives the single stamp's mesh (same refinement, same displacement), and a
/// blend of two stamps side by side refines under both.
#[test]
fn a_blend_refines_the_union_of_its_footprints_once() {
    let stamp = big_bump_stamp(&StampOptions::default());
    let coarse = grid_plane(11, 11, 2.0, 0.3, 3);
    let layer = |x: f32, blend: f32| StampLayer {
        stamp: &stamp,
        placement: Placement {
            at: Vec3::new(x, 1.0, 0.0),
            ..Placement::identity(stamp.origin)
        },
        weight: 1.0,
        blend,
        on_surface: false,
    };
    let opts = PasteOptions::default();
    let (one, s1) = paste_stamps_with_stats(&coarse, &[layer(1.0, 1.0)], &opts).unwrap();
    let (two, s2) =
        paste_stamps_with_stats(&coarse, &[layer(1.0, 0.5), layer(1.0, 0.5)], &opts).unwrap();
    assert!(s1.refined > 0);
    assert_eq!(
        (s2.refined, two.triangles.clone()),
        (s1.refined, one.triangles.clone())
    );
    for (a, b) in one.positions.iter().zip(&two.positions) {
        assert!(a.distance(*b) < 1e-5, "{a} vs {b}");
    }
    // Apart (one refinement budget, the larger of the two alone): both are refined.
    let (apart, _) =
        paste_stamps_with_stats(&coarse, &[layer(0.6, 0.5), layer(1.4, 0.5)], &opts).unwrap();
    let new = &apart.positions[coarse.vertex_count()..];
    assert!(new.iter().any(|p| p.x < 0.9) && new.iter().any(|p| p.x > 1.1));
}

#[test]
fn displacing_many_vertices_at_once_gives_the_values_of_one_at_a_time() {
    let vector = big_bump_stamp(&StampOptions {
        vector: true,
        ..Default::default()
    });
    let raster = Stamp {
        vector: None,
        ..vector.clone()
    };
    let target = grid_plane(45, 45, 2.0, 0.3, 3);
    let adj = VertexAdjacency::from_mesh(&target);
    for stamp in [&vector, &raster] {
        let p = Placed::new(
            stamp,
            Placement {
                at: Vec3::new(1.02, 0.97, 0.0),
                ..Placement::identity(stamp.origin)
            },
        );
        let fp = footprint::projected(&target, &adj, &p, target.vertex_count());
        let all: Vec<u32> = (0..target.vertex_count() as u32).collect();
        assert!(fp.vertices().count() > DISPLACE_PARALLEL_MIN);
        // One at a time, as refinement measures edges without `prepare`.
        let mut one = Samples {
            of: vec![Vec::new()],
        };
        let mut moved_one = Vec::new();
        let each: Vec<Vec3> = all
            .iter()
            .map(|&v| displaced(&target, &p, &fp, 0, v as usize, &mut moved_one, &mut one))
            .collect();
        // At once, with a few samples already cached; then read back through `displaced`.
        let mut many = Samples {
            of: vec![Vec::new()],
        };
        let mut moved_many = Vec::new();
        for v in (0..target.vertex_count()).step_by(7) {
            if let Some(c) = fp.coords[v] {
                many.get(0, &p, v, c);
            }
        }
        displace_all(&target, &p, &fp, 0, &all, &mut moved_many, &mut many);
        assert!(moved_many.iter().all(Option::is_some));
        for &v in &all {
            let got = displaced(&target, &p, &fp, 0, v as usize, &mut moved_many, &mut many);
            assert_eq!(
                got.to_array().map(f32::to_bits),
                each[v as usize].to_array().map(f32::to_bits)
            );
            let (a, b) = (
                one.of[0].get(v as usize).copied().flatten(),
                many.of[0].get(v as usize).copied().flatten(),
            );
            assert_eq!(a.is_some(), b.is_some(), "vertex {v}");
            if let (Some(a), Some(b)) = (a, b) {
                assert_eq!(
                    (a.0.to_bits(), a.1, a.2),
                    (b.0.to_bits(), b.1, b.2),
                    "vertex {v}"
                );
            }
        }
        // Some vertices are moved by the stamp, some are outside it.
        assert!(all
            .iter()
            .any(|&v| each[v as usize] != target.positions[v as usize]));
        assert!(all
            .iter()
            .any(|&v| each[v as usize] == target.positions[v as usize]));
        // Edge lengths measured at once, as a blend's refinement measures them one at a
        // time: the largest over its layers (here the same layer twice, the second with no
        // limit, so not measured) of the displaced length in units of the limit.
        let edges: Vec<(u32, u32)> = target
            .triangles
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .collect();
        let moved = [moved_many.clone(), Vec::new()];
        let mut out = Vec::new();
        assert!(measure_all(&moved, &[0.5, 0.0], &edges, &mut out));
        for (&(a, b), &l) in edges.iter().zip(&out) {
            let d = each[a as usize].distance(each[b as usize]) / 0.5;
            assert_eq!(l.to_bits(), d.max(0.0).to_bits(), "edge {a}-{b}");
        }
        // An end point not displaced yet: not measured at once.
        let mut partial = moved_many.clone();
        partial[edges[0].0 as usize] = None;
        assert!(!measure_all(&[partial], &[0.5], &edges, &mut out));
        assert!(out.is_empty());
    }
}

/// The sample of a vector stamp at `p` by brute force: of the base triangles whose
/// barycentric weights at `p` are all at least −`SLACK_W`, the highest at `p`, the first
/// of those equally high (the triangle test and the interpolation are the locator's own:
/// what is checked is the search).
fn brute_force_sample(v: &crate::clip::stamp::VectorStamp, p: Vec2) -> (f32, Vec3, Vec3) {
    let mut best: Option<(f32, [usize; 3], [f32; 3])> = None;
    for t in &v.triangles {
        let t = t.map(|x| x as usize);
        if let Some((w, height)) = weights_and_height(v, t, p) {
            if best.is_none_or(|(h, _, _)| height > h) {
                best = Some((height, t, w));
            }
        }
    }
    best.map_or((0.0, Vec3::ZERO, Vec3::ZERO), |(_, t, w)| {
        interpolated(v, t, w)
    })
}

/// A folded vector stamp (random overlapping triangles, a third of them flat at height 0
/// above the others, so that several contain a point at exactly the same height): the locator's sample is
/// the brute-force one, bit for bit, at points not within the slack band of any triangle's
/// border (there the box tests, not the weights, decide).
#[test]
fn the_vector_locator_samples_the_brute_force_triangle() {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let n = 90;
    let base: Vec<Vec3> = (0..n)
        .map(|k| {
            let z = if k % 3 == 0 { 0.0 } else { -next() };
            Vec3::new(next(), next(), z)
        })
        .collect();
    let mut pick = |flat: bool| loop {
        let k =
            (next() * (n / 3) as f32) as u32 * 3 + if flat { 0 } else { (next() * 2.0) as u32 + 1 };
        if (k as usize) < n {
            break k;
        }
    };
    let triangles: Vec<[u32; 3]> = (0..400)
        .map(|i| {
            let flat = i % 3 == 0;
            [pick(flat), pick(flat), pick(flat || i % 5 == 0)]
        })
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    let displacement: Vec<Vec3> = (0..n).map(|_| Vec3::new(next(), next(), next())).collect();
    let normal: Vec<Vec3> = (0..n)
        .map(|_| Vec3::new(next() - 0.5, next() - 0.5, 1.0))
        .collect();
    let v = crate::clip::stamp::VectorStamp::new(base, displacement, normal, triangles);
    let loc = VectorLocator::new(&v).unwrap();
    let (mut used, mut ties) = (0, 0);
    for _ in 0..4000 {
        let p = Vec2::new(next(), next());
        let mut near_border = false;
        let mut heights = Vec::new();
        for t in &v.triangles {
            let [a, b, c] = t.map(|x| v.base[x as usize].truncate());
            let area = (b - a).perp_dot(c - a);
            let wa = (b - p).perp_dot(c - p) / area;
            let wb = (c - p).perp_dot(a - p) / area;
            let m = wa.min(wb).min(1.0 - wa - wb);
            near_border |= (-4.0 * SLACK_W..1e-4).contains(&m);
            if m >= 0.0 {
                let z = t.map(|x| v.base[x as usize].z);
                heights.push(wa * z[0] + wb * z[1] + (1.0 - wa - wb) * z[2]);
            }
        }
        if near_border {
            continue;
        }
        used += 1;
        let top = heights.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        ties += usize::from(heights.iter().filter(|&&h| h == top).count() > 1);
        let (a, b) = (loc.sample(p), brute_force_sample(&v, p));
        assert_eq!(a.0.to_bits(), b.0.to_bits(), "{p}");
        assert_eq!(
            a.1.to_array().map(f32::to_bits),
            b.1.to_array().map(f32::to_bits),
            "{p}"
        );
        assert_eq!(
            a.2.to_array().map(f32::to_bits),
            b.2.to_array().map(f32::to_bits),
            "{p}"
        );
    }
    assert!(
        used > 500 && ties > 50,
        "{used} points, {ties} with tied heights"
    );
}

/// Nested triangles in one corner, each 0.9 times the size of the one before (sizes over
/// 18 orders of magnitude): the area-cost tree stays within the traversal stack and samples
/// as the brute force does. (This input builds a tree 26 deep with or without the
/// `SAH_DEPTH` cap; no input found so far needs the cap, which bounds the depth by
/// construction.)
#[test]
fn nested_triangles_stay_within_the_stack_and_sample_as_the_brute_force() {
    let n = 400u32;
    let mut base = Vec::new();
    let mut triangles = Vec::new();
    for k in 0..n {
        let r = 0.9f32.powi(k as i32);
        base.extend([
            Vec3::new(0.0, 0.0, -(k as f32)),
            Vec3::new(r, 0.0, -(k as f32)),
            Vec3::new(0.0, r, -(k as f32)),
        ]);
        triangles.push([3 * k, 3 * k + 1, 3 * k + 2]);
    }
    let v = crate::clip::stamp::VectorStamp::new(
        base.clone(),
        base.iter().map(|p| Vec3::new(0.0, 0.0, -p.z)).collect(),
        vec![Vec3::Z; base.len()],
        triangles,
    );
    let loc = VectorLocator::new(&v).unwrap();
    let (mut deepest, mut todo) = (0, vec![(0usize, 0usize)]);
    while let Some((i, d)) = todo.pop() {
        deepest = deepest.max(d);
        if loc.tree.nodes[i].count == 0 {
            let c = loc.tree.nodes[i].first as usize;
            todo.extend([(c, d + 1), (c + 1, d + 1)]);
        }
    }
    assert!(deepest < STACK, "depth {deepest}");
    for p in [
        Vec2::new(0.3, 0.2),
        Vec2::new(1e-3, 2e-3),
        Vec2::new(1e-9, 2e-9),
    ] {
        let (a, b) = (loc.sample(p), brute_force_sample(&v, p));
        assert_eq!((a.0, a.1, a.2), (b.0, b.1, b.2), "{p}");
    }
    // Far outside, the weights in a triangle 1e-7 across cancel to noise (the brute force
    // can take one); the boxes cannot.
    assert_eq!(loc.sample(Vec2::splat(5.0)).0, 0.0);
}

/// The box tree kept with a vector stamp: the second locator of a stamp reuses the first's
/// tree, clones share it, and a stamp whose base or triangles changed since samples as a
/// new stamp of the same values does (the tree is rebuilt, never stale). The tree is not
/// part of the stamp's value: equal stamps compare equal and serialize alike with or
/// without it.
#[test]
fn the_kept_locator_is_reused_and_never_stale() {
    use std::sync::Arc;
    let base = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(1.0, 1.0, 0.5),
    ];
    let values = |z: f32| vec![Vec3::new(0.0, 0.0, z); 4];
    let mut v = crate::clip::stamp::VectorStamp::new(
        base,
        values(1.0),
        values(1.0),
        vec![[0, 1, 2], [1, 3, 2]],
    );
    let fresh = v.clone();
    let first = VectorLocator::new(&v).unwrap();
    let again = VectorLocator::new(&v).unwrap();
    assert!(Arc::ptr_eq(&first.tree, &again.tree));
    let copy = v.clone();
    assert!(Arc::ptr_eq(
        &first.tree,
        &VectorLocator::new(&copy).unwrap().tree
    ));
    assert_eq!(v, fresh);
    let bytes = |s: &crate::clip::stamp::VectorStamp| serde_json::to_vec(s).unwrap();
    assert_eq!(bytes(&v), bytes(&fresh));
    let p = Vec2::new(0.8, 0.6);
    assert_eq!(first.sample(p).0, 1.0);
    drop((first, again));

    // Move the second triangle away: the point is no longer covered.
    v.base[3] = Vec3::new(5.0, 5.0, 0.5);
    v.base[1] = Vec3::new(4.0, 5.0, 0.0);
    let moved = VectorLocator::new(&v).unwrap();
    let rebuilt = crate::clip::stamp::VectorStamp::new(
        v.base.clone(),
        v.displacement.clone(),
        v.normal.clone(),
        v.triangles.clone(),
    );
    for q in [p, Vec2::new(0.1, 0.1), Vec2::new(4.5, 4.9)] {
        assert_eq!(
            moved.sample(q),
            VectorLocator::new(&rebuilt).unwrap().sample(q)
        );
        assert_eq!(moved.sample(q), brute_force_sample(&v, q));
    }
    assert_eq!(moved.sample(p).0, 0.0);
    // Fewer triangles than the tree was built over: rebuilt, no index out of range.
    v.triangles.truncate(1);
    assert_eq!(
        VectorLocator::new(&v)
            .unwrap()
            .sample(Vec2::new(4.5, 4.9))
            .0,
        0.0
    );
}
