//! Any text given to the USD ASCII reader gives time samples that make valid meshes (or
//! errors naming the frame), or an error; never a panic, a hang or an allocation the
//! input cannot justify.
#![no_main]

use libfuzzer_sys::fuzz_target;
use stf_core::io::usd::parse_usda;
use stf_core::TriMesh;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(mut seq) = parse_usda(text) {
        seq.to_z_up_meters();
        for f in &seq.frames {
            if let Ok((mesh, _)) = TriMesh::from_raw(f.positions.clone(), f.raw_faces()) {
                mesh.validate().expect("a parsed mesh is valid");
            }
        }
    }
});
