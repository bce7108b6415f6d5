//! `shadow-volume merge OUT.svol IN1.svol IN2.svol ... [--json]`: joins bakes (for example the
//! shards of `bake --shard`) into one file, written atomically. Every input is validated in full
//! first; a (mesh, light, options) entry baked twice is refused, since a loader would only ever
//! find one. A z-pass and a z-fail bake of one light are different entries and both kept.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use serde_json::json;
use shadow_volume::Light;
use shadow_volume::bake::svol::{BakeOptions, EntryToWrite, SvolFile, SvolWriter};

use super::CliError;

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The merged bake to write (may be one of the inputs: all are read before it is replaced).
    output: PathBuf,
    /// The bakes to join, in order; their entries keep this order.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// What identifies an entry: the mesh hash, the light's bits (range included) and the options
/// it was baked with.
fn key(mesh_hash: u64, light: &Light, options: BakeOptions) -> (u64, [u32; 4], Option<u32>, BakeOptions) {
    (mesh_hash, light.homogeneous().to_array().map(f32::to_bits), light.range().map(f32::to_bits), options)
}

pub fn run(args: MergeArgs) -> Result<ExitCode, CliError> {
    super::check_output_path("merge OUT", &args.output)?;
    let files: Vec<SvolFile> = args
        .inputs
        .iter()
        .map(|path| {
            SvolFile::open(path).map_err(|e| match e {
                e @ shadow_volume::bake::svol::SvolError::Io { .. } => CliError::from(e),
                e => CliError(format!(
                    "{}: invalid: {e}; run `shadow-volume inspect {}` for details",
                    path.display(),
                    path.display()
                )),
            })
        })
        .collect::<Result<_, _>>()?;
    let mut seen = HashMap::new();
    for (f, file) in files.iter().enumerate() {
        for entry in file.entries() {
            let light = entry.light();
            if let Some((g, j)) = seen.insert(key(entry.mesh_hash(), &light, entry.options()), (f, entry.index())) {
                let l = light.homogeneous();
                return Err(CliError(format!(
                    "input {} ({}) entry {} duplicates input {} ({}) entry {j}: both hold mesh {:#018x}, light ({}, {}, {}, {}){} and options {:?}; drop one input, or bake disjoint lights (bake --shard)",
                    f + 1,
                    args.inputs[f].display(),
                    entry.index(),
                    g + 1,
                    args.inputs[g].display(),
                    entry.mesh_hash(),
                    l.x,
                    l.y,
                    l.z,
                    l.w,
                    light.range().map(|r| format!(" range {r}")).unwrap_or_default(),
                    entry.options(),
                )));
            }
        }
    }
    // Streamed: one entry's copy at a time, not a second copy of every input.
    let total = seen.len();
    let mut writer = SvolWriter::create(&args.output, total)?;
    for entry in files.iter().flat_map(|file| file.entries()) {
        let volume = entry.to_volume_buffers();
        writer.push(&EntryToWrite {
            mesh_hash: entry.mesh_hash(),
            light: entry.light(),
            options: entry.options(),
            volume: &volume,
        })?;
    }
    writer.commit()?;
    let bytes = std::fs::metadata(&args.output).map(|m| m.len()).ok();
    if args.json {
        let value = json!({
            "output": args.output.display().to_string(),
            "entries": total,
            "bytes": bytes,
            "inputs": args.inputs.iter().zip(&files).map(|(p, f)| json!({
                "path": p.display().to_string(),
                "entries": f.len(),
            })).collect::<Vec<_>>(),
        });
        outln!("{value}");
    } else {
        outln!("wrote {}: {} entries from {} files", args.output.display(), total, files.len());
    }
    Ok(ExitCode::SUCCESS)
}
