//! Loading a mesh file by its extension.
//!
//! [`load_path`] picks the reader from the extension (case-insensitive): `.obj` (feature `obj`),
//! `.gltf` / `.glb` (feature `gltf`) and `.off` (always). Every reader takes the whole file into
//! memory through [`read_file`], which refuses files over [`MAX_FILE_BYTES`]; glTF external
//! buffers are read with [`read_file_prefix`], up to their declared length.

use std::io::Read;
use std::path::Path;

use super::{Mesh, MeshError};

/// The largest mesh file [`read_file`] accepts: 2 GiB (tens of millions of triangles).
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// A mesh file format this crate knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Wavefront OBJ (feature `obj`).
    Obj,
    /// glTF 2.0 JSON with external or embedded buffers (feature `gltf`).
    Gltf,
    /// Binary glTF 2.0 (feature `gltf`).
    Glb,
    /// ASCII Object File Format.
    Off,
}

impl Format {
    /// The format named by the path's extension, ignoring case; `None` for anything else.
    ///
    /// ```
    /// use shadow_volume::mesh::load::Format;
    /// assert_eq!(Format::from_path("models/Bunny.OBJ".as_ref()), Some(Format::Obj));
    /// assert_eq!(Format::from_path("scene.stl".as_ref()), None);
    /// ```
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "obj" => Some(Format::Obj),
            "gltf" => Some(Format::Gltf),
            "glb" => Some(Format::Glb),
            "off" => Some(Format::Off),
            _ => None,
        }
    }

    /// The crate feature that reading this format needs; `None` for OFF, which is always read.
    pub fn feature(self) -> Option<&'static str> {
        match self {
            Format::Obj => Some("obj"),
            Format::Gltf | Format::Glb => Some("gltf"),
            Format::Off => None,
        }
    }

    /// Whether this build has the crate feature the format needs.
    pub fn is_enabled(self) -> bool {
        match self {
            Format::Obj => cfg!(feature = "obj"),
            Format::Gltf | Format::Glb => cfg!(feature = "gltf"),
            Format::Off => true,
        }
    }
}

/// Loads a mesh, choosing the reader from the file extension.
///
/// Fails with [`MeshError::UnsupportedFormat`] for an unknown extension,
/// [`MeshError::FeatureDisabled`] (naming the feature) for a known one whose crate feature is
/// off, [`MeshError::Io`] if the file cannot be read, and otherwise with whatever the
/// reader reports (see [`super::off`], `obj` and `gltf`).
///
/// ```
/// use shadow_volume::mesh::{load_path, MeshError};
/// let err = load_path("mesh.stl").unwrap_err();
/// assert!(matches!(err.kind(), MeshError::UnsupportedFormat { .. }));
/// ```
pub fn load_path(path: impl AsRef<Path>) -> Result<Mesh, MeshError> {
    let path = path.as_ref();
    let unsupported = || MeshError::UnsupportedFormat { path: path.to_path_buf() };
    let format = Format::from_path(path).ok_or_else(unsupported)?;
    if !format.is_enabled() {
        let feature = format.feature().unwrap_or_default();
        return Err(MeshError::FeatureDisabled { path: path.to_path_buf(), format, feature });
    }
    match format {
        Format::Off => super::off::load_off(path),
        #[cfg(feature = "obj")]
        Format::Obj => super::obj::load_obj(path),
        #[cfg(feature = "gltf")]
        Format::Gltf | Format::Glb => super::gltf::load_gltf(path),
        #[allow(unreachable_patterns)]
        _ => Err(unsupported()),
    }
}

/// Reads a whole file, refusing anything larger than [`MAX_FILE_BYTES`] (checked before and
/// while reading, so a file that grows meanwhile is caught too).
pub fn read_file(path: &Path) -> Result<Vec<u8>, MeshError> {
    let too_large = || MeshError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!("the file is larger than the {MAX_FILE_BYTES}-byte limit for mesh files"),
        ),
    };
    let len = std::fs::metadata(path).map_err(|source| MeshError::Io { path: path.to_path_buf(), source })?.len();
    if len > MAX_FILE_BYTES {
        return Err(too_large());
    }
    let bytes = read_file_prefix(path, MAX_FILE_BYTES + 1)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(too_large());
    }
    Ok(bytes)
}

/// Reads at most the first `limit` bytes of a file (all of it if shorter). Nothing larger is
/// ever allocated, whatever the file claims to be or grows to, so a device such as
/// `/dev/zero` reads `limit` bytes too.
pub fn read_file_prefix(path: &Path, limit: u64) -> Result<Vec<u8>, MeshError> {
    let io = |source| MeshError::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut bytes = Vec::with_capacity(len.min(limit) as usize);
    file.take(limit).read_to_end(&mut bytes).map_err(io)?;
    Ok(bytes)
}
