//! `shadow-volume bake <MESH> --light point:X,Y,Z | dir:X,Y,Z [...] [--range R] [--caps zfail|zpass]
//! [--two-sided] [--silhouette linear|clustered] [--obj OUT.obj] [--json]`

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, ValueEnum};
use serde_json::json;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, SilhouetteMethod, VolumeOptions, VolumeScratch, VolumeStats};
use shadow_volume::mesh::weld::Weld;
use shadow_volume::silhouette::Casting;
use shadow_volume::topology::MeshDiagnostics;
use shadow_volume::volume::{Caps, Extrusion, VolumeBuffers};

use super::{CliError, load_and_weld, milliseconds, parse_light, write_output};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum CapsArg {
    Zfail,
    Zpass,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SilhouetteArg {
    Linear,
    Clustered,
}

#[derive(Debug, Args)]
pub struct BakeArgs {
    /// The mesh file (.obj, .gltf, .glb or .off).
    mesh: PathBuf,
    /// A light: `point:X,Y,Z`, or `dir:X,Y,Z` for the direction the light travels. Repeatable.
    #[arg(long = "light", required = true, value_parser = parse_light)]
    lights: Vec<Light>,
    /// A range for every point light: volumes then extrude only as far as the light reaches.
    #[arg(long)]
    range: Option<f32>,
    /// zfail (sides and caps, right wherever the camera is) or zpass (sides only).
    #[arg(long, value_enum, default_value = "zfail")]
    caps: CapsArg,
    /// Every face casts: for open meshes, leaves, single-sided walls, scans with holes.
    #[arg(long)]
    two_sided: bool,
    /// Silhouette method (default: whichever is faster for the mesh).
    #[arg(long, value_enum)]
    silhouette: Option<SilhouetteArg>,
    /// Position welding: `exact`, `off`, or a tolerance relative to the bounding-box diagonal.
    #[arg(long, default_value = "exact", value_parser = |s: &str| s.parse::<Weld>().map_err(|e| e.to_string()))]
    weld: Weld,
    /// Write the volumes as Wavefront OBJ with homogeneous `v x y z w` lines.
    #[arg(long)]
    obj: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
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
    let mut casting = if args.two_sided { Casting::TwoSided } else { Casting::Auto };
    if !d.closed && !args.two_sided {
        eprintln!(
            "warning: {} is not closed ({} boundary, {} non-manifold, {} inconsistent edges); casting two-sided so no shadow is lost",
            args.mesh.display(),
            d.boundary_edges,
            d.non_manifold_edges,
            d.inconsistent_edges
        );
        casting = Casting::TwoSided;
    } else if d.closed && d.signed_volume < 0.0 {
        eprintln!(
            "warning: {} is wound inward (signed volume {:.6}); the volumes are right but face inward, and caps lie on the lit side",
            args.mesh.display(),
            d.signed_volume
        );
    }
    let options = VolumeOptions {
        casting,
        caps: match args.caps {
            CapsArg::Zfail => Caps::ZFail,
            CapsArg::Zpass => Caps::ZPass,
        },
        extrusion: if args.range.is_some() { Extrusion::ToRange } else { Extrusion::Infinite },
        silhouette: match args.silhouette {
            None => SilhouetteMethod::Auto,
            Some(SilhouetteArg::Linear) => SilhouetteMethod::Linear,
            Some(SilhouetteArg::Clustered) => SilhouetteMethod::Clustered,
        },
        ..Default::default()
    };
    let lights: Vec<Light> = args
        .lights
        .iter()
        .map(|light| match args.range {
            Some(range) if !light.is_directional() => light.with_range(range),
            _ => Ok(*light),
        })
        .collect::<Result<_, _>>()?;

    let mut scratch = VolumeScratch::new();
    let mut volumes = Vec::with_capacity(lights.len());
    let mut stats: Vec<VolumeStats> = Vec::with_capacity(lights.len());
    for light in &lights {
        let options =
            if light.range().is_none() { VolumeOptions { extrusion: Extrusion::Infinite, ..options } } else { options };
        let mut volume = VolumeBuffers::new();
        stats.push(caster.build(light, &options, &mut scratch, &mut volume)?);
        volumes.push(volume);
    }
    if let Some(path) = &args.obj {
        write_output(path, |out| write_obj(out, &volumes))?;
    }

    if args.json {
        let lights_json: Vec<_> = lights
            .iter()
            .zip(&stats)
            .map(|(light, s)| {
                json!({
                    "light": light.homogeneous().to_array(),
                    "range": light.range(),
                    "casting": format!("{:?}", s.casting),
                    "clustered": s.clustered,
                    "silhouette_edges": s.silhouette_edges,
                    "side_triangles": s.side_triangles,
                    "near_cap_triangles": s.near_cap_triangles,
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
            "timings_ms": {
                "load": milliseconds(loaded.load),
                "weld": milliseconds(loaded.weld),
                "prepare": milliseconds(prepare),
            },
            "lights": lights_json,
        });
        println!("{value}");
    } else {
        println!("{}: {} triangles, {}", args.mesh.display(), d.triangles, if d.closed { "closed" } else { "open" });
        for (light, s) in lights.iter().zip(&stats) {
            println!(
                "  light {:?}: {} silhouette edges, {} side + {} far cap + {} near cap triangles, {} exact facing tests, {:.3} ms",
                light.homogeneous().to_array(),
                s.silhouette_edges,
                s.side_triangles,
                s.far_cap_triangles,
                s.near_cap_triangles,
                s.exact_facing_fallbacks,
                milliseconds(s.timings.facing + s.timings.silhouette + s.timings.extrude)
            );
        }
    }
    Ok(ExitCode::SUCCESS)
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
