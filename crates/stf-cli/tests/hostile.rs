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

fn stf(args: &[&str]) -> Output {
    stf_in(args, None)
}

fn stf_in(args: &[&str], dir: Option<&Path>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_stf"));
    c.args(args).env("NODEVICE_SELECT", "1");
    if let Some(d) = dir {
        c.current_dir(d);
    }
    c.output().expect("run stf")
}

/// Runs `stf` and kills it after `limit`: a hang is a failure, not a stuck test.
fn stf_within(args: &[&str], limit: Duration) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_stf"))
        .args(args)
        .env("NODEVICE_SELECT", "1")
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

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stf-hostile-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit status 1 and exactly one `error: ...` line naming every needle, never a panic.
fn assert_error_line(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with("stf-gpu: "))
        .collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {err:?}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(!lines[0].chars().any(|c| c.is_control()), "{err:?}");
    for n in needles {
        assert!(lines[0].contains(n), "'{n}' not in: {err}");
    }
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
    let d = tmp("uri");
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
    assert!(o.status.success(), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn d2_a_project_naming_dev_zero_as_its_clip_is_refused_at_once() {
    let d = tmp("zeroclip");
    let project = d.join("p.json");
    std::fs::write(
        &project,
        r#"{"version": 1, "target": {"generate": {"plane": {"resolution": 8, "size": 1,
            "origin": [0, 0, 0], "frames": 2}}},
            "operations": [{"paste": {"clip": {"file": "/dev/zero"}}}]}"#,
    )
    .unwrap();
    let o = stf_within(
        &["apply", s(&project), "-o", s(&d.join("out"))],
        Duration::from_secs(30),
    );
    assert_error_line(&o, &["/dev/zero", "not a regular file"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d8_huge_finite_coordinates_name_the_file_and_vertex() {
    let d = tmp("huge");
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
    let d = tmp("lastframe");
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
    let d = tmp("emptycut");
    let seq = d.join("seq");
    spheres(&seq, 3);
    let out = d.join("out");
    let o = stf(&[
        "cut",
        s(&seq),
        "--feature",
        "0",
        "--min-vertices",
        "1",
        "-o",
        s(&out),
    ]);
    assert_error_line(&o, &["removes every vertex", "frame 0"]);
    assert!(!out.exists(), "nothing may be written");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d12_placements_that_overflow_are_refused_before_writing() {
    let d = tmp("overflow");
    let seq = d.join("seq");
    spheres(&seq, 3);
    let clip = d.join("ball.stf");
    let o = stf(&["copy", s(&seq), "--feature", "0", "-o", s(&clip)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = d.join("out");
    let o = stf(&[
        "paste",
        s(&seq),
        s(&clip),
        "--at",
        "3.4e38,0,0",
        "--scale",
        "1e37,1e37,1e37",
        "-o",
        s(&out),
    ]);
    assert_error_line(&o, &["at"]);
    assert!(!out.exists());
    // Within the bound per flag, but the product overflows: refused at the writer.
    let o = stf(&[
        "paste",
        s(&seq),
        s(&clip),
        "--at",
        "9.99999e8,0,0",
        "--scale",
        "1e6,1e6,1e6",
        "-o",
        s(&out),
    ]);
    assert_error_line(&o, &["beyond"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn d13_copy_never_writes_over_an_input_even_with_force() {
    let d = tmp("copyinput");
    let seq = d.join("seq");
    spheres(&seq, 3);
    let frame = seq.join("frame_0001.ply");
    let before = std::fs::read(&frame).unwrap();
    let o = stf(&[
        "copy",
        s(&seq),
        "--feature",
        "0",
        "-o",
        s(&frame),
        "--force",
    ]);
    assert_error_line(&o, &["input"]);
    // Through a linked directory too.
    std::os::unix::fs::symlink(&seq, d.join("alias")).unwrap();
    let via = d.join("alias/frame_0001.ply");
    let o = stf(&["copy", s(&seq), "--feature", "0", "-o", s(&via), "--force"]);
    assert_error_line(&o, &["input"]);
    // Nor over its own --features file.
    let feats = d.join("f.stfx");
    assert!(stf(&["extract", s(&seq), "-o", s(&feats)]).status.success());
    let o = stf(&[
        "copy",
        s(&seq),
        "--feature",
        "0",
        "--features",
        s(&feats),
        "-o",
        s(&feats),
        "--force",
    ]);
    assert_error_line(&o, &["input"]);
    assert_eq!(std::fs::read(&frame).unwrap(), before);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d14_d15_feature_files_are_checked_against_their_values_and_sequence() {
    use stf_core::extract::FeatureSet;
    let d = tmp("stfx");
    let seq = d.join("seq");
    spheres(&seq, 3);
    let feats = d.join("f.stfx");
    assert!(stf(&["extract", s(&seq), "-o", s(&feats)]).status.success());
    let set = FeatureSet::read(&feats).unwrap();
    // 14. A valid container with a meaningless L(M) is refused by every reader.
    for l in [f64::NAN, f64::INFINITY, 0.0, -1.0] {
        let mut bad = set.clone();
        bad.characteristic_length = l;
        let p = d.join("bad.stfx");
        std::fs::write(&p, bad.to_bytes().unwrap()).unwrap();
        let o = stf(&[
            "copy",
            s(&seq),
            "--feature",
            "0",
            "--features",
            s(&p),
            "-o",
            s(&d.join("c.stf")),
        ]);
        assert_error_line(&o, &["bad.stfx", "characteristic length"]);
    }
    let mut bad = set.clone();
    bad.features[0].frames[0].area = f64::NAN;
    let p = d.join("bad.stfx");
    std::fs::write(&p, bad.to_bytes().unwrap()).unwrap();
    let o = stf(&[
        "copy",
        s(&seq),
        "--feature",
        "0",
        "--features",
        s(&p),
        "-o",
        s(&d.join("c.stf")),
    ]);
    assert_error_line(&o, &["bad.stfx", "finite"]);
    // 15. Features of another sequence with as many frames: refused, naming the frame.
    let (a, b) = (d.join("a"), d.join("b"));
    sphere_and_pool(&a, 3, 3);
    sphere_and_pool(&b, 3, 2);
    let fa = d.join("a.stfx");
    assert!(stf(&["extract", s(&a), "-o", s(&fa)]).status.success());
    let o = stf(&[
        "cut",
        s(&b),
        "--feature",
        "0",
        "--features",
        s(&fa),
        "-o",
        s(&d.join("cut")),
    ]);
    assert_error_line(&o, &["another sequence", "frame 0"]);
    let o = stf(&[
        "copy",
        s(&b),
        "--feature",
        "0",
        "--features",
        s(&fa),
        "-o",
        s(&d.join("c.stf")),
    ]);
    assert_error_line(&o, &["another sequence"]);
    // Its own sequence is accepted.
    let o = stf(&[
        "cut",
        s(&a),
        "--feature",
        "0",
        "--features",
        s(&fa),
        "-o",
        s(&d.join("cut")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d16_input_bytes_cannot_reach_the_terminal() {
    let d = tmp("escape");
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
    let d = tmp("pipe");
    let seq = d.join("seq");
    spheres(&seq, 400);
    let mut child = Command::new(env!("CARGO_BIN_EXE_stf"))
        .args(["info", s(&seq), "--json"])
        .env("NODEVICE_SELECT", "1")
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
    let d = tmp("stale");
    let seq = d.join("seq");
    spheres(&seq, 5);
    let out = d.join("out");
    let long = stf(&[
        "demo-sequence",
        s(&out),
        "--kind",
        "plane",
        "--frames",
        "7",
        "--resolution",
        "4",
    ]);
    assert!(long.status.success(), "{}", stderr(&long));
    std::fs::write(out.join("notes.txt"), "keep me").unwrap();
    let o = stf(&[
        "demo-sequence",
        s(&out),
        "--kind",
        "plane",
        "--frames",
        "3",
        "--resolution",
        "4",
        "--force",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info: serde_json::Value =
        serde_json::from_slice(&stf(&["info", s(&out.join("frame_%04d.ply")), "--json"]).stdout)
            .unwrap();
    assert_eq!(info["frames"], 3);
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "keep me"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn d19_absurd_projects_are_refused_up_front() {
    let d = tmp("absurd");
    let project = d.join("p.json");
    std::fs::write(
        &project,
        r#"{"version": 1, "target": {"generate": {"plane": {"resolution": 4096, "size": 1,
            "origin": [0, 0, 0], "frames": 10000}}}, "operations": []}"#,
    )
    .unwrap();
    let o = stf_within(
        &["apply", s(&project), "-o", s(&d.join("out"))],
        Duration::from_secs(30),
    );
    assert_error_line(&o, &["p.json", "GB", "--max-output-gb"]);
    assert!(!d.join("out").exists());
    let o = stf_within(
        &[
            "demo-sequence",
            s(&d.join("out")),
            "--kind",
            "plane",
            "--resolution",
            "4096",
            "--frames",
            "10000",
        ],
        Duration::from_secs(30),
    );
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
