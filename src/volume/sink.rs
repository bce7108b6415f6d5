//! Where a volume's indices are written: a growable `Vec<u32>`, or a caller's fixed slice such
//! as a mapped GPU buffer ([`SliceSink`]), in the manner of lyon's `GeometryBuilder`. The build
//! sizes the whole volume first and asks the sink for room once, so a sink that is too small
//! gets nothing written and the build a typed error.

/// A destination for volume indices. The build calls [`reserve`](Self::reserve) once with the
/// volume's total, then only appends within that room.
pub trait IndexSink {
    /// Indices written so far.
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Makes room for `additional` more indices; false when the sink cannot hold them.
    fn reserve(&mut self, additional: usize) -> bool;
    /// Appends `indices`, within reserved room.
    fn extend_from_slice(&mut self, indices: &[u32]);
    /// Appends `n` slots, within reserved room, and returns them to be filled.
    fn grow(&mut self, n: usize) -> &mut [u32];
    /// Every index written so far.
    fn written(&self) -> &[u32];
    /// Forgets the indices written after the first `len`.
    fn truncate(&mut self, len: usize);
}

impl IndexSink for Vec<u32> {
    fn len(&self) -> usize {
        Vec::len(self)
    }
    fn reserve(&mut self, additional: usize) -> bool {
        Vec::reserve(self, additional);
        true
    }
    fn extend_from_slice(&mut self, indices: &[u32]) {
        Vec::extend_from_slice(self, indices);
    }
    fn grow(&mut self, n: usize) -> &mut [u32] {
        let start = Vec::len(self);
        self.resize(start + n, 0);
        &mut self[start..]
    }
    fn written(&self) -> &[u32] {
        self
    }
    fn truncate(&mut self, len: usize) {
        Vec::truncate(self, len);
    }
}

/// Writes into a caller's slice, such as a mapped GPU index buffer, from its start.
///
/// ```
/// use shadow_volume::volume::{IndexSink, SliceSink};
/// use shadow_volume::{Light, ShadowCaster, VolumeOptions, VolumeScratch, glam::Vec3, mesh::shapes};
///
/// let caster = ShadowCaster::new(&shapes::unit_cube());
/// let light = Light::point(Vec3::new(0.3, 4.0, 0.2))?;
/// let mut mapped = vec![0u32; 1024]; // stands for a mapped GPU buffer
/// let mut sink = SliceSink::new(&mut mapped);
/// let mut extra = Vec::new(); // the light's extra far vertices, uploaded after the 2N
/// let (stats, ranges) =
///     caster.build_indices_into(&light, &VolumeOptions::zfail(), &mut VolumeScratch::new(), &mut sink, &mut extra)?;
/// assert_eq!(sink.len(), ranges.total_indices());
/// assert!(extra.is_empty()); // a light this far from the cube sees no far edge wider than 120°
/// assert!(stats.silhouette_edges > 0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug)]
pub struct SliceSink<'a> {
    slice: &'a mut [u32],
    len: usize,
}

impl<'a> SliceSink<'a> {
    pub fn new(slice: &'a mut [u32]) -> SliceSink<'a> {
        SliceSink { slice, len: 0 }
    }
    /// The most indices it can hold.
    pub fn capacity(&self) -> usize {
        self.slice.len()
    }
}

impl IndexSink for SliceSink<'_> {
    fn len(&self) -> usize {
        self.len
    }
    fn reserve(&mut self, additional: usize) -> bool {
        self.len.checked_add(additional).is_some_and(|end| end <= self.slice.len())
    }
    fn extend_from_slice(&mut self, indices: &[u32]) {
        self.grow(indices.len()).copy_from_slice(indices);
    }
    fn grow(&mut self, n: usize) -> &mut [u32] {
        let start = self.len;
        self.len += n;
        &mut self.slice[start..self.len]
    }
    fn written(&self) -> &[u32] {
        &self.slice[..self.len]
    }
    fn truncate(&mut self, len: usize) {
        self.len = self.len.min(len);
    }
}
