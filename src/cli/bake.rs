//! `shadow-volume bake <MESH> [--light point:X,Y,Z | dir:X,Y,Z ...] [--lights FILE] [--range R]
//! [--caps zfail|zpass] [--far-cap compact|full] [--two-sided] [--silhouette linear|clustered] [-o OUT.svol] [--glb OUT.glb]
//! [--obj OUT.obj] [--shard I/N] [--quiet] [--json]`
//!
//! Lights bake in parallel on all cores ([`ShadowCaster::build_many`]). Every volume is held in
//! memory until the end, because the `.svol` writer lays out its entry table before the data:
//! peak memory is about the size of the output file (plus the caster).

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::str::FromStr;
use std::time::{Duration, Instant};

use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::json;
use shadow_volume::Light;
use shadow_volume::bake::glb::{FiniteReach, save_glb_atomic};
use shadow_volume::bake::lights::load_lights;
use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, WriteError, mesh_hash, save_svol_atomic};
use shadow_volume::caster::{ShadowCaster, SilhouetteMethod, VolumeOptions, VolumeStats};
use shadow_volume::mesh::weld::Weld;
use shadow_volume::silhouette::Casting;
use shadow_volume::topology::MeshDiagnostics;
use shadow_volume::volume::{Caps, Extrusion, FarCap, FarCapFallback, VolumeBuffers};

use super::{CliError, load_and_weld, milliseconds, parse_light, write_output};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum CapsArg {
    Zfail,
    Zpass,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum FarCapArg {
    Compact,
    Full,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SilhouetteArg {
    Linear,
    Clustered,
}

/// `I/N`: this run bakes the lights whose index k (in the full list) has k % N == I.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(text: &str) -> Result<Shard, String> {
        let (i, n) = text.split_once('/').ok_or_else(|| format!("shard {text:?}: expected I/N, e.g. 0/4"))?;
        let number =
            |s: &str| s.trim().parse::<usize>().map_err(|_| format!("shard {text:?}: {s:?} is not a whole number"));
        let (index, count) = (number(i)?, number(n)?);
        if count == 0 || index >= count {
            return Err(format!(
                "shard {text:?}: needs 0 <= I < N, e.g. 0/{} .. {}/{}",
                count.max(1),
                count.max(1) - 1,
                count.max(1)
            ));
        }
        Ok(Shard { index, count })
    }
}

#[derive(Debug, Args)]
pub struct BakeArgs {
    /// The mesh file (.obj, .gltf, .glb or .off). A glTF scene bakes as one mesh: every node of
    /// the default scene, with its transform.
    mesh: PathBuf,
    /// A light: `point:X,Y,Z`, or `dir:X,Y,Z` for the direction the light travels. Repeatable.
    #[arg(long = "light", value_parser = parse_light, required_unless_present = "lights_file")]
    lights: Vec<Light>,
    /// A lights file (.json or .toml): a list of `{kind = "point"|"dir", position|direction =
    /// [x, y, z], range = r}`. Its lights come after any --light ones.
    #[arg(long = "lights", value_name = "FILE")]
    lights_file: Option<PathBuf>,
    /// A range for every point light that has none of its own: volumes then extrude only as far
    /// as the light reaches.
    #[arg(long)]
    range: Option<f32>,
    /// zfail (sides and caps, right wherever the camera is) or zpass (sides only).
    #[arg(long, value_enum, default_value = "zfail")]
    caps: CapsArg,
    /// z-fail far caps of point lights: compact (the silhouette triangulated, where that is
    /// exact) or full (one triangle per casting face).
    #[arg(long, value_enum, default_value = "compact")]
    far_cap: FarCapArg,
    /// Every face casts: for open meshes, leaves, single-sided walls, scans with holes.
    #[arg(long)]
    two_sided: bool,
    /// Silhouette method (default: whichever is faster for the mesh).
    #[arg(long, value_enum)]
    silhouette: Option<SilhouetteArg>,
    /// Position welding: `exact`, `off`, or a tolerance relative to the bounding-box diagonal.
    #[arg(long, default_value = "exact", value_parser = |s: &str| s.parse::<Weld>().map_err(|e| e.to_string()))]
    weld: Weld,
    /// Write the bake as a `.svol` file (atomically): one entry per light.
    #[arg(short = 'o', long = "output", value_name = "OUT.svol")]
    output: Option<PathBuf>,
    /// Write a GLB copy for glTF viewers, vertices at infinity brought to a finite distance.
    #[arg(long, value_name = "OUT.glb")]
    glb: Option<PathBuf>,
    /// Write the volumes as Wavefront OBJ with homogeneous `v x y z w` lines.
    #[arg(long)]
    obj: Option<PathBuf>,
    /// Bake only shard I of N: the lights whose index k has k % N == I. `merge` joins the shards.
    #[arg(long, value_name = "I/N")]
    shard: Option<Shard>,
    /// No progress bar, warnings or summary (errors still go to stderr; --json still prints).
    #[arg(long, short = 'q')]
    quiet: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// What the bake of each light produced, in the order of the selected lights.
struct Baked {
    volumes: Vec<VolumeBuffers>,
    stats: Vec<VolumeStats>,
}

pub fn run(args: BakeArgs) -> Result<ExitCode, CliError> {
    let loaded = load_and_weld(&args.mesh, args.weld)?;
    let start = Instant::now();
    let caster = ShadowCaster::new(&loaded.mesh);
    let prepare = start.elapsed();
    let d = MeshDiagnostics::compute(
        caster.mesh(),
        caster.topology(),
        loaded.vertices_before_weld,
        loaded.collapsed_triangles,
    );
    let warn = |message: String| {
        if !args.quiet {
            eprintln!("warning: {message}");
        }
    };
    let mut casting = if args.two_sided { Casting::TwoSided } else { Casting::Auto };
    if !d.closed && !args.two_sided {
        warn(format!(
            "{} is not closed ({} boundary, {} non-manifold, {} inconsistent edges); casting two-sided so no shadow is lost",
            args.mesh.display(),
            d.boundary_edges,
            d.non_manifold_edges,
            d.inconsistent_edges
        ));
        casting = Casting::TwoSided;
    } else if d.closed && d.signed_volume < 0.0 {
        warn(format!(
            "{} is wound inward (signed volume {:.6}); the volumes are right but face inward, and caps lie on the lit side",
            args.mesh.display(),
            d.signed_volume
        ));
    }
    let options = VolumeOptions {
        casting,
        caps: match args.caps {
            CapsArg::Zfail => Caps::ZFail,
            CapsArg::Zpass => Caps::ZPass,
        },
        extrusion: Extrusion::Infinite,
        far_cap: match args.far_cap {
            FarCapArg::Compact => FarCap::Compact,
            FarCapArg::Full => FarCap::Full,
        },
        silhouette: match args.silhouette {
            None => SilhouetteMethod::Auto,
            Some(SilhouetteArg::Linear) => SilhouetteMethod::Linear,
            Some(SilhouetteArg::Clustered) => SilhouetteMethod::Clustered,
        },
        ..Default::default()
    };

    let mut all_lights = args.lights.clone();
    if let Some(path) = &args.lights_file {
        all_lights.extend(load_lights(path)?);
    }
    let all_lights: Vec<Light> = all_lights
        .iter()
        .map(|light| match args.range {
            Some(range) if !light.is_directional() && light.range().is_none() => light.with_range(range),
            _ => Ok(*light),
        })
        .collect::<Result<_, _>>()
        .map_err(|e| CliError(format!("--range: {e}")))?;
    let total_lights = all_lights.len();
    // (index in the full list, light) for this shard.
    let selected: Vec<(usize, Light)> =
        all_lights.into_iter().enumerate().filter(|(k, _)| args.shard.is_none_or(|s| k % s.count == s.index)).collect();
    let lights: Vec<Light> = selected.iter().map(|(_, l)| *l).collect();

    let bake_start = Instant::now();
    let progress = progress_bar(&args, caster.mesh().triangles().len(), lights.len());
    let baked = bake_lights(&caster, &lights, options, progress.as_ref()).map_err(|(k, light, e)| {
        CliError(format!("{}: light {} ({}): {e}", args.mesh.display(), selected[k].0, describe_light(&light)))
    })?;
    if let Some(bar) = &progress {
        bar.finish_and_clear();
    }
    let bake_time = bake_start.elapsed();

    let write_start = Instant::now();
    let hash = mesh_hash(caster.mesh());
    let mut svol_json = serde_json::Value::Null;
    if let Some(path) = &args.output {
        let entries: Vec<EntryToWrite<'_>> = lights
            .iter()
            .zip(&baked.volumes)
            .zip(&baked.stats)
            .map(|((light, volume), s)| EntryToWrite {
                mesh_hash: hash,
                light: *light,
                options: BakeOptions { caps: options.caps, casting: s.casting, extrusion: extrusion_for(light) },
                volume,
            })
            .collect();
        save_svol_atomic(path, &entries).map_err(|e| svol_write_error(path, &selected, e))?;
        svol_json = json!({
            "path": path.display().to_string(),
            "entries": entries.len(),
            "bytes": file_len(path),
            "mesh_hash": format!("{hash:#018x}"),
        });
    }
    let mut glb_json = serde_json::Value::Null;
    if let Some(path) = &args.glb {
        let volumes: Vec<(Light, &VolumeBuffers)> = lights.iter().copied().zip(&baked.volumes).collect();
        save_glb_atomic(path, &volumes, FiniteReach::of_bounds(&caster.mesh().bounds()))?;
        glb_json = json!({ "path": path.display().to_string(), "nodes": volumes.len(), "bytes": file_len(path) });
    }
    if let Some(path) = &args.obj {
        write_output(path, |out| write_obj(out, &baked.volumes))?;
    }
    let write_time = write_start.elapsed();

    if args.json {
        let lights_json: Vec<_> = selected
            .iter()
            .zip(&baked.stats)
            .map(|((k, light), s)| {
                json!({
                    "index": k,
                    "light": light.homogeneous().to_array(),
                    "range": light.range(),
                    "casting": format!("{:?}", s.casting),
                    "clustered": s.clustered,
                    "silhouette_edges": s.silhouette_edges,
                    "side_triangles": s.side_triangles,
                    "near_cap_triangles": s.near_cap_triangles,
                    "far_cap": s.far_cap.map(FarCap::name),
                    "far_cap_fallback": s.far_cap_fallback.map(FarCapFallback::name),
                    "far_cap_triangles": s.far_cap_triangles,
                    "exact_facing_fallbacks": s.exact_facing_fallbacks,
                    "timings_ms": {
                        "facing": milliseconds(s.timings.facing),
                        "silhouette": milliseconds(s.timings.silhouette),
                        "extrude": milliseconds(s.timings.extrude),
                    },
                })
            })
            .collect();
        let value = json!({
            "mesh": args.mesh.display().to_string(),
            "triangles": d.triangles,
            "closed": d.closed,
            "mesh_hash": format!("{hash:#018x}"),
            "timings_ms": {
                "load": milliseconds(loaded.load),
                "weld": milliseconds(loaded.weld),
                "prepare": milliseconds(prepare),
                "bake": milliseconds(bake_time),
                "write": milliseconds(write_time),
            },
            "lights_total": total_lights,
            "shard": args.shard.map(|s| json!({ "index": s.index, "count": s.count })),
            "lights": lights_json,
            "output": {
                "svol": svol_json,
                "glb": glb_json,
                "obj": args.obj.as_ref().map(|p| p.display().to_string()),
            },
        });
        println!("{value}");
    } else if !args.quiet {
        println!("{}: {} triangles, {}", args.mesh.display(), d.triangles, if d.closed { "closed" } else { "open" });
        for ((k, light), s) in selected.iter().zip(&baked.stats) {
            println!(
                "  light {k} {:?}: {} silhouette edges, {} side + {} far cap + {} near cap triangles, {} exact facing tests, {:.3} ms",
                light.homogeneous().to_array(),
                s.silhouette_edges,
                s.side_triangles,
                s.far_cap_triangles,
                s.near_cap_triangles,
                s.exact_facing_fallbacks,
                milliseconds(s.timings.facing + s.timings.silhouette + s.timings.extrude)
            );
        }
        if let Some(s) = args.shard {
            println!("  shard {}/{}: {} of {} lights", s.index, s.count, lights.len(), total_lights);
        }
        println!("  baked in {:.1} ms, written in {:.1} ms", milliseconds(bake_time), milliseconds(write_time));
        for path in [&args.output, &args.glb, &args.obj].into_iter().flatten() {
            println!("  wrote {}", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Ranged lights extrude to their range; the others to infinity.
fn extrusion_for(light: &Light) -> Extrusion {
    if light.range().is_some() { Extrusion::ToRange } else { Extrusion::Infinite }
}

/// Bakes every light with [`ShadowCaster::build_many`], one call per extrusion (the options are
/// shared by a call) and, when a progress bar shows, per chunk of lights so it can advance.
/// On failure: (position in `lights`, the light, why).
fn bake_lights(
    caster: &ShadowCaster,
    lights: &[Light],
    options: VolumeOptions,
    progress: Option<&ProgressBar>,
) -> Result<Baked, (usize, Light, shadow_volume::caster::VolumeBuildError)> {
    let mut volumes: Vec<VolumeBuffers> = std::iter::repeat_with(VolumeBuffers::new).take(lights.len()).collect();
    let mut stats = vec![VolumeStats::default(); lights.len()];
    let chunk = if progress.is_some() { 4 * rayon::current_num_threads().max(1) } else { usize::MAX };
    for extrusion in [Extrusion::Infinite, Extrusion::ToRange] {
        let group: Vec<usize> = (0..lights.len()).filter(|&k| extrusion_for(&lights[k]) == extrusion).collect();
        let options = VolumeOptions { extrusion, ..options };
        for part in group.chunks(chunk.min(group.len().max(1))) {
            let part_lights: Vec<Light> = part.iter().map(|&k| lights[k]).collect();
            let mut outputs = Vec::new();
            let results = caster.build_many(&part_lights, &options, &mut outputs);
            for ((&k, result), volume) in part.iter().zip(results).zip(outputs) {
                stats[k] = result.map_err(|e| (k, lights[k], e))?;
                volumes[k] = volume;
            }
            if let Some(bar) = progress {
                bar.inc(part.len() as u64);
            }
        }
    }
    Ok(Baked { volumes, stats })
}

/// A bar over lights on a terminal, unless quiet, and only for bakes long enough to watch: more
/// than 8 lights, or more than about half a second by a rough cost model.
fn progress_bar(args: &BakeArgs, triangles: usize, lights: usize) -> Option<ProgressBar> {
    if args.quiet || !std::io::stderr().is_terminal() {
        return None;
    }
    // About 20 ns per triangle per light on one core, from the volume bench's order of magnitude.
    let expected =
        Duration::from_secs_f64(triangles as f64 * lights as f64 * 20e-9 / rayon::current_num_threads().max(1) as f64);
    if lights <= 8 && expected < Duration::from_millis(500) {
        return None;
    }
    let bar = ProgressBar::with_draw_target(Some(lights as u64), ProgressDrawTarget::stderr());
    if let Ok(style) = ProgressStyle::with_template("baking {bar:40} {pos}/{len} lights, {elapsed} elapsed, ETA {eta}")
    {
        bar.set_style(style);
    }
    Some(bar)
}

fn describe_light(light: &Light) -> String {
    let l = light.homogeneous();
    match (light.is_directional(), light.range()) {
        (true, _) => format!("dir:{},{},{}", -l.x, -l.y, -l.z),
        (false, None) => format!("point:{},{},{}", l.x, l.y, l.z),
        (false, Some(r)) => format!("point:{},{},{} range {r}", l.x, l.y, l.z),
    }
}

/// A `.svol` write error that names the file and, for a problem in one entry, the light (by its
/// index in the full list) whose volume it holds.
fn svol_write_error(path: &Path, selected: &[(usize, Light)], error: WriteError) -> CliError {
    let entry = match error {
        WriteError::Io { .. } => return error.into(), // names the path already
        WriteError::BadVolume { entry, .. } | WriteError::ExtrusionNeedsRange { entry } => selected.get(entry),
        _ => None,
    };
    let light = entry.map(|(k, light)| format!("light {k} ({}): ", describe_light(light))).unwrap_or_default();
    CliError(format!("cannot write {}: {light}{}", path.display(), CliError::from(error)))
}

fn file_len(path: &Path) -> Option<u64> {
    std::fs::metadata(path).ok().map(|m| m.len())
}

/// Wavefront OBJ with homogeneous vertices (`v x y z w`, w = 0 at infinity) and outward
/// counter-clockwise faces, one `o light<k>` object per light.
pub fn write_obj(out: &mut dyn Write, volumes: &[VolumeBuffers]) -> std::io::Result<()> {
    writeln!(out, "# shadow-volume {}: homogeneous vertices, w = 0 at infinity", env!("CARGO_PKG_VERSION"))?;
    let mut base = 1usize;
    for (k, volume) in volumes.iter().enumerate() {
        writeln!(out, "o light{k}")?;
        for v in volume.vertices() {
            writeln!(out, "v {} {} {} {}", v[0], v[1], v[2], v[3])?;
        }
        for t in volume.indices().chunks_exact(3) {
            writeln!(out, "f {} {} {}", base + t[0] as usize, base + t[1] as usize, base + t[2] as usize)?;
        }
        base += volume.vertices().len();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use glam::Vec3;
    use shadow_volume::volume::VolumeError;

    use super::*;

    #[test]
    fn svol_errors_name_the_file_and_the_light() {
        let light = Light::point(Vec3::new(1.0, 1.0, -1e38)).unwrap();
        let error = WriteError::BadVolume { entry: 1, source: VolumeError::NonFiniteVertex { vertex: 7 } };
        let message = svol_write_error(Path::new("out/scene.svol"), &[(0, light), (5, light)], error).0;
        assert!(message.contains("out/scene.svol"), "{message}");
        assert!(message.contains("light 5 (point:1,1,"), "{message}");
        assert!(message.contains("vertex 7 is not finite"), "{message}");
    }
}
