//! Any bytes given to the XYZ/CSV reader give a cloud or an error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = blockscan::cloud::read_xyz_bytes(std::path::Path::new("fuzz.xyz"), data, None);
});
