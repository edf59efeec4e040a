//! Files of a production pipeline (issue 14): frame numbers and names kept from input to
//! output, untouched frames copied byte for byte, output patterns, axes and normals, and
//! USD read back by Pixar's own library.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::path::{Path, PathBuf};

mod common;
use common::{assert_error_line, assert_ok, clean, demo_at, on_feature_0, s, stf, stf_json, tmp};

/// The demo's 10 frames renamed as a farm writes them: fluid.1001.ply .. fluid.1010.ply.
fn numbered_from_1001(tag: &str) -> PathBuf {
    let d = demo_at(tag, "10", "0.025");
    for t in 0..10 {
        std::fs::rename(
            d.join(format!("frame_{t:04}.ply")),
            d.join(format!("fluid.{}.ply", 1001 + t)),
        )
        .unwrap();
    }
    d
}

/// `--pick` of a point near the top of the demo's falling ball.
const BALL: &str = "0,0,0.6";

/// `stf paste <seq> <clip> --at 0.2,0.1,0.2 -o <out> <flags>`: the ball beside itself.
fn paste_beside(seq: &Path, clip: &Path, out: &Path, flags: &[&str]) -> std::process::Output {
    let head = [
        "paste",
        s(seq),
        s(clip),
        "--at",
        "0.2,0.1,0.2",
        "-o",
        s(out),
    ];
    stf(&[&head[..], flags].concat())
}

/// The demo's falling ball of `seq` copied at frame 1001 into `<seq>.stf`.
fn ball_clip(seq: &Path) -> PathBuf {
    let clip = seq.with_extension("stf");
    let o = stf(&[
        "copy",
        s(seq),
        "--pick",
        BALL,
        "--frame",
        "1001",
        "-o",
        s(&clip),
    ]);
    assert_ok(&o);
    clip
}

#[test]
fn frame_numbers_survive_copy_and_paste_and_untouched_frames_are_the_input_bytes() {
    let d = numbered_from_1001("numbers");
    let info = stf_json(&["info", s(&d), "--json"]);
    assert_eq!(info["per_frame"][0]["frame"], 1001);
    assert_eq!(info["per_frame"][9]["frame"], 1010);
    // #### and $F4 patterns name the same sequence.
    for pattern in ["fluid.####.ply", "fluid.$F4.ply", "fluid.%04d.ply"] {
        let v = stf_json(&["info", s(&d.join(pattern)), "--json"]);
        assert_eq!(v["frames"], 10, "{pattern}");
    }
    let features = stf_json(&["extract", s(&d), "--json"]);
    assert_eq!(features["features"][0]["start"], 1001);

    // --frame is a frame number: 3 is not one of this sequence's.
    let clip = d.with_extension("stf");
    let copy_at = |frame: &str| {
        stf(&[
            "copy",
            s(&d),
            "--pick",
            BALL,
            "--frame",
            frame,
            "-o",
            s(&clip),
            "--force",
        ])
    };
    assert_error_line(&copy_at("3"), &["frame 3", "1001"]);
    let o = copy_at("1002");
    assert_ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("frames 1001..="));

    // Pasted from frame 1004 on: 1001-1003 are the input files, byte for byte.
    let out = d.with_extension("out");
    let paste = |out: &Path, flags: &[&str]| paste_beside(&d, &clip, out, flags);
    assert_ok(&paste(&out, &["--frame", "1004"]));
    let names: Vec<String> = (1001..=1010).map(|n| format!("fluid.{n}.ply")).collect();
    let mut written: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    assert_eq!(written, names);
    for n in 1001..=1010 {
        let name = format!("fluid.{n}.ply");
        let same = std::fs::read(d.join(&name)).unwrap() == std::fs::read(out.join(&name)).unwrap();
        assert_eq!(same, n < 1004, "{name}");
    }
    // A paste that plays in no frame is refused before anything is written.
    let none = d.with_extension("none");
    assert_error_line(&paste(&none, &["--frame", "1200"]), &["1200", "none of"]);
    assert!(!none.exists());

    // --force over a longer earlier run leaves only this run's frames, and other files.
    std::fs::write(out.join("notes.txt"), "keep").unwrap();
    let flags = ["--frame", "1004", "--frames", "1001..=1005", "--force"];
    assert_ok(&paste(&out, &flags));
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 6);
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "keep"
    );
    assert!(out.join("fluid.1005.ply").exists() && !out.join("fluid.1006.ply").exists());

    for p in [&d, &out] {
        let _ = std::fs::remove_dir_all(p);
    }
    let _ = std::fs::remove_file(&clip);
}

#[test]
fn outputs_carry_normals_and_their_formats_axes() {
    let d = numbered_from_1001("axes");
    let out = tmp("axes-out");
    let mut read_back = Vec::new();
    for (ext, normals) in [
        ("ply", "property float nx"),
        ("obj", "\nvn "),
        ("glb", "NORMAL"),
    ] {
        let pattern = out.join(format!("splash.####.{ext}"));
        assert_ok(&on_feature_0("cut", &d, &["-o", s(&pattern), "--force"]));
        let first = out.join(format!("splash.1001.{ext}"));
        let bytes = std::fs::read(&first).unwrap();
        assert!(
            bytes
                .windows(normals.len())
                .any(|w| w == normals.as_bytes()),
            "{ext}: no normals"
        );
        let back = stf_json(&["info", s(&pattern), "--json"]);
        assert_eq!(back["frames"], 10, "{ext}");
        read_back.push((ext, back));
    }
    // Read back (OBJ and glTF y up, as written; PLY z up) every frame stands where the
    // PLY's does.
    let (_, ply) = &read_back[0];
    for (ext, back) in &read_back[1..] {
        for t in 0..10 {
            let (a, b) = (&ply["per_frame"][t], &back["per_frame"][t]);
            assert_eq!(a["vertices"], b["vertices"], "{ext}");
            for k in ["bbox_min", "bbox_max"] {
                for i in 0..3 {
                    let (x, y) = (a[k][i].as_f64().unwrap(), b[k][i].as_f64().unwrap());
                    assert!((x - y).abs() < 1e-5, "{ext} frame {t} {k}[{i}]: {x} vs {y}");
                }
            }
        }
    }
    // A USD file must be named .usda, and a pattern cannot be one file.
    assert_error_line(
        &on_feature_0("cut", &d, &["-o", s(&out.join("x")), "--format", "usda"]),
        &[".usda"],
    );
    clean(&[&d, &out]);
}

/// The JSON that `scripts/<script>` prints for `args`; `None` (skip) where python3 or the
/// Python package it needs (`package`; the script exits 3 without it) is absent, unless
/// the variable `require` is set, and then that is a failure. Exit 1 is a report of
/// mismatches, still JSON.
fn python_check(
    script: &str,
    args: &[&str],
    package: &str,
    require: &str,
) -> Option<serde_json::Value> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scripts")
        .join(script);
    let out = std::process::Command::new("python3")
        .arg(&path)
        .args(args)
        .output();
    let required = std::env::var_os(require).is_some();
    match out {
        Ok(o) if o.status.code() == Some(3) && !required => {
            eprintln!("skipping: {package} is not installed (pip install {package})");
            None
        }
        Err(e) if !required => {
            eprintln!("skipping: no python3 ({e})");
            None
        }
        Ok(o) if o.status.code().is_some_and(|c| c <= 1) => Some(
            serde_json::from_slice(&o.stdout)
                .unwrap_or_else(|_| panic!("{script}: {}", String::from_utf8_lossy(&o.stderr))),
        ),
        Ok(o) => panic!("{script} failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => panic!("{require} is set but python3 cannot run: {e}"),
    }
}

/// What `scripts/usd-check.py` (usd-core) reads in `file`.
fn usd_core_reads(file: &Path) -> Option<serde_json::Value> {
    python_check("usd-check.py", &[s(file)], "usd-core", "STF_REQUIRE_USD")
}

#[test]
fn usda_output_is_one_sample_per_frame_as_usd_core_reads_it() {
    let d = numbered_from_1001("usd");
    let out = tmp("usd-out");
    let usda = out.join("fluid.usda");
    let ply = out.join("ply");
    assert_ok(&on_feature_0("cut", &d, &["-o", s(&usda), "--fps", "30"]));
    assert_ok(&on_feature_0("cut", &d, &["-o", s(&ply)]));
    let plys = stf_json(&["info", s(&ply), "--json"]);
    // stf reads its own USD back as the same frames.
    let back = stf_json(&["info", s(&usda), "--json"]);
    assert_eq!(back["frames"], 10);
    for t in 0..10 {
        assert_eq!(back["per_frame"][t]["frame"], 1001 + t as i64);
        assert_eq!(
            back["per_frame"][t]["vertices"],
            plys["per_frame"][t]["vertices"]
        );
        assert_eq!(back["per_frame"][t]["faces"], plys["per_frame"][t]["faces"]);
    }
    let Some(v) = usd_core_reads(&usda) else {
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::remove_dir_all(&out);
        return;
    };
    assert_eq!(v["up_axis"], "Z");
    assert_eq!(v["meters_per_unit"], 1.0);
    assert_eq!(v["time_codes_per_second"], 30.0);
    assert_eq!(v["start"], 1001.0);
    assert_eq!(v["end"], 1010.0);
    let meshes = v["meshes"].as_array().unwrap();
    assert_eq!(meshes.len(), 1);
    assert_eq!(meshes[0]["normals_interpolation"], "vertex");
    let samples = meshes[0]["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 10);
    for (t, sample) in samples.iter().enumerate() {
        let frame = &plys["per_frame"][t];
        assert_eq!(sample["time"], 1001.0 + t as f64);
        assert_eq!(sample["points"], frame["vertices"], "frame {t}");
        assert_eq!(sample["faces"], frame["faces"], "frame {t}");
        assert_eq!(sample["normals"], frame["vertices"], "frame {t}");
        assert_eq!(sample["triangles_only"], true);
        assert!(sample["max_index"].as_i64().unwrap() < frame["vertices"].as_i64().unwrap());
        for i in 0..3 {
            let lo = sample["extent"][0][i].as_f64().unwrap();
            let hi = sample["extent"][1][i].as_f64().unwrap();
            assert!((lo - frame["bbox_min"][i].as_f64().unwrap()).abs() < 1e-5);
            assert!((hi - frame["bbox_max"][i].as_f64().unwrap()).abs() < 1e-5);
        }
    }
    clean(&[&d, &out]);
}

/// What `scripts/blender-check.py` (Blender's importers through PyPI `bpy`, Python 3.11)
/// finds in `output`, frames equal to `input`'s counted as copies.
fn blender_check(output: &Path, input: &Path) -> Option<serde_json::Value> {
    let stf = env!("CARGO_BIN_EXE_stf");
    let args = ["--stf", stf, "--input", s(input), s(output)];
    python_check("blender-check.py", &args, "bpy", "STF_REQUIRE_BLENDER")
}

#[test]
fn every_output_format_opens_upright_and_smooth_in_blender() {
    let d = numbered_from_1001("blender");
    let out = tmp("blender-out");
    let clip = ball_clip(&d);
    for (name, copies) in [
        ("ply", 3),
        ("splash.####.obj", 0),
        ("splash.####.glb", 0),
        ("fluid.usda", 0),
    ] {
        let target = out.join(name);
        assert_ok(&paste_beside(&d, &clip, &target, &["--frame", "1004"]));
        let Some(v) = blender_check(&target, &d) else {
            break;
        };
        assert_eq!(v["failures"], serde_json::json!([]), "{name}");
        assert_eq!(v["frames"], 10, "{name}");
        assert_eq!(v["copied"], copies, "{name}");
    }
    clean(&[&d, &out, &clip]);
}

/// The bytes of a Mantaflow `.bobj.gz` holding `vertices` (a count that may lie) and the
/// positions, normals and triangles given.
fn bobj_gz(vertices: i32, positions: &[[f32; 3]], triangles: &[[i32; 3]]) -> Vec<u8> {
    use std::io::Write;
    let mut raw = Vec::new();
    raw.extend_from_slice(&vertices.to_le_bytes());
    positions
        .iter()
        .flatten()
        .for_each(|x| raw.extend_from_slice(&x.to_le_bytes()));
    raw.extend_from_slice(&(positions.len() as i32).to_le_bytes());
    positions
        .iter()
        .flatten()
        .for_each(|x| raw.extend_from_slice(&x.to_le_bytes()));
    raw.extend_from_slice(&(triangles.len() as i32).to_le_bytes());
    triangles
        .iter()
        .flatten()
        .for_each(|x| raw.extend_from_slice(&x.to_le_bytes()));
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(&raw).unwrap();
    e.finish().unwrap()
}

#[test]
fn bad_pipeline_inputs_give_one_error_line() {
    let d = tmp("bad-pipeline");
    std::fs::create_dir_all(&d).unwrap();
    let tet = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ];
    let faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
    let good = bobj_gz(4, &tet, &faces);

    // A truncated cache frame names the file.
    let cache = d.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    std::fs::write(cache.join("fluid_mesh_0001.bobj.gz"), &good).unwrap();
    std::fs::write(
        cache.join("fluid_mesh_0002.bobj.gz"),
        &good[..good.len() / 2],
    )
    .unwrap();
    assert_error_line(
        &stf(&["info", s(&cache)]),
        &["fluid_mesh_0002.bobj.gz", "frame 2"],
    );
    // A vertex count larger than the data.
    std::fs::write(
        cache.join("fluid_mesh_0002.bobj.gz"),
        bobj_gz(1000, &tet, &faces),
    )
    .unwrap();
    assert_error_line(&stf(&["info", s(&cache)]), &["fluid_mesh_0002.bobj.gz"]);

    // A pattern that matches nothing says so.
    assert_error_line(
        &stf(&["info", s(&d.join("nothing.####.ply"))]),
        &["nothing.####.ply"],
    );

    // A USD whose points lack a sample that its topology has.
    let usda = d.join("gap.usda");
    std::fs::write(
        &usda,
        "#usda 1.0\n(\n    startTimeCode = 1\n    endTimeCode = 2\n    upAxis = \"Z\"\n)\n\
         def Mesh \"m\"\n{\n    int[] faceVertexCounts = [3]\n\
         int[] faceVertexIndices.timeSamples = { 1: [0, 1, 2], 2: [0, 1, 3] }\n\
         point3f[] points.timeSamples = { 1: [(0,0,0), (1,0,0), (0,1,0)], 2: None }\n}\n",
    )
    .unwrap();
    assert_error_line(&stf(&["info", s(&usda)]), &["gap.usda", "points"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_y_up_centimetre_usd_from_usd_core_reads_upright_in_metres() {
    let d = tmp("usd-y-up");
    std::fs::create_dir_all(&d).unwrap();
    let usda = d.join("houdini.usda");
    // A 2 m tall tetrahedron, y up, in centimetres, at frames 1001 and 1002.
    let script = format!(
        r#"
from pxr import Usd, UsdGeom
stage = Usd.Stage.CreateNew({path:?})
UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
UsdGeom.SetStageMetersPerUnit(stage, 0.01)
stage.SetStartTimeCode(1001)
stage.SetEndTimeCode(1002)
mesh = UsdGeom.Mesh.Define(stage, "/fluid/mesh_0")
mesh.CreateFaceVertexCountsAttr([3, 3, 3, 3])
mesh.CreateFaceVertexIndicesAttr([0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3])
for t, h in ((1001, 200.0), (1002, 150.0)):
    mesh.CreatePointsAttr().Set([(0, 0, 0), (100, 0, 0), (0, 0, -100), (0, h, 0)], t)
stage.GetRootLayer().Save()
"#,
        path = s(&usda)
    );
    let made = std::process::Command::new("python3")
        .args(["-c", &script])
        .output();
    let required = std::env::var_os("STF_REQUIRE_USD").is_some();
    match made {
        Ok(o) if o.status.success() => {}
        _ if !required => {
            eprintln!("skipping: python3 with usd-core is not available");
            let _ = std::fs::remove_dir_all(&d);
            return;
        }
        o => panic!("STF_REQUIRE_USD is set but usd-core could not write: {o:?}"),
    }
    let v = stf_json(&["info", s(&usda), "--json"]);
    assert_eq!(v["frames"], 2);
    assert_eq!(v["per_frame"][0]["frame"], 1001);
    assert_eq!(v["per_frame"][1]["frame"], 1002);
    for (t, h) in [(0, 2.0), (1, 1.5)] {
        let (lo, hi) = (
            &v["per_frame"][t]["bbox_min"],
            &v["per_frame"][t]["bbox_max"],
        );
        // y up becomes z up, centimetres become metres: the tip is h above the base.
        assert!((hi[2].as_f64().unwrap() - h).abs() < 1e-6, "{v}");
        assert!(lo[2].as_f64().unwrap().abs() < 1e-6);
        assert!((hi[0].as_f64().unwrap() - 1.0).abs() < 1e-6);
        assert!(
            (hi[1].as_f64().unwrap() - 1.0).abs() < 1e-6,
            "y: -z of y-up"
        );
        // Still a closed, outward-facing solid (the handedness of the turn is right).
        assert!(v["per_frame"][t]["volume"].as_f64().unwrap() > 0.0);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn velocities_are_made_for_frames_without_them() {
    use stf_core::io::{read_mesh_attributed, ReadOptions};
    let d = numbered_from_1001("make-velocities");
    let out = tmp("make-velocities-out");
    let clip = ball_clip(&d);
    let flags = ["--frame", "1004", "--velocities", "--fps", "30"];
    let o = paste_beside(&d, &clip, &out, &flags);
    assert_ok(&o);
    // Every frame written (none copied), each with a velocity per vertex.
    for n in 1001..=1010 {
        let name = format!("fluid.{n}.ply");
        assert_ne!(
            std::fs::read(d.join(&name)).unwrap(),
            std::fs::read(out.join(&name)).unwrap()
        );
        let (m, _, a) = read_mesh_attributed(&out.join(&name), &ReadOptions::default()).unwrap();
        assert_eq!(a.velocities().unwrap().len(), m.positions.len(), "{name}");
    }
    // The pasted ball, falling, moves down; the pool under it hardly moves at all.
    let (m, _, a) =
        read_mesh_attributed(&out.join("fluid.1005.ply"), &ReadOptions::default()).unwrap();
    let v = a.velocities().unwrap();
    let ball: Vec<_> = (0..m.positions.len())
        .filter(|&i| m.positions[i].z > 0.3)
        .collect();
    assert!(ball.len() > 100);
    let mean = ball.iter().map(|&i| v[i]).sum::<glam::Vec3>() / ball.len() as f32;
    assert!(mean.z < -0.5, "the pasted ball moves at {mean} per second");
    clean(&[&d, &out, &clip]);
}

#[test]
fn frames_left_out_by_frames_are_still_inputs_and_version_1_ranges_are_indices() {
    // Houdini-style unpadded numbers: frame_1.ply .. frame_10.ply.
    let d = demo_at("unpadded", "10", "0.025");
    for t in 0..10 {
        std::fs::rename(
            d.join(format!("frame_{t:04}.ply")),
            d.join(format!("frame_{}.ply", t + 1)),
        )
        .unwrap();
    }
    let before = std::fs::read(d.join("frame_10.ply")).unwrap();
    // Frames 1-9 into the same folder as frame_01 ..: frame_10 is an input that the
    // pattern matches, even though --frames leaves it out.
    let o = stf(&[
        "cut",
        s(&d),
        "--frames",
        "1..=9",
        "--feature",
        "0",
        "-o",
        s(&d.join("frame_##.ply")),
        "--force",
    ]);
    assert_error_line(&o, &["frame_10.ply", "input"]);
    assert_eq!(std::fs::read(d.join("frame_10.ply")).unwrap(), before);

    // A version 1 project's `frames` are indices: 2..5 is frames 3, 4 and 5.
    let project = d.with_extension("json");
    std::fs::write(
        &project,
        format!(
            r#"{{"version": 1, "target": {{"path": {:?}, "frames": "2..5"}}, "operations": []}}"#,
            s(&d)
        ),
    )
    .unwrap();
    let out = tmp("unpadded-out");
    let _ = std::fs::remove_dir_all(&out);
    assert_ok(&stf(&["apply", s(&project), "-o", s(&out)]));
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["frame_3.ply", "frame_4.ply", "frame_5.ply"]);
    clean(&[&d, &out, &project]);
}
