//! Feeds arbitrary bytes to the `.svol` loader: it must return an error or a file whose views
//! are consistent, and never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shadow_volume::bake::svol::SvolFile;

fuzz_target!(|data: &[u8]| {
    if let Ok(file) = SvolFile::from_bytes(data) {
        for entry in file.entries() {
            let vertices = entry.vertices().len();
            assert!(entry.indices().iter().all(|&i| (i as usize) < vertices));
            assert_eq!(entry.ranges().total_indices(), entry.indices().len());
            let _ = entry.to_volume_buffers();
        }
        let _ = file.describe().to_string();
    }
});
