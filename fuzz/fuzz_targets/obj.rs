#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = shapecorr::io::parse_obj(std::path::Path::new("fuzz.obj"), data);
});
