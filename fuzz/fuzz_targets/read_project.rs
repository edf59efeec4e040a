//! Any text given to the project reader gives a project that validates, or an error; a
//! project that parses re-encodes to JSON that parses to the same project.
#![no_main]

use libfuzzer_sys::fuzz_target;
use stf_core::project::Project;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(p) = Project::from_json(text) {
        let again = Project::from_json(&p.to_json().expect("encode")).expect("decode");
        assert_eq!(again, p);
        // The up-front estimate never panics, whatever the sizes.
        let _ = p.target.estimate(std::path::Path::new("/nonexistent"), p.format());
    }
});
