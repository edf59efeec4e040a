//! The GPU kernels against the CPU reference on the real `drop` and `boat` scenes: the
//! same features from extraction, diffused curvature within 1e-4, and the same stamps.
//! Skips without a GPU adapter unless `STF_REQUIRE_GPU=1`, and without the data unless
//! `STF_DATA` is set.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

mod common;

use stf::core::clip::{FeatureClip, FrameRep, StampOptions};
use stf::core::detect::{DetectParams, FrameGeometry};
use stf::core::extract::{extract, DiskSource, ExtractParams};
use stf::core::io::{ReadOptions, Sequence};
use stf::core::kernels::{CpuKernels, Kernels};
use stf::gpu::{test_context, GpuKernels};

#[test]
fn real_scenes_extract_to_the_same_features_on_gpu_and_cpu() {
    let Some(context) = test_context("real_scenes_extract_to_the_same_features_on_gpu_and_cpu")
    else {
        return;
    };
    let Some(data) = common::data_dir() else {
        return;
    };
    let gpu = GpuKernels { context };
    for scene in ["drop", "boat"] {
        let seq = Sequence::open(&data.join(scene)).expect("open");
        let src = DiskSource {
            sequence: &seq,
            options: ReadOptions::default(),
        };
        let params = ExtractParams::default();
        let cpu_set = extract(&src, scene, &params, &stf::core::Run::on(&CpuKernels)).unwrap();
        let gpu_set = extract(&src, scene, &params, &stf::core::Run::on(&gpu)).unwrap();
        assert!(
            cpu_set.features.len() > 3,
            "{scene}: {} features",
            cpu_set.features.len()
        );
        assert_eq!(cpu_set, gpu_set, "{scene}: the feature sets differ");
        assert_eq!(cpu_set.to_bytes().unwrap(), gpu_set.to_bytes().unwrap());

        // Curvature itself, with β = 100, on every tenth frame.
        let p = DetectParams {
            beta: 100,
            morphology: vec![],
            ..DetectParams::default()
        };
        let mut worst = 0f32;
        for t in (0..seq.len()).step_by(10) {
            let (m, _) = seq.load(t, &ReadOptions::default()).unwrap();
            let g = FrameGeometry::build(&m);
            let c = CpuKernels.detect_region(&m, &g, &p).unwrap();
            let d = gpu.detect_region(&m, &g, &p).unwrap();
            let scale = c.curvature.iter().fold(0f32, |a, &x| a.max(x.abs()));
            for (k, (a, b)) in [(&c.curvature, &d.curvature), (&c.diffused, &d.diffused)]
                .into_iter()
                .enumerate()
            {
                let e = a
                    .iter()
                    .zip(b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0f32, f32::max)
                    / scale;
                assert!(
                    e < 1e-4,
                    "{scene} frame {t} ({}): {e}",
                    ["raw", "diffused"][k]
                );
                worst = worst.max(e);
            }
        }
        eprintln!("{scene}: worst relative curvature error {worst:.2e}");
    }
}

#[test]
fn real_crown_stamps_match_on_gpu_and_cpu() {
    let Some(context) = test_context("real_crown_stamps_match_on_gpu_and_cpu") else {
        return;
    };
    let Some(data) = common::data_dir() else {
        return;
    };
    let context_precision = context.stamp_precision();
    eprintln!(
        "stamp targets: {:?} (precision {context_precision:.1e})",
        context.stamp_format
    );
    let gpu = GpuKernels { context };
    let seq = Sequence::open(&data.join("drop")).expect("open");
    let src = DiskSource {
        sequence: &seq,
        options: ReadOptions::default(),
    };
    let set = extract(
        &src,
        "drop",
        &ExtractParams::default(),
        &stf::core::Run::on(&CpuKernels),
    )
    .unwrap();
    // The crown (feature 3) and the jet (11): open patches, so stamps.
    let chosen: Vec<_> = set
        .features
        .iter()
        .filter(|f| [3, 11].contains(&f.id.0))
        .collect();
    assert_eq!(chosen.len(), 2);
    let load = |t| seq.load(t, &ReadOptions::default()).map(|(m, _)| m);
    let options = StampOptions::default();
    let l = set.characteristic_length;
    let a = FeatureClip::from_features(&chosen, "drop", l, &options, &CpuKernels, load).unwrap();
    let b = FeatureClip::from_features(&chosen, "drop", l, &options, &gpu, load).unwrap();
    let (mut stamps, mut texels, mut mismatched, mut worst) = (0, 0usize, 0usize, 0f32);
    let mut errors: Vec<f32> = Vec::new();
    for (fa, fb) in a.frames.iter().zip(&b.frames) {
        for (pa, pb) in fa.parts.iter().zip(&fb.parts) {
            let (FrameRep::Stamp(sa), FrameRep::Stamp(sb)) = (&pa.rep, &pb.rep) else {
                assert_eq!(pa, pb, "mesh parts are the same on both");
                continue;
            };
            assert_eq!((sa.nx, sa.ny, sa.origin), (sb.nx, sb.ny, sb.origin));
            stamps += 1;
            texels += sa.coverage.len();
            let amp = sa.amplitude.max(1e-6);
            for k in 0..sa.coverage.len() {
                if sa.coverage[k] != sb.coverage[k] {
                    mismatched += 1;
                    continue;
                }
                let e = (0..3)
                    .map(|q| (sa.displacement[k][q] - sb.displacement[k][q]).abs() / amp)
                    .chain((0..3).map(|q| (sa.normal_map[k][q] - sb.normal_map[k][q]).abs()))
                    .fold(0f32, f32::max);
                if sa.coverage[k] {
                    errors.push(e);
                }
                worst = worst.max(e);
            }
        }
    }
    errors.sort_by(f32::total_cmp);
    let q = |f: f64| errors[((errors.len() - 1) as f64 * f) as usize];
    // Tolerances from the target format actually used (ARCHITECTURE.md D14): values are
    // at most about 1 in these units (displacements over the amplitude, unit normals), so
    // rounding one value to the target moves it by at most `eps`; 16-bit targets (the GL
    // backend) round to 2⁻¹¹, 32-bit ones to 2⁻²⁴, where float noise of the two pipelines
    // dominates.
    let eps = context_precision;
    let typical = (2.0 * eps).max(1e-5);
    let large_at = (4.0 * eps).max(1e-3);
    let large = errors.iter().filter(|&&e| e > large_at).count();
    eprintln!(
        "covered {}: median {:.2e}, 99% {:.2e}, 99.99% {:.2e}, {large} above 1e-3",
        errors.len(),
        q(0.5),
        q(0.99),
        q(0.9999)
    );
    eprintln!(
        "{stamps} stamps, {texels} texels: {mismatched} differ in coverage, worst value error {worst:.2e}"
    );
    assert!(stamps > 20, "{stamps} stamps");
    // Texel centres on a triangle edge may be owned differently (the rasteriser snaps to
    // its sub-pixel grid); where the patch folds, that flips which layer a texel shows. Such
    // texels are rare; everywhere else the values agree to float noise.
    assert!(
        (mismatched as f64) < 1e-4 * texels as f64,
        "{mismatched} of {texels} texels differ in coverage"
    );
    assert!(
        (large as f64) < 1e-4 * errors.len() as f64,
        "{large} of {} covered texels differ by more than {large_at:.1e}",
        errors.len()
    );
    assert!(
        q(0.99) < typical,
        "99th percentile of the value error: {} (tolerance {typical:.1e})",
        q(0.99)
    );
    assert!(worst.is_finite());
}
