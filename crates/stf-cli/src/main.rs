//! `stf`: batch extraction of space-time features from liquid mesh sequences.

/// `println!` that fails instead of panicking when stdout is closed (`stf ... | head`):
/// the error reaches `main`, which ends quietly on a broken pipe.
macro_rules! outln {
    ($($arg:tt)*) => {
        crate::write_stdout(format_args!($($arg)*))?
    };
}

mod commands;
mod params;
mod render;

/// One line to stdout.
pub(crate) fn write_stdout(line: std::fmt::Arguments) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_fmt(line)?;
    out.write_all(b"\n")
}

/// Whether `e` is a write to a closed pipe, which ends the command without complaint.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "stf",
    version,
    about = "Space-time sculpting of liquid animation: batch tools"
)]
struct Cli {
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
    /// Where detection and stamp rasters run: auto (a hardware GPU if there is one, else
    /// the CPU), cpu, or gpu (any adapter, software ones such as lavapipe included).
    #[arg(long, global = true, default_value = "auto")]
    backend: stf_gpu::Backend,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Runs the method on the built-in demo animation and writes the results.
    Demo(commands::DemoArgs),
    /// Frames, vertex and face counts, bounding box, L(M), components per frame.
    Info(commands::InfoArgs),
    /// Detection, segmentation and aggregation: writes the space-time features.
    Extract(commands::ExtractArgs),
    /// Aggregates the chunks of `stf extract --partial` into one feature file.
    Merge(commands::MergeArgs),
    /// Writes a built-in animation (the demo splash, a plane, an ocean) as numbered files.
    DemoSequence(commands::DemoSequenceArgs),
    /// Midpoint-subdivides a mesh (each level multiplies the faces by 4).
    Subdivide(commands::SubdivideArgs),
    /// Copies space-time features into a clip file (.stf): meshes and stamps per frame.
    Copy(commands::CopyArgs),
    /// Describes a clip file.
    ClipInfo(commands::ClipInfoArgs),
    /// Removes features from a sequence and writes the edited frames.
    Cut(commands::CutArgs),
    /// Pastes a clip into a sequence (placed, rotated, scaled, retimed, faded).
    Paste(commands::PasteArgs),
    /// Runs an edit project (JSON): cuts and pastes, and writes the edited frames.
    Apply(commands::ApplyArgs),
    /// Writes one stamp of a clip as OpenEXR maps (and a PNG preview).
    StampExport(render::StampExportArgs),
    /// Renders frames of one or more sequences into a PNG contact sheet.
    ContactSheet(render::ContactSheetArgs),
}

/// What the restart sets: huge pages for glibc's heaps and large blocks, blocks below
/// 4 MiB taken from the heaps (not mapped and unmapped each time), and up to 32 MiB free at
/// a heap's top kept for the next frame. Fixed thresholds, since glibc's sliding ones gave
/// a small frame's buffers back to the kernel after each frame.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const ALLOCATOR_TUNABLES: &str =
    "glibc.malloc.hugetlb=1:glibc.malloc.mmap_threshold=4194304:glibc.malloc.trim_threshold=33554432";

/// Restarts the process once with glibc's allocator putting its memory on transparent
/// huge pages and keeping freed blocks below 4 MiB for the next frame
/// ([`ALLOCATOR_TUNABLES`], ARCHITECTURE.md D21): a frame of a million vertices makes and
/// frees hundreds of megabytes, faulted in one 4 KiB page at a time otherwise, and small
/// frames gave their buffers back to the kernel after each frame and faulted them in
/// again. Only where the kernel gives huge pages on request (`madvise` mode; with small
/// pages the fixed thresholds made large frames fault more, 286k faults against 238k on
/// four 1.35M-vertex frames); not when `GLIBC_TUNABLES` is set
/// already (the user's own), after the restart (`STF_HUGE_PAGES_RESTARTED`), when
/// `STF_NO_HUGE_PAGES` is set, or when started through the dynamic loader. When the
/// restart fails the process goes on as it is. The restarted process keeps the arguments
/// and the environment (with the two variables added) but not a blocked signal mask,
/// which `exec` through `Command` clears.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn restart_with_huge_pages() {
    use std::os::unix::process::CommandExt;
    const TUNABLES: &str = "GLIBC_TUNABLES";
    // Set by the restart: glibc drops `GLIBC_TUNABLES` for a setuid program, which would
    // then restart again and again.
    const RESTARTED: &str = "STF_HUGE_PAGES_RESTARTED";
    let set = |name: &str| std::env::var_os(name).is_some();
    if set(TUNABLES) || set(RESTARTED) || set("STF_NO_HUGE_PAGES") {
        return;
    }
    let mode = std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled");
    if !mode.is_ok_and(|m| m.contains("[madvise]")) {
        return;
    }
    // Started through the dynamic loader (`ld-linux… ./stf`), the process's executable is
    // the loader, which would take the first argument for the program.
    let Ok(exe) = std::env::current_exe() else {
        return;
    };
    let name = exe.file_name().map(|n| n.to_string_lossy().into_owned());
    if name.is_none_or(|n| n.starts_with("ld-") || n.starts_with("ld.so")) {
        return;
    }
    let mut args = std::env::args_os();
    let mut command = std::process::Command::new(exe);
    if let Some(arg0) = args.next() {
        command.arg0(arg0);
    }
    // `exec` returns only when it failed.
    let _failed = command
        .args(args)
        .env(TUNABLES, ALLOCATOR_TUNABLES)
        .env(RESTARTED, "1")
        .exec();
}

fn main() -> ExitCode {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    restart_with_huge_pages();
    stf_core::notice::show_on_stderr();
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build_global()
        {
            eprintln!("error: cannot start {n} threads: {e}");
            return ExitCode::from(1);
        }
    }
    commands::set_backend(cli.backend);
    let result = match cli.command {
        Command::Demo(a) => commands::demo(a),
        Command::Info(a) => commands::info(a),
        Command::Extract(a) => commands::extract(a),
        Command::Merge(a) => commands::merge(a),
        Command::DemoSequence(a) => commands::demo_sequence(a),
        Command::Subdivide(a) => commands::subdivide(a),
        Command::Copy(a) => commands::copy(a),
        Command::ClipInfo(a) => commands::clip_info(a),
        Command::Cut(a) => commands::cut(a),
        Command::Paste(a) => commands::paste(a),
        Command::Apply(a) => commands::apply(a),
        Command::StampExport(a) => render::stamp_export(a),
        Command::ContactSheet(a) => render::contact_sheet_cmd(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the innermost stf error already names file, frame and element;
            // whatever came from the input is escaped and cut short.
            eprintln!(
                "error: {}",
                stf_core::error::one_line(&format!("{e:#}"), 2000)
            );
            ExitCode::from(1)
        }
    }
}
