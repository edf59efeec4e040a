//! Any bytes given to the `.stfp` chunk decoder give a chunk or an error, never a panic,
//! and merging a decoded chunk gives a feature set or an error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use stf_core::format::encode_container;
use stf_core::partial::{merge, PartialExtraction, PARTIAL_KIND, PARTIAL_VERSION};

fuzz_target!(|data: &[u8]| {
    for bytes in [
        data.to_vec(),
        encode_container(PARTIAL_KIND, PARTIAL_VERSION, data),
    ] {
        if let Ok(p) = PartialExtraction::from_bytes(&bytes) {
            let _ = merge(&[("fuzz".to_string(), p)]);
        }
    }
});
