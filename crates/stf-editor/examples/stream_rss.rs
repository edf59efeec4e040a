//! The editor's memory and latency on a large sequence, without a window: opens SEQ with
//! a frame cache budget, scrubs it, waits for the extraction, and prints the first-frame
//! time, scrub latencies, the longest `update` (what the UI thread would wait), and the
//! peak resident set (README "Editor streaming").
//!
//! ```text
//! cargo run --release -p stf-editor --example stream_rss -- SEQ [--cache-mb MB] [--repeat N] [--no-wait]
//! ```
//!
//! `--no-wait` ends after the scrubbing instead of waiting for the whole extraction (for
//! sequences of a thousand large frames).
#![allow(clippy::unwrap_used, clippy::expect_used)] // a measurement: failures may panic

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use stf_core::project::SequenceSpec;
use stf_editor::{Command, Document, EditorState};

/// The process's peak resident set, in MB (`VmHWM`).
fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let l = s.lines().find(|l| l.starts_with("VmHWM:"))?;
            l.split_whitespace().nth(1)?.parse::<f64>().ok()
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    // As the editor's `main` does.
    stf_editor::tune_allocator();
    let mut args = std::env::args().skip(1);
    let mut seq = None;
    let (mut cache_mb, mut repeat, mut wait) = (400usize, None, true);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--cache-mb" => cache_mb = args.next().and_then(|v| v.parse().ok()).unwrap(),
            "--repeat" => repeat = args.next().and_then(|v| v.parse().ok()),
            "--no-wait" => wait = false,
            _ => seq = Some(PathBuf::from(a)),
        }
    }
    let spec = SequenceSpec {
        path: Some(seq.expect("usage: stream_rss SEQ [--cache-mb MB] [--repeat N]")),
        repeat,
        ..Default::default()
    };
    let mut s = EditorState::new(
        Document::on_target(spec.clone(), PathBuf::from(".")),
        Arc::new(stf_core::CpuKernels),
        Arc::new(|| {}),
    );
    let budget = cache_mb << 20;
    s.set_cache_budget(budget);
    let mut longest_update = Duration::ZERO;
    let mut update = |s: &mut EditorState| {
        let t0 = Instant::now();
        s.update(false);
        longest_update = longest_update.max(t0.elapsed());
    };
    let opened = Instant::now();
    s.load(Document::on_target(spec, PathBuf::from(".")), None);
    while s.source_frame(0).is_none() {
        update(&mut s);
        std::thread::sleep(Duration::from_millis(1));
    }
    let first_frame = opened.elapsed();
    while !s.detection_is_current() {
        update(&mut s);
        std::thread::sleep(Duration::from_millis(1));
    }
    let first_detection = opened.elapsed();
    let n = s.frame_count();
    // Scrub: jumps across the sequence (a fixed pattern), each timed until the frame is
    // shown (read by the cache), while the extraction runs behind.
    // Shows frame t: milliseconds until the cache has it.
    let mut show = |s: &mut EditorState, t: usize| {
        s.apply(Command::SetFrame(t)).unwrap();
        let t0 = Instant::now();
        while s.source_frame(t).is_none() {
            update(s);
            std::thread::sleep(Duration::from_millis(1));
        }
        t0.elapsed().as_secs_f64() * 1e3
    };
    let mut latencies = Vec::new();
    let mut t = 0usize;
    for k in 0..12 {
        t = (t + 7 + 5 * k) % n;
        latencies.push(show(&mut s, t));
    }
    // Then play forward one frame at a time, as the reader reads ahead.
    let mut played = Vec::new();
    for _ in 0..n.min(12) {
        t = (t + 1) % n;
        played.push(show(&mut s, t));
        // A frame shown for 1/24 s.
        std::thread::sleep(Duration::from_millis(42));
    }
    while wait && !s.is_idle() {
        update(&mut s);
        std::thread::sleep(Duration::from_millis(5));
    }
    let all = opened.elapsed();
    let stats = s.cache_stats().unwrap_or_default();
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    println!(
        "{n} frames, cache {cache_mb} MB: first frame {:.2} s, first detection {:.2} s; \
         scrub jumps median {:.0} ms, max {:.0} ms; play-through median {:.0} ms, max {:.0} ms; \
         longest update {:.1} ms; {} at {:.1} s; cache {} frames {:.0} MB, {} reads; \
         peak RSS {:.0} MB",
        first_frame.as_secs_f64(),
        first_detection.as_secs_f64(),
        median(&mut latencies.clone()),
        max(&latencies),
        median(&mut played.clone()),
        max(&played),
        longest_update.as_secs_f64() * 1e3,
        if wait {
            "extraction done"
        } else {
            "stopped (extraction still running)"
        },
        all.as_secs_f64(),
        stats.frames,
        stats.bytes as f64 / (1u64 << 20) as f64,
        stats.reads,
        peak_rss_mb()
    );
}
