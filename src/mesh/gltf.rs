//! glTF 2.0 / GLB intake: every mesh primitive of the default scene, with node transforms.
