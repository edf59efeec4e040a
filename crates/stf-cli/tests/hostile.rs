//! Hostile and odd inputs through the `stf` binary, one test per defect of the
//! reliability review: each failed before its fix (a wrong exit 0, a hang, a panic, a lost
//! input) and gives one clear error line, or the right result, after.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use stf_core::io::{write_mesh, MeshFormat};
use stf_core::synth::icosphere;

mod common;
use common::{
    assert_error_line, assert_ok, on_feature_0, procedural, s, stderr, stf, stf_command, stf_json,
    tmp_dir,
};

/// Runs `stf` and kills it after `limit`: a hang is a failure, not a stuck test.
fn stf_within(args: &[&str], limit: Duration) -> Output {
    let mut child = stf_command()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run stf");
    let start = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("stf {args:?} still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `stf apply` into `d/out` of a project (`d/p.json`) that runs `operations` on a
/// generated plane; a hang past 30 s is a failure.
fn apply_on_plane(d: &Path, resolution: u32, frames: u32, operations: &str) -> Output {
    let project = d.join("p.json");
    let json = format!(
        r#"{{"version": 1, "target": {{"generate": {{"plane": {{"resolution": {resolution},
            "size": 1, "origin": [0, 0, 0], "frames": {frames}}}}}}}, "operations": {operations}}}"#
    );
    std::fs::write(&project, json).unwrap();
    let out = d.join("out");
    stf_within(
        &["apply", s(&project), "-o", s(&out)],
        Duration::from_secs(30),
    )
}

/// A numbered sequence of `n` spheres (radius 0.1, moving up) in `dir`.
fn spheres(dir: &Path, n: usize) {
    std::fs::create_dir_all(dir).unwrap();
    for t in 0..n {
        let mut m = icosphere(0.1, 3);
        for p in &mut m.positions {
            p.z += 0.02 * t as f32;
        }
        write_mesh(&dir.join(format!("frame_{t:04}.ply")), &m, MeshFormat::Ply).unwrap();
    }
}

/// A scratch folder for `tag` holding `seq`, `n` frames of `spheres`.
fn spheres_in(tag: &str, n: usize) -> (PathBuf, PathBuf) {
    let d = tmp_dir(tag);
    let seq = d.join("seq");
    spheres(&seq, n);
    (d, seq)
}

/// Frames of a small sphere (radius 0.1, a feature at the default γ) moving up beside a
/// large one (radius 2, curvature 1/m: no feature), the small one subdivided `level` times.
fn sphere_and_pool(dir: &Path, n: usize, level: u32) {
    std::fs::create_dir_all(dir).unwrap();
    for t in 0..n {
        let mut m = icosphere(0.1, level);
        for p in &mut m.positions {
            p.z += 0.02 * t as f32;
        }
        let mut pool = icosphere(2.0, 4);
        for p in &mut pool.positions {
            p.z -= 2.5;
        }
        m.append(&pool);
        write_mesh(&dir.join(format!("frame_{t:04}.ply")), &m, MeshFormat::Ply).unwrap();
    }
}

/// A glTF file `m.gltf` in `dir` whose one buffer is the file `uri`.
fn gltf_with_uri(dir: &Path, uri: &str) -> PathBuf {
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],"buffers":[{{"byteLength":42,"uri":"{uri}"}}],"bufferViews":[{{"buffer":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":6}}],"accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},{{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}}]}}"#
    );
    let p = dir.join("m.gltf");
    std::fs::write(&p, json).unwrap();
    p
}

/// `stf <cmd> <input> --feature 0 <flags>`: the one feature of `spheres`.
fn triangle_bin() -> Vec<u8> {
    let mut bin = Vec::new();
    for c in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
        bin.extend_from_slice(&c.to_le_bytes());
    }
    for i in [0u16, 1, 2] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    bin
}

#[cfg(unix)]
#[test]
fn d1_to_d4_gltf_buffer_uris_are_confined_decoded_and_never_block() {
    let d = tmp_dir("uri");
    // 1. A link to a file outside the directory, and a linked directory.
    std::os::unix::fs::symlink("/etc/passwd", d.join("link.bin")).unwrap();
    let m = gltf_with_uri(&d, "link.bin");
    assert_error_line(&stf(&["info", s(&m)]), &["m.gltf", "outside"]);
    std::os::unix::fs::symlink("/", d.join("up")).unwrap();
    let m = gltf_with_uri(&d, "up/etc/passwd");
    assert_error_line(&stf(&["info", s(&m)]), &["m.gltf", "outside"]);
    // 2. A link to /dev/zero inside the directory: refused at once, not read forever.
    std::os::unix::fs::symlink("/dev/zero", d.join("zero.bin")).unwrap();
    let inner = d.join("inner");
    std::fs::create_dir_all(&inner).unwrap();
    std::os::unix::fs::symlink("/dev/zero", inner.join("zero.bin")).unwrap();
    let m = gltf_with_uri(&inner, "zero.bin");
    let o = stf_within(&["info", s(&m)], Duration::from_secs(20));
    assert_error_line(&o, &["m.gltf"]);
    // 3. A FIFO: refused without opening it (opening would block).
    let fifo = inner.join("fifo.bin");
    if Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success())
    {
        let m = gltf_with_uri(&inner, "fifo.bin");
        let o = stf_within(&["info", s(&m)], Duration::from_secs(20));
        assert_error_line(&o, &["fifo.bin", "FIFO"]);
    }
    // 4. A percent-encoded name is decoded.
    std::fs::write(inner.join("my mesh.bin"), triangle_bin()).unwrap();
    let m = gltf_with_uri(&inner, "my%20mesh.bin");
    let o = stf(&["info", s(&m)]);
    assert_ok(&o);
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn d2_a_project_naming_dev_zero_as_its_clip_is_refused_at_once() {
    let d = tmp_dir("zeroclip");
    let paste = r#"[{"paste": {"clip": {"file": "/dev/zero"}}}]"#;
    let o = apply_on_plane(&d, 8, 2, paste);
    assert_error_line(&o, &["/dev/zero", "not a regular file"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d8_huge_finite_coordinates_name_the_file_and_vertex() {
    let d = tmp_dir("huge");
    let p = d.join("big.obj");
    std::fs::write(&p, "v 0 0 0\nv 3e37 0 0\nv 0 1e38 0\nf 1 2 3\n").unwrap();
    for cmd in ["info", "extract"] {
        assert_error_line(&stf(&[cmd, s(&p)]), &["big.obj", "beyond", "vertex 1"]);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn d9_a_bad_last_frame_is_reported_not_dropped() {
    let d = tmp_dir("lastframe");
    spheres(&d, 3);
    std::os::unix::fs::symlink(d.join("gone.ply"), d.join("frame_0003.ply")).unwrap();
    assert_error_line(&stf(&["info", s(&d)]), &["frame_0003.ply"]);
    std::fs::remove_file(d.join("frame_0003.ply")).unwrap();
    std::fs::create_dir(d.join("frame_0003.ply")).unwrap();
    assert_error_line(&stf(&["info", s(&d)]), &["frame_0003.ply", "directory"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d10_a_cut_that_empties_a_frame_is_refused_before_writing() {
    let (d, seq) = spheres_in("emptycut", 3);
    let out = d.join("out");
    let o = on_feature_0("cut", &seq, &["--min-vertices", "1", "-o", s(&out)]);
    assert_error_line(&o, &["removes every vertex", "frame 0"]);
    assert!(!out.exists(), "nothing may be written");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d12_placements_that_overflow_are_refused_before_writing() {
    let (d, seq) = spheres_in("overflow", 3);
    let clip = d.join("ball.stf");
    assert_ok(&on_feature_0("copy", &seq, &["-o", s(&clip)]));
    let out = d.join("out");
    let paste = |at: &str, scale: &str| {
        stf(&[
            "paste",
            s(&seq),
            s(&clip),
            "--at",
            at,
            "--scale",
            scale,
            "-o",
            s(&out),
        ])
    };
    assert_error_line(&paste("3.4e38,0,0", "1e37,1e37,1e37"), &["at"]);
    assert!(!out.exists());
    // Within the bound per flag, but the product overflows: refused at the writer.
    assert_error_line(&paste("9.99999e8,0,0", "1e6,1e6,1e6"), &["beyond"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn d13_copy_never_writes_over_an_input_even_with_force() {
    let (d, seq) = spheres_in("copyinput", 3);
    let frame = seq.join("frame_0001.ply");
    let before = std::fs::read(&frame).unwrap();
    let o = on_feature_0("copy", &seq, &["-o", s(&frame), "--force"]);
    assert_error_line(&o, &["input"]);
    // Through a linked directory too.
    std::os::unix::fs::symlink(&seq, d.join("alias")).unwrap();
    let via = d.join("alias/frame_0001.ply");
    let o = on_feature_0("copy", &seq, &["-o", s(&via), "--force"]);
    assert_error_line(&o, &["input"]);
    // Nor over its own --features file.
    let feats = d.join("f.stfx");
    assert_ok(&stf(&["extract", s(&seq), "-o", s(&feats)]));
    let flags = ["--features", s(&feats), "-o", s(&feats), "--force"];
    let o = on_feature_0("copy", &seq, &flags);
    assert_error_line(&o, &["input"]);
    assert_eq!(std::fs::read(&frame).unwrap(), before);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d14_d15_feature_files_are_checked_against_their_values_and_sequence() {
    use stf_core::extract::FeatureSet;
    let (d, seq) = spheres_in("stfx", 3);
    let feats = d.join("f.stfx");
    assert_ok(&stf(&["extract", s(&seq), "-o", s(&feats)]));
    let set = FeatureSet::read(&feats).unwrap();
    // `stf <cmd> <input> --feature 0 --features <feats> -o <out in d>`.
    let with_features = |cmd: &str, input: &Path, feats: &Path, out: &str| {
        on_feature_0(cmd, input, &["--features", s(feats), "-o", s(&d.join(out))])
    };
    let refused = |bad: FeatureSet, needle: &str| {
        let p = d.join("bad.stfx");
        std::fs::write(&p, bad.to_bytes().unwrap()).unwrap();
        let o = with_features("copy", &seq, &p, "c.stf");
        assert_error_line(&o, &["bad.stfx", needle]);
    };
    // 14. A valid container with a meaningless L(M) is refused by every reader.
    for l in [f64::NAN, f64::INFINITY, 0.0, -1.0] {
        let mut bad = set.clone();
        bad.characteristic_length = l;
        refused(bad, "characteristic length");
    }
    let mut bad = set.clone();
    bad.features[0].frames[0].area = f64::NAN;
    refused(bad, "finite");
    // 15. Features of another sequence with as many frames: refused, naming the frame.
    let (a, b) = (d.join("a"), d.join("b"));
    sphere_and_pool(&a, 3, 3);
    sphere_and_pool(&b, 3, 2);
    let fa = d.join("a.stfx");
    assert_ok(&stf(&["extract", s(&a), "-o", s(&fa)]));
    let o = with_features("cut", &b, &fa, "cut");
    assert_error_line(&o, &["another sequence", "frame 0"]);
    let o = with_features("copy", &b, &fa, "c.stf");
    assert_error_line(&o, &["another sequence"]);
    // Its own sequence is accepted.
    let o = with_features("cut", &a, &fa, "cut");
    assert_ok(&o);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d16_input_bytes_cannot_reach_the_terminal() {
    let d = tmp_dir("escape");
    let p = d.join("evil.ply");
    let mut bytes = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n".to_vec();
    bytes.extend_from_slice(b"frobnicate \x1b[2J\x1b]0;owned\x07\r\x0b");
    bytes.extend_from_slice(&vec![b'A'; 200_000]);
    bytes.extend_from_slice(b"\nend_header\n");
    std::fs::write(&p, bytes).unwrap();
    let o = stf(&["info", s(&p)]);
    assert_error_line(&o, &["evil.ply", "unknown header keyword"]);
    let err = stderr(&o);
    assert!(!err.contains('\x1b') && !err.contains('\x07'), "{err:?}");
    assert!(err.len() < 3000, "{} bytes", err.len());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d17_a_closed_pipe_ends_quietly() {
    // 400 frames: the JSON (about 140 kB) is larger than a pipe's buffer, so stf is
    // still writing when the reader goes away.
    let (d, seq) = spheres_in("pipe", 400);
    let mut child = stf_command()
        .args(["info", s(&seq), "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Read one byte, then close the pipe, as `| head -c 1` does.
    let mut out = child.stdout.take().unwrap();
    let mut one = [0u8; 1];
    let _ = out.read(&mut one);
    drop(out);
    let o = child.wait_with_output().unwrap();
    let err = stderr(&o);
    assert!(
        !err.contains("panicked") && !err.contains("Broken pipe"),
        "{err}"
    );
    assert!(
        matches!(o.status.code(), Some(0) | None),
        "{:?}: {err}",
        o.status
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d18_force_replaces_the_earlier_run_and_keeps_other_files() {
    let (d, _) = spheres_in("stale", 5);
    let out = d.join("out");
    assert_ok(&stf(&procedural(&out, "plane", "4", &["--frames", "7"])));
    std::fs::write(out.join("notes.txt"), "keep me").unwrap();
    let flags = ["--frames", "3", "--force"];
    assert_ok(&stf(&procedural(&out, "plane", "4", &flags)));
    let info = stf_json(&["info", s(&out.join("frame_%04d.ply")), "--json"]);
    assert_eq!(info["frames"], 3);
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "keep me"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d19_absurd_projects_are_refused_up_front() {
    let d = tmp_dir("absurd");
    let o = apply_on_plane(&d, 4096, 10000, "[]");
    assert_error_line(&o, &["p.json", "GB", "--max-output-gb"]);
    let out = d.join("out");
    assert!(!out.exists());
    let args = procedural(&out, "plane", "4096", &["--frames", "10000"]);
    let o = stf_within(&args, Duration::from_secs(30));
    assert_error_line(&o, &["GB"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn usage_errors_exit_2_as_documented() {
    let o = stf(&["extract"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = stf(&["no-such-command"]);
    assert_eq!(o.status.code(), Some(2));
}
