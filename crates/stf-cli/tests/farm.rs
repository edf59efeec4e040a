//! Extraction split into farm chunks (issue 15): `stf extract --partial` per frame range and
//! `stf merge` give the single run's feature file byte for byte, on the real `drop` scene,
//! in any chunking and order, and under a real batch system (a Slurm array job).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: failures may panic

use std::path::{Path, PathBuf};

mod common;
use common::{assert_error_line, assert_ok, real_scene, s, stf, tmp_dir};

/// `stf --backend cpu extract <seq> --frames <range> --partial -o <part>`.
fn partial(seq: &Path, range: &str, part: &Path, flags: &[&str]) {
    let head = [
        "--backend",
        "cpu",
        "extract",
        s(seq),
        "--frames",
        range,
        "--partial",
        "-o",
        s(part),
    ];
    assert_ok(&stf(&[&head[..], flags].concat()));
}

/// The single run's feature file of `seq`, at `dir/single.stfx`.
fn single_run(seq: &Path, dir: &Path) -> Vec<u8> {
    let out = dir.join("single.stfx");
    assert_ok(&stf(&[
        "--backend",
        "cpu",
        "extract",
        s(seq),
        "-o",
        s(&out),
    ]));
    std::fs::read(out).unwrap()
}

/// Frame ranges `A..B` cutting `frames` frames into `k` chunks of near-equal length.
fn chunks(frames: usize, k: usize) -> Vec<String> {
    (0..k)
        .map(|i| format!("{}..{}", i * frames / k, (i + 1) * frames / k))
        .collect()
}

/// `stf merge <parts> -o <out>`, and the merged bytes.
fn merged(parts: &[PathBuf], out: &Path) -> Vec<u8> {
    let mut args = vec!["merge"];
    args.extend(parts.iter().map(|p| s(p)));
    args.extend(["-o", s(out)]);
    assert_ok(&stf(&args));
    std::fs::read(out).unwrap()
}

#[test]
fn two_and_seven_chunks_in_any_order_merge_to_the_single_run_on_drop() {
    let Some(drop) = real_scene("drop") else {
        return;
    };
    let dir = tmp_dir("chunks");
    let single = single_run(&drop, &dir);
    for k in [2, 7] {
        let mut parts: Vec<PathBuf> = chunks(72, k)
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let p = dir.join(format!("k{k}_{i}.stfp"));
                partial(&drop, r, &p, &[]);
                p
            })
            .collect();
        // Not in frame order: the last chunk first, the others after.
        parts.rotate_right(1);
        let m = merged(&parts, &dir.join(format!("merged{k}.stfx")));
        assert!(m == single, "{k} chunks differ from the single run");
        // The printed features as well.
        let mut args = vec!["merge", "--json"];
        args.extend(parts.iter().map(|p| s(p)));
        let json = stf(&args).stdout;
        let one = stf(&["--backend", "cpu", "extract", s(&drop), "--json"]).stdout;
        assert_eq!(json, one);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn merge_refuses_other_sequences_other_parameters_and_bad_ranges_naming_them() {
    let (Some(drop), Some(boat)) = (real_scene("drop"), real_scene("boat")) else {
        return;
    };
    let dir = tmp_dir("refuse");
    let p = |name: &str| dir.join(name);
    partial(&drop, "0..40", &p("a.stfp"), &[]);
    partial(&drop, "40..", &p("b.stfp"), &[]);
    partial(&drop, "30..50", &p("c.stfp"), &[]);
    partial(&drop, "40..", &p("gamma.stfp"), &["--gamma", "14"]);
    partial(&boat, "40..", &p("boat.stfp"), &[]);
    let merge = |parts: &[&str]| {
        let mut args = vec!["merge".to_string()];
        args.extend(parts.iter().map(|n| p(n).display().to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        stf(&args)
    };
    assert_error_line(
        &merge(&["a.stfp", "boat.stfp"]),
        &["boat.stfp is a chunk of another sequence", "60 frames"],
    );
    assert_error_line(
        &merge(&["a.stfp", "gamma.stfp"]),
        &[
            "gamma.stfp",
            "other parameters",
            "detect.gamma: 12.0 → 14.0",
        ],
    );
    assert_error_line(
        &merge(&["a.stfp", "c.stfp", "b.stfp"]),
        &["frames 30..=39 are in both", "a.stfp", "c.stfp"],
    );
    assert_error_line(&merge(&["b.stfp"]), &["frames 0..=39 are in no chunk"]);
    assert_error_line(&merge(&["a.stfp"]), &["frames 40..=71 are in no chunk"]);
    // The same name, but one frame file changed since the first chunk was made.
    let copy = p("drop");
    std::fs::create_dir_all(&copy).unwrap();
    for e in std::fs::read_dir(&drop).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), copy.join(e.file_name())).unwrap();
    }
    partial(&copy, "0..40", &p("copy_a.stfp"), &[]);
    std::fs::copy(drop.join("frame_0049.ply"), copy.join("frame_0050.ply")).unwrap();
    partial(&copy, "40..", &p("copy_b.stfp"), &[]);
    assert_error_line(
        &merge(&["copy_a.stfp", "copy_b.stfp"]),
        &["copy_b.stfp is a chunk of another sequence"],
    );
    // The frame put back, then the last frame simulated again with its size kept (one bit
    // of its first coordinate changed): still another sequence.
    std::fs::copy(drop.join("frame_0050.ply"), copy.join("frame_0050.ply")).unwrap();
    partial(&copy, "40..", &p("copy_b2.stfp"), &[]);
    merged(&[p("copy_a.stfp"), p("copy_b2.stfp")], &p("copy.stfx"));
    let last = copy.join("frame_0071.ply");
    let mut bytes = std::fs::read(&last).unwrap();
    let header = b"end_header\n";
    let body = bytes
        .windows(header.len())
        .position(|w| w == header)
        .unwrap()
        + header.len();
    bytes[body] ^= 1;
    std::fs::write(&last, bytes).unwrap();
    partial(&copy, "40..", &p("copy_c.stfp"), &[]);
    assert_error_line(
        &merge(&["copy_a.stfp", "copy_c.stfp"]),
        &["copy_c.stfp is a chunk of another sequence"],
    );
    // A chunk file cut short, and a feature file given as a chunk.
    let bytes = std::fs::read(p("a.stfp")).unwrap();
    std::fs::write(p("short.stfp"), &bytes[..bytes.len() / 2]).unwrap();
    assert_error_line(&merge(&["short.stfp", "b.stfp"]), &["short.stfp"]);
    let _ = single_run(&drop, &dir);
    assert_error_line(&merge(&["single.stfx"]), &["single.stfx", "'FEAT'"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Whether `sinfo` answers within a few seconds (a Slurm controller is up).
fn slurm_is_up() -> bool {
    std::process::Command::new("timeout")
        .args(["10", "sinfo", "-h", "-o", "%t"])
        .output()
        .is_ok_and(|o| {
            let state = String::from_utf8_lossy(&o.stdout);
            o.status.success() && ["idle", "mix", "alloc"].iter().any(|s| state.contains(s))
        })
}

/// A Slurm array job of 7 tasks, each `stf extract --partial` of its chunk, then `stf
/// merge`: the single run's bytes. Skips where no Slurm controller answers, unless
/// `STF_REQUIRE_SLURM` is set (`.ci/run` starts one with `scripts/slurm-local.sh`).
#[test]
fn a_slurm_array_job_of_chunks_merges_to_the_single_run() {
    if !slurm_is_up() {
        assert!(
            std::env::var_os("STF_REQUIRE_SLURM").is_none(),
            "STF_REQUIRE_SLURM is set but no Slurm controller answers sinfo"
        );
        eprintln!(
            "skipping: no Slurm controller answers sinfo (scripts/slurm-local.sh up starts one)"
        );
        return;
    }
    let Some(drop) = real_scene("drop") else {
        return;
    };
    let dir = tmp_dir("slurm");
    let script = dir.join("chunk.sh");
    // The farm-manager recipe of the README: task i of k takes frames i*n/k..(i+1)*n/k.
    std::fs::write(
        &script,
        format!(
            "#!/bin/sh\nset -e\nn=72\nk=7\ni=$SLURM_ARRAY_TASK_ID\n\
             \"{stf}\" --backend cpu --threads 1 extract \"{seq}\" \
             --frames $((i * n / k))..$(((i + 1) * n / k)) --partial -o \"{dir}/part_$i.stfp\"\n",
            stf = env!("CARGO_BIN_EXE_stf"),
            seq = drop.display(),
            dir = dir.display(),
        ),
    )
    .unwrap();
    let o = std::process::Command::new("timeout")
        .args([
            "600",
            "sbatch",
            "--wait",
            "--array=0-6",
            "--cpus-per-task=1",
        ])
        .arg(format!("--output={}/slurm-%A_%a.log", dir.display()))
        .arg(format!("--chdir={}", dir.display()))
        .arg(&script)
        .output()
        .unwrap();
    let logs: String = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            let log = p.extension().is_some_and(|x| x == "log");
            log.then(|| std::fs::read_to_string(&p).unwrap_or_default())
        })
        .collect();
    assert!(
        o.status.success(),
        "sbatch: {}{}\n{logs}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let parts: Vec<PathBuf> = (0..7).map(|i| dir.join(format!("part_{i}.stfp"))).collect();
    let m = merged(&parts, &dir.join("merged.stfx"));
    assert!(
        m == single_run(&drop, &dir),
        "the Slurm chunks differ from the single run"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
