//! The `stf` binary end to end: outputs, JSON shape, refusals and error lines.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::path::Path;

mod common;
use common::{
    assert_error_line, assert_ok, clean, demo_at, demo_sequence, procedural, real_scene, s, stf,
    stf_command, stf_json, tmp, tmp_dir,
};

/// `stf <cmd> <input> --pick <a point near the top of the demo's falling ball> --frame
/// <frame> <flags>`.
fn pick_ball(cmd: &str, input: &Path, frame: &str, flags: &[&str]) -> std::process::Output {
    stf(&[
        &[cmd, s(input), "--pick", "0,0,0.6", "--frame", frame],
        flags,
    ]
    .concat())
}

#[test]
fn demo_sequence_then_extract_json_and_feature_file() {
    let d = demo_at("seq", "14", "0.02");
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 14);
    // A second run without --force is refused.
    assert_error_line(&demo_sequence(&d, &["--frames", "2"]), &["already exists"]);

    let out = d.with_extension("stfx");
    let o = stf(&["extract", s(&d), "--json", "-o", s(&out)]);
    assert_ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    assert_eq!(v["frames"], 14);
    assert!(v["characteristic_length"].as_f64().unwrap() > 1.0);
    let feats = v["features"].as_array().unwrap();
    assert!(!feats.is_empty());
    for f in feats {
        let fr = f["frames"].as_array().unwrap();
        assert_eq!(f["start"], fr[0]["frame"]);
        assert_eq!(f["end"], fr[fr.len() - 1]["frame"]);
        for x in fr {
            assert!(x["vertices"].as_u64().unwrap() > 0);
            assert_eq!(x["centroid"].as_array().unwrap().len(), 3);
            assert!(x["area"].as_f64().unwrap() > 0.0);
            assert_eq!(x["closed"].as_bool().unwrap(), !x["volume"].is_null());
        }
    }
    // The falling ball is one closed feature from frame 0.
    let ball = feats
        .iter()
        .find(|f| f["start"] == 0 && f["frames"][0]["centroid"][2].as_f64().unwrap() > 0.4)
        .expect("ball");
    assert!(ball["frames"][0]["closed"].as_bool().unwrap());
    assert!(std::fs::metadata(&out).unwrap().len() > 24);
    // The output file is refused as an existing file, and the table mode works.
    assert_error_line(
        &stf(&["extract", s(&d), "-o", s(&out)]),
        &["already exists"],
    );
    let o = stf(&["extract", s(&d), "--frames", "0..4", "--greedy-unused-flag"]);
    assert_eq!(o.status.code(), Some(2), "clap rejects unknown flags");
    let o = stf(&[
        "--threads",
        "1",
        "extract",
        s(&d),
        "--frames",
        "0..=3",
        "--assign",
        "optimal",
        "--abs",
        "--morph",
        "open:1,close:1",
    ]);
    assert_ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("4 frames"));
    let v = stf_json(&["info", s(&d), "--json", "--frames", "0..2"]);
    assert_eq!(v["per_frame"][0]["components"], 2);
    assert_eq!(v["per_frame"][0]["closed"], true);
    clean(&[&d, &out]);
}

#[test]
fn bad_inputs_give_one_error_line() {
    let d = tmp_dir("bad");
    assert_error_line(&stf(&["extract", s(&d.join("absent"))]), &["absent"]);
    assert_error_line(&stf(&["extract", s(&d)]), &["no mesh frames"]);

    // Truncated binary PLY: names the file, the frame and the face.
    let seq = d.join("trunc");
    std::fs::create_dir_all(&seq).unwrap();
    assert_ok(&demo_sequence(
        &seq.join("src"),
        &["--frames", "2", "--cell", "0.04"],
    ));
    let bytes = std::fs::read(seq.join("src/frame_0001.ply")).unwrap();
    std::fs::copy(seq.join("src/frame_0000.ply"), seq.join("frame_0000.ply")).unwrap();
    std::fs::write(seq.join("frame_0001.ply"), &bytes[..bytes.len() - 7]).unwrap();
    assert_error_line(
        &stf(&["extract", s(&seq.join("frame_%04d.ply"))]),
        &["frame_0001.ply", "truncated", "frame 1", "face"],
    );

    // A gap in the numbering names the missing file.
    std::fs::rename(seq.join("frame_0001.ply"), seq.join("frame_0002.ply")).unwrap();
    assert_error_line(
        &stf(&["info", s(&seq.join("frame_%04d.ply"))]),
        &["frame_0001.ply", "missing"],
    );

    // OBJ with a face index out of range names the line.
    let obj = d.join("bad.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").unwrap();
    assert_error_line(
        &stf(&["info", s(&obj)]),
        &["bad.obj", "out of range", "line 4"],
    );

    // NaN coordinates name the vertex; an empty file says so.
    let nan = d.join("nan.obj");
    std::fs::write(&nan, "v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    assert_error_line(
        &stf(&["extract", s(&nan)]),
        &["nan.obj", "non-finite", "vertex"],
    );
    let empty = d.join("empty.ply");
    std::fs::write(&empty, b"").unwrap();
    assert_error_line(&stf(&["info", s(&empty)]), &["empty.ply", "empty"]);

    // Bad parameters.
    assert_error_line(&stf(&["extract", s(&obj), "--lambda", "3"]), &["lambda"]);
    assert_error_line(
        &stf(&["extract", s(&obj), "--weights", "1,2"]),
        &["weights"],
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn demo_runs_and_can_be_rerun_in_its_own_directory() {
    let d = tmp("demo");
    for _ in 0..2 {
        let o = stf(&["demo", s(&d), "--frames", "12"]);
        assert_ok(&o);
    }
    assert!(d.join("features.stfx").is_file());
    assert!(d.join("frames/frame_0011.ply").is_file());
    // The demo's edit is a project: `stf apply` of it, reading frames/ back, writes the
    // same edited frames byte for byte (one edit session under both).
    let again = d.with_extension("applied");
    let _ = std::fs::remove_dir_all(&again);
    let o = stf(&["apply", s(&d.join("project.json")), "-o", s(&again)]);
    assert_ok(&o);
    for t in 0..12 {
        let name = format!("frame_{t:04}.ply");
        let (a, b) = (
            std::fs::read(d.join("edited").join(&name)).unwrap(),
            std::fs::read(again.join(&name)).unwrap(),
        );
        assert!(a == b, "{name}: the demo and stf apply differ");
    }
    let _ = std::fs::remove_dir_all(&again);
    // A directory that an earlier demo did not make is refused.
    let other = tmp_dir("demo-other");
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    assert_error_line(
        &stf(&["demo", s(&other), "--frames", "3"]),
        &["already exists"],
    );
    clean(&[&d, &other]);
}

#[test]
fn copy_a_feature_into_a_clip_and_describe_it() {
    let d = demo_at("copy", "10", "0.025");
    let feats = d.with_extension("feat.stfx");
    assert_ok(&stf(&["extract", s(&d), "-o", s(&feats)]));
    let clip = d.with_extension("stf");
    let o = pick_ball("copy", &d, "2", &["--features", s(&feats), "-o", s(&clip)]);
    assert_ok(&o);
    let o = stf(&["clip-info", s(&clip), "--json"]);
    assert_ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["start"], 0);
    assert_eq!(v["parts"][0]["kind"], "mesh");
    assert!(v["parts"][0]["vertices"].as_u64().unwrap() > 100);
    // A damaged clip is one error line.
    let mut bytes = std::fs::read(&clip).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    let bad = d.with_extension("bad.stf");
    std::fs::write(&bad, &bytes).unwrap();
    assert_error_line(&stf(&["clip-info", s(&bad)]), &["bad.stf", "checksum"]);
    assert_error_line(
        &stf(&[
            "copy",
            s(&d),
            "--features",
            s(&feats),
            "--feature",
            "999",
            "-o",
            s(&bad),
            "--force",
        ]),
        &["no feature 999"],
    );
    for p in [&feats, &clip, &bad] {
        let _ = std::fs::remove_file(p);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn cut_removes_the_ball_and_never_writes_over_inputs() {
    let d = demo_at("cut", "6", "0.025");
    let out = d.with_extension("cut");
    let _ = std::fs::remove_dir_all(&out);
    let o = pick_ball("cut", &d, "0", &["-o", s(&out)]);
    assert_ok(&o);
    let info = |dir: &Path| stf_json(&["info", s(dir), "--json"]);
    let (before, after) = (info(&d), info(&out));
    for t in 0..4 {
        // The ball is a separate closed component before impact; cutting removes it.
        assert_eq!(before["per_frame"][t]["components"], 2, "frame {t}");
        assert_eq!(after["per_frame"][t]["components"], 1, "frame {t}");
        assert_eq!(after["per_frame"][t]["closed"], true);
        let dv = before["per_frame"][t]["volume"].as_f64().unwrap()
            - after["per_frame"][t]["volume"].as_f64().unwrap();
        let ball = 4.0 / 3.0 * std::f64::consts::PI * 0.075f64.powi(3);
        assert!(
            (dv - ball).abs() < 0.2 * ball,
            "frame {t}: removed volume {dv}, ball {ball}"
        );
    }
    // Writing into the input directory is refused.
    assert_error_line(
        &stf(&["cut", s(&d), "--feature", "1", "-o", s(&d), "--force"]),
        &["input"],
    );
    clean(&[&d, &out]);
}

#[test]
fn procedural_targets_a_project_and_image_outputs() {
    let d = tmp_dir("apply");
    let plane = d.join("plane");
    let flags = ["--size", "1", "--frames", "4"];
    assert_ok(&stf(&procedural(&plane, "plane", "20", &flags)));
    assert_eq!(std::fs::read_dir(&plane).unwrap().count(), 4);
    let ocean = d.join("ocean");
    assert_ok(&stf(&procedural(&ocean, "ocean", "16", &["--frames", "3"])));
    let o2 = d.join("o2");
    assert_error_line(
        &stf(&procedural(&o2, "ocean", "100", &[])),
        &["power of two"],
    );
    // A clip of the demo's ball, with the stamps of its impact frames.
    let demo = d.join("demo");
    assert_ok(&demo_sequence(
        &demo,
        &["--frames", "12", "--cell", "0.025"],
    ));
    let clip = d.join("ball.stf");
    let o = pick_ball("copy", &demo, "1", &["-o", s(&clip)]);
    assert_ok(&o);
    let info = stf_json(&["clip-info", s(&clip), "--json"]);
    let stamp_frame = info["parts"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["kind"] == "stamp")
        .map(|p| p["frame"].as_u64().unwrap())
        .expect("the ball's clip holds a stamp after impact");
    let exr = d.join("maps.exr");
    let png = d.join("maps.png");
    let o = stf(&[
        "stamp-export",
        s(&clip),
        "--frame",
        &stamp_frame.to_string(),
        "-o",
        s(&exr),
        "--preview",
        s(&png),
    ]);
    assert_ok(&o);
    assert_eq!(
        &std::fs::read(&exr).unwrap()[..4],
        &[0x76, 0x2f, 0x31, 0x01]
    ); // EXR magic
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    assert_error_line(
        &stf(&[
            "stamp-export",
            s(&clip),
            "--frame",
            "0",
            "-o",
            s(&exr),
            "--force",
        ]),
        &["no such stamp"],
    );
    // A project: the plane generated, the ball pasted above it, then written twice.
    let project = d.join("project.json");
    std::fs::write(
        &project,
        r#"{"version": 1,
            "target": {"generate": {"plane": {"resolution": 20, "size": 1.0, "origin": [0, 0, 0.1], "frames": 5}}},
            "operations": [{"paste": {"clip": {"file": "ball.stf"},
                                      "edit": {"at": [0.5, 0.5, 0.5], "frame": 1, "keyframes":
                                               {"translation": [{"time": 0, "value": [0, 0, 0]},
                                                                {"time": 2, "value": [0, 0, 0.2], "interpolation": "smooth"}]}}}}]}"#,
    )
    .unwrap();
    let (out1, out2) = (d.join("out1"), d.join("out2"));
    let o = stf(&["apply", s(&project), "-o", s(&out1)]);
    assert_ok(&o);
    let o = stf(&["--threads", "1", "apply", s(&project), "-o", s(&out2)]);
    assert_ok(&o);
    let info = stf_json(&["info", s(&out1), "--json"]);
    assert_eq!(info["per_frame"][0]["components"], 1, "before the paste");
    assert_eq!(info["per_frame"][1]["components"], 2, "plane and ball");
    for t in 0..5 {
        let name = format!("frame_{t:04}.ply");
        assert_eq!(
            std::fs::read(out1.join(&name)).unwrap(),
            std::fs::read(out2.join(&name)).unwrap(),
            "{name} depends on the thread count"
        );
    }
    assert_error_line(
        &stf(&["apply", s(&project), "-o", s(&out1)]),
        &["already exists"],
    );
    std::fs::write(
        &project,
        r#"{"version": 1, "target": {"path": "x"}, "operations": [], "bogus": 1}"#,
    )
    .unwrap();
    assert_error_line(
        &stf(&["apply", s(&project), "-o", s(&d.join("o3"))]),
        &["project.json", "bogus"],
    );
    // A contact sheet of two sequences.
    let sheet = d.join("sheet.png");
    let o = stf(&[
        "contact-sheet",
        s(&plane),
        s(&out1),
        "--frames",
        "0,2",
        "--tile",
        "64",
        "-o",
        s(&sheet),
    ]);
    assert_ok(&o);
    assert_eq!(&std::fs::read(&sheet).unwrap()[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(&d);
}

/// `stf extract --backend gpu` writes the same features as `--backend cpu` on the real
/// `drop` scene: the JSON and the `.stfx` bytes.
#[test]
fn extract_on_the_gpu_backend_gives_the_cpu_features_on_real_data() {
    if stf_gpu::test_context("extract_on_the_gpu_backend_gives_the_cpu_features").is_none() {
        return;
    }
    let Some(drop) = real_scene("drop") else {
        return;
    };
    let dir = tmp_dir("backend");
    let mut outputs = Vec::new();
    for backend in ["cpu", "gpu"] {
        let file = dir.join(format!("{backend}.stfx"));
        let o = stf(&[
            "--backend",
            backend,
            "extract",
            s(&drop),
            "--json",
            "-o",
            s(&file),
        ]);
        assert_ok(&o);
        outputs.push((o.stdout, std::fs::read(&file).unwrap()));
    }
    assert!(outputs[0].0.len() > 1000);
    assert_eq!(outputs[0].0, outputs[1].0, "the JSON differs");
    assert_eq!(outputs[0].1, outputs[1].1, "the .stfx bytes differ");
    // A backend that does not exist is a usage error naming it.
    let o = stf(&["--backend", "tpu", "info", s(&drop)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown backend 'tpu'"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_huge_page_restart_is_invisible() {
    // On Linux with glibc, where the kernel gives huge pages on request, stf restarts
    // itself once with glibc's huge-page tunable (ARCHITECTURE.md D21): the same output
    // bytes, exit status and error line as without the restart.
    let d = demo_at("huge_pages", "4", "0.05");
    let run = |args: &[&str], restart: bool| {
        let mut c = stf_command();
        c.env_remove("GLIBC_TUNABLES");
        if !restart {
            c.env("STF_NO_HUGE_PAGES", "1");
        }
        c.args(args).output().expect("run stf")
    };
    let args = ["--backend", "cpu", "extract", s(&d), "--json"];
    let (restarted, as_is) = (run(&args, true), run(&args, false));
    assert_ok(&restarted);
    assert_eq!(restarted.stdout, as_is.stdout);
    let missing = d.join("no such folder");
    let args = ["extract", s(&missing)];
    let (restarted, as_is) = (run(&args, true), run(&args, false));
    assert!(!restarted.status.success());
    assert_eq!(restarted.status.code(), as_is.status.code());
    assert_eq!(restarted.stderr, as_is.stderr);
    clean(&[&d]);
}
