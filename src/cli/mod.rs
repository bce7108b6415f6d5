//! Subcommands and what they share: typed errors, light parsing, mesh loading with timings,
//! and the one path all terminal output takes.

/// `println!` for the commands: everything printed to stdout goes through [`print_stdout`], so
/// a closed pipe (`shadow-volume inspect x.svol | head -1`) never panics.
macro_rules! outln {
    ($($arg:tt)*) => { $crate::cli::print_stdout(format_args!("{}\n", format_args!($($arg)*))) };
}

/// `print!` through [`print_stdout`].
macro_rules! out {
    ($($arg:tt)*) => { $crate::cli::print_stdout(format_args!($($arg)*)) };
}

/// `eprintln!` through [`print_stderr`], which never panics either.
macro_rules! errln {
    ($($arg:tt)*) => { $crate::cli::print_stderr(format_args!("{}\n", format_args!($($arg)*))) };
}

mod bake;
mod compare;
mod demo;
mod inspect;
mod merge;
mod repair;
mod verify;

use std::fmt;
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use glam::Vec3;
use shadow_volume::Light;
use shadow_volume::mesh::repair::{RepairOptions, RepairReport, repair};
use shadow_volume::mesh::weld::{Weld, weld};
use shadow_volume::mesh::{Mesh, load_path};

#[derive(Debug, Parser)]
#[command(name = "shadow-volume", version, about = "Stencil shadow volumes: inspect, bake and verify.")]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print mesh diagnostics (OBJ, glTF, GLB, OFF), or check a .svol bake (exit 0 valid, 1 corrupt, 2 unreadable).
    Inspect(inspect::InspectArgs),
    /// Build shadow volumes for lights and export them (.svol, GLB, OBJ).
    Bake(bake::BakeArgs),
    /// Join .svol bakes (for example the shards of `bake --shard`) into one.
    Merge(merge::MergeArgs),
    /// Render a volume with the CPU stencil rasterizer and compare it with ray-traced truth.
    Verify(verify::VerifyArgs),
    /// Time against error: shadow volumes and shadow maps against ray-traced truth, as a table, JSON or a plot.
    Compare(compare::CompareArgs),
    /// Fill a mesh's holes and fix its winding, so that a scan casts one-sided; write OBJ or GLB.
    Repair(repair::RepairCommandArgs),
    /// Bake and verify an embedded scene (the bunny on a ground plane), write demo.png.
    Demo(demo::DemoArgs),
}

pub fn run(cli: Cli) -> Result<ExitCode, CliError> {
    match cli.command {
        Command::Inspect(args) => inspect::run(args),
        Command::Bake(args) => bake::run(args),
        Command::Merge(args) => merge::run(args),
        Command::Verify(args) => verify::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Repair(args) => repair::run(args),
        Command::Demo(args) => demo::run(args),
    }
}

/// A failure reported as one line on stderr, with exit code 2.
#[derive(Debug)]
pub struct CliError(pub String);

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl<E: std::error::Error> From<E> for CliError {
    fn from(error: E) -> CliError {
        // One line: error chains are joined.
        let mut message = error.to_string();
        let mut source = error.source();
        while let Some(cause) = source {
            let text = cause.to_string();
            if !message.contains(&text) {
                message.push_str(": ");
                message.push_str(&text);
            }
            source = cause.source();
        }
        CliError(message.replace('\n', " "))
    }
}

/// A light as written on the command line: `point:X,Y,Z` or `dir:X,Y,Z` (the direction the
/// light travels; `dir:0,-1,0` shines straight down).
pub fn parse_light(text: &str) -> Result<Light, String> {
    let (kind, rest) =
        text.split_once(':').ok_or_else(|| format!("light {text:?}: expected point:X,Y,Z or dir:X,Y,Z"))?;
    let v = parse_vec3(rest).map_err(|e| format!("light {text:?}: {e}"))?;
    match kind {
        "point" => Light::point(v),
        "dir" => Light::directional(v),
        other => return Err(format!("light {text:?}: unknown kind {other:?}, expected point or dir")),
    }
    .map_err(|e| format!("light {text:?}: {e}"))
}

/// `X,Y,Z` as three finite numbers.
pub fn parse_vec3(text: &str) -> Result<Vec3, String> {
    let parts: Vec<&str> = text.split(',').collect();
    let [x, y, z] = parts.as_slice() else {
        return Err(format!("expected three comma-separated numbers, got {text:?}"));
    };
    let number = |s: &str| -> Result<f32, String> {
        let value: f32 = s.trim().parse().map_err(|_| format!("{s:?} is not a number"))?;
        if value.is_finite() { Ok(value) } else { Err(format!("{s:?} is not finite")) }
    };
    Ok(Vec3::new(number(x)?, number(y)?, number(z)?))
}

/// A mesh loaded and welded (and repaired, if asked), with what it took.
pub struct LoadedMesh {
    pub mesh: Mesh,
    pub vertices_before_weld: usize,
    pub collapsed_triangles: usize,
    pub load: Duration,
    pub weld: Duration,
    /// What [`load_and_prepare`] repaired, if it was asked to.
    pub repair: Option<RepairReport>,
    pub repair_time: Duration,
}

/// `--fill-holes` and `--orient`: mesh repair after welding, for the commands that load a mesh.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct RepairArgs {
    /// Fill holes (each boundary loop triangulated on its best-fit plane; loops that are not
    /// simple there stay open), so that a scan can cast one-sided. See `repair`.
    #[arg(long)]
    pub fill_holes: bool,
    /// Make the winding consistent across each component and turn closed components outward.
    #[arg(long)]
    pub orient: bool,
}

impl RepairArgs {
    /// The repairs asked for; `None` for none.
    pub fn options(self) -> Option<RepairOptions> {
        (self.fill_holes || self.orient).then_some(RepairOptions { fill_holes: self.fill_holes, orient: self.orient })
    }
}

/// [`load_and_weld`], then the repairs `steps` asks for.
pub fn load_and_prepare(path: &Path, mode: Weld, steps: RepairArgs) -> Result<LoadedMesh, CliError> {
    let mut loaded = load_and_weld(path, mode)?;
    if let Some(options) = steps.options() {
        let start = Instant::now();
        let (mesh, report) = repair(&loaded.mesh, &options);
        loaded.repair_time = start.elapsed();
        loaded.mesh = mesh;
        loaded.repair = Some(report);
    }
    Ok(loaded)
}

pub fn load_and_weld(path: &Path, mode: Weld) -> Result<LoadedMesh, CliError> {
    let start = Instant::now();
    let raw = load_path(path)?;
    let loaded = Instant::now();
    let welded = weld(&raw, mode).map_err(|e| CliError(format!("{}: {e}", path.display())))?;
    Ok(LoadedMesh {
        vertices_before_weld: raw.positions().len(),
        collapsed_triangles: welded.collapsed_triangles,
        mesh: welded.mesh,
        load: loaded - start,
        weld: loaded.elapsed(),
        repair: None,
        repair_time: Duration::ZERO,
    })
}

pub fn milliseconds(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Writes `path` atomically through a buffered writer: the file holds its old or its new
/// content, never a torn one.
pub fn write_output(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<(), CliError> {
    shadow_volume::bake::atomic::write_atomic(path, |file: &mut std::fs::File| {
        let mut writer = std::io::BufWriter::new(file);
        fill(&mut writer)?;
        writer.flush()
    })
    .map_err(|e: std::io::Error| CliError(format!("cannot write {}: {e}", path.display())))
}

/// The first error writing to stdout, after which further output is dropped. A reader that
/// goes away (`BrokenPipe`, as with `| head`) is no failure: the command runs on and keeps its
/// exit code. Any other error is reported by [`stdout_failure`].
static STDOUT_ERROR: Mutex<Option<std::io::Error>> = Mutex::new(None);

/// Writes to stdout (flushed, so errors surface at once) without ever panicking.
pub fn print_stdout(text: fmt::Arguments<'_>) {
    let mut error = STDOUT_ERROR.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    if error.is_some() {
        return;
    }
    let mut stdout = std::io::stdout().lock();
    if let Err(e) = stdout.write_fmt(text).and_then(|()| stdout.flush()) {
        *error = Some(e);
    }
}

/// Writes to stderr, ignoring errors: there is nowhere left to report them.
pub fn print_stderr(text: fmt::Arguments<'_>) {
    let _ = std::io::stderr().lock().write_fmt(text);
}

/// A stdout error other than a closed pipe, which the command must not pass over in silence
/// (for instance a full disk behind `> file`).
pub fn stdout_failure() -> Option<String> {
    let error = STDOUT_ERROR.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    error
        .as_ref()
        .filter(|e| e.kind() != std::io::ErrorKind::BrokenPipe)
        .map(|e| format!("cannot write to stdout: {e}"))
}
