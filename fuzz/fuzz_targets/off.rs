#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = shapecorr::io::parse_off(std::path::Path::new("fuzz.off"), data);
});
