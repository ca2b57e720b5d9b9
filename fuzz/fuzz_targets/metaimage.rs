#![no_main]
//! Fuzz target `metaimage`: see `isoaccel_fuzz::run_target`.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = isoaccel_fuzz::run_target("metaimage", data);
});
