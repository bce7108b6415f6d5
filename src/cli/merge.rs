//! `shadow-volume merge OUT.svol IN1.svol IN2.svol ... [--json]`: joins the shards of one bake
//! (`bake --shard`) into the whole bake, written atomically. Every input is validated in full
//! first, and their provenance must show they belong together: the same mesh, lights and
//! options, the same shard count, each shard once, and their blocks of lights tiling every
//! light. The inputs may come in any order; the output is laid out as the unsharded bake
//! (instance-major, lights in order), so it is the unsharded bake byte for byte.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use serde_json::json;
use shadow_volume::bake::svol::{self, EntryToWrite, Provenance, SvolError, SvolFile, SvolWriter, WriteOptions};

use super::CliError;

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The merged bake to write (may be one of the inputs: all are read before it is replaced).
    output: PathBuf,
    /// The shards to join, in any order.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

pub fn run(args: MergeArgs) -> Result<ExitCode, CliError> {
    super::bake::remove_temp_files_on_signal();
    super::check_output_path("merge OUT", &args.output)?;
    let files: Vec<SvolFile> = args.inputs.iter().map(|path| open(path)).collect::<Result<_, _>>()?;
    let provenances = check_shards(&args.inputs, &files)?;
    let first = provenances[0];
    // Inputs in the order of their blocks of lights; within each instance, the blocks in turn.
    let mut order: Vec<usize> = (0..files.len()).collect();
    order.sort_by_key(|&f| provenances[f].first_light);
    let whole = first.whole();
    let total = whole.entry_count();
    let mut writer = SvolWriter::create_with(&args.output, total, WriteOptions::default().provenance(whole))?;
    // Streamed: one entry's copy at a time, not a second copy of every input.
    for instance in 0..whole.instances as usize {
        for &f in &order {
            let held = provenances[f].lights().len();
            for k in instance * held..(instance + 1) * held {
                let entry = files[f].entry(k).expect("validated: instances × lights entries");
                let volume = entry.to_volume_buffers();
                writer.push(&EntryToWrite {
                    mesh_hash: entry.mesh_hash(),
                    light: entry.light(),
                    options: entry.options(),
                    volume: &volume,
                })?;
            }
        }
    }
    writer.commit()?;
    let bytes = std::fs::metadata(&args.output).map(|m| m.len()).ok();
    if args.json {
        let value = json!({
            "output": args.output.display().to_string(),
            "entries": total,
            "bytes": bytes,
            "lights": whole.light_count,
            "instances": whole.instances,
            "inputs": args.inputs.iter().zip(&files).zip(&provenances).map(|((p, f), s)| json!({
                "path": p.display().to_string(),
                "entries": f.len(),
                "shard": { "index": s.shard_index, "count": s.shard_count },
                "lights": [s.first_light, s.end_light],
            })).collect::<Vec<_>>(),
        });
        outln!("{value}");
    } else {
        outln!(
            "wrote {}: {} entries ({} lights × {} instances) from {} shards",
            args.output.display(),
            total,
            whole.light_count,
            whole.instances,
            files.len()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn open(path: &Path) -> Result<SvolFile, CliError> {
    SvolFile::open(path).map_err(|e| match e {
        e @ SvolError::Io { .. } => CliError::from(e),
        SvolError::BadMagic { .. } | SvolError::Truncated { what: "magic", .. } => {
            CliError(format!("{}: not a .svol file: {}", path.display(), what_is(path)))
        }
        e => CliError(format!("{}: invalid .svol: {e}", path.display())),
    })
}

/// Each input's provenance, once they are known to be the shards of one bake; else the first
/// problem, naming the inputs.
fn check_shards(paths: &[PathBuf], files: &[SvolFile]) -> Result<Vec<Provenance>, CliError> {
    let name = |f: usize| format!("input {} ({})", f + 1, paths[f].display());
    let provenances: Vec<Provenance> = files
        .iter()
        .enumerate()
        .map(|(f, file)| {
            file.provenance().ok_or_else(|| {
                CliError(format!(
                    "{}: records no provenance (it was written without one), so nothing shows which bake it is a shard of; re-bake it with `shadow-volume bake`",
                    name(f)
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    let first = provenances[0];
    let differs = |what: &str, f: usize, a: String, b: String, fix: &str| {
        CliError(format!("{what} mismatch: {} has {b} but {} has {a}; {fix}", name(f), name(0)))
    };
    for (f, p) in provenances.iter().enumerate().skip(1) {
        if p.mesh_digest != first.mesh_digest || p.instances != first.instances {
            return Err(differs(
                "mesh",
                f,
                format!("mesh digest {:#018x} ({} instances)", first.mesh_digest, first.instances),
                format!("mesh digest {:#018x} ({} instances)", p.mesh_digest, p.instances),
                "these are bakes of different meshes (or welds, repairs, scene placements); merge only the shards of one bake",
            ));
        }
        if p.options_digest != first.options_digest {
            return Err(differs(
                "options",
                f,
                format!("options digest {:#018x}", first.options_digest),
                format!("options digest {:#018x}", p.options_digest),
                "the shards were baked with different --caps, --far-cap or --two-sided; re-bake them with the same options",
            ));
        }
        if p.light_count != first.light_count || p.lights_digest != first.lights_digest {
            return Err(differs(
                "light count",
                f,
                format!("{} lights (digest {:#018x})", first.light_count, first.lights_digest),
                format!("{} lights (digest {:#018x})", p.light_count, p.lights_digest),
                "the shards were baked from different lights (--light, --lights, --range); re-bake them from the same list",
            ));
        }
        if p.shard_count != first.shard_count {
            return Err(differs(
                "shard count",
                f,
                format!("shard {} of {}", first.shard_index, first.shard_count),
                format!("shard {} of {}", p.shard_index, p.shard_count),
                "the shards come from splits into different counts; merge the N shards of one --shard I/N split",
            ));
        }
    }
    for (f, p) in provenances.iter().enumerate() {
        if let Some(g) = provenances[..f].iter().position(|q| q.shard_index == p.shard_index) {
            return Err(CliError(format!(
                "{} duplicates {}: both are shard {} of {} (lights {}..{}); drop one of them",
                name(f),
                name(g),
                p.shard_index,
                p.shard_count,
                p.first_light,
                p.end_light
            )));
        }
    }
    let mut order: Vec<usize> = (0..files.len()).collect();
    order.sort_by_key(|&f| (provenances[f].first_light, provenances[f].end_light));
    let mut covered = 0u32;
    let mut previous: Option<usize> = None;
    for &f in &order {
        let p = provenances[f];
        if p.first_light < covered {
            let g = previous.expect("a block before this one");
            return Err(CliError(format!(
                "overlap: {} holds lights {}..{} and {} holds lights {}..{}: lights {}..{} would be baked twice; merge shards of one split",
                name(g),
                provenances[g].first_light,
                provenances[g].end_light,
                name(f),
                p.first_light,
                p.end_light,
                p.first_light,
                covered.min(p.end_light)
            )));
        }
        if p.first_light > covered {
            return Err(gap(covered, p.first_light, &first));
        }
        covered = p.end_light;
        previous = Some(f);
    }
    if covered < first.light_count {
        return Err(gap(covered, first.light_count, &first));
    }
    Ok(provenances)
}

fn gap(start: u32, end: u32, p: &Provenance) -> CliError {
    let missing = missing_shards(p, start, end);
    CliError(format!(
        "gap: no input holds lights {start}..{end} of the bake's {}{missing}; give every shard of the {}-way split",
        p.light_count, p.shard_count
    ))
}

/// The shards of the standard split that would hold lights `start..end`, as " (shard 1 of 3)".
fn missing_shards(p: &Provenance, start: u32, end: u32) -> String {
    let shards: Vec<String> = (0..p.shard_count)
        .filter(|&i| p.shard(i, p.shard_count).is_ok_and(|s| s.first_light < end && s.end_light > start))
        .map(|i| i.to_string())
        .collect();
    match shards.len() {
        0 => String::new(),
        1 => format!(" (shard {} of {})", shards[0], p.shard_count),
        _ => format!(" (shards {} of {})", shards.join(", "), p.shard_count),
    }
}

/// What a file that is not a `.svol` seems to be, from its first bytes.
fn what_is(path: &Path) -> String {
    let mut head = Vec::with_capacity(64);
    let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    if let Ok(file) = std::fs::File::open(path) {
        let _ = file.take(64).read_to_end(&mut head);
    }
    describe_bytes(&head, len)
}

/// What `head` (the first bytes of a file of `len` bytes) looks like.
fn describe_bytes(head: &[u8], len: u64) -> String {
    if len == 0 {
        return "the file is empty (0 bytes); was the bake interrupted before it wrote anything?".into();
    }
    if svol::MAGIC.starts_with(head) || head.starts_with(&svol::MAGIC[..4]) {
        return format!(
            "it starts like a .svol but is cut short or mangled after {} bytes (a truncated copy, or a text-mode transfer); re-copy it as binary or re-bake it",
            head.len().min(8)
        );
    }
    if head.starts_with(b"glTF") {
        return format!(
            "it is a GLB (binary glTF) file of {len} bytes, a mesh or the --glb copy of a bake; give the .svol bake (bake -o OUT.svol)"
        );
    }
    let text = head.iter().all(|&b| b.is_ascii_graphic() || b.is_ascii_whitespace());
    let trimmed = String::from_utf8_lossy(head);
    let trimmed = trimmed.trim_start();
    if text && trimmed.starts_with('{') {
        let kind = if trimmed.contains("\"asset\"") { "glTF JSON" } else { "JSON text" };
        return format!("it is {kind} ({len} bytes), not a bake; give the .svol that bake -o wrote");
    }
    if text && (trimmed.starts_with("OFF") || trimmed.starts_with("COFF") || trimmed.starts_with("NOFF")) {
        return format!(
            "it is an OFF mesh (text, {len} bytes), not a bake; bake it first: shadow-volume bake MESH --light ... -o OUT.svol"
        );
    }
    if text
        && trimmed
            .lines()
            .take(8)
            .any(|l| ["v ", "vn ", "f ", "o ", "g ", "mtllib ", "#"].iter().any(|p| l.starts_with(p)))
    {
        return format!(
            "it looks like an OBJ mesh (text, {len} bytes), not a bake; bake it first: shadow-volume bake MESH --light ... -o OUT.svol"
        );
    }
    if text {
        let line = trimmed.lines().next().unwrap_or("").chars().take(40).collect::<String>();
        return format!("it is text ({len} bytes) starting {line:?}, not a bake");
    }
    let shown: Vec<String> = head.iter().take(8).map(|b| format!("{b:02x}")).collect();
    format!(
        "it is a binary file of {len} bytes starting {}, not a bake (a .svol starts 53 56 4f 4c 0d 0a 1a 0a, \"SVOL\\r\\n\\x1a\\n\")",
        shown.join(" ")
    )
}

#[cfg(test)]
mod tests {
    use super::describe_bytes;

    #[test]
    fn files_that_are_not_bakes_are_named() {
        let cases: [(&[u8], u64, &str); 8] = [
            (b"", 0, "empty"),
            (b"glTF\x02\x00\x00\x00", 1000, "GLB"),
            (b"{\"asset\": {\"version\": \"2.0\"}}", 29, "glTF JSON"),
            (b"{\"lights\": []}", 14, "JSON text"),
            (b"OFF\n8 12 0\n", 11, "OFF mesh"),
            (b"# exported\nv 0 0 0\nv 1 0 0\n", 27, "OBJ mesh"),
            (b"\x89PNG\r\n\x1a\n\x00\x00", 4000, "89 50 4e 47 0d 0a 1a 0a"),
            (b"SVOL\n\x1a\n", 7, "cut short or mangled"),
        ];
        for (head, len, expect) in cases {
            let text = describe_bytes(head, len);
            assert!(text.contains(expect), "{expect}: {text}");
        }
    }
}
