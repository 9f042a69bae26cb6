//! Any bytes given to the PLY reader give a cloud or an error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = blockscan::cloud::read_ply_bytes(std::path::Path::new("fuzz.ply"), data, None);
});
