#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let p = std::path::Path::new("fuzz.txt");
    let _ = shapecorr::eval::parse_vts(p, data, 1000);
    let _ = shapecorr::eval::parse_map(p, data, Some(16), 1000);
    let _ = shapecorr::eval::parse_map(p, data, None, 1000);
});
