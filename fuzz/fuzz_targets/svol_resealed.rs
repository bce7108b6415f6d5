//! libFuzzer entry point; the checks live in `shadow_volume_fuzz::svol_resealed`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| shadow_volume_fuzz::svol_resealed(data));
