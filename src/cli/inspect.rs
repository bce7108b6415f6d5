//! `shadow-volume inspect <MESH> [--weld exact|off|EPS] [--json]`

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use serde_json::json;
use shadow_volume::mesh::weld::Weld;
use shadow_volume::topology::{MeshDiagnostics, Topology};

use super::{CliError, load_and_weld, milliseconds};

#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The mesh file (.obj, .gltf, .glb or .off).
    mesh: PathBuf,
    /// Position welding: `exact`, `off`, or a tolerance relative to the bounding-box diagonal.
    #[arg(long, default_value = "exact", value_parser = |s: &str| s.parse::<Weld>().map_err(|e| e.to_string()))]
    weld: Weld,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(args: InspectArgs) -> Result<ExitCode, CliError> {
    let loaded = load_and_weld(&args.mesh, args.weld)?;
    let start = Instant::now();
    let topology = Topology::build(&loaded.mesh);
    let topology_time = start.elapsed();
    let d = MeshDiagnostics::compute(&loaded.mesh, &topology, loaded.vertices_before_weld, loaded.collapsed_triangles);
    if args.json {
        let value = json!({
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
            "timings_ms": {
                "load": milliseconds(loaded.load),
                "weld": milliseconds(loaded.weld),
                "topology": milliseconds(topology_time),
            },
        });
        println!("{value}");
    } else {
        println!("{}", args.mesh.display());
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
            println!("  {name:<22} {value}");
        }
        println!(
            "  timings                load {:.2} ms, weld {:.2} ms, topology {:.2} ms",
            milliseconds(loaded.load),
            milliseconds(loaded.weld),
            milliseconds(topology_time)
        );
    }
    Ok(ExitCode::SUCCESS)
}
