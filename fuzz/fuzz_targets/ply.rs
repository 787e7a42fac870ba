#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = shapecorr::io::parse_ply(std::path::Path::new("fuzz.ply"), data);
});
