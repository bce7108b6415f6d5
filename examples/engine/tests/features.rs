//! What an engine sees with a format's feature off: the error names the feature to turn on.

use shadow_volume::mesh::{MeshError, load_path};

#[test]
fn a_format_without_its_feature_names_the_feature() {
    for (file, feature, enabled) in [
        ("scene.gltf", "gltf", cfg!(feature = "gltf")),
        ("scene.glb", "gltf", cfg!(feature = "gltf")),
        ("bunny.obj", "obj", cfg!(feature = "obj")),
    ] {
        let error = load_path(file).unwrap_err();
        if enabled {
            // The file does not exist: the reader ran and could not open it.
            assert!(matches!(error.kind(), MeshError::Io { .. }), "{file}: {error}");
        } else {
            assert!(matches!(error.kind(), MeshError::FeatureDisabled { .. }), "{file}: {error}");
            assert!(error.to_string().contains(&format!("`{feature}` feature")), "{file}: {error}");
        }
    }
}
