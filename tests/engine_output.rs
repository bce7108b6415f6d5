//! Output forms for engines: 16-bit indices where a volume fits, the GPU layout's vertices
//! written into a caller's buffer, and indices written through a sink (a mapped buffer).

use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::caster::VolumeBuildError;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::shapes;
use shadow_volume::volume::{Caps, IndexSink, SliceSink, VolumeBuffers, VolumeIndexBuffer, VolumeRanges};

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
    assert_eq!(out, caster.to_extrusion_vertices().vertices());
    // Rewriting reuses the storage.
    let storage = out.as_ptr();
    caster.write_extrusion_vertices(&mut out);
    assert_eq!(out.as_ptr(), storage);
}

/// A slice sink (a mapped GPU buffer, say) takes exactly what `build_indices` gives, for z-pass
/// and z-fail, point and directional lights.
#[test]
fn a_slice_sink_gets_the_indices_build_indices_gives() {
    let caster = ShadowCaster::new(&shapes::torus(1.0, 0.4, 24, 12));
    let lights =
        [Light::point(Vec3::new(0.5, 3.0, 0.2)).unwrap(), Light::directional(Vec3::new(0.3, -1.0, 0.1)).unwrap()];
    let (mut scratch, mut gpu) = (VolumeScratch::new(), VolumeIndexBuffer::new());
    for light in &lights {
        for caps in [Caps::ZPass, Caps::ZFail] {
            let options = VolumeOptions { caps, ..VolumeOptions::default() };
            let stats = caster.build_indices(light, &options, &mut scratch, &mut gpu).unwrap();
            let mut mapped = vec![u32::MAX; gpu.indices().len() + 5];
            let mut sink = SliceSink::new(&mut mapped);
            let mut extra = Vec::new();
            let (into_stats, ranges) =
                caster.build_indices_into(light, &options, &mut scratch, &mut sink, &mut extra).unwrap();
            assert_eq!((into_stats, ranges), (stats, gpu.ranges()), "{light:?} {caps:?}");
            assert_eq!(extra, gpu.extra_vertices(), "{light:?} {caps:?}");
            assert_eq!(sink.written(), gpu.indices(), "{light:?} {caps:?}");
            assert_eq!(&mapped[gpu.indices().len()..], &[u32::MAX; 5], "nothing past the volume");
        }
    }
}

/// A sink without room gets nothing, and the build says how many indices it needed.
#[test]
fn a_sink_too_small_is_left_untouched_with_a_typed_error() {
    let caster = ShadowCaster::new(&shapes::icosphere(Vec3::ZERO, 1.0, 2));
    let light = Light::point(Vec3::new(2.0, 4.0, 1.0)).unwrap();
    let options = VolumeOptions::zfail();
    let (mut scratch, mut gpu) = (VolumeScratch::new(), VolumeIndexBuffer::new());
    caster.build_indices(&light, &options, &mut scratch, &mut gpu).unwrap();
    let needed = gpu.indices().len();
    let mut mapped = vec![7u32; needed - 1];
    let mut sink = SliceSink::new(&mut mapped);
    let error = caster.build_indices_into(&light, &options, &mut scratch, &mut sink, &mut Vec::new()).unwrap_err();
    assert_eq!(error, VolumeBuildError::IndexSinkFull { needed });
    assert!(sink.is_empty());
    assert!(mapped.iter().all(|&i| i == 7), "nothing written");
}

/// Several casters' volumes go one after another into one sink, each with its own ranges.
#[test]
fn casters_pack_one_after_another_into_one_sink() {
    let casters =
        [shapes::unit_cube(), shapes::icosphere(Vec3::new(3.0, 0.0, 0.0), 1.0, 2)].map(|m| ShadowCaster::new(&m));
    let light = Light::point(Vec3::new(1.0, 5.0, 0.5)).unwrap();
    let options = VolumeOptions::zfail();
    let (mut scratch, mut gpu) = (VolumeScratch::new(), VolumeIndexBuffer::new());
    let mut packed: Vec<u32> = Vec::new();
    let mut starts = Vec::new();
    for caster in &casters {
        starts.push(packed.len());
        let (_, ranges) =
            caster.build_indices_into(&light, &options, &mut scratch, &mut packed, &mut Vec::new()).unwrap();
        assert_eq!(ranges.total_indices(), packed.len() - starts.last().unwrap());
    }
    for (caster, start) in casters.iter().zip(&starts) {
        caster.build_indices(&light, &options, &mut scratch, &mut gpu).unwrap();
        assert_eq!(&packed[*start..*start + gpu.indices().len()], gpu.indices());
    }
}
