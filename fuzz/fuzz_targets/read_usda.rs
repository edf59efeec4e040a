//! Any text given to the USD ASCII reader gives time samples that make valid meshes (or
//! errors naming the frame), or an error; never a panic, a hang or an allocation the
//! input cannot justify. The layer that reads frames when asked ([`UsdLayer`]) gives the
//! whole parse's frames, bit for bit, and never refuses what the whole parse reads.
#![no_main]

use libfuzzer_sys::fuzz_target;
use stf_core::io::usd::{parse_usda, UsdLayer};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let whole = parse_usda(text);
    let layer = UsdLayer::parse(text.to_string()).and_then(|l| l.frames());
    match (&whole, &layer) {
        (Ok(seq), Ok(frames)) => {
            assert_eq!(format!("{:?}", seq.frames), format!("{frames:?}"));
        }
        (Ok(_), Err(e)) => panic!("the layer refuses what the whole parse reads: {e}"),
        // The layer reads less: not the arrays of normals it leaves out (not per-vertex),
        // and it never expands held samples, which the whole parse bounds.
        (Err(_), _) => {}
    }
    if let Ok(mut seq) = whole {
        seq.to_z_up_meters();
        for f in &seq.frames {
            if let Ok((mesh, _)) = f.to_mesh() {
                mesh.validate().expect("a parsed mesh is valid");
            }
        }
    }
});
