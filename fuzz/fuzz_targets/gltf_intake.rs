//! libFuzzer entry point; the checks live in `shadow_volume_fuzz::gltf_intake`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| shadow_volume_fuzz::gltf_intake(data));
