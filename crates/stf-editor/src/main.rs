//! `stf-editor`: the interactive editor.
//!
//! ```text
//! stf-editor [SEQ_OR_PROJECT] [--backend auto|cpu|gpu] [--frame N] [--cache-mb MB] [--no-recovery]
//! stf-editor --screenshot OUT.png [SEQ_OR_PROJECT] [--frame N] [--size WxH]
//! ```

use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;
use eframe::egui;
use stf_editor::{EditorApp, Options};

#[derive(Parser)]
#[command(
    name = "stf-editor",
    version,
    about = "Space-time sculpting of liquid animation: the editor"
)]
struct Args {
    /// A mesh sequence (directory, %04d pattern, file) or an edit project (.json); none:
    /// the built-in demo animation.
    input: Option<PathBuf>,
    /// Where detection and stamp rasters run (see `stf --help`).
    #[arg(long, default_value = "auto")]
    backend: stf_gpu::Backend,
    /// The frame shown first, by its number as the timeline shows it (`fluid.1004.ply` is
    /// frame 1004; clamped to the sequence).
    #[arg(long, allow_negative_numbers = true)]
    frame: Option<i64>,
    /// Render one window frame to this PNG once loading and extraction are done, and exit.
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Window size for --screenshot, WIDTHxHEIGHT in points.
    #[arg(long, default_value = "1400x860")]
    size: String,
    /// The frame cache's budget in megabytes (default: a quarter of the available memory,
    /// 256 MB to 8 GB). Frames around the playhead are read ahead in the background.
    #[arg(long, value_name = "MB")]
    cache_mb: Option<usize>,
    /// No autosave and no recovery offer.
    #[arg(long)]
    no_recovery: bool,
}

/// The autosave file: `$STF_EDITOR_RECOVERY`, else under `$XDG_STATE_HOME` or
/// `~/.local/state`.
fn recovery_path() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("STF_EDITOR_RECOVERY") {
        return Some(PathBuf::from(p));
    }
    let state = std::env::var_os("XDG_STATE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/state")))?;
    Some(state.join("stf-editor").join("recovery.json"))
}

fn main() -> Result<()> {
    stf_editor::tune_allocator();
    stf_core::notice::show_on_stderr();
    let args = Args::parse();
    let options = Options {
        input: args.input.clone(),
        backend: args.backend,
        recovery: if args.no_recovery || args.screenshot.is_some() {
            None
        } else {
            recovery_path()
        },
        frame: args.frame,
        cache_bytes: args.cache_mb.map(|mb| mb.max(1).saturating_mul(1 << 20)),
    };
    match &args.screenshot {
        Some(out) => screenshot(options, out, &args.size),
        None => {
            let native = eframe::NativeOptions {
                viewport: egui::ViewportBuilder::default()
                    .with_title("stf editor")
                    .with_inner_size([1400.0, 860.0]),
                renderer: eframe::Renderer::Wgpu,
                ..Default::default()
            };
            eframe::run_native(
                "stf-editor",
                native,
                Box::new(move |cc| Ok(Box::new(EditorApp::new(cc, options)))),
            )
            .map_err(|e| anyhow::anyhow!("cannot open the editor window: {e}"))
        }
    }
}

/// Without the `screenshot` feature, says how to build with it.
#[cfg(not(feature = "screenshot"))]
fn screenshot(_: Options, _: &std::path::Path, _: &str) -> Result<()> {
    anyhow::bail!(
        "this stf-editor was built without --screenshot; build it with \
         `cargo run --release -p stf-editor --features screenshot -- --screenshot OUT.png`"
    )
}

/// Renders the editor headless (egui_kittest's wgpu renderer, lavapipe without a GPU).
#[cfg(feature = "screenshot")]
fn screenshot(options: Options, out: &std::path::Path, size: &str) -> Result<()> {
    use anyhow::{bail, Context};
    use std::time::{Duration, Instant};
    let (w, h) = size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<f32>().ok()?, h.parse::<f32>().ok()?)))
        .filter(|(w, h)| (64.0..=8192.0).contains(w) && (64.0..=8192.0).contains(h))
        .context("--size: expected WIDTHxHEIGHT, e.g. 1400x860")?;
    let mut harness = egui_kittest::Harness::builder()
        .with_size(egui::vec2(w, h))
        .with_accessibility_check(false)
        .wgpu()
        .build_eframe(|cc| EditorApp::new(cc, options));
    let start = Instant::now();
    while !harness.state().is_idle() {
        if start.elapsed() > Duration::from_secs(600) {
            bail!("loading did not finish within 10 minutes");
        }
        std::thread::sleep(Duration::from_millis(20));
        harness.step();
    }
    harness.run_steps(3);
    let image = harness
        .render()
        .map_err(|e| anyhow::anyhow!("rendering: {e}"))?;
    let tmp = out.with_extension("png.tmp");
    image
        .save_with_format(&tmp, image::ImageFormat::Png)
        .with_context(|| format!("{}", tmp.display()))?;
    std::fs::rename(&tmp, out).with_context(|| format!("{}", out.display()))?;
    println!(
        "wrote {} ({}×{})",
        out.display(),
        image.width(),
        image.height()
    );
    Ok(())
}
