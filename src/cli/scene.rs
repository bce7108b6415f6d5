//! glTF scenes on the command line: `verify SCENE.gltf|glb` and `bake SCENE.gltf|glb` over
//! [`load_gltf_scene`] and the scene stage ([`Scene`], [`SceneCheck`]).
//!
//! When is a file a scene? A `.gltf` or `.glb` given without `--light` (and, for `bake`,
//! without `--lights`) is a scene when it carries `KHR_lights_punctual` lights, or when a
//! scene-only flag (`--skip`, `--ground`) asks for one. Otherwise the file is one flattened mesh,
//! as before scenes existed, so every earlier command line keeps its meaning.

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use glam::{Affine3A, Vec3};
use serde_json::{Value, json};
use shadow_volume::Casting;
use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, SvolWriter, mesh_hash};
use shadow_volume::caster::{ShadowCaster, VolumeOptions};
use shadow_volume::mesh::Bounds;
use shadow_volume::mesh::gltf::{GltfLight, GltfLightKind, GltfProjection, GltfScene, load_gltf_scene};
use shadow_volume::mesh::weld::{Weld, weld};
use shadow_volume::scene::verify::{SceneCheck, SceneRender};
use shadow_volume::scene::{CasterId, FramePlan, InstanceId, LightId, Scene, SceneError, SceneLight, Skips};
use shadow_volume::verify::compare::{Figures, ProjectionKind, View};
use shadow_volume::verify::run::{bounds_radius, ground_quad};

use super::bake::{BakeArgs, bake_lights, caps_option, extrusion_for, far_cap_option, silhouette_option};
use super::verify::{
    MethodArg, NEAR_CLIPPED, ProjectionArg, UNCOVERED, VerifyArgs, exceeds_max_gross, figures_json, near_clip_json,
    near_clip_note, near_clipped_figure, near_distance, per_light_path, side_by_side, write_png,
};
use super::{CliError, milliseconds, write_output};

/// `--skip all|none|LIST`, `LIST` a comma list of `culling`, `method`, `scissor`, `caps`.
pub fn parse_skips(text: &str) -> Result<Skips, String> {
    match text {
        "all" => return Ok(Skips::ALL),
        "none" => return Ok(Skips::NONE),
        _ => {}
    }
    let mut skips = Skips::NONE;
    for part in text.split(',') {
        match part.trim() {
            "culling" => skips.culling = true,
            "method" => skips.method = true,
            "scissor" => skips.scissor = true,
            "caps" => skips.caps = true,
            other => {
                return Err(format!(
                    "skip {other:?}: expected all, none, or a comma list of culling, method, scissor, caps"
                ));
            }
        }
    }
    Ok(skips)
}

/// `skips` as `--skip` spells it.
fn skips_name(skips: Skips) -> String {
    match skips {
        Skips::ALL => "all".into(),
        Skips::NONE => "none".into(),
        s => [(s.culling, "culling"), (s.method, "method"), (s.scissor, "scissor"), (s.caps, "caps")]
            .iter()
            .filter_map(|&(on, name)| on.then_some(name))
            .collect::<Vec<_>>()
            .join(","),
    }
}

fn skips_json(skips: Skips) -> Value {
    json!({
        "name": skips_name(skips),
        "culling": skips.culling, "method": skips.method, "scissor": skips.scissor, "caps": skips.caps,
    })
}

fn is_gltf(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
}

/// The file as a scene, if it is one (see the module docs): `wanted` says a scene-only flag
/// asked for scene mode.
fn scene_file(path: &Path, lights_given: bool, wanted: bool) -> Result<Option<GltfScene>, CliError> {
    if lights_given || !is_gltf(path) {
        return Ok(None);
    }
    let gltf = load_gltf_scene(path)?;
    Ok((wanted || !gltf.lights.is_empty()).then_some(gltf))
}

/// A glTF scene ready for the scene stage: one caster per glTF mesh, shared by the nodes that
/// place it, and the file's lights in file order.
struct LoadedScene {
    gltf: GltfScene,
    scene: Scene,
    /// Of every instance, in world space.
    bounds: Bounds,
}

fn load_scene(path: &Path, gltf: GltfScene, mode: Weld, options: VolumeOptions) -> Result<LoadedScene, CliError> {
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
    for mesh in &gltf.meshes {
        let welded = weld(&mesh.mesh, mode).map_err(|e| in_file(format!("mesh {}", mesh.index), &e))?;
        scene.add_caster(ShadowCaster::new(&welded.mesh));
    }
    let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for instance in &gltf.instances {
        let id = scene
            .add_instance(CasterId(instance.mesh as u32), Affine3A::from_mat4(instance.world))
            .map_err(|e| in_file(format!("node {}", instance.node), &e))?;
        let b = scene.instance_bounds(id).expect("just added");
        (min, max) = (min.min(b.min), max.max(b.max));
    }
    for light in &gltf.lights {
        let scene_light =
            scene_light(light).map_err(|e| in_file(format!("node {} light {}", light.node, light.index), &e))?;
        scene.add_light(scene_light);
    }
    Ok(LoadedScene { gltf, scene, bounds: Bounds { min, max } })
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

/// The view: `--camera`, else the file's first camera, else framed from the bounds. A glTF
/// camera without `zfar` is infinite (reverse-Z unless `--projection`); with one, its far
/// plane is kept with depth clamp (unless `--projection`), so that far caps are not clipped.
fn scene_view(args: &VerifyArgs, loaded: &LoadedScene) -> Result<(View, String), CliError> {
    let size = args.size;
    let first = loaded.gltf.cameras.first().filter(|_| args.camera.is_none());
    let Some(camera) = first else {
        let camera = super::Camera::resolve(args.camera.as_ref(), &loaded.bounds)?;
        let kind = projection_kind(args.projection.unwrap_or(ProjectionArg::ReverseZ));
        let source = if args.camera.is_some() { "--camera" } else { "framed" };
        return Ok((camera.view(kind, args.far, size), source.into()));
    };
    let GltfProjection::Perspective { yfov, znear, zfar, .. } = camera.projection else {
        return Err(CliError(format!(
            "{}: node {}: orthographic cameras are not supported; give --camera",
            args.mesh.display(),
            camera.node
        )));
    };
    let default_kind = if zfar.is_some() { ProjectionArg::DepthClamp } else { ProjectionArg::ReverseZ };
    let kind = projection_kind(args.projection.unwrap_or(default_kind));
    let radius = bounds_radius(&loaded.bounds) as f32;
    let far = args.far.or(zfar).unwrap_or(radius * 1000.0);
    let (w, h) = size;
    let view = View::look_at(camera.eye, camera.eye + camera.forward, camera.up, yfov, znear, far, kind, w, h);
    Ok((view, format!("node {}", camera.node)))
}

/// `verify` on a scene, or `None` when the file is not one.
pub fn verify(args: &VerifyArgs) -> Result<Option<ExitCode>, CliError> {
    let wanted = args.skip.is_some() || args.ground.is_some() || args.reach_out.is_some();
    let Some(gltf) = scene_file(&args.mesh, !args.light.is_empty(), wanted)? else {
        if wanted {
            return Err(CliError(
                "--skip, --ground and --reach-out verify a glTF scene: give a .gltf or .glb file and no --light".into(),
            ));
        }
        return Ok(None);
    };
    let flat_only = [
        (args.method != MethodArg::Auto, "--method (a scene picks z-pass or z-fail per caster; see --skip)"),
        (args.range.is_some(), "--range (a scene's lights carry their own)"),
        (args.finite_extrusion, "--finite-extrusion"),
        (args.no_ground, "--no-ground (a scene has no ground unless --ground Y)"),
        (args.repair.options().is_some(), "--fill-holes and --orient"),
    ];
    if let Some((_, flag)) = flat_only.iter().find(|(given, _)| *given) {
        return Err(CliError(format!("{}: {flag} does not apply to a glTF scene", args.mesh.display())));
    }
    let casting = if args.two_sided { Casting::TwoSided } else { Casting::Auto };
    let mut loaded = load_scene(&args.mesh, gltf, args.weld, VolumeOptions { casting, ..VolumeOptions::default() })?;
    let (view, camera_source) = scene_view(args, &loaded)?;
    let radius = bounds_radius(&loaded.bounds) as f32;
    let ground = args.ground.map(|y| ground_quad(loaded.bounds.center(), radius * 60.0, y)).transpose()?;
    let in_file = |e: &dyn std::fmt::Display| CliError(format!("{}: {e}", args.mesh.display()));
    // Every receiver is known here (the meshes and the ground), so volumes can be clamped to them.
    let receivers = ground.as_ref().map_or(loaded.bounds, |g| g.bounds());
    loaded.scene.set_receiver_bounds(Some(receivers)).map_err(|e| in_file(&e))?;
    let mut check = SceneCheck::new(&loaded.scene, ground.as_ref(), &view).map_err(|e| in_file(&e))?;
    let skips = args.skip.unwrap_or(Skips::ALL);
    let render = check.render(&loaded.scene, skips, &mut FramePlan::new()).map_err(|e| in_file(&e))?;
    let figures: Vec<Figures> = (0..render.lights.len())
        .map(|light| check.figures(light, &render.lights[light].mask))
        .collect::<Result<_, _>>()
        .map_err(|e| in_file(&e))?;

    let (width, height) = args.size;
    if let Some(path) = &args.stencil_out {
        write_output(path, |out| {
            for light in &render.lights {
                out.write_all(&light.mask.iter().map(|&m| u8::from(m)).collect::<Vec<u8>>())?;
            }
            Ok(())
        })?;
    }
    if let Some(path) = &args.reach_out {
        write_output(path, |out| {
            for light in 0..render.lights.len() {
                out.write_all(&check.reach(light).iter().map(|&r| u8::from(r)).collect::<Vec<u8>>())?;
            }
            Ok(())
        })?;
    }
    if let Some(path) = &args.png {
        for (index, light) in render.lights.iter().enumerate() {
            let rgb = render_rgb(&check, index, &light.mask, &loaded.scene, width, height);
            write_png(&per_light_path(path, index, render.lights.len()), &rgb, width, height)?;
        }
    }
    if args.json {
        let value = scene_json(&loaded, &check, &view, &camera_source, args, skips, &render, &figures);
        outln!("{value}");
    } else {
        print_scene(&args.mesh, &loaded, &check, &view, skips, &render, &figures);
    }
    let mut exit = ExitCode::SUCCESS;
    for (light, f) in figures.iter().enumerate() {
        let name = || format!("{} light {light}", args.mesh.display());
        if args.max_gross.is_some_and(|limit| exceeds_max_gross(f, limit, name)) {
            exit = ExitCode::from(1);
        }
    }
    Ok(Some(exit))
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
    view: &View,
    camera_source: &str,
    args: &VerifyArgs,
    skips: Skips,
    render: &SceneRender,
    figures: &[Figures],
) -> Value {
    let total = loaded.scene.instance_count();
    let (near_clip, near) = (check.near_clip(), near_distance(view));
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
    json!({
        "scene": args.mesh.display().to_string(),
        "meshes": loaded.scene.caster_count(),
        "instances": total,
        "camera": camera_source,
        "view": view.view.to_cols_array(),
        "projection": view.projection.to_cols_array(),
        "projection_kind": format!("{:?}", view.kind),
        "size": [view.width, view.height],
        "ground": args.ground.map(|y| json!({"y": y})),
        "skips": skips_json(skips),
        "figures": figures_json(&total_figures(figures)),
        "volume_fragments": render.volume_fragments(),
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
    view: &View,
    skips: Skips,
    render: &SceneRender,
    figures: &[Figures],
) {
    let total = loaded.scene.instance_count();
    outln!(
        "{}: {} meshes, {} instances, {} lights; --skip {}: {} volume fragments, plan {:.1} ms, frame {:.1} ms",
        path.display(),
        loaded.scene.caster_count(),
        total,
        render.lights.len(),
        skips_name(skips),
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
        if let Some(note) = near_clip_note(check.near_clip(), f.near_clipped, near_distance(view), "a caster", name) {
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
pub fn bake(args: &BakeArgs) -> Result<Option<ExitCode>, CliError> {
    let lights_given = !args.lights.is_empty() || args.lights_file.is_some();
    let Some(gltf) = scene_file(&args.mesh, lights_given, false)? else {
        return Ok(None);
    };
    let flat_only = [
        (args.range.is_some(), "--range (a scene's lights carry their own)"),
        (args.glb.is_some() || args.obj.is_some(), "--glb and --obj"),
        (args.shard.is_some(), "--shard"),
        (args.repair.options().is_some(), "--fill-holes and --orient"),
    ];
    if let Some((_, flag)) = flat_only.iter().find(|(given, _)| *given) {
        return Err(CliError(format!("{}: {flag} does not apply to a glTF scene", args.mesh.display())));
    }
    let options = VolumeOptions {
        casting: if args.two_sided { Casting::TwoSided } else { Casting::Auto },
        caps: caps_option(args.caps),
        far_cap: far_cap_option(args.far_cap),
        silhouette: silhouette_option(args.silhouette),
        ..VolumeOptions::default()
    };
    let start = Instant::now();
    let loaded = load_scene(&args.mesh, gltf, args.weld, options)?;
    let prepare = start.elapsed();
    let scene = &loaded.scene;
    let light_count = scene.light_count();
    let entries = scene.instance_count() * light_count;
    let mut svol = args.output.as_ref().map(|path| SvolWriter::create(path, entries)).transpose()?;
    let hashes: Vec<u64> = (0..scene.caster_count())
        .map(|c| mesh_hash(scene.caster(CasterId(c as u32)).expect("caster exists").mesh()))
        .collect();
    let bake_start = Instant::now();
    let mut instances_json = Vec::with_capacity(scene.instance_count());
    for (i, placed) in loaded.gltf.instances.iter().enumerate() {
        let id = InstanceId(i as u32);
        let (caster_id, transform) = scene.instance(id).expect("instance exists");
        let caster = scene.caster(caster_id).expect("caster exists");
        let lights = (0..light_count)
            .map(|l| scene.object_space_light(id, LightId(l as u32)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| CliError(format!("{}: node {}: {e}", args.mesh.display(), placed.node)))?;
        let fail = |l: usize, e| CliError(format!("{}: node {} light {l}: {e}", args.mesh.display(), placed.node));
        let mut triangles = (0, 0);
        bake_lights(caster, &lights, options, None, fail, |l, volume, stats| {
            triangles.0 += stats.side_triangles;
            triangles.1 += stats.far_cap_triangles + stats.near_cap_triangles;
            if let (Some(writer), Some(path)) = (&mut svol, &args.output) {
                let light = lights[l];
                let options =
                    BakeOptions { caps: options.caps, casting: stats.casting, extrusion: extrusion_for(&light) };
                writer
                    .push(&EntryToWrite { mesh_hash: hashes[caster_id.0 as usize], light, options, volume })
                    .map_err(|e| {
                        CliError(format!(
                            "cannot write {}: node {} light {l}: {}",
                            path.display(),
                            placed.node,
                            CliError::from(e)
                        ))
                    })?;
            }
            Ok(())
        })?;
        instances_json.push(json!({
            "node": placed.node,
            "mesh": loaded.gltf.meshes[placed.mesh].index,
            "mesh_hash": format!("{:#018x}", hashes[caster_id.0 as usize]),
            "entries": [i * light_count, (i + 1) * light_count],
            "world": glam::Mat4::from(transform).to_cols_array(),
            "mirrored": transform.matrix3.determinant() < 0.0,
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
            "instances": instances_json,
            "lights": lights,
            "entries": entries,
            "output": args.output.as_ref().map(|p| p.display().to_string()),
            "timings_ms": { "prepare": milliseconds(prepare), "bake": milliseconds(bake_time) },
        });
        outln!("{value}");
    } else if !args.quiet {
        outln!(
            "{}: {} meshes, {} instances, {} lights: {entries} entries (instance-major) baked in {:.1} ms",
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
