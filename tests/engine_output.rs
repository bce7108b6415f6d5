//! Output forms for engines: 16-bit indices where a volume fits, and the GPU layout's vertices
//! written into a caller's buffer.

use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::shapes;
use shadow_volume::volume::{VolumeBuffers, VolumeIndexBuffer, VolumeRanges};

#[test]
fn volumes_that_fit_give_the_same_indices_as_u16() {
    let caster = ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 1.0, 3));
    let light = Light::point(Vec3::new(2.0, 4.0, 1.0)).unwrap();
    let (mut scratch, mut volume, mut gpu) = (VolumeScratch::new(), VolumeBuffers::new(), VolumeIndexBuffer::new());
    caster.build(&light, &VolumeOptions::default(), &mut scratch, &mut volume).unwrap();
    caster.build_indices(&light, &VolumeOptions::default(), &mut scratch, &mut gpu).unwrap();
    let mut narrow = vec![7u16; 5];
    assert!(volume.write_indices_u16(&mut narrow));
    assert!(!narrow.is_empty());
    assert_eq!(narrow.iter().map(|&i| u32::from(i)).collect::<Vec<_>>(), volume.indices());
    assert!(gpu.write_indices_u16(&mut narrow));
    assert_eq!(narrow.iter().map(|&i| u32::from(i)).collect::<Vec<_>>(), gpu.indices());
}

#[test]
fn volumes_that_do_not_fit_refuse_u16() {
    // One triangle whose last index needs 17 bits.
    let mut vertices = vec![[0.0, 0.0, 0.0, 1.0]; 65_537];
    vertices[65_536] = [1.0, 0.0, 0.0, 1.0];
    vertices[1] = [0.0, 1.0, 0.0, 1.0];
    let ranges = VolumeRanges { side_indices: 3, far_cap_indices: 0, near_cap_indices: 0 };
    let volume = VolumeBuffers::from_parts(vertices, vec![0, 1, 65_536], ranges).unwrap();
    let mut narrow = vec![1u16; 3];
    assert!(!volume.write_indices_u16(&mut narrow));
    assert!(narrow.is_empty(), "nothing half-written");
}

#[test]
fn extrusion_vertices_are_written_into_the_callers_buffer() {
    let mesh = shapes::icosphere(Vec3::ZERO, 1.0, 2);
    let caster = ShadowCaster::new(&mesh);
    let mut out = vec![[9.0; 4]; 3];
    caster.write_extrusion_vertices(&mut out);
    let n = caster.mesh().positions().len();
    assert_eq!(out.len(), 2 * n);
    for (i, p) in caster.mesh().positions().iter().enumerate() {
        assert_eq!(out[i], p.extend(1.0).to_array());
        assert_eq!(out[n + i], p.extend(0.0).to_array());
    }
    assert_eq!(out, caster.extrusion_vertices().vertices());
    // Rewriting reuses the storage.
    let storage = out.as_ptr();
    caster.write_extrusion_vertices(&mut out);
    assert_eq!(out.as_ptr(), storage);
}
