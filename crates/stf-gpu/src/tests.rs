//! Shader validation (naga) and CPU/GPU parity on generated meshes. Tests that need a
//! device skip with a message unless `STF_REQUIRE_GPU=1`.

use super::*;
use glam::{Vec2, Vec3};
use stf_core::detect::ThresholdMode;
use stf_core::kernels::STAMP_ATTRIBUTES;
use stf_core::synth::{grid_plane, icosphere};

#[test]
fn every_shader_parses_and_validates_with_naga() {
    for (name, src) in [
        ("curvature.wgsl", context::CURVATURE_WGSL),
        ("diffuse.wgsl", context::DIFFUSE_WGSL),
        ("threshold.wgsl", context::THRESHOLD_WGSL),
        ("stamp.wgsl", context::STAMP_WGSL),
    ] {
        let module = naga::front::wgsl::parse_str(src)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }
}

#[test]
fn backends_parse_and_cpu_resolves() {
    assert_eq!("cpu".parse::<Backend>().unwrap(), Backend::Cpu);
    assert_eq!("gpu".parse::<Backend>().unwrap(), Backend::Gpu);
    assert!("tpu".parse::<Backend>().is_err());
    assert!(matches!(resolve(Backend::Cpu), Ok(Resolved::Cpu)));
    // Auto never fails: it is the GPU or the CPU fallback.
    assert!(resolve(Backend::Auto).is_ok());
}

#[test]
fn workgroups_cover_every_item_within_the_limit() {
    for &(n, max) in &[
        (1usize, 65535u32),
        (256, 65535),
        (257, 65535),
        (20_000_000, 65535),
        (10_000, 7),
    ] {
        let (x, y) = context::workgroups(n, max);
        assert!(x <= max);
        assert!(
            x as u64 * y as u64 * 256 >= n as u64,
            "{n} items, limit {max}: {x} × {y}"
        );
        assert!(((x as u64 * y as u64) - 1) * 256 < n as u64 + 256 * x as u64);
    }
}

/// A wavy, jittered plane, so curvature has both signs and all sizes.
pub(crate) fn wavy(n: usize) -> TriMesh {
    let mut m = grid_plane(n, n, 1.0, 0.3, 7);
    for p in m.positions.iter_mut() {
        p.z = 0.05 * (9.0 * p.x).sin() * (7.0 * p.y).cos() + 0.01 * (31.0 * p.x * p.y).sin();
    }
    m
}

/// Largest |gpu − cpu| over the largest |cpu|.
fn relative_error(gpu: &[f32], cpu: &[f32]) -> f32 {
    let scale = cpu
        .iter()
        .fold(0f32, |a, &c| a.max(c.abs()))
        .max(f32::MIN_POSITIVE);
    gpu.iter()
        .zip(cpu)
        .map(|(g, c)| (g - c).abs())
        .fold(0f32, f32::max)
        / scale
}

/// Checks the GPU detection of `mesh` against the CPU reference; returns the relative
/// errors of curvature and diffused curvature.
pub(crate) fn check_detection(
    ctx: &GpuContext,
    mesh: &TriMesh,
    params: &DetectParams,
) -> (f32, f32) {
    let g = FrameGeometry::build(mesh);
    let cpu = CpuKernels.detect_region(mesh, &g, params).unwrap();
    let gpu = ctx.detect_region(mesh, &g, params).unwrap();
    assert_eq!(gpu.curvature.len(), cpu.curvature.len());
    let ec = relative_error(&gpu.curvature, &cpu.curvature);
    let ed = relative_error(&gpu.diffused, &cpu.diffused);
    assert!(ec < 1e-4, "curvature: relative error {ec}");
    assert!(ed < 1e-4, "diffused: relative error {ed}");
    // The mask is the threshold of the GPU's own values, exactly...
    let own = stf_core::detect::threshold(&gpu.diffused, params.gamma, params.mode);
    assert_eq!(own.mask(), gpu.region.mask());
    // ...and the CPU's selection but for values within the tolerance of γ.
    let scale = cpu.diffused.iter().fold(0f32, |a, &c| a.max(c.abs()));
    for (i, (&a, &b)) in cpu.region.mask().iter().zip(gpu.region.mask()).enumerate() {
        if a != b {
            let v = match params.mode {
                ThresholdMode::Signed => cpu.diffused[i],
                ThresholdMode::Magnitude => cpu.diffused[i].abs(),
            };
            assert!(
                (v - params.gamma).abs() <= 1e-4 * scale,
                "vertex {i}: cpu {a}, gpu {b}, value {v}, γ {}",
                params.gamma
            );
        }
    }
    (ec, ed)
}

#[test]
fn gpu_detection_matches_the_cpu_on_generated_meshes() {
    let Some(ctx) = test_context("gpu_detection_matches_the_cpu_on_generated_meshes") else {
        return;
    };
    let sphere = icosphere(0.3, 4);
    let plane = wavy(60);
    for (name, mesh) in [("sphere", &sphere), ("wavy plane", &plane)] {
        for &(beta, lambda, mode) in &[
            (0usize, 1.0f32, ThresholdMode::Signed),
            (1, 0.5, ThresholdMode::Magnitude),
            (10, 1.0, ThresholdMode::Signed),
            (100, 0.7, ThresholdMode::Magnitude),
        ] {
            let params = DetectParams {
                beta,
                lambda,
                gamma: 1.0,
                mode,
                morphology: vec![],
            };
            let (ec, ed) = check_detection(&ctx, mesh, &params);
            eprintln!("{name} β={beta}: curvature {ec:.2e}, diffused {ed:.2e}");
        }
    }
    // A sphere's curvature is 2/r everywhere: every vertex above γ = 6, none above 7.
    let g = FrameGeometry::build(&sphere);
    for (gamma, all) in [(6.0, true), (7.0, false)] {
        let p = DetectParams {
            gamma,
            morphology: vec![],
            ..DetectParams::default()
        };
        let d = ctx.detect_region(&sphere, &g, &p).unwrap();
        assert_eq!(d.region.len(), if all { sphere.vertex_count() } else { 0 });
    }
}

#[test]
fn gpu_mask_only_detection_reads_back_one_bit_per_vertex_and_selects_the_same() {
    let test = "gpu_mask_only_detection_reads_back_one_bit_per_vertex_and_selects_the_same";
    if test_context(test).is_none() {
        return;
    }
    // A context of its own: the shared one's byte count moves with the other tests.
    let kernels = GpuKernels {
        context: Arc::new(GpuContext::new().unwrap()),
    };
    let ctx = &kernels.context;
    for mesh in [wavy(61), wavy(40)] {
        let n = mesh.vertex_count();
        let g = FrameGeometry::build(&mesh);
        let mut params = DetectParams {
            beta: 10,
            mode: ThresholdMode::Magnitude,
            morphology: vec![],
            ..DetectParams::default()
        };
        // γ at the median |curvature|: about half the vertices selected.
        let mut k: Vec<f32> = CpuKernels
            .detect_region(&mesh, &g, &params)
            .unwrap()
            .diffused;
        k.iter_mut().for_each(|x| *x = x.abs());
        k.sort_by(f32::total_cmp);
        params.gamma = k[n / 2];
        let before = ctx.bytes_read_back();
        let full = ctx.detect_region(&mesh, &g, &params).unwrap();
        let between = ctx.bytes_read_back();
        let region = ctx.select_region(&mesh, &g, &params).unwrap();
        let after = ctx.bytes_read_back();
        let words = n.div_ceil(32) as u64;
        assert_eq!(
            between - before,
            4 * (2 * n as u64 + words),
            "{n} vertices, fields"
        );
        assert_eq!(after - between, 4 * words, "{n} vertices, mask only");
        assert_eq!(region.mask(), full.region.mask());
        assert!(
            !region.is_empty() && region.len() < n,
            "a selection that can differ"
        );
        // Through the kernels trait, as the extraction calls it.
        let run = stf_core::Run::on(&kernels);
        let through = stf_core::detect::select_region(&mesh, &g, 0, &params, &run).unwrap();
        assert_eq!(ctx.bytes_read_back() - after, 4 * words);
        assert_eq!(through.mask(), full.region.mask());
    }
}

#[test]
fn gpu_detection_survives_degenerate_input() {
    let Some(ctx) = test_context("gpu_detection_survives_degenerate_input") else {
        return;
    };
    // Zero-area slivers, a repeated vertex position, an isolated vertex, a non-manifold
    // fan: the CPU gives finite values by its boundary rules and the GPU must agree.
    let mut m = wavy(12);
    let n = m.positions.len() as u32;
    m.positions.push(Vec3::new(0.3, 0.3, 0.0));
    m.positions.push(Vec3::new(0.3, 0.3, 0.0));
    m.positions.push(Vec3::new(0.6, 0.3, 0.0));
    m.positions.push(Vec3::new(5.0, 5.0, 5.0)); // isolated
    m.triangles.push([n, n + 1, n + 2]); // zero area (repeated point)
    m.triangles.push([n, n + 2, n + 2 - 1]);
    m.triangles.push([0, 1, 2]); // collinear on the grid's first row: a sliver
    m.triangles.push([0, 1, n + 2]); // a third face on an edge: non-manifold
    let params = DetectParams {
        beta: 5,
        morphology: vec![],
        ..DetectParams::default()
    };
    check_detection(&ctx, &m, &params);
    // An empty mesh is an empty result, not a device error.
    let empty = TriMesh::default();
    let d = ctx
        .detect_region(&empty, &FrameGeometry::build(&empty), &params)
        .unwrap();
    assert!(d.curvature.is_empty() && d.region.is_empty());
    // A geometry that belongs to another mesh is refused.
    let g = FrameGeometry::build(&m);
    assert!(matches!(
        ctx.detect_region(&icosphere(1.0, 1), &g, &params),
        Err(GpuError::Input(_))
    ));
}

#[test]
fn batches_and_threads_give_the_same_results_as_single_calls() {
    let Some(ctx) = test_context("batches_and_threads_give_the_same_results_as_single_calls")
    else {
        return;
    };
    // Frames of growing size, so slot buffers are regrown mid-batch.
    let meshes: Vec<TriMesh> = (0..6).map(|k| wavy(10 + 9 * k)).collect();
    let geoms: Vec<FrameGeometry> = meshes.iter().map(FrameGeometry::build).collect();
    let params = DetectParams {
        beta: 20,
        gamma: 0.5,
        morphology: vec![],
        ..DetectParams::default()
    };
    let single: Vec<Detection> = meshes
        .iter()
        .zip(&geoms)
        .map(|(m, g)| ctx.detect_region(m, g, &params).unwrap())
        .collect();
    let frames: Vec<(&TriMesh, &FrameGeometry)> = meshes.iter().zip(&geoms).collect();
    let batch = ctx.detect_regions(&frames, &params).unwrap();
    use rayon::prelude::*;
    let threaded: Vec<Detection> = (0..24)
        .into_par_iter()
        .map(|k| {
            let k = (k * 5) % meshes.len();
            ctx.detect_region(&meshes[k], &geoms[k], &params).unwrap()
        })
        .collect();
    for (k, s) in single.iter().enumerate() {
        assert_eq!(s.diffused, batch[k].diffused, "batch frame {k}");
        assert_eq!(s.region.mask(), batch[k].region.mask());
    }
    for (k, t) in threaded.iter().enumerate() {
        let s = &single[(k * 5) % meshes.len()];
        assert_eq!(s.diffused, t.diffused, "threaded call {k}");
    }
}

#[test]
fn cpu_fallback_selects_what_the_gpu_selects() {
    let Some(_ctx) = test_context("cpu_fallback_selects_what_the_gpu_selects") else {
        return;
    };
    let m = wavy(50);
    let g = FrameGeometry::build(&m);
    let params = DetectParams {
        gamma: 2.0,
        ..DetectParams::default()
    };
    let on = |backend| {
        let kernels = kernels(backend).unwrap();
        stf_core::detect::detect(&m, &g, 0, &params, &stf_core::Run::on(&*kernels)).unwrap()
    };
    let (cpu, gpu) = (on(Backend::Cpu), on(Backend::Gpu));
    assert!(
        cpu.region.len() > 50,
        "the test selects something: {}",
        cpu.region.len()
    );
    assert_eq!(cpu.region.mask(), gpu.region.mask());
}

/// Compares the GPU raster with the CPU reference; returns (coverage mismatches, largest
/// value error over its tolerance). The tolerance is 2e-4 of each attribute's range, or
/// four roundings to the target format of its largest magnitude where that is larger.
pub(crate) fn check_raster(
    ctx: &GpuContext,
    grid: &Grid,
    points: &[Vec2],
    depth: &[f32],
    attributes: &[[f32; STAMP_ATTRIBUTES]],
    triangles: &[[u32; 3]],
) -> (usize, f32) {
    let mesh = StampProjection {
        points,
        depth,
        attributes,
        triangles,
    };
    let (cv, cc) = CpuKernels.rasterize_stamp(grid, &mesh).unwrap();
    let (gv, gc) = ctx.rasterize_stamp(grid, &mesh).unwrap();
    assert_eq!(gv.len(), cv.len());
    // 2e-4 of the attribute's range (float noise of two pipelines), or four roundings to
    // the target format where that is coarser (16-bit on GL; ARCHITECTURE.md D14).
    let rounding = 4.0 * ctx.stamp_precision();
    let mut tolerance = [0f32; STAMP_ATTRIBUTES];
    for (q, t) in tolerance.iter_mut().enumerate() {
        let (lo, hi) = attributes
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), a| {
                (l.min(a[q]), h.max(a[q]))
            });
        *t = (2e-4 * (hi - lo))
            .max(rounding * lo.abs().max(hi.abs()))
            .max(1e-7);
    }
    let mut mismatched = 0;
    let mut worst = 0f32;
    for k in 0..cv.len() {
        if cc[k] != gc[k] {
            mismatched += 1;
            continue;
        }
        for q in 0..STAMP_ATTRIBUTES {
            worst = worst.max((gv[k][q] - cv[k][q]).abs() / tolerance[q]);
        }
    }
    (mismatched, worst)
}

#[test]
fn gpu_raster_matches_the_cpu_on_linear_and_folded_patches() {
    let Some(ctx) = test_context("gpu_raster_matches_the_cpu_on_linear_and_folded_patches") else {
        return;
    };
    // A jittered disc-like patch with smooth attributes, off the texel lattice.
    let m = wavy(30);
    let pts: Vec<Vec2> = m
        .positions
        .iter()
        .map(|p| p.truncate() * 0.9 + 0.013)
        .collect();
    let depth: Vec<f32> = m.positions.iter().map(|p| p.z).collect();
    let attrs: Vec<[f32; STAMP_ATTRIBUTES]> = m
        .positions
        .iter()
        .map(|p| {
            [
                p.x,
                p.y,
                p.z,
                (3.0 * p.x).sin(),
                (2.0 * p.y).cos(),
                p.x * p.y,
                1.0 + p.z,
            ]
        })
        .collect();
    for &(nx, ny) in &[(37usize, 53usize), (128, 128), (300, 17)] {
        let grid = Grid {
            min: Vec2::ZERO,
            max: Vec2::ONE,
            nx,
            ny,
        };
        let (mis, worst) = check_raster(&ctx, &grid, &pts, &depth, &attrs, &m.triangles);
        eprintln!(
            "{nx}×{ny} on {:?}: {mis} coverage mismatches, worst value error {worst:.2} of the tolerance",
            ctx.stamp_format
        );
        assert!(
            mis <= (nx + ny) / 50,
            "{nx}×{ny}: {mis} texels differ in coverage"
        );
        assert!(
            worst <= 1.0,
            "{nx}×{ny}: value error {worst} of the tolerance"
        );
    }
    // A fold: the upper layer must win on both.
    let pts = [Vec2::ZERO, Vec2::new(2.0, 0.0), Vec2::new(0.0, 2.0)];
    let grid = Grid {
        min: Vec2::splat(0.01),
        max: Vec2::splat(0.97),
        nx: 8,
        ny: 8,
    };
    let (v, c) = ctx
        .rasterize_stamp(
            &grid,
            &StampProjection {
                points: &[pts[0], pts[1], pts[2], pts[0], pts[1], pts[2]],
                depth: &[0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
                attributes: &[[1.0; 7], [1.0; 7], [1.0; 7], [5.0; 7], [5.0; 7], [5.0; 7]],
                triangles: &[[0, 1, 2], [3, 4, 5]],
            },
        )
        .unwrap();
    assert!(c.iter().all(|&x| x));
    assert!(v.iter().all(|a| a[0] == 5.0), "the top layer wins");
    // Nothing drawable: an empty raster, not an error.
    let (_, c) = ctx
        .rasterize_stamp(
            &grid,
            &StampProjection {
                points: &pts,
                depth: &[0.0; 3],
                attributes: &[[0.0; 7]; 3],
                triangles: &[[0, 1, 1]],
            },
        )
        .unwrap();
    assert!(c.iter().all(|&x| !x));
}
