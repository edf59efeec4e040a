//! The fuzz targets' seeds and every input the fuzzers ever found a crash with
//! (`fuzz/seeds/<target>/`, `fuzz/regressions/<target>/`), run through the same checks as
//! the targets, so a fixed crash stays fixed without a fuzzer installed.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::path::{Path, PathBuf};

use stf_core::clip::{FeatureClip, CLIP_KIND, CLIP_VERSION};
use stf_core::extract::{analyze_frame, ExtractParams, FeatureSet};
use stf_core::format::encode_container;
use stf_core::io::{parse_mesh, ReadOptions};
use stf_core::project::Project;

fn inputs(target: &str) -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz");
    let mut files = Vec::new();
    for kind in ["seeds", "regressions"] {
        let Ok(dir) = std::fs::read_dir(root.join(kind).join(target)) else {
            continue;
        };
        files.extend(dir.filter_map(|e| e.ok()).map(|e| e.path()));
    }
    files.sort();
    files
}

fn mesh_target(target: &str, ext: &str) {
    let files = inputs(target);
    assert!(!files.is_empty(), "{target}: no seeds");
    for f in files {
        let data = std::fs::read(&f).unwrap();
        for weld in [0.0, 1e-3] {
            let opts = ReadOptions {
                weld_eps: weld,
                up: None,
            };
            if let Ok((mesh, _)) = parse_mesh(&data, Path::new(&format!("x.{ext}")), &opts) {
                mesh.validate().unwrap();
                let params = ExtractParams {
                    min_vertices: 1,
                    ..ExtractParams::default()
                };
                analyze_frame(&mesh, 0, &params, &stf_core::Run::default()).unwrap();
            }
        }
    }
}

#[test]
fn ply_corpus() {
    mesh_target("read_ply", "ply");
}

#[test]
fn obj_corpus() {
    mesh_target("read_obj", "obj");
}

#[test]
fn gltf_corpus() {
    mesh_target("read_gltf", "gltf");
}

#[test]
fn glb_corpus() {
    mesh_target("read_glb", "glb");
}

#[test]
fn bobj_corpus() {
    mesh_target("read_bobj", "bobj.gz");
}

#[test]
fn usda_corpus() {
    let files = inputs("read_usda");
    assert!(!files.is_empty(), "read_usda: no seeds");
    for f in files {
        let Ok(text) = String::from_utf8(std::fs::read(&f).unwrap()) else {
            continue;
        };
        // The layer that reads frames when asked gives the whole parse's frames.
        let whole = stf_core::io::usd::parse_usda(&text);
        let layer = stf_core::io::usd::UsdLayer::parse(text.clone()).and_then(|l| l.frames());
        match (&whole, &layer) {
            (Ok(seq), Ok(frames)) => {
                assert_eq!(format!("{:?}", seq.frames), format!("{frames:?}"), "{f:?}")
            }
            (Ok(_), Err(e)) => panic!("{f:?}: the layer refuses what the parse reads: {e}"),
            _ => {}
        }
        if let Ok(mut seq) = whole {
            seq.to_z_up_meters();
            for fr in &seq.frames {
                if let Ok((mesh, _)) = fr.to_mesh() {
                    mesh.validate().unwrap();
                }
            }
        }
    }
}

#[test]
fn project_corpus() {
    let files = inputs("read_project");
    assert!(!files.is_empty());
    for f in files {
        let text = String::from_utf8_lossy(&std::fs::read(&f).unwrap()).into_owned();
        if let Ok(p) = Project::from_json(&text) {
            assert_eq!(Project::from_json(&p.to_json().unwrap()).unwrap(), p);
        }
    }
}

#[test]
fn clip_and_feature_corpus() {
    for f in inputs("decode_clip") {
        let data = std::fs::read(&f).unwrap();
        let _ = FeatureClip::from_bytes(&data);
        for version in [1, CLIP_VERSION] {
            if let Ok(clip) = FeatureClip::from_bytes(&encode_container(CLIP_KIND, version, &data))
            {
                assert_eq!(
                    FeatureClip::from_bytes(&clip.to_bytes().unwrap()).unwrap(),
                    clip
                );
            }
        }
    }
    for f in inputs("decode_features") {
        let data = std::fs::read(&f).unwrap();
        let _ = FeatureSet::from_bytes(&data);
        let _ = FeatureSet::from_bytes(&encode_container(*b"FEAT", 1, &data));
    }
    let chunks = inputs("decode_partial");
    assert!(!chunks.is_empty(), "decode_partial: no seeds");
    for f in chunks {
        use stf_core::partial::{merge, PartialExtraction, PARTIAL_KIND, PARTIAL_VERSION};
        let data = std::fs::read(&f).unwrap();
        for bytes in [
            data.clone(),
            encode_container(PARTIAL_KIND, PARTIAL_VERSION, &data),
        ] {
            if let Ok(p) = PartialExtraction::from_bytes(&bytes) {
                let _ = merge(&[("seed".to_string(), p)]);
            }
        }
    }
}
