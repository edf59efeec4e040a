//! `stf-editor`: the interactive editor. Not built yet: this binary says so and points to
//! the command-line tool, which runs the same library.

fn main() -> std::process::ExitCode {
    eprintln!(
        "stf-editor {}: the interactive editor is not built yet.\n\
         Use the command-line tool meanwhile: cargo run --release -p stf-cli -- --help",
        env!("CARGO_PKG_VERSION")
    );
    std::process::ExitCode::from(2)
}
