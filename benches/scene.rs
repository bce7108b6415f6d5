//! A scene's frame: 120 instances of the fixtures (bunny, elephant) and a cube and sphere on a
//! ground, four lights (point with a range, point without, spot with a range, directional),
//! and a 16-frame camera path that passes through volumes. Per saving set (none, each alone,
//! all): volume-pass fragments (those that ran the depth test, as a GPU pays for them) and
//! frame time (plan + build + volume pass), side by side; then per view, none against all.
//!
//! With `SHADOW_VOLUME_SCANS` set (`scripts/fetch-scans`), the same 120 instances and path with
//! the CGAL scans as casters, none against all; and (feature `gltf`) the views of a glTF scene
//! from each of its six cameras, loaded as `verify SCENE.glb` loads it, none against all. Only
//! the fixtures' scene is timed; the scans' 5.4M placed triangles take about a minute per view
//! (truth and both renders, on a loaded 2-core machine) and about 2 GB while one view is held.
//!
//! Before timing, every frame of every saving set is checked: masks identical to `--savings none`
//! inside each light's reach, and the gross mismatches against truth printed. `cold` builds
//! every volume each frame (a fresh plan, as when lights move); `warm` reuses them.

use std::borrow::BorrowMut;
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use shadow_volume::glam::{Affine3A, Quat, Vec3};
use shadow_volume::mesh::{Mesh, load_path, shapes, weld};
use shadow_volume::scene::verify::SceneCheck;
use shadow_volume::scene::{FramePlan, Savings, Scene, SceneLight};
use shadow_volume::verify::compare::{ProjectionKind, View};
use shadow_volume::verify::run::ground_quad;
use shadow_volume::{ShadowCaster, VolumeOptions};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 200;

#[path = "common/scans.rs"]
mod scans;

#[cfg(feature = "gltf")]
#[path = "common/glb.rs"]
mod glb;

/// `mesh` at unit size, resting on y = 0 and centred on the y axis.
fn on_ground(mesh: &Mesh) -> Mesh {
    let b = mesh.bounds();
    let scale = 1.0 / b.size().max_element();
    let to_ground = shadow_volume::glam::Mat4::from_scale(Vec3::splat(scale))
        * shadow_volume::glam::Mat4::from_translation(-Vec3::new(b.center().x, b.min.y, b.center().z));
    mesh.transformed(to_ground).expect("finite")
}

fn fixture(name: &str) -> Mesh {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name);
    let mesh = load_path(&path).expect("fixture loads");
    on_ground(&weld::weld(&mesh, weld::Weld::Exact).expect("fixture welds").mesh)
}

/// The bunny, the elephant, a box and a sphere.
fn fixture_casters() -> Vec<Mesh> {
    vec![
        fixture("bunny.obj"),
        fixture("elephant.off"),
        shapes::cuboid(Vec3::new(-0.4, 0.0, -0.4), Vec3::new(0.4, 0.8, 0.4)),
        shapes::icosphere(Vec3::new(0.0, 0.5, 0.0), 0.5, 3),
    ]
}

/// The scans named in `SHADOW_VOLUME_SCANS` (`scripts/fetch-scans`), at unit size on the
/// ground; `None` without any.
fn scan_casters() -> Option<Vec<Mesh>> {
    let fixtures = ["bunny.obj", "elephant.off"];
    let scans: Vec<Mesh> = scans::real_scans()
        .into_iter()
        .filter(|scan| !fixtures.contains(&scan.name.as_str()))
        .map(|scan| {
            println!("scan {}: {} triangles", scan.name, scan.mesh.triangles().len());
            on_ground(&scan.mesh)
        })
        .collect();
    (!scans.is_empty()).then_some(scans)
}

/// 120 instances of `meshes` in turn on a 12 × 10 grid (spun, some scaled non-uniformly, some
/// mirrored), the four lights, and the ground, which is returned.
fn grid_scene(meshes: Vec<Mesh>) -> (Scene, Mesh) {
    let mut scene = Scene::with_options(VolumeOptions::default());
    let casters: Vec<_> = meshes.iter().map(|mesh| scene.add_caster(ShadowCaster::new(mesh))).collect();
    for k in 0..120usize {
        let at = Vec3::new((k % 12) as f32 * 2.2 - 12.0, 0.0, (k / 12) as f32 * 2.2 - 10.0);
        let spin = Affine3A::from_quat(Quat::from_rotation_y(0.7 * k as f32));
        let shape = match k % 4 {
            0 => Affine3A::from_scale(Vec3::new(1.3, 1.0, 0.9)),
            1 => Affine3A::from_scale(Vec3::new(-1.0, 1.2, 1.0)),
            _ => Affine3A::IDENTITY,
        };
        scene
            .add_instance(casters[k % casters.len()], Affine3A::from_translation(at) * spin * shape)
            .expect("valid transform");
    }
    scene.add_light(SceneLight::point(Vec3::new(-3.0, 3.5, -2.0)).unwrap().with_range(7.0).unwrap());
    scene.add_light(SceneLight::point(Vec3::new(6.0, 9.0, 4.0)).unwrap());
    let spot = SceneLight::spot(Vec3::new(4.0, 8.0, -4.0), Vec3::new(-0.2, -1.0, 0.1), 0.5).unwrap();
    scene.add_light(spot.with_range(16.0).unwrap());
    scene.add_light(SceneLight::directional(Vec3::new(0.4, -1.0, 0.3)).unwrap());
    let ground = ground_quad(Vec3::ZERO, 60.0, -0.01).unwrap();
    // The ground and the instances receive every shadow: volumes are clamped to them.
    scene.set_receiver_bounds(Some(ground.bounds())).unwrap();
    (scene, ground)
}

/// From high above the scene down among the instances, through their shadows.
fn path() -> Vec<View> {
    (0..16)
        .map(|i| {
            let t = i as f32 / 15.0;
            let eye = Vec3::new(-14.0 + 16.0 * t, 9.0 - 8.4 * t, 12.0 - 15.0 * t);
            let target = Vec3::new(-1.0 + 2.0 * t, 0.0, -2.0 - 2.0 * t);
            View::look_at(eye, target, Vec3::Y, 1.1, 0.05, 500.0, ProjectionKind::ReverseZ, WIDTH, HEIGHT)
        })
        .collect()
}

const SETS: [(&str, Savings); 6] = [
    ("none", Savings::NONE),
    ("cull", Savings { cull: true, ..Savings::NONE }),
    ("choose-method", Savings { choose_method: true, ..Savings::NONE }),
    ("scissor", Savings { scissor: true, ..Savings::NONE }),
    ("compact-caps", Savings { compact_caps: true, ..Savings::NONE }),
    ("all", Savings::ALL),
];

/// What one saving set drew over the path, and how its masks compare.
#[derive(Default)]
struct SetTotals {
    fragments: u64,
    culled: usize,
    zpass: usize,
    drawn: usize,
    caps: usize,
    differ: usize,
    gross: usize,
}

/// Renders every view with `none` and with each of `sets`, checks each mask against `none`
/// inside each light's reach (identical, or the bench stops) and counts gross pixels against
/// truth; prints one row per set, then per view none against all, light by light. The checks
/// are taken one view at a time, so a large scene holds one view's truth at once.
fn fill<C: BorrowMut<SceneCheck>>(
    title: &str,
    scene: &Scene,
    checks: impl IntoIterator<Item = C>,
    sets: &[(&str, Savings)],
) {
    let mut totals: Vec<SetTotals> = sets.iter().map(|_| SetTotals::default()).collect();
    // Per view and light: volume fragments with none and with all savings.
    let mut per_view: Vec<(Vec<u64>, Vec<u64>)> = Vec::new();
    for mut check in checks {
        let check = check.borrow_mut();
        let none = check.render(scene, Savings::NONE, &mut FramePlan::new()).unwrap();
        let mut with_all = Vec::new();
        for (&(_, savings), total) in sets.iter().zip(&mut totals) {
            let render = check.render(scene, savings, &mut FramePlan::new()).unwrap();
            total.fragments += render.volume_fragments();
            if savings == Savings::ALL {
                with_all = render.lights.iter().map(|l| l.volume_fragments).collect();
            }
            for (light, (a, b)) in render.lights.iter().zip(&none.lights).enumerate() {
                total.culled += a.counts.culled();
                total.zpass += a.counts.zpass;
                total.drawn += a.counts.drawn;
                total.caps += a.counts.cap_triangles;
                total.differ += check.differences_in_reach(light, &a.mask, &b.mask);
                total.gross += check.figures(light, &a.mask).unwrap().gross_upper_bound;
            }
        }
        per_view.push((none.lights.iter().map(|l| l.volume_fragments).collect(), with_all));
    }
    println!("{title}");
    println!("savings     fragments  ratio  culled  zpass-share  cap-tris  differ  gross");
    let baseline: u64 = per_view.iter().map(|(none, _)| none.iter().sum::<u64>()).sum();
    for (&(name, _), t) in sets.iter().zip(&totals) {
        let share = t.zpass as f64 / t.drawn.max(1) as f64;
        let ratio = baseline as f64 / t.fragments.max(1) as f64;
        println!(
            "{name:<8} {:>10}  {ratio:>5.2}  {:>6}  {share:>11.2}  {:>8}  {:>6}  {:>5}",
            t.fragments, t.culled, t.caps, t.differ, t.gross
        );
        assert_eq!(t.differ, 0, "{title}, {name}: masks differ from the baseline inside the lights' reach");
    }
    // The fill target is per view: every view ≥ 3× fewer volume fragments with all savings.
    println!("view  none-fragments  all-fragments  none/all  per light none/all");
    for (view, (none, all)) in per_view.iter().enumerate() {
        let per_light: Vec<String> = none.iter().zip(all).map(|(n, a)| format!("{n}/{a}")).collect();
        let (none, all) = (none.iter().sum::<u64>(), all.iter().sum::<u64>());
        println!(
            "{view:>4}  {none:>14}  {all:>13}  {:>8.2}  {}",
            none as f64 / all.max(1) as f64,
            per_light.join("  ")
        );
    }
}

fn bench(c: &mut Criterion) {
    let (scene, ground) = grid_scene(fixture_casters());
    let mut checks: Vec<SceneCheck> =
        path().iter().map(|view| SceneCheck::new(&scene, Some(&ground), view).expect("frame checks")).collect();
    fill("fixtures, 120 instances", &scene, checks.iter_mut(), &SETS);
    #[cfg(feature = "gltf")]
    gltf_views::fill_per_camera();
    if let Some(scans) = scan_casters() {
        let (scans_scene, scans_ground) = grid_scene(scans);
        let scan_checks = path()
            .into_iter()
            .map(|view| SceneCheck::new(&scans_scene, Some(&scans_ground), &view).expect("frame checks"));
        fill("CGAL scans (SHADOW_VOLUME_SCANS), 120 instances", &scans_scene, scan_checks, &[SETS[0], SETS[5]]);
    }

    for (mode, cold) in [("cold", true), ("warm", false)] {
        let mut group = c.benchmark_group(format!("scene_path_{mode}"));
        group.sample_size(10);
        for (name, savings) in SETS {
            let mut plan = FramePlan::new();
            // Timed: the plan (builds included) and the volume passes, as the renders measure
            // them; not the mask read-back that only verification needs.
            group.bench_function(name, |b| {
                b.iter_custom(|iterations| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iterations {
                        for check in &mut checks {
                            if cold {
                                plan = FramePlan::new();
                            }
                            let render = check.render(&scene, savings, &mut plan).unwrap();
                            total += black_box(render).frame_time();
                        }
                    }
                    total
                })
            });
        }
        group.finish();
    }
}

/// The GLB views: a glTF scene with several cameras, loaded and set up as `verify SCENE.glb`
/// does (the scene loader, each mesh welded in its own space, every instance a receiver, no
/// ground), measured from each of its cameras in turn.
#[cfg(feature = "gltf")]
mod gltf_views {
    use shadow_volume::glam::camera::rh::proj::directx::orthographic;
    use shadow_volume::glam::{Affine3A, Mat4, Quat, Vec3};
    use shadow_volume::mesh::gltf::{GltfCamera, GltfLight, GltfLightKind, GltfProjection, parse_gltf_scene};
    use shadow_volume::mesh::weld::{Weld, weld};
    use shadow_volume::mesh::{Bounds, Mesh, shapes};
    use shadow_volume::scene::verify::SceneCheck;
    use shadow_volume::scene::{InstanceId, Scene, SceneLight};
    use shadow_volume::verify::compare::{ProjectionKind, View};
    use shadow_volume::verify::run::bounds_radius;
    use shadow_volume::{ShadowCaster, VolumeOptions};

    use super::glb::{MeshNode, Placed, glb, looking_at};
    use super::{HEIGHT, SETS, WIDTH, fill, fixture};

    /// 36 casters (bunny, elephant, box, sphere; spun, stretched, mirrored) on a slab, a ranged
    /// point light, a ranged spot, a sun and a point light without range, and six cameras:
    /// overview, a finite far plane, among the casters, orthographic from above, grazing the
    /// slab, and close above the casters.
    fn file() -> Vec<u8> {
        let meshes = vec![
            fixture("bunny.obj"),
            fixture("elephant.off"),
            shapes::cuboid(Vec3::new(-0.4, 0.0, -0.4), Vec3::new(0.4, 0.8, 0.4)),
            shapes::icosphere(Vec3::new(0.0, 0.5, 0.0), 0.5, 3),
            shapes::cuboid(Vec3::new(-9.0, -0.3, -9.0), Vec3::new(9.0, 0.0, 9.0)),
        ];
        let mut nodes: Vec<MeshNode> = (0..36usize)
            .map(|k| {
                let at = Vec3::new((k % 6) as f32 * 2.2 - 5.5, 0.0, (k / 6) as f32 * 2.2 - 5.5);
                let scale = match k % 3 {
                    0 => Vec3::new(1.3, 1.0, 0.9),
                    1 => Vec3::new(-1.0, 1.2, 1.0),
                    _ => Vec3::ONE,
                };
                let world = Mat4::from_scale_rotation_translation(scale, Quat::from_rotation_y(0.9 * k as f32), at);
                MeshNode { mesh: k % 4, world }
            })
            .collect();
        nodes.push(MeshNode { mesh: 4, world: Mat4::IDENTITY });
        let light = |json: &str, at: Vec3, towards: Vec3| Placed {
            json: json.to_string(),
            world: looking_at(
                at,
                at + towards,
                if towards.x.abs() + towards.z.abs() > 0.0 { Vec3::Y } else { Vec3::Z },
            ),
        };
        let lights = [
            light(r#"{"type":"point","range":7.0}"#, Vec3::new(-2.0, 3.5, -1.0), Vec3::NEG_Z),
            light(
                r#"{"type":"spot","range":16.0,"spot":{"innerConeAngle":0.3,"outerConeAngle":0.5}}"#,
                Vec3::new(3.0, 8.0, -3.0),
                Vec3::new(-0.2, -1.0, 0.1),
            ),
            light(r#"{"type":"directional"}"#, Vec3::ZERO, Vec3::new(0.4, -1.0, 0.3)),
            light(r#"{"type":"point"}"#, Vec3::new(5.0, 9.0, 3.0), Vec3::NEG_Z),
        ];
        let perspective = |zfar: Option<f32>| match zfar {
            Some(zfar) => {
                format!(r#"{{"type":"perspective","perspective":{{"yfov":0.9,"znear":0.05,"zfar":{zfar:?}}}}}"#)
            }
            None => r#"{"type":"perspective","perspective":{"yfov":0.9,"znear":0.05}}"#.to_string(),
        };
        let camera =
            |json: String, eye: Vec3, target: Vec3, up: Vec3| Placed { json, world: looking_at(eye, target, up) };
        let cameras = [
            camera(perspective(None), Vec3::new(-10.0, 10.0, 10.0), Vec3::ZERO, Vec3::Y),
            camera(perspective(Some(80.0)), Vec3::new(6.0, 4.0, 8.0), Vec3::new(0.0, 0.5, 0.0), Vec3::Y),
            camera(perspective(None), Vec3::new(0.0, 0.6, 0.0), Vec3::new(2.0, 0.3, -2.0), Vec3::Y),
            camera(
                r#"{"type":"orthographic","orthographic":{"xmag":8.0,"ymag":5.0,"znear":0.0,"zfar":40.0}}"#.to_string(),
                Vec3::new(0.0, 20.0, 0.0),
                Vec3::ZERO,
                Vec3::NEG_Z,
            ),
            camera(perspective(None), Vec3::new(-9.0, 1.2, 0.5), Vec3::new(9.0, 0.2, 0.0), Vec3::Y),
            camera(perspective(None), Vec3::new(2.4, 2.2, 2.6), Vec3::new(-1.0, 0.0, -1.5), Vec3::Y),
        ];
        glb(&meshes, &nodes, &lights, &cameras)
    }

    /// A `KHR_lights_punctual` light as the scene stage takes it: a spot keeps its outer cone.
    fn scene_light(light: &GltfLight) -> SceneLight {
        let placed = match light.kind {
            GltfLightKind::Directional => return SceneLight::directional(light.direction).unwrap(),
            GltfLightKind::Point => SceneLight::point(light.position).unwrap(),
            GltfLightKind::Spot { outer_cone_angle, .. } => {
                SceneLight::spot(light.position, light.direction, outer_cone_angle).unwrap()
            }
        };
        match light.range {
            Some(range) => placed.with_range(range).unwrap(),
            None => placed,
        }
    }

    /// The view of a file camera as `verify` takes it without `--camera`: a perspective one
    /// infinite (reverse-Z) without `zfar`, depth-clamped at it with one; an orthographic one
    /// as glTF defines it, with depth clamp.
    fn camera_view(camera: &GltfCamera, radius: f32) -> View {
        let target = camera.eye + camera.forward;
        match camera.projection {
            GltfProjection::Perspective { yfov, znear, zfar, .. } => {
                let kind = if zfar.is_some() { ProjectionKind::DepthClamp } else { ProjectionKind::ReverseZ };
                let far = zfar.unwrap_or(radius * 1000.0);
                View::look_at(camera.eye, target, camera.up, yfov, znear, far, kind, WIDTH, HEIGHT)
            }
            GltfProjection::Orthographic { xmag, ymag, znear, zfar } => {
                let projection = orthographic(-xmag, xmag, -ymag, ymag, znear, zfar);
                let kind = ProjectionKind::DepthClamp;
                View { projection, ..View::look_at(camera.eye, target, camera.up, 1.0, 1.0, 2.0, kind, WIDTH, HEIGHT) }
            }
        }
    }

    pub fn fill_per_camera() {
        let gltf = parse_gltf_scene(&file(), None, "views.glb").expect("the generated GLB loads");
        let mut scene = Scene::with_options(VolumeOptions::default());
        let casters: Vec<_> = gltf
            .meshes
            .iter()
            .map(|m| scene.add_caster(ShadowCaster::new(&weld(&m.mesh, Weld::Tolerance(f32::EPSILON)).unwrap().mesh)))
            .collect();
        for instance in &gltf.instances {
            scene.add_instance(casters[instance.mesh], Affine3A::from_mat4(instance.world)).unwrap();
        }
        for light in &gltf.lights {
            scene.add_light(scene_light(light));
        }
        let bounds = (0..scene.instance_count())
            .filter_map(|i| scene.instance_bounds(InstanceId(i as u32)))
            .reduce(|a, b| Bounds { min: a.min.min(b.min), max: a.max.max(b.max) })
            .unwrap();
        // Without a ground every instance receives: the volumes are clamped to their bounds.
        scene.set_receiver_bounds(Some(bounds)).unwrap();
        let radius = bounds_radius(&bounds) as f32;
        let checks = gltf
            .cameras
            .iter()
            .map(|camera| SceneCheck::new(&scene, None::<&Mesh>, &camera_view(camera, radius)).expect("camera checks"));
        let title = format!(
            "GLB views: {} instances, {} lights, one view per camera ({})",
            scene.instance_count(),
            gltf.lights.len(),
            gltf.cameras.len()
        );
        fill(&title, &scene, checks, &[SETS[0], SETS[5]]);
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
