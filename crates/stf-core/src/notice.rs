//! Library notices: stf's crates report what a user should know but that is no error (a
//! GPU fallback, a repair) through the `log` facade; a front end decides how to show them.
//! [`show_on_stderr`] is the command-line way: one line per notice, named by its crate
//! (`stf-gpu: only a software adapter ...`), control characters escaped.

/// The stderr logger of [`show_on_stderr`].
struct OneLine;

impl log::Log for OneLine {
    fn enabled(&self, m: &log::Metadata) -> bool {
        m.level() <= log::Level::Warn && m.target().starts_with("stf")
    }

    fn log(&self, r: &log::Record) {
        if self.enabled(r.metadata()) {
            let krate = r
                .target()
                .split("::")
                .next()
                .unwrap_or("stf")
                .replace('_', "-");
            eprintln!(
                "{krate}: {}",
                crate::error::one_line(&r.args().to_string(), 2000)
            );
        }
    }

    fn flush(&self) {}
}

static ONE_LINE: OneLine = OneLine;

/// Shows stf's warnings and errors on stderr, one line each (a no-op when a logger is set).
pub fn show_on_stderr() {
    if log::set_logger(&ONE_LINE).is_ok() {
        log::set_max_level(log::LevelFilter::Warn);
    }
}
