//! `shadow-volume inspect <MESH> [--weld exact|off|EPS] [--json]` (for glTF, also its skins,
//! morph targets and animations), or
//! `shadow-volume inspect <FILE.svol> [--json]`: header, sections and checksums of a bake, which is
//! validated in full. Exit status for a bake: 0 valid, 1 invalid (corrupt), 2 unreadable.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use serde_json::json;
use shadow_volume::bake::svol::{self, SvolError, SvolFile};
use shadow_volume::mesh::MeshError;
use shadow_volume::mesh::gltf::load_gltf_scene;
use shadow_volume::mesh::load::Format;
use shadow_volume::mesh::weld::Weld;
use shadow_volume::topology::{MeshDiagnostics, Topology};
use shadow_volume::volume::{Caps, EdgeBalance};

use super::{CliError, load_and_weld, milliseconds};

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The mesh file (.obj, .gltf, .glb or .off), or a .svol bake.
    mesh: PathBuf,
    /// Position welding: `exact`, `off`, or a tolerance relative to the bounding-box diagonal.
    #[arg(long, default_value = "exact", allow_hyphen_values = true, value_parser = super::parse_weld)]
    weld: Weld,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(args: InspectArgs) -> Result<ExitCode, CliError> {
    if is_svol(&args.mesh) {
        return Ok(inspect_svol(&args.mesh, args.json));
    }
    let loaded = load_and_weld(&args.mesh, args.weld)?;
    let start = Instant::now();
    let topology = Topology::build(&loaded.mesh);
    let topology_time = start.elapsed();
    let d = MeshDiagnostics::compute(&loaded.mesh, &topology, loaded.vertices_before_weld, loaded.collapsed_triangles);
    let animated = animated_summary(&args.mesh)?;
    if args.json {
        let mut value = diagnostics_json(&d);
        if let Some(summary) = &animated {
            value["skins"] = json!(
                summary
                    .skins
                    .iter()
                    .map(|(index, joints)| json!({ "index": index, "joints": joints }))
                    .collect::<Vec<_>>()
            );
            value["morph_targets"] = json!(
                summary
                    .morphs
                    .iter()
                    .map(|(mesh, targets)| json!({ "mesh": mesh, "targets": targets }))
                    .collect::<Vec<_>>()
            );
            value["animations"] = json!(
                summary
                    .animations
                    .iter()
                    .enumerate()
                    .map(|(index, (name, duration, channels))| {
                        json!({ "index": index, "name": name, "duration": duration, "channels": channels })
                    })
                    .collect::<Vec<_>>()
            );
        }
        value["timings_ms"] = json!({
            "load": milliseconds(loaded.load),
            "weld": milliseconds(loaded.weld),
            "topology": milliseconds(topology_time),
        });
        outln!("{value}");
    } else {
        outln!("{}", args.mesh.display());
        let rows: [(&str, String); 13] = [
            ("vertices", d.vertices.to_string()),
            ("welded vertices", d.welded_vertices.to_string()),
            ("triangles", d.triangles.to_string()),
            ("degenerate triangles", d.degenerate_triangles.to_string()),
            ("edges", d.edges.to_string()),
            ("boundary edges", d.boundary_edges.to_string()),
            ("non-manifold edges", d.non_manifold_edges.to_string()),
            ("inconsistent edges", d.inconsistent_edges.to_string()),
            ("components", d.components.to_string()),
            ("closed", d.closed.to_string()),
            ("euler characteristic", d.euler_characteristic.to_string()),
            ("genus", d.genus.map_or("-".into(), |g| g.to_string())),
            ("signed volume", format!("{:.6}", d.signed_volume)),
        ];
        for (name, value) in rows {
            outln!("  {name:<22} {value}");
        }
        if let Some(summary) = &animated {
            print_animated(summary);
        }
        outln!(
            "  timings                load {:.2} ms, weld {:.2} ms, topology {:.2} ms",
            milliseconds(loaded.load),
            milliseconds(loaded.weld),
            milliseconds(topology_time)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The diagnostics as the JSON keys `inspect` prints (and `repair` prints for its result).
pub fn diagnostics_json(d: &MeshDiagnostics) -> serde_json::Value {
    json!({
        "vertices": d.vertices,
        "welded_vertices": d.welded_vertices,
        "triangles": d.triangles,
        "degenerate_triangles": d.degenerate_triangles,
        "edges": d.edges,
        "boundary_edges": d.boundary_edges,
        "non_manifold_edges": d.non_manifold_edges,
        "inconsistent_edges": d.inconsistent_edges,
        "components": d.components,
        "closed": d.closed,
        "euler_characteristic": d.euler_characteristic,
        "genus": d.genus,
        "signed_volume": d.signed_volume,
    })
}

/// A `.svol` by extension, or a file of no mesh format that starts with the `.svol` magic.
fn is_svol(path: &Path) -> bool {
    if path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("svol")) {
        return true;
    }
    if Format::from_path(path).is_some() {
        return false;
    }
    let mut magic = [0u8; 8];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)).is_ok() && magic == svol::MAGIC
}

/// Prints the report (or the problem) and returns 0 valid, 1 invalid, 2 unreadable.
fn inspect_svol(path: &Path, as_json: bool) -> ExitCode {
    let shown = path.display().to_string();
    let refuse = |unreadable: bool, error: String, offset: Option<u64>, entry: Option<usize>| {
        let message = if unreadable { error.clone() } else { format!("{shown}: invalid: {error}") };
        errln!("shadow-volume: {message}");
        if as_json {
            let value = json!({
                "file": shown,
                "readable": !unreadable,
                "valid": false,
                "error": error,
                "offset": offset,
                "entry": entry,
            });
            outln!("{value}");
        }
        ExitCode::from(if unreadable { 2 } else { 1 })
    };
    let file = match SvolFile::open(path) {
        Ok(file) => file,
        Err(error) => {
            let unreadable = matches!(error, SvolError::Io { .. });
            return refuse(unreadable, error.to_string(), error.offset(), error.entry());
        }
    };
    // Checksums cannot tell a volume written with a hole; a z-fail volume must be closed.
    let mut balance = EdgeBalance::new();
    for entry in file.entries().filter(|e| e.options().caps == Caps::ZFail) {
        if let Err(open) = balance.check(entry.indices()) {
            let error = format!("entry {}: the z-fail volume is not closed: {open}", entry.index());
            return refuse(false, error, None, Some(entry.index()));
        }
    }
    let report = file.describe();
    if as_json {
        let hex = |x: u64| format!("{x:#018x}");
        let entries: Vec<_> = report
            .entries
            .iter()
            .map(|e| {
                json!({
                    "index": e.index,
                    "mesh_hash": hex(e.mesh_hash),
                    "light": e.light.homogeneous().to_array(),
                    "range": e.light.range(),
                    "caps": format!("{:?}", e.options.caps),
                    "casting": format!("{:?}", e.options.casting),
                    "extrusion": format!("{:?}", e.options.extrusion),
                    "bounds": e.bounds.map(|b| json!({ "min": b.min.to_array(), "max": b.max.to_array() })),
                    "vertices": e.vertex_count,
                    "side_indices": e.ranges.side_indices,
                    "far_cap_indices": e.ranges.far_cap_indices,
                    "near_cap_indices": e.ranges.near_cap_indices,
                    "sections": e.sections.iter().map(|s| json!({
                        "kind": s.kind.to_string(),
                        "offset": s.offset,
                        "bytes": s.len,
                        "checksum": hex(s.checksum),
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        let value = json!({
            "file": shown,
            "readable": true,
            "valid": true,
            "version": report.version,
            "file_size": report.file_size,
            "header_size": report.header_size,
            "flags": report.flags,
            "alignment": report.alignment,
            "header_checksum": hex(report.header_checksum),
            "table_checksum": hex(report.table_checksum),
            "entry_count": report.entry_count,
            "section_count": report.section_count,
            "provenance": report.provenance.map(|p| json!({
                "shard": { "index": p.shard_index, "count": p.shard_count },
                "lights": { "total": p.light_count, "first": p.first_light, "end": p.end_light, "digest": hex(p.lights_digest) },
                "instances": p.instances,
                "mesh_digest": hex(p.mesh_digest),
                "options_digest": hex(p.options_digest),
            })),
            "entries": entries,
        });
        outln!("{value}");
    } else {
        outln!("{shown}");
        out!("{report}");
        outln!("valid: every checksum, field, padding byte, vertex and index checked, every z-fail volume closed");
    }
    ExitCode::SUCCESS
}

/// What `inspect` lists of a glTF scene's deforming parts.
struct AnimatedSummary {
    /// (skin index, joint count)
    skins: Vec<(usize, usize)>,
    /// (mesh index in the file, morph target count), meshes with targets only.
    morphs: Vec<(usize, usize)>,
    /// (name, duration in seconds, channel count)
    animations: Vec<(Option<String>, f32, usize)>,
}

/// The skins, morph targets and animations of a glTF file (`None` for other formats). A scene
/// over the scene budget (it still loads as one mesh) is not summarised, and a note says so.
fn animated_summary(path: &Path) -> Result<Option<AnimatedSummary>, CliError> {
    if !matches!(Format::from_path(path), Some(Format::Gltf | Format::Glb)) {
        return Ok(None);
    }
    let scene = match load_gltf_scene(path) {
        Ok(scene) => scene,
        Err(error) if matches!(error.kind(), MeshError::SceneOverBudget { .. }) => {
            errln!("shadow-volume: note: skins, morph targets and animations not listed: {error}");
            return Ok(None);
        }
        Err(error) => return Err(CliError(error.to_string())),
    };
    Ok(Some(AnimatedSummary {
        skins: scene.skins().iter().map(|s| (s.index, s.joints.len())).collect(),
        morphs: scene
            .meshes
            .iter()
            .filter(|m| !m.morph_targets.is_empty())
            .map(|m| (m.index, m.morph_targets.len()))
            .collect(),
        animations: scene.animations().iter().map(|a| (a.name.clone(), a.duration, a.channels)).collect(),
    }))
}

fn print_animated(summary: &AnimatedSummary) {
    let skins: Vec<String> = summary.skins.iter().map(|(i, joints)| format!("skin {i}: {joints} joints")).collect();
    outln!("  {:<22} {}", "skins", if skins.is_empty() { "none".to_string() } else { skins.join(", ") });
    let morphs: Vec<String> = summary.morphs.iter().map(|(m, targets)| format!("mesh {m}: {targets}")).collect();
    outln!("  {:<22} {}", "morph targets", if morphs.is_empty() { "none".to_string() } else { morphs.join(", ") });
    outln!("  {:<22} {}", "animations", summary.animations.len());
    for (index, (name, duration, channels)) in summary.animations.iter().enumerate() {
        let name = name.as_deref().unwrap_or("(unnamed)");
        outln!("    {index} {name}: {duration:.3} s, {channels} channels");
    }
}
