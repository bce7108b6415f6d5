//! `shadow-volume repair <MESH> -o OUT.obj|OUT.glb [--weld exact|off|EPS] [--fill-holes]
//! [--orient] [--json]`: fills holes and fixes the winding (both when neither is named), writes
//! the result atomically, and reports what it did and the diagnostics of the result.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use serde_json::json;
use shadow_volume::bake::atomic::write_atomic;
use shadow_volume::bake::glb::write_mesh_glb;
use shadow_volume::mesh::weld::Weld;
use shadow_volume::mesh::write::write_obj;
use shadow_volume::topology::{MeshDiagnostics, Topology};

use super::inspect::diagnostics_json;
use super::{CliError, RepairArgs, load_and_prepare, milliseconds, write_output};

#[derive(Debug, Args)]
pub struct RepairCommandArgs {
    /// The mesh file (.obj, .gltf, .glb or .off).
    mesh: PathBuf,
    /// Where to write the repaired mesh: `.obj` or `.glb` (written atomically).
    #[arg(short = 'o', long = "output", value_name = "OUT.obj|OUT.glb")]
    output: PathBuf,
    /// Position welding: `exact`, `off`, or a tolerance relative to the bounding-box diagonal.
    #[arg(long, default_value = "exact", allow_hyphen_values = true, value_parser = super::parse_weld)]
    weld: Weld,
    #[command(flatten)]
    steps: RepairArgs,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// No progress bar (it is drawn only when stderr is a terminal, and never on stdout).
    #[arg(long, short = 'q')]
    quiet: bool,
}

#[derive(Clone, Copy)]
enum OutputFormat {
    Obj,
    Glb,
}

fn output_format(path: &Path) -> Result<OutputFormat, CliError> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("obj") => Ok(OutputFormat::Obj),
        Some("glb") => Ok(OutputFormat::Glb),
        _ => Err(CliError(format!("{}: the output must be .obj or .glb", path.display()))),
    }
}

pub fn run(args: RepairCommandArgs) -> Result<ExitCode, CliError> {
    let format = output_format(&args.output)?;
    super::check_output_path("-o", &args.output)?;
    let steps = if args.steps.fill_holes || args.steps.orient {
        args.steps
    } else {
        RepairArgs { fill_holes: true, orient: true }
    };
    // Two steps: load, weld and repair; then write.
    let progress = super::progress_bar(args.quiet, 2, "repair {bar:20} {pos}/{len}, {elapsed} elapsed: {msg}");
    super::progress_step(progress.as_ref(), format!("repairing {}", args.mesh.display()));
    let loaded = load_and_prepare(&args.mesh, args.weld, steps)?;
    super::progress_inc(progress.as_ref());
    super::progress_step(progress.as_ref(), format!("writing {}", args.output.display()));
    let report = loaded.repair.clone().unwrap_or_default();
    let write_start = Instant::now();
    match format {
        OutputFormat::Obj => write_output(&args.output, |out| write_obj(out, &loaded.mesh))?,
        OutputFormat::Glb => write_atomic(&args.output, |file| write_mesh_glb(&mut *file, &loaded.mesh))
            .map_err(|e| CliError(format!("{}: {e}", args.output.display())))?,
    }
    let write_time = write_start.elapsed();
    super::progress_done(progress);
    let topology = Topology::build(&loaded.mesh);
    let d = MeshDiagnostics::compute(&loaded.mesh, &topology, loaded.vertices_before_weld, loaded.collapsed_triangles);

    if args.json {
        let mut value = diagnostics_json(&d);
        value["mesh"] = json!(args.mesh.display().to_string());
        value["output"] = json!(args.output.display().to_string());
        value["holes_filled"] = json!(report.holes_filled);
        value["holes_refused"] = report
            .holes_refused
            .iter()
            .map(|h| {
                json!({
                    "index": h.index,
                    "vertices": h.vertices.len(),
                    "first_vertex": h.vertices.first(),
                    "reason": h.reason.to_string(),
                })
            })
            .collect();
        value["holes_filled_in_3d"] = json!(report.holes_filled_in_3d);
        value["triangles_added"] = json!(report.triangles_added);
        value["faces_flipped"] = json!(report.faces_flipped);
        value["components_turned_outward"] = json!(report.components_turned_outward);
        value["non_orientable_edges"] = json!(report.non_orientable_edges);
        value["timings_ms"] = json!({
            "load": milliseconds(loaded.load),
            "weld": milliseconds(loaded.weld),
            "repair": milliseconds(loaded.repair_time),
            "write": milliseconds(write_time),
        });
        outln!("{value}");
    } else {
        outln!(
            "{}: {} holes filled ({} in 3D, {} triangles added), {} refused, {} faces flipped, {} components turned outward",
            args.mesh.display(),
            report.holes_filled,
            report.holes_filled_in_3d,
            report.triangles_added,
            report.holes_refused.len(),
            report.faces_flipped,
            report.components_turned_outward
        );
        for hole in &report.holes_refused {
            outln!("  refused {hole}");
        }
        outln!(
            "  result: {} triangles, {}, {} boundary, {} non-manifold, {} inconsistent edges, signed volume {:.6}",
            d.triangles,
            if d.closed { "closed" } else { "open" },
            d.boundary_edges,
            d.non_manifold_edges,
            d.inconsistent_edges,
            d.signed_volume
        );
        outln!(
            "  wrote {} in {:.1} ms (repair {:.1} ms)",
            args.output.display(),
            milliseconds(write_time),
            milliseconds(loaded.repair_time)
        );
    }
    Ok(ExitCode::SUCCESS)
}
