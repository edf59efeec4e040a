//! Any bytes given to the `.stf` decoder give a clip or an error, never a panic. Inputs
//! are also re-wrapped with a valid header and checksum, so the fuzzer reaches the body
//! decoder and the clip validation instead of stopping at the CRC.
#![no_main]

use libfuzzer_sys::fuzz_target;
use stf_core::clip::{FeatureClip, CLIP_KIND, CLIP_VERSION};
use stf_core::format::encode_container;

fuzz_target!(|data: &[u8]| {
    let _ = FeatureClip::from_bytes(data);
    for version in [1, CLIP_VERSION] {
        if let Ok(clip) = FeatureClip::from_bytes(&encode_container(CLIP_KIND, version, data)) {
            // Whatever decodes must be usable: re-encoding and decoding gives it back.
            let again = FeatureClip::from_bytes(&clip.to_bytes().expect("encode")).expect("decode");
            assert_eq!(again, clip);
        }
    }
});
