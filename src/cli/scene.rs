//! glTF scenes on the command line: `verify SCENE.gltf|glb` and `bake SCENE.gltf|glb` over
//! [`load_gltf_scene`] and the scene stage ([`Scene`], [`SceneCheck`]).
//!
//! When is a file a scene? A `.gltf` or `.glb` given without `--light` (and, for `bake`,
//! without `--lights`) is a scene when it carries `KHR_lights_punctual` lights, or when a
//! scene-only flag (`--savings`, `--ground`) asks for one. Otherwise the file is one flattened mesh,
//! as before scenes existed, so every earlier command line keeps its meaning.
//!
//! Animated scenes: each skinned or morphed instance gets a deforming caster of its own (welded
//! only between vertices that deform alike); per frame, [`pose_scene`] poses the file, refits
//! those casters, moves rigid instances, lights and the camera whose nodes the pose moves, and
//! `verify` traces the truth again. `bake` refuses an animated caster unless `--time` poses it.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::ValueEnum;
use glam::{Affine3A, Vec3};
use serde_json::{Value, json};
use shadow_volume::bake::atomic::AtomicFile;
use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, Provenance, SvolWriter, WriteOptions, mesh_hash};
use shadow_volume::caster::{DeformingCaster, ShadowCaster, VolumeOptions};
use shadow_volume::mesh::Bounds;
use shadow_volume::mesh::MeshError;
use shadow_volume::mesh::gltf::{
    GltfCamera, GltfLight, GltfLightKind, GltfPose, GltfProjection, GltfScene, SceneBudget, load_gltf_scene_within,
};
use shadow_volume::mesh::weld::{Weld, weld};
use shadow_volume::pose::TargetPath;
use shadow_volume::scene::verify::{SceneCheck, SceneRender};
use shadow_volume::scene::{CasterId, FramePlan, InstanceId, LightId, Savings, Scene, SceneError, SceneLight};
use shadow_volume::topology::MeshDiagnostics;
use shadow_volume::verify::compare::{Figures, ProjectionKind, View};
use shadow_volume::verify::run::{bounds_radius, ground_quad};
use shadow_volume::volume::{Caps, EdgeBalance};
use shadow_volume::{Casting, CastingRule};

use super::animation::{AnimationError, Poses, resolve_animation};
use super::bake::shard::{Shard, Source};
use super::bake::{
    BakeArgs, bake_lights, caps_option, extrusion_for, far_cap_option, max_output_bytes, over_budget, silhouette_option,
};
use super::verify::{
    MethodArg, NEAR_CLIPPED, ProjectionArg, UNCOVERED, VerifyArgs, exceeds_max_gross, figures_json, near_clip_json,
    near_clip_note, near_clipped_figure, near_distance, per_light_path, side_by_side, write_png,
};
use super::{CliError, milliseconds};

/// `--savings all|none|LIST` (alias `--skip`), `LIST` a comma list of `cull`, `choose-method`,
/// `scissor`, `compact-caps` (the old `culling`, `method`, `caps` still accepted).
pub fn parse_savings(text: &str) -> Result<Savings, String> {
    match text {
        "all" => return Ok(Savings::ALL),
        "none" => return Ok(Savings::NONE),
        _ => {}
    }
    let mut savings = Savings::NONE;
    for part in text.split(',') {
        match part.trim() {
            "cull" | "culling" => savings.cull = true,
            "choose-method" | "method" => savings.choose_method = true,
            "scissor" => savings.scissor = true,
            "compact-caps" | "caps" => savings.compact_caps = true,
            other => {
                return Err(format!(
                    "saving {other:?}: expected all, none, or a comma list of cull, choose-method, scissor, compact-caps"
                ));
            }
        }
    }
    Ok(savings)
}

/// `savings` as `--savings` spells it.
fn savings_name(savings: Savings) -> String {
    match savings {
        Savings::ALL => "all".into(),
        Savings::NONE => "none".into(),
        s => [
            (s.cull, "cull"),
            (s.choose_method, "choose-method"),
            (s.scissor, "scissor"),
            (s.compact_caps, "compact-caps"),
        ]
        .iter()
        .filter_map(|&(on, name)| on.then_some(name))
        .collect::<Vec<_>>()
        .join(","),
    }
}

fn savings_json(savings: Savings) -> Value {
    json!({
        "name": savings_name(savings),
        "cull": savings.cull, "choose_method": savings.choose_method, "scissor": savings.scissor,
        "compact_caps": savings.compact_caps,
    })
}

fn is_gltf(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
}

/// The file as a scene, if it is one (see the module docs), within `budget`: `wanted` says a
/// scene-only flag asked for scene mode; `flag` is the option that raises the budget, named in
/// the refusal.
fn scene_file_within(
    path: &Path,
    lights_given: bool,
    wanted: bool,
    budget: SceneBudget,
    flag: Option<&str>,
) -> Result<Option<GltfScene>, CliError> {
    if lights_given || !is_gltf(path) {
        return Ok(None);
    }
    let gltf = match load_gltf_scene_within(path, budget) {
        Ok(gltf) => gltf,
        // Over the scene budget, but no scene: a file without lights (and no scene flag) is one
        // mesh, which the mesh intake bounds on its own.
        Err(MeshError::SceneOverBudget { lights: 0, .. }) if !wanted => return Ok(None),
        Err(e @ MeshError::SceneOverBudget { .. }) => {
            let raise = flag.map(|f| format!("; raise it with {f} N")).unwrap_or_default();
            return Err(CliError(format!("{}{raise}", CliError::from(e))));
        }
        Err(e) => return Err(e.into()),
    };
    Ok((wanted || !gltf.lights.is_empty()).then_some(gltf))
}

/// A glTF scene ready for the scene stage: one caster per glTF mesh, shared by the rigid nodes
/// that place it, one deforming caster per skinned or morphed instance (a skin poses each
/// instance on its own), and the file's lights in file order.
struct LoadedScene {
    gltf: GltfScene,
    scene: Scene,
    /// Of every instance, in world space, as last posed.
    bounds: Bounds,
    /// Per scene caster (in [`CasterId`] order), how it was welded and how it casts.
    casters: Vec<CasterReport>,
    /// Per instance (scene instances are the glTF instances, in order), how it is posed.
    posing: Vec<Posing>,
    /// The lights as last posed (the file's at rest), in file order.
    lights: Vec<GltfLight>,
    /// The rest pose (the nodes' own transforms), against which a frame's nodes are moved.
    rest: GltfPose,
}

/// How an instance follows a pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Posing {
    /// Placed by its node's world transform, which an animation may move
    /// ([`Scene::set_transform`]).
    Rigid,
    /// Skinned or morphed: a deforming caster of its own, placed at the identity, whose
    /// positions the pose sets ([`Scene::set_caster_positions`]).
    Deforming(CasterId),
}

/// One scene caster as the reports describe it.
struct CasterReport {
    /// The glTF mesh's index in the file.
    mesh: usize,
    instances: usize,
    /// The node of a deforming caster (`None`: a rigid caster, shared by its mesh's nodes).
    deforming_node: Option<usize>,
    vertices_before_weld: usize,
    vertices: usize,
    triangles: usize,
    boundary_edges: usize,
    non_manifold_edges: usize,
    inconsistent_edges: usize,
    closed: bool,
    /// The rule its volumes use: `Casting::Auto` casts an open mesh two-sided.
    casting: CastingRule,
}

impl CasterReport {
    fn new(
        mesh: usize,
        instances: usize,
        deforming_node: Option<usize>,
        caster: &ShadowCaster,
        vertices_before_weld: usize,
        collapsed_triangles: usize,
        options: VolumeOptions,
    ) -> CasterReport {
        let d = MeshDiagnostics::compute(caster.mesh(), caster.topology(), vertices_before_weld, collapsed_triangles);
        CasterReport {
            mesh,
            instances,
            deforming_node,
            vertices_before_weld,
            vertices: caster.mesh().positions().len(),
            triangles: caster.mesh().triangles().len(),
            boundary_edges: d.boundary_edges,
            non_manifold_edges: d.non_manifold_edges,
            inconsistent_edges: d.inconsistent_edges,
            closed: caster.is_closed(),
            casting: options.casting.resolve(caster.is_closed()),
        }
    }

    fn json(&self) -> Value {
        let mut value = json!({
            "mesh": self.mesh,
            "instances": self.instances,
            "vertices_before_weld": self.vertices_before_weld,
            "vertices": self.vertices,
            "triangles": self.triangles,
            "closed": self.closed,
            "boundary_edges": self.boundary_edges,
            "non_manifold_edges": self.non_manifold_edges,
            "inconsistent_edges": self.inconsistent_edges,
            "casting": format!("{:?}", self.casting),
        });
        if let Some(node) = self.deforming_node {
            value["deforming"] = json!({ "node": node });
        }
        value
    }

    /// Warns on stderr that an open caster casts two-sided.
    fn warn_if_open(&self, path: &Path, options: VolumeOptions) {
        if self.closed || options.casting != Casting::Auto {
            return;
        }
        let what = match self.deforming_node {
            Some(node) => format!("mesh {} (deforming, node {node})", self.mesh),
            None => format!("mesh {} ({} instances)", self.mesh, self.instances),
        };
        errln!(
            "warning: {}: {what} is not closed ({} boundary, {} non-manifold, {} inconsistent edges); casting two-sided so no shadow is lost",
            path.display(),
            self.boundary_edges,
            self.non_manifold_edges,
            self.inconsistent_edges
        );
    }
}

/// How a scene mesh is welded, in its own space, for `--weld mode`. `exact` there would keep
/// corners apart that every placement rounds together (0 and 6e-17 both land on 5.0 under a
/// translation by 5, so the flattened mesh welds them), so it merges corners within a few f32
/// steps of the mesh's size: `Tolerance(f32::EPSILON)`, relative to its bounding-box diagonal.
/// A deforming mesh is welded the same way, but only between vertices that deform alike.
fn scene_weld(mode: Weld) -> Weld {
    match mode {
        Weld::Exact => Weld::Tolerance(f32::EPSILON),
        other => other,
    }
}

/// Builds the scene stage from `gltf`, welding each mesh with [`scene_weld`], and poses it at
/// rest (the nodes' own transforms; see [`pose_scene`] for a frame of an animation); unless
/// `quiet`, warns on stderr about each open caster that will cast two-sided.
fn load_scene(
    path: &Path,
    gltf: GltfScene,
    mode: Weld,
    options: VolumeOptions,
    quiet: bool,
) -> Result<LoadedScene, CliError> {
    let in_file = |what: String, e: &dyn std::fmt::Display| CliError(format!("{}: {what}: {e}", path.display()));
    if gltf.instances.is_empty() {
        return Err(CliError(format!("{}: the scene places no mesh with triangles", path.display())));
    }
    if gltf.lights.is_empty() {
        return Err(CliError(format!(
            "{}: the scene has no KHR_lights_punctual light; add one, or give --light",
            path.display()
        )));
    }
    let mut scene = Scene::with_options(options);
    let deforming: Vec<bool> = (0..gltf.instances.len()).map(|i| gltf.is_deforming(i)).collect();
    let (mut placements, mut rigid_placements) = (vec![0usize; gltf.meshes.len()], vec![0usize; gltf.meshes.len()]);
    for (instance, &deforms) in gltf.instances.iter().zip(&deforming) {
        placements[instance.mesh] += 1;
        rigid_placements[instance.mesh] += usize::from(!deforms);
    }
    let mut casters = Vec::with_capacity(gltf.meshes.len());
    // The rigid caster of each mesh: every mesh placed rigidly, or not at all, has one (as
    // before deforming casters); a mesh only ever deformed has none.
    let mut rigid_casters = vec![None; gltf.meshes.len()];
    for (slot, mesh) in gltf.meshes.iter().enumerate() {
        if rigid_placements[slot] == 0 && placements[slot] > 0 {
            continue;
        }
        let welded = weld(&mesh.mesh, scene_weld(mode)).map_err(|e| in_file(format!("mesh {}", mesh.index), &e))?;
        let caster = ShadowCaster::new(&welded.mesh);
        let report = CasterReport::new(
            mesh.index,
            rigid_placements[slot],
            None,
            &caster,
            mesh.mesh.positions().len(),
            welded.collapsed_triangles,
            options,
        );
        if !quiet {
            report.warn_if_open(path, options);
        }
        casters.push(report);
        rigid_casters[slot] = Some(scene.add_caster(caster));
    }
    let mut posing = Vec::with_capacity(gltf.instances.len());
    for (i, instance) in gltf.instances.iter().enumerate() {
        let at_node = |e: &dyn std::fmt::Display| in_file(format!("node {}", instance.node), e);
        if deforming[i] {
            let mesh = &gltf.meshes[instance.mesh];
            let keys = gltf.deformation_keys(i).unwrap_or_default();
            let caster = DeformingCaster::new_keyed(&mesh.mesh, scene_weld(mode), &keys).map_err(|e| at_node(&e))?;
            let report = CasterReport::new(
                mesh.index,
                1,
                Some(instance.node),
                caster.caster(),
                mesh.mesh.positions().len(),
                0,
                options,
            );
            if !quiet {
                report.warn_if_open(path, options);
            }
            casters.push(report);
            let id = scene.add_deforming_caster(caster);
            scene.add_instance(id, Affine3A::IDENTITY).map_err(|e| at_node(&e))?;
            posing.push(Posing::Deforming(id));
        } else {
            let caster = rigid_casters[instance.mesh].expect("a rigidly placed mesh has a caster");
            scene.add_instance(caster, Affine3A::from_mat4(instance.world)).map_err(|e| at_node(&e))?;
            posing.push(Posing::Rigid);
        }
    }
    for light in &gltf.lights {
        let scene_light =
            scene_light(light).map_err(|e| in_file(format!("node {} light {}", light.node, light.index), &e))?;
        scene.add_light(scene_light);
    }
    let lights = gltf.lights.clone();
    let mut rest = GltfPose::new();
    gltf.pose(None, 0.0, &mut rest).map_err(|e| CliError(format!("{}: {}", path.display(), CliError::from(e))))?;
    let bounds = instance_bounds(&scene);
    Ok(LoadedScene { gltf, scene, bounds, casters, posing, lights, rest })
}

/// Of every instance of `scene`, in world space.
fn instance_bounds(scene: &Scene) -> Bounds {
    let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for i in 0..scene.instance_count() {
        if let Some(b) = scene.instance_bounds(InstanceId(i as u32)) {
            (min, max) = (min.min(b.min), max.max(b.max));
        }
    }
    Bounds { min, max }
}

/// What posing one frame took: the animation, skinning and morphs (`pose`), and bringing the
/// scene to it (`refit`: the deforming casters' refits and the rigid instances' transforms).
#[derive(Clone, Copy, Debug, Default)]
struct PoseTimings {
    pose: Duration,
    refit: Duration,
}

/// Poses `loaded` at `time` of `animation` (`None`: at rest, the nodes' own transforms):
/// deforming casters take the posed positions, rigid instances and lights on nodes the pose
/// moves from rest their posed world transforms (the others keep the loader's), and the bounds
/// follow. A deforming caster holds the mesh as loaded until it is first posed.
fn pose_scene(
    path: &Path,
    loaded: &mut LoadedScene,
    animation: Option<usize>,
    time: f32,
    pose: &mut GltfPose,
) -> Result<PoseTimings, CliError> {
    let in_file = |what: String, e: &dyn std::fmt::Display| CliError(format!("{}: {what}: {e}", path.display()));
    let start = Instant::now();
    loaded
        .gltf
        .pose(animation, time, pose)
        .map_err(|e| CliError(format!("{}: {}", path.display(), CliError::from(e))))?;
    let posed = start.elapsed();
    let start = Instant::now();
    for (i, posing) in loaded.posing.iter().enumerate() {
        let node = loaded.gltf.instances[i].node;
        match *posing {
            Posing::Deforming(caster) => {
                let positions = pose.positions(i).ok_or_else(|| {
                    in_file(format!("node {node}"), &"the pose has no positions for this deforming mesh")
                })?;
                loaded
                    .scene
                    .set_caster_positions(caster, positions)
                    .map_err(|e| in_file(format!("node {node}"), &e))?;
            }
            Posing::Rigid => {
                let id = InstanceId(i as u32);
                let moved = animation.is_some() && pose.world(i) != loaded.rest.world(i);
                let world = Affine3A::from_mat4(if moved { pose.world(i) } else { loaded.gltf.instances[i].world });
                if loaded.scene.instance(id).is_some_and(|(_, now)| now != world) {
                    loaded.scene.set_transform(id, world).map_err(|e| in_file(format!("node {node}"), &e))?;
                }
            }
        }
    }
    let refit = start.elapsed();
    for (k, light) in loaded.gltf.lights.iter().enumerate() {
        let world = pose.node_world(light.node);
        // Unmoved, the loader's own figures stand, whatever the rounding of a recomputation.
        let posed = if animation.is_some() && world != loaded.rest.node_world(light.node) {
            GltfLight {
                position: world.transform_point3(Vec3::ZERO),
                direction: world.transform_vector3(Vec3::NEG_Z).normalize_or(light.direction),
                ..*light
            }
        } else {
            *light
        };
        if posed != loaded.lights[k] {
            let moved =
                scene_light(&posed).map_err(|e| in_file(format!("node {} light {}", light.node, light.index), &e))?;
            loaded.scene.set_light(LightId(k as u32), moved).map_err(|e| in_file(format!("light {k}"), &e))?;
            loaded.lights[k] = posed;
        }
    }
    loaded.bounds = instance_bounds(&loaded.scene);
    Ok(PoseTimings { pose: posed, refit })
}

/// The file's first camera as `pose` places it (as loaded where the pose leaves its node at
/// rest).
fn posed_camera(loaded: &LoadedScene, pose: &GltfPose) -> Option<GltfCamera> {
    let camera = *loaded.gltf.cameras.first()?;
    let world = pose.node_world(camera.node);
    if world == loaded.rest.node_world(camera.node) {
        return Some(camera);
    }
    let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or(camera.forward);
    let up = world.transform_vector3(Vec3::Y);
    let up = (up - forward * up.dot(forward)).normalize_or(camera.up);
    Some(GltfCamera { eye: world.transform_point3(Vec3::ZERO), forward, up, ..camera })
}

/// A `KHR_lights_punctual` light as a scene light: a spot keeps its outer cone.
fn scene_light(light: &GltfLight) -> Result<SceneLight, SceneError> {
    let placed = match light.kind {
        GltfLightKind::Directional => return SceneLight::directional(light.direction),
        GltfLightKind::Point => SceneLight::point(light.position)?,
        GltfLightKind::Spot { outer_cone_angle, .. } => {
            SceneLight::spot(light.position, light.direction, outer_cone_angle)?
        }
    };
    match light.range {
        Some(range) => placed.with_range(range),
        None => Ok(placed),
    }
}

fn kind_name(light: &GltfLight) -> &'static str {
    match light.kind {
        GltfLightKind::Point => "point",
        GltfLightKind::Spot { .. } => "spot",
        GltfLightKind::Directional => "directional",
    }
}

fn projection_kind(arg: ProjectionArg) -> ProjectionKind {
    match arg {
        ProjectionArg::ReverseZ => ProjectionKind::ReverseZ,
        ProjectionArg::GlInfinite => ProjectionKind::GlInfinite,
        ProjectionArg::DepthClamp => ProjectionKind::DepthClamp,
        ProjectionArg::Finite => ProjectionKind::FiniteUnclamped,
    }
}

/// The view a scene is verified from, and where its near plane came from.
struct SceneView {
    view: View,
    /// `--camera`, `node N`, or `framed`.
    source: String,
    /// Where the field of view (or magnification) and far plane came from: `--camera` (or its
    /// defaults), `node N` (a file camera moved by `--camera` keeps its projection), or `framed`.
    projection_source: String,
    near: f32,
    /// `--camera`, `node N` (the file camera's `znear`), or `framed` (5% of the radius).
    near_source: String,
    /// An orthographic file camera's `(xmag, ymag)`: the view spans `[-xmag, xmag]` ×
    /// `[-ymag, ymag]` in eye space.
    orthographic: Option<(f32, f32)>,
}

/// The view: `--camera`, else the file's first camera, else framed from the bounds. A glTF
/// perspective camera without `zfar` is infinite (reverse-Z unless `--projection`); with one,
/// its far plane is kept with depth clamp (unless `--projection`), so that far caps are not
/// clipped. A glTF orthographic camera (always with `zfar`; `znear` may be 0) keeps its
/// projection as glTF defines it (`xmag`, `ymag` the half-extents, whatever `--size`) with
/// depth clamp, which z-fail needs without an eye (`--projection finite` drops it; the infinite
/// projections do not apply). `--camera` with a file camera moves that camera: its field of view
/// (or magnification), near and far planes stay unless `--camera` sets `fov=` (perspective
/// only) or `near=` (or `--far` the far plane).
/// `file` is the file's first camera (as posed, for an animated scene).
fn scene_view(args: &VerifyArgs, bounds: &Bounds, file: Option<&GltfCamera>) -> Result<SceneView, CliError> {
    let size = args.size;
    let (w, h) = size;
    let radius = bounds_radius(bounds) as f32;
    let Some(camera) = file else {
        let camera = super::Camera::resolve(args.camera.as_ref(), bounds)?;
        let given = args.camera.as_ref();
        let kind = projection_kind(args.projection.unwrap_or(ProjectionArg::ReverseZ));
        let source = if given.is_some() { "--camera" } else { "framed" };
        let near_source = if given.is_some_and(|c| c.near.is_some()) { "--camera" } else { "framed" };
        let view = camera.view(kind, args.far, size);
        let (source, near_source) = (source.to_string(), near_source.to_string());
        return Ok(SceneView {
            view,
            projection_source: source.clone(),
            source,
            near: camera.near,
            near_source,
            orthographic: None,
        });
    };
    let node = format!("node {}", camera.node);
    // Where the camera is: moved by `--camera`, or the file's.
    let (eye, target, up, source) = match args.camera.as_ref() {
        Some(given) => {
            let moved = super::Camera::resolve(Some(given), bounds)?;
            (moved.eye, moved.target, moved.up, "--camera".to_string())
        }
        None => (camera.eye, camera.eye + camera.forward, camera.up, node.clone()),
    };
    let given_near = args.camera.as_ref().and_then(|c| c.near);
    let near_source = if given_near.is_some() { "--camera".to_string() } else { node.clone() };
    match camera.projection {
        GltfProjection::Perspective { yfov, znear, zfar, .. } => {
            let fov = args.camera.as_ref().and_then(|c| c.fov_degrees).map_or(yfov, f32::to_radians);
            let near = given_near.unwrap_or(znear);
            let default_kind = if zfar.is_some() { ProjectionArg::DepthClamp } else { ProjectionArg::ReverseZ };
            let kind = projection_kind(args.projection.unwrap_or(default_kind));
            let far = args.far.or(zfar).unwrap_or(radius * 1000.0);
            let view = View::look_at(eye, target, up, fov, near, far, kind, w, h);
            Ok(SceneView { view, source, projection_source: node, near, near_source, orthographic: None })
        }
        GltfProjection::Orthographic { xmag, ymag, znear, zfar } => {
            let refuse = |why: String| CliError(format!("{}: {node}: {why}", args.mesh.display()));
            if args.camera.as_ref().is_some_and(|c| c.fov_degrees.is_some()) {
                return Err(refuse(format!(
                    "the file camera is orthographic (xmag {xmag}, ymag {ymag}), so --camera fov= does not apply; drop it"
                )));
            }
            let kind = match args.projection.unwrap_or(ProjectionArg::DepthClamp) {
                ProjectionArg::DepthClamp => ProjectionKind::DepthClamp,
                ProjectionArg::Finite => ProjectionKind::FiniteUnclamped,
                infinite => {
                    let name = infinite.to_possible_value().map(|v| v.get_name().to_string()).unwrap_or_default();
                    return Err(refuse(format!(
                        "the file camera is orthographic, with a far plane: --projection {name} is an infinite perspective projection; give depth-clamp (the default) or finite"
                    )));
                }
            };
            let near = given_near.unwrap_or(znear);
            let far = args.far.unwrap_or(zfar);
            let projection = glam::camera::rh::proj::directx::orthographic(-xmag, xmag, -ymag, ymag, near, far);
            // The look-at view (in f64), with the glTF projection in place of the perspective.
            let view = View { projection, ..View::look_at(eye, target, up, 1.0, 1.0, 2.0, kind, w, h) };
            Ok(SceneView { view, source, projection_source: node, near, near_source, orthographic: Some((xmag, ymag)) })
        }
    }
}

/// `verify` on a scene, or `None` when the file is not one. With `--time` or `--frames`, each
/// frame is posed ([`pose_scene`]), traced and drawn in turn.
pub fn verify(args: &VerifyArgs) -> Result<Option<ExitCode>, CliError> {
    let wanted = args.skip.is_some() || args.ground.is_some() || args.reach_out.is_some();
    let budget = SceneBudget::with_max_instanced_triangles(args.max_scene_triangles);
    let Some(gltf) =
        scene_file_within(&args.mesh, !args.light.is_empty(), wanted, budget, Some("--max-scene-triangles"))?
    else {
        if wanted {
            return Err(CliError(
                "--savings (--skip), --ground and --reach-out verify a glTF scene: give a .gltf or .glb file and no --light".into(),
            ));
        }
        return Ok(None);
    };
    let flat_only = [
        (args.method != MethodArg::Auto, "--method (a scene picks z-pass or z-fail per caster; see --savings)"),
        (args.range.is_some(), "--range (a scene's lights carry their own)"),
        (args.finite_extrusion, "--finite-extrusion"),
        (args.no_ground, "--no-ground (a scene has no ground unless --ground Y)"),
        (args.repair.options().is_some(), "--fill-holes and --orient"),
    ];
    if let Some((_, flag)) = flat_only.iter().find(|(given, _)| *given) {
        return Err(CliError(format!("{}: {flag} does not apply to a glTF scene", args.mesh.display())));
    }
    let poses = args.poses();
    let path_text = args.mesh.display().to_string();
    let animation = poses
        .animated()
        .then(|| {
            let names: Vec<Option<&str>> = gltf.animations().iter().map(|a| a.name.as_deref()).collect();
            resolve_animation(&path_text, args.animation.as_ref(), &names, poses.flag(), |given| {
                gltf.find_animation(given)
            })
        })
        .transpose()?;
    if poses.len() > 1 && args.png.is_some() {
        return Err(AnimationError::OnePoseOnly { flag: "--png", path: path_text }.into());
    }
    // Welding, casters, then per frame: posing, the truth per light, the frame, the figures.
    let lights = gltf.lights.len() as u64;
    let frames = poses.len() as u64;
    let progress = super::progress_bar(
        args.quiet,
        1 + frames.saturating_mul(2 + lights),
        "verify {bar:30} {pos}/{len} steps, {elapsed} elapsed: {msg}",
    );
    let bar = progress.as_ref();
    super::progress_step(bar, "welding the meshes");
    let casting = if args.two_sided { Casting::TwoSided } else { Casting::Auto };
    let options = VolumeOptions { casting, ..VolumeOptions::default() };
    let mut loaded = super::outside_bar(bar, || load_scene(&args.mesh, gltf, args.weld, options, args.quiet))?;
    super::progress_inc(bar);
    let in_file = |e: &dyn std::fmt::Display| CliError(format!("{}: {e}", args.mesh.display()));
    let mut pose = GltfPose::new();
    let first = pose_scene(&args.mesh, &mut loaded, animation, poses.time(0).unwrap_or(0.0), &mut pose)?;
    // The framing (and the ground) of the first frame holds for every frame: a camera that
    // moves is the file camera on an animated node.
    let framing = loaded.bounds;
    let radius = bounds_radius(&framing) as f32;
    let ground = args.ground.map(|y| ground_quad(framing.center(), radius * 60.0, y)).transpose()?;
    let skips = args.skip.unwrap_or(Savings::ALL);
    let animation_json = animation.map(|index| {
        let a = &loaded.gltf.animations()[index];
        json!({"index": index, "name": a.name, "duration": a.duration})
    });
    let (width, height) = args.size;
    // Every frame's masks go straight to their files (atomic, committed after the last frame),
    // so `--frames` holds one frame in memory, not all of them.
    let mut stencils = args.stencil_out.as_deref().map(FrameOutput::create).transpose()?;
    let mut reaches = args.reach_out.as_deref().map(FrameOutput::create).transpose()?;
    let mut summary = FramesSummary::default();
    let mut exit = ExitCode::SUCCESS;
    let mut plan = FramePlan::new();
    for k in 0..poses.len() {
        let time = poses.time(k);
        let timings = match k {
            0 => first,
            _ => pose_scene(&args.mesh, &mut loaded, animation, time.unwrap_or(0.0), &mut pose)?,
        };
        let camera = posed_camera(&loaded, &pose);
        let camera = scene_view(args, &framing, camera.as_ref())?;
        let view = camera.view;
        // Every receiver is known here (the meshes and the ground), so volumes can be clamped
        // to them.
        let receivers = ground.as_ref().map_or(loaded.bounds, |g| g.bounds());
        loaded.scene.set_receiver_bounds(Some(receivers)).map_err(|e| in_file(&e))?;
        let at = time.map_or(String::new(), |t| format!(" at t = {t} s"));
        super::progress_step(
            bar,
            format!("depth and ray-traced truth of {} instances, {lights} lights{at}", loaded.scene.instance_count()),
        );
        let check = SceneCheck::new(&loaded.scene, ground.as_ref(), &view).map_err(|e| in_file(&e))?;
        super::progress_inc(bar);
        super::progress_step(bar, format!("planning and drawing the frame{at}"));
        let mut check = check;
        let render = check.render(&loaded.scene, skips, &mut plan).map_err(|e| in_file(&e))?;
        super::progress_inc(bar);
        let mut figures = Vec::with_capacity(render.lights.len());
        let mut closure = Vec::with_capacity(render.lights.len());
        for (light, drawn) in render.lights.iter().enumerate() {
            super::progress_step(bar, format!("figures of light {light}{at}"));
            figures.push(check.figures(light, &drawn.mask).map_err(|e| in_file(&e))?);
            closure.push(VolumeClosure::of(&plan, LightId(light as u32)));
            super::progress_inc(bar);
        }
        let frame = Frame { k, time, timings, render: &render, figures: &figures, closure: &closure };
        // The results first, so that a failed write does not swallow them.
        super::outside_bar(bar, || match (poses, args.json) {
            (Poses::Frames { .. }, true) => {
                for value in frame_json(&loaded, &frame, animation_json.as_ref()) {
                    outln!("{value}");
                }
            }
            (Poses::Frames { .. }, false) => print_frame(&loaded, &frame),
            (_, true) => {
                let mut value = scene_json(&loaded, &check, &camera, args, skips, &render, &figures);
                value["time"] = json!(time);
                value["animation"] = json!(animation_json);
                value["timings_ms"]["pose"] = json!(milliseconds(timings.pose));
                value["timings_ms"]["refit"] = json!(milliseconds(timings.refit));
                for (light, c) in value["lights"].as_array_mut().into_iter().flatten().zip(&closure) {
                    light["volumes"] = c.json();
                }
                outln!("{value}");
            }
            (_, false) => {
                print_scene(&args.mesh, &loaded, &check, &camera, skips, &render, &figures);
                if let (Some(t), Some(a)) = (time, &animation_json) {
                    outln!(
                        "  posed at t = {t} s of animation {} {}: pose {:.2} ms, refit {:.2} ms",
                        a["index"],
                        a["name"],
                        milliseconds(timings.pose),
                        milliseconds(timings.refit)
                    );
                }
            }
        });
        if let Some(out) = &mut stencils {
            for light in &render.lights {
                out.write(light.mask.iter().map(|&m| u8::from(m)))?;
            }
        }
        if let Some(out) = &mut reaches {
            for light in 0..render.lights.len() {
                out.write(check.reach(light).iter().map(|&r| u8::from(r)))?;
            }
        }
        if let Some(path) = &args.png {
            for (index, light) in render.lights.iter().enumerate() {
                let rgb = render_rgb(&check, index, &light.mask, &loaded.scene, width, height);
                write_png(&per_light_path(path, index, render.lights.len()), &rgb, width, height)?;
            }
        }
        for (light, f) in figures.iter().enumerate() {
            let name = || match time {
                Some(t) if poses.len() > 1 => format!("{} frame {k} (t = {t} s) light {light}", args.mesh.display()),
                _ => format!("{} light {light}", args.mesh.display()),
            };
            let failed = args.max_gross.is_some_and(|limit| exceeds_max_gross(f, limit, name));
            if failed {
                exit = ExitCode::from(1);
            }
            summary.add(k, light, f, &closure[light], failed);
        }
    }
    super::progress_done(progress);
    if let Poses::Frames { .. } = poses {
        if args.json {
            outln!("{}", summary.json(poses.len(), loaded.gltf.lights.len(), animation_json.as_ref()));
        } else {
            outln!("{}", summary.line(&args.mesh, poses.len(), loaded.gltf.lights.len(), animation_json.as_ref()));
        }
    }
    for out in [stencils, reaches].into_iter().flatten() {
        out.commit()?;
    }
    Ok(Some(exit))
}

/// A byte-per-pixel output file that frames are appended to as they are checked, replaced
/// atomically when the last one is in (and left untouched on an error or a signal).
struct FrameOutput {
    path: PathBuf,
    file: std::io::BufWriter<AtomicFile>,
}

impl FrameOutput {
    fn create(path: &Path) -> Result<FrameOutput, CliError> {
        let file = AtomicFile::create(path).map_err(|e| FrameOutput::error(path, e))?;
        Ok(FrameOutput { path: path.to_path_buf(), file: std::io::BufWriter::new(file) })
    }

    fn error(path: &Path, e: std::io::Error) -> CliError {
        CliError(format!("cannot write {}: {e}", path.display()))
    }

    fn write(&mut self, bytes: impl Iterator<Item = u8>) -> Result<(), CliError> {
        for byte in bytes {
            self.file.write_all(&[byte]).map_err(|e| FrameOutput::error(&self.path, e))?;
        }
        Ok(())
    }

    fn commit(self) -> Result<(), CliError> {
        let path = self.path;
        let file = self.file.into_inner().map_err(|e| FrameOutput::error(&path, e.into_error()))?;
        file.commit().map_err(|e| FrameOutput::error(&path, e))
    }
}

/// Whether the z-fail volumes drawn for a light are closed: every directed edge matched by its
/// reverse (a z-pass volume has no caps, so it is open by design and not counted).
#[derive(Clone, Copy, Debug, Default)]
struct VolumeClosure {
    drawn: usize,
    zfail: usize,
    zfail_open: usize,
}

impl VolumeClosure {
    fn of(plan: &FramePlan, light: LightId) -> VolumeClosure {
        let mut closure = VolumeClosure::default();
        let mut balance = EdgeBalance::new();
        for draw in plan.draws(light) {
            closure.drawn += 1;
            if draw.method != Caps::ZFail {
                continue;
            }
            closure.zfail += 1;
            closure.zfail_open +=
                usize::from(balance.check(&plan.volume(draw).indices()[draw.indices.clone()]).is_err());
        }
        closure
    }

    fn json(&self) -> Value {
        json!({"drawn": self.drawn, "zfail": self.zfail, "zfail_open": self.zfail_open})
    }
}

/// One checked frame of `--frames`.
struct Frame<'a> {
    k: usize,
    time: Option<f32>,
    timings: PoseTimings,
    render: &'a SceneRender,
    figures: &'a [Figures],
    closure: &'a [VolumeClosure],
}

/// One JSON object per light of a frame of `--frames`.
fn frame_json(loaded: &LoadedScene, frame: &Frame<'_>, animation: Option<&Value>) -> Vec<Value> {
    let total = loaded.scene.instance_count();
    frame
        .render
        .lights
        .iter()
        .zip(frame.figures)
        .zip(frame.closure)
        .zip(&loaded.gltf.lights)
        .enumerate()
        .map(|(index, (((light, f), closure), gltf))| {
            let c = &light.counts;
            json!({
                "frame": frame.k,
                "time": frame.time,
                "animation": animation,
                "light": index,
                "node": gltf.node,
                "kind": kind_name(gltf),
                "figures": figures_json(f),
                "volumes": closure.json(),
                "volume_fragments": light.volume_fragments,
                "volume_fragments_per_covered_pixel": fragments_per_covered_pixel(light.volume_fragments, f.covered),
                "casters_total": total,
                "casters_culled": total - c.drawn,
                "casters_zpass": c.zpass,
                "timings_ms": {
                    "pose": milliseconds(frame.timings.pose),
                    "refit": milliseconds(frame.timings.refit),
                    "plan": milliseconds(light.timings.plan),
                    "build": milliseconds(light.timings.build),
                    "volume_pass": milliseconds(light.timings.volume_pass),
                },
            })
        })
        .collect()
}

/// One line per light of a frame of `--frames`.
fn print_frame(loaded: &LoadedScene, frame: &Frame<'_>) {
    let total = loaded.scene.instance_count();
    let lights = frame.render.lights.iter().zip(frame.figures).zip(frame.closure).zip(&loaded.gltf.lights);
    for (index, (((light, f), closure), gltf)) in lights.enumerate() {
        let c = &light.counts;
        outln!(
            "frame {} (t = {} s) light {index} (node {}, {}): {} of {total} casters drawn ({} z-pass, {} open z-fail volumes); covered {} px, shadowed {} (truth {}), false shadow {}, leak {}, gross {}{}{}; pose {:.2} ms, refit {:.2} ms, plan {:.2} ms, volume {:.2} ms",
            frame.k,
            frame.time.unwrap_or(0.0),
            gltf.node,
            kind_name(gltf),
            c.drawn,
            c.zpass,
            closure.zfail_open,
            f.covered,
            f.shadowed,
            f.truth_shadowed,
            f.false_shadow,
            f.leak,
            f.gross,
            if f.gross_upper_bound > f.gross {
                format!(" (up to {}: not all refined)", f.gross_upper_bound)
            } else {
                String::new()
            },
            near_clipped_figure(f),
            milliseconds(frame.timings.pose),
            milliseconds(frame.timings.refit),
            milliseconds(light.timings.plan),
            milliseconds(light.timings.volume_pass),
        );
    }
}

/// The worst figures over every frame and light of `--frames`, and where they were.
#[derive(Debug, Default)]
struct FramesSummary {
    /// The largest gross count (its upper bound, so unrefined candidates count), and where.
    max_gross: Option<(usize, usize, usize)>,
    /// The most mismatched pixels (false shadow + leak), and where.
    max_mismatch: Option<(usize, usize, usize)>,
    zfail_open: usize,
    /// Frame-lights over `--max-gross`.
    failed: usize,
}

impl FramesSummary {
    fn add(&mut self, frame: usize, light: usize, f: &Figures, closure: &VolumeClosure, failed: bool) {
        let worse = |best: Option<(usize, usize, usize)>, value: usize| best.is_none_or(|(v, _, _)| value > v);
        if worse(self.max_gross, f.gross_upper_bound) {
            self.max_gross = Some((f.gross_upper_bound, frame, light));
        }
        let mismatch = f.false_shadow + f.leak;
        if worse(self.max_mismatch, mismatch) {
            self.max_mismatch = Some((mismatch, frame, light));
        }
        self.zfail_open += closure.zfail_open;
        self.failed += usize::from(failed);
    }

    fn json(&self, frames: usize, lights: usize, animation: Option<&Value>) -> Value {
        let at = |worst: Option<(usize, usize, usize)>| {
            worst.map(|(_, frame, light)| json!({"frame": frame, "light": light}))
        };
        json!({"summary": {
            "animation": animation,
            "frames": frames,
            "lights": lights,
            "max_gross": self.max_gross.map_or(0, |w| w.0),
            "max_gross_at": at(self.max_gross),
            "max_mismatch": self.max_mismatch.map_or(0, |w| w.0),
            "max_mismatch_at": at(self.max_mismatch),
            "zfail_open": self.zfail_open,
            "failed": self.failed,
        }})
    }

    fn line(&self, path: &Path, frames: usize, lights: usize, animation: Option<&Value>) -> String {
        let name = animation.map_or(String::new(), |a| format!(" animation {} {}", a["index"], a["name"]));
        let at = |worst: Option<(usize, usize, usize)>| {
            worst.map_or(String::new(), |(_, frame, light)| format!(" (frame {frame}, light {light})"))
        };
        format!(
            "{}{name}: {frames} frames × {lights} lights: max gross {}{}, max mismatch {} px{}, {} open z-fail volumes, {} over --max-gross",
            path.display(),
            self.max_gross.map_or(0, |w| w.0),
            at(self.max_gross),
            self.max_mismatch.map_or(0, |w| w.0),
            at(self.max_mismatch),
            self.zfail_open,
            self.failed
        )
    }
}

/// Volume fill per covered pixel: a light's volume fragments (those that ran the depth test)
/// over the covered pixels in its reach, or over all lights the fragments over the sum of
/// their covered pixels. `null` when nothing is covered.
fn fragments_per_covered_pixel(fragments: u64, covered: usize) -> Value {
    if covered == 0 { Value::Null } else { json!(fragments as f64 / covered as f64) }
}

fn total_figures(figures: &[Figures]) -> Figures {
    let mut total = Figures::default();
    for f in figures {
        total.covered += f.covered;
        total.truth_shadowed += f.truth_shadowed;
        total.shadowed += f.shadowed;
        total.false_shadow += f.false_shadow;
        total.leak += f.leak;
        total.gross += f.gross;
        total.gross_upper_bound += f.gross_upper_bound;
        total.truth_corrected += f.truth_corrected;
        total.near_clipped += f.near_clipped;
    }
    total
}

#[allow(clippy::too_many_arguments)]
fn scene_json(
    loaded: &LoadedScene,
    check: &SceneCheck,
    camera: &SceneView,
    args: &VerifyArgs,
    skips: Savings,
    render: &SceneRender,
    figures: &[Figures],
) -> Value {
    let total = loaded.scene.instance_count();
    let (near_clip, near) = (check.near_clip(), near_distance(&camera.view));
    let node_of = |instance: usize| json!(loaded.gltf.instances.get(instance).map(|i| i.node));
    let lights: Vec<Value> = render
        .lights
        .iter()
        .zip(figures)
        .zip(&loaded.gltf.lights)
        .enumerate()
        .map(|(index, ((light, f), gltf))| {
            let c = &light.counts;
            json!({
                "node": gltf.node,
                "kind": kind_name(gltf),
                "light": loaded.scene.light(LightId(index as u32)).map(|l| l.light().homogeneous().to_array()),
                "range": gltf.range,
                "figures": figures_json(f),
                "near_clip": near_clip_json(near_clip, f.near_clipped, near, node_of),
                "volume_fragments": light.volume_fragments,
                "volume_fragments_per_covered_pixel": fragments_per_covered_pixel(light.volume_fragments, f.covered),
                "casters_total": total,
                "casters_culled": total - c.drawn,
                "casters_culled_out_of_reach": c.culled_out_of_reach,
                "casters_culled_off_screen": c.culled_off_screen,
                "light_culled": c.lights_culled > 0,
                "casters_zpass": c.zpass,
                "cap_triangles": c.cap_triangles,
                "side_triangles": c.side_triangles,
                "scissor": light.scissor.map(|r| json!({"x": r.x, "y": r.y, "width": r.width, "height": r.height})),
                "depth_bounds": light.depth_bounds.map(|d| json!({"min": d.min, "max": d.max})),
                "timings_ms": {
                    "plan": milliseconds(light.timings.plan),
                    "build": milliseconds(light.timings.build),
                    "volume_pass": milliseconds(light.timings.volume_pass),
                },
            })
        })
        .collect();
    let volume_pass = render.lights.iter().map(|l| l.timings.volume_pass).sum();
    let view = &camera.view;
    json!({
        "scene": args.mesh.display().to_string(),
        "meshes": loaded.scene.caster_count(),
        "casters": loaded.casters.iter().map(CasterReport::json).collect::<Vec<_>>(),
        "instances": total,
        "camera": camera.source,
        "projection_source": camera.projection_source,
        "near": camera.near,
        "near_source": camera.near_source,
        "orthographic": camera.orthographic.map(|(xmag, ymag)| json!({"xmag": xmag, "ymag": ymag})),
        "view": view.view.to_cols_array(),
        "projection": view.projection.to_cols_array(),
        "projection_kind": format!("{:?}", view.kind),
        "size": [view.width, view.height],
        "ground": args.ground.map(|y| json!({"y": y})),
        "savings": savings_json(skips),
        "figures": figures_json(&total_figures(figures)),
        "volume_fragments": render.volume_fragments(),
        "volume_fragments_per_covered_pixel":
            fragments_per_covered_pixel(render.volume_fragments(), figures.iter().map(|f| f.covered).sum()),
        "timings_ms": {
            "plan": milliseconds(render.plan_time),
            "volume_pass": milliseconds(volume_pass),
            "frame": milliseconds(render.frame_time()),
        },
        "lights": lights,
    })
}

fn print_scene(
    path: &Path,
    loaded: &LoadedScene,
    check: &SceneCheck,
    camera: &SceneView,
    skips: Savings,
    render: &SceneRender,
    figures: &[Figures],
) {
    let total = loaded.scene.instance_count();
    let two_sided = loaded.casters.iter().filter(|c| c.casting == CastingRule::TwoSided).count();
    outln!(
        "{}: {} meshes ({two_sided} two-sided), {} instances, {} lights; camera {} (projection of {}), near plane {} ({}); --savings {}: {} volume fragments, plan {:.1} ms, frame {:.1} ms",
        path.display(),
        loaded.scene.caster_count(),
        total,
        render.lights.len(),
        camera.source,
        match camera.orthographic {
            Some((xmag, ymag)) => format!("{}: orthographic, xmag {xmag}, ymag {ymag}", camera.projection_source),
            None => camera.projection_source.clone(),
        },
        camera.near,
        camera.near_source,
        savings_name(skips),
        render.volume_fragments(),
        milliseconds(render.plan_time),
        milliseconds(render.frame_time())
    );
    for ((light, f), gltf) in render.lights.iter().zip(figures).zip(&loaded.gltf.lights) {
        let c = &light.counts;
        outln!(
            "  light {} (node {}, {}): {} of {} casters drawn ({} z-pass), {} side + {} cap triangles, {} volume fragments; covered {} px, shadowed {} (truth {}), false shadow {}, leak {}, gross {}{}{}",
            gltf.index,
            gltf.node,
            kind_name(gltf),
            c.drawn,
            total,
            c.zpass,
            c.side_triangles,
            c.cap_triangles,
            light.volume_fragments,
            f.covered,
            f.shadowed,
            f.truth_shadowed,
            f.false_shadow,
            f.leak,
            f.gross,
            if f.gross_upper_bound > f.gross {
                format!(" (up to {}: not all refined)", f.gross_upper_bound)
            } else {
                String::new()
            },
            near_clipped_figure(f)
        );
        let name = |instance: usize| loaded.gltf.instances.get(instance).map(|i| format!("node {}", i.node));
        if let Some(note) =
            near_clip_note(check.near_clip(), f.near_clipped, near_distance(&camera.view), "a caster", name)
        {
            outln!("  light {}: {note}", gltf.index);
        }
    }
}

/// The scene lit by one light (left; unlit where the mask shadows it or out of the light's
/// reach) and the diff inside its reach (right: leaks red, false shadows blue, left out of the
/// verdict by the near plane purple).
fn render_rgb(check: &SceneCheck, light: usize, mask: &[bool], scene: &Scene, width: u32, height: u32) -> Vec<u8> {
    let l = scene.light(LightId(light as u32)).map(|s| s.light().homogeneous()).unwrap_or_default();
    let (truth, reach) = (check.truth(light).pixels(), check.reach(light));
    let near_clipped = check.near_clip().pixels();
    side_by_side(width, height, |i| {
        let p = &truth[i];
        if !p.covered {
            return UNCOVERED;
        }
        let to_light = (l.truncate() - p.position * l.w).normalize_or_zero();
        let lit = reach[i] && !mask[i];
        let diffuse = if lit { p.normal.dot(to_light).max(0.0) } else { 0.0 };
        let color = Vec3::new(0.80, 0.74, 0.66) * (0.22 + 0.78 * diffuse);
        let shaded = color.to_array().map(|c| (c.clamp(0.0, 1.0) * 255.0) as u8);
        let diff = match (reach[i], mask[i], p.shadowed) {
            _ if near_clipped.get(i).copied().unwrap_or(false) => NEAR_CLIPPED,
            (true, false, true) => [255, 0, 0],
            (true, true, false) => [0, 90, 255],
            _ => shaded.map(|c| c / 3),
        };
        (shaded, diff)
    })
}

/// `bake` on a scene, or `None` when the file is not one. Each instance × light is one entry
/// (instances in scene order, then lights in file order): the instance's mesh in its own space,
/// with the light brought there, since an entry holds a mesh and a light but no transform.
/// With `--shard`, a shard bakes a contiguous block of the scene's lights for every instance
/// (still instance-major), and `merge` of the shards is the unsharded scene bake.
pub fn bake(args: &BakeArgs, shard: Option<(Shard, Source)>) -> Result<Option<ExitCode>, CliError> {
    let lights_given = !args.lights.is_empty() || args.lights_file.is_some();
    if lights_given && is_gltf(&args.mesh) && !args.quiet {
        errln!(
            "note: {}: with --light or --lights a glTF file bakes as one mesh, every node of its default scene merged with its transform, and the file's own lights are not used; without them, a file with KHR_lights_punctual lights bakes as a scene (one entry per node and light, shardable by light)",
            args.mesh.display()
        );
    }
    let budget = SceneBudget::with_max_instanced_triangles(args.max_scene_triangles);
    let Some(gltf) = scene_file_within(&args.mesh, lights_given, false, budget, Some("--max-scene-triangles"))? else {
        return Ok(None);
    };
    let flat_only = [
        (args.range.is_some(), "--range (a scene's lights carry their own)"),
        (args.glb.is_some() || args.obj.is_some(), "--glb and --obj"),
        (args.repair.options().is_some(), "--fill-holes and --orient"),
    ];
    if let Some((_, flag)) = flat_only.iter().find(|(given, _)| *given) {
        return Err(CliError(format!("{}: {flag} does not apply to a glTF scene", args.mesh.display())));
    }
    let path_text = args.mesh.display().to_string();
    let animation = args
        .time
        .map(|_| {
            let names: Vec<Option<&str>> = gltf.animations().iter().map(|a| a.name.as_deref()).collect();
            resolve_animation(&path_text, args.animation.as_ref(), &names, "--time", |given| gltf.find_animation(given))
        })
        .transpose()?;
    let options = VolumeOptions {
        casting: if args.two_sided { Casting::TwoSided } else { Casting::Auto },
        caps: caps_option(args.caps),
        far_cap: far_cap_option(args.far_cap),
        silhouette: silhouette_option(args.silhouette),
        ..VolumeOptions::default()
    };
    let start = Instant::now();
    let mut loaded = load_scene(&args.mesh, gltf, args.weld, options, args.quiet)?;
    if animation.is_none() {
        refuse_animated_casters(&path_text, &loaded)?;
    }
    let timings = pose_scene(&args.mesh, &mut loaded, animation, args.time.unwrap_or(0.0), &mut GltfPose::new())?;
    let prepare = start.elapsed();
    let animation_json = animation.map(|index| {
        let a = &loaded.gltf.animations()[index];
        json!({"index": index, "name": a.name, "duration": a.duration})
    });
    let scene = &loaded.scene;
    let light_count = scene.light_count();
    let hashes: Vec<u64> = (0..scene.caster_count())
        .map(|c| mesh_hash(scene.caster(CasterId(c as u32)).expect("caster exists").mesh()))
        .collect();
    let world_lights: Vec<_> =
        (0..light_count).filter_map(|l| scene.light(LightId(l as u32)).map(|l| *l.light())).collect();
    let placements = (0..scene.instance_count()).filter_map(|i| scene.instance(InstanceId(i as u32)));
    let instances_digest = Provenance::instances_digest(placements.map(|(c, t)| (hashes[c.0 as usize], t)));
    let instance_count = u32::try_from(scene.instance_count()).unwrap_or(u32::MAX);
    let whole = Provenance::new(instances_digest, &world_lights, Provenance::options_digest(&options), instance_count);
    let provenance = match shard {
        Some((s, _)) => s.of(whole)?,
        None => whole,
    };
    let shard_lights = provenance.lights();
    let per_instance = shard_lights.len();
    let entries = scene.instance_count() * per_instance;
    let write_options = WriteOptions::default().provenance(provenance).max_bytes(max_output_bytes(args));
    let mut svol = args
        .output
        .as_ref()
        .map(|path| {
            SvolWriter::create_with(path, entries, write_options)
                .map_err(|e| over_budget(path, &e).unwrap_or_else(|| CliError::from(e)))
        })
        .transpose()?;
    let bake_start = Instant::now();
    let mut instances_json = Vec::with_capacity(scene.instance_count());
    for (i, placed) in loaded.gltf.instances.iter().enumerate() {
        let id = InstanceId(i as u32);
        let (caster_id, transform) = scene.instance(id).expect("instance exists");
        let caster = scene.caster(caster_id).expect("caster exists");
        let lights = shard_lights
            .clone()
            .map(|l| scene.object_space_light(id, LightId(l)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| CliError(format!("{}: node {}: {e}", args.mesh.display(), placed.node)))?;
        let light_index = |k: usize| shard_lights.start as usize + k;
        let fail = |k: usize, e| {
            CliError(format!("{}: node {} light {}: {e}", args.mesh.display(), placed.node, light_index(k)))
        };
        let mut triangles = (0, 0);
        bake_lights(caster, &lights, options, None, fail, |k, volume, stats| {
            triangles.0 += stats.side_triangles;
            triangles.1 += stats.far_cap_triangles + stats.near_cap_triangles;
            if let (Some(writer), Some(path)) = (&mut svol, &args.output) {
                let light = lights[k];
                let options =
                    BakeOptions { caps: options.caps, casting: stats.casting, extrusion: extrusion_for(&light) };
                writer
                    .push(&EntryToWrite { mesh_hash: hashes[caster_id.0 as usize], light, options, volume })
                    .map_err(|e| {
                        over_budget(path, &e).unwrap_or_else(|| {
                            CliError(format!(
                                "cannot write {}: node {} light {}: {}",
                                path.display(),
                                placed.node,
                                light_index(k),
                                CliError::from(e)
                            ))
                        })
                    })?;
            }
            Ok(())
        })?;
        instances_json.push(json!({
            "node": placed.node,
            "mesh": loaded.gltf.meshes[placed.mesh].index,
            "mesh_hash": format!("{:#018x}", hashes[caster_id.0 as usize]),
            "entries": [i * per_instance, (i + 1) * per_instance],
            "world": glam::Mat4::from(transform).to_cols_array(),
            "mirrored": transform.matrix3.determinant() < 0.0,
            "casting": format!("{:?}", loaded.casters[caster_id.0 as usize].casting),
            "side_triangles": triangles.0,
            "cap_triangles": triangles.1,
        }));
    }
    let bake_time = bake_start.elapsed();
    if let Some(writer) = svol {
        writer.commit()?;
    }
    if args.json {
        let lights: Vec<Value> = loaded
            .gltf
            .lights
            .iter()
            .map(|l| json!({"node": l.node, "kind": kind_name(l), "range": l.range}))
            .collect();
        let value = json!({
            "scene": args.mesh.display().to_string(),
            "meshes": scene.caster_count(),
            "casters": loaded.casters.iter().map(CasterReport::json).collect::<Vec<_>>(),
            "instances": instances_json,
            "lights": lights,
            "lights_baked": [shard_lights.start, shard_lights.end],
            "shard": shard.map(|(s, from)| json!({ "index": s.index, "count": s.count, "from": from.name() })),
            "entries": entries,
            "output": args.output.as_ref().map(|p| p.display().to_string()),
            "time": args.time,
            "animation": animation_json,
            "timings_ms": {
                "prepare": milliseconds(prepare),
                "pose": milliseconds(timings.pose),
                "refit": milliseconds(timings.refit),
                "bake": milliseconds(bake_time),
            },
        });
        outln!("{value}");
    } else if !args.quiet {
        let shard_note = shard.map_or(String::new(), |(s, _)| {
            format!(" (shard {}/{}: lights {}..{})", s.index, s.count, shard_lights.start, shard_lights.end)
        });
        outln!(
            "{}: {} meshes, {} instances, {} lights{shard_note}: {entries} entries (instance-major) baked in {:.1} ms",
            args.mesh.display(),
            scene.caster_count(),
            scene.instance_count(),
            light_count,
            milliseconds(bake_time)
        );
        if let Some(path) = &args.output {
            outln!("  wrote {}", path.display());
        }
    }
    Ok(Some(ExitCode::SUCCESS))
}

/// Refuses, naming the first, a caster that an animation of the file moves: a deforming one
/// (skinned or morphed), or a rigid one on a node some animation moves. A file without
/// animations has none: a skinned mesh there is baked in its rest pose.
fn refuse_animated_casters(path: &str, loaded: &LoadedScene) -> Result<(), CliError> {
    let gltf = &loaded.gltf;
    if gltf.animations().is_empty() {
        return Ok(());
    }
    let moved = moved_instances(loaded);
    for (i, posing) in loaded.posing.iter().enumerate() {
        let node = gltf.instances[i].node;
        let why = match posing {
            Posing::Deforming(_) => "skinned or morphed (its shape follows the file's animations)",
            Posing::Rigid if moved[i] => "on a node that an animation moves",
            Posing::Rigid => continue,
        };
        let mesh = gltf.meshes[gltf.instances[i].mesh].index;
        return Err(AnimationError::AnimatedCaster { path: path.to_string(), node, mesh, why }.into());
    }
    Ok(())
}

/// Per instance, whether an animation of the file drives its node's transform or an
/// ancestor's (a translation, rotation or scale channel), so that its placement can change.
fn moved_instances(loaded: &LoadedScene) -> Vec<bool> {
    let gltf = &loaded.gltf;
    let mut driven = vec![false; gltf.nodes.len()];
    for animation in gltf.animations() {
        for channel in animation.animation().channels() {
            if channel.path != TargetPath::Weights
                && let Some(d) = driven.get_mut(channel.node)
            {
                *d = true;
            }
        }
    }
    let under_driven = |node: usize| {
        let mut at = Some(node);
        // A hierarchy has no cycles (the loader checks), so this walks up to a root.
        while let Some(n) = at {
            if driven.get(n).copied().unwrap_or(false) {
                return true;
            }
            at = gltf.nodes.parent(n);
        }
        false
    };
    gltf.instances.iter().map(|i| under_driven(i.node)).collect()
}
