//! Any bytes given to the `.stfx` decoder give a feature set or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use stf_core::extract::FeatureSet;
use stf_core::format::encode_container;

fuzz_target!(|data: &[u8]| {
    let _ = FeatureSet::from_bytes(data);
    let _ = FeatureSet::from_bytes(&encode_container(*b"FEAT", 1, data));
});
