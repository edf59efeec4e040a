//! Any bytes given to the Mantaflow `.bobj.gz` reader give a mesh every later stage
//! accepts, or an error; never a panic, a hang or an allocation the input cannot justify.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "read_mesh_common.rs"]
mod common;

fuzz_target!(|data: &[u8]| common::check(data, "fuzz.bobj.gz"));
