//! `shadow-volume demo [--out demo.png]`: the embedded bunny on a ground plane, one point and
//! one directional light, both methods; prints a table and writes a picture: per light the
//! z-fail run shaded and its diff against truth, labelled with the method, the light and the
//! figures, the mismatched pixels ringed.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use glam::Vec3;
use shadow_volume::Casting;
use shadow_volume::Light;
use shadow_volume::caster::ShadowCaster;
use shadow_volume::mesh::obj::parse_obj;
use shadow_volume::mesh::weld::{Weld, weld};
use shadow_volume::verify::compare::{Method, PixelClass, ProjectionKind, View};
use shadow_volume::verify::run::{VerifyOutcome, bounds_radius, default_camera, default_ground_y, ground_quad, verify};

use super::label::{Canvas, GLYPH};
use super::verify::{render_rgb, write_png};
use super::{CliError, milliseconds};

const BUNNY: &[u8] = include_bytes!("../../fixtures/bunny.obj");

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Where to write the picture.
    #[arg(long, default_value = "demo.png")]
    out: PathBuf,
    #[arg(long, default_value_t = 384)]
    width: u32,
    #[arg(long, default_value_t = 288)]
    height: u32,
}

pub fn run(args: DemoArgs) -> Result<ExitCode, CliError> {
    let mesh = weld(&parse_obj(BUNNY, "bunny.obj")?, Weld::Exact)?.mesh;
    let caster = ShadowCaster::new(&mesh);
    let bounds = mesh.bounds();
    let radius = bounds_radius(&bounds) as f32;
    let ground = ground_quad(bounds.center(), radius * 60.0, default_ground_y(&bounds))?;
    let (eye, target) = default_camera(&bounds);
    let view = View::look_at(
        eye,
        target,
        Vec3::Y,
        45f32.to_radians(),
        radius * 0.05,
        radius * 1000.0,
        ProjectionKind::ReverseZ,
        args.width,
        args.height,
    );
    let lights = [
        ("point", Light::point(bounds.center() + Vec3::new(-0.6, 2.2, 0.4) * radius)?),
        ("directional", Light::directional(Vec3::new(0.5, -1.0, -0.3))?),
    ];
    outln!("bunny: {} triangles, closed: {}", mesh.triangles().len(), caster.is_closed());
    outln!(
        "{:<12} {:<6} {:>9} {:>9} {:>9} {:>7} {:>7} {:>6} {:>9} {:>9} {:>9}",
        "light",
        "method",
        "silhouette",
        "triangles",
        "covered",
        "false%",
        "leak%",
        "gross",
        "depth ms",
        "volume ms",
        "truth ms"
    );
    let mut rows = Vec::new();
    let mut gross_total = 0;
    for (name, light) in &lights {
        for method in [Method::ZFail, Method::ZPass] {
            let o = verify(&caster, Some(&ground), light, &view, method, Casting::Auto)
                .map_err(|e| CliError(e.to_string()))?;
            let f = o.figures;
            gross_total += f.gross;
            outln!(
                "{:<12} {:<6} {:>10} {:>9} {:>9} {:>7.3} {:>7.3} {:>6} {:>9.2} {:>9.2} {:>9.2}",
                name,
                if method == Method::ZFail { "zfail" } else { "zpass" },
                o.stats.silhouette_edges,
                o.stats.side_triangles + o.stats.far_cap_triangles + o.stats.near_cap_triangles,
                f.covered,
                f.false_shadow_percent(),
                f.leak_percent(),
                f.gross,
                milliseconds(o.timings.depth_pass),
                milliseconds(o.timings.volume_pass),
                milliseconds(o.timings.truth)
            );
            if method == Method::ZFail {
                let mut rgb = render_rgb(&o, args.width, args.height, light, mesh.triangles().len(), radius * 0.5);
                annotate(&mut rgb, args.width as usize, args.height as usize, name, &o);
                rows.push(rgb);
            }
        }
    }
    // One row per light: shaded scene and diff side by side.
    let (w, h) = (args.width, args.height);
    write_png(&args.out, &rows.concat(), w, h * rows.len() as u32)?;
    outln!(
        "wrote {} (left: shaded with the stencil shadow mask; right: diff, leaks red, false shadows blue; mismatches ringed yellow)",
        args.out.display()
    );
    outln!("gross mismatches in all runs: {gross_total}");
    Ok(ExitCode::SUCCESS)
}

/// Where a mismatched pixel's ring goes: this far from it, in pixels.
pub const RING_RADIUS: f32 = 4.0;
/// The rings' colour.
pub const RING: [u8; 3] = [255, 220, 0];
/// Labels: white text on a dark box.
const TEXT: [u8; 3] = [255, 255, 255];
const TEXT_BACKGROUND: [u8; 3] = [20, 22, 28];

/// Labels one row of the picture (the shaded panel and the diff of `light`'s z-fail run, each
/// `width` × `height`, side by side) with the method, the light and the figures, and rings the
/// mismatched pixels in both panels so that single pixels show at 1:1.
fn annotate(rgb: &mut [u8], width: usize, height: usize, light: &str, o: &VerifyOutcome) {
    let f = o.figures;
    let mismatched: Vec<bool> =
        o.classes.iter().map(|c| matches!(c, PixelClass::Leak | PixelClass::FalseShadow)).collect();
    let mut canvas = Canvas { rgb, width: 2 * width };
    for x in [0, width] {
        canvas.ring_marks((x, 0, width, height), &mismatched, RING_RADIUS, RING);
    }
    // Titles at twice the font size where the panel is wide enough for them.
    let scale = if width >= 300 { 2 } else { 1 };
    let (line, title) = ((GLYPH.1 + 3) * scale, |s: &str| s.to_uppercase());
    let (left, right) = (4, width + 4);
    canvas.label(left, 4, &title(&format!("{light} light, z-fail")), scale, TEXT, TEXT_BACKGROUND);
    canvas.label(left, 4 + line + 2, "SHADED WITH THE STENCIL MASK", 1, TEXT, TEXT_BACKGROUND);
    canvas.label(right, 4, "DIFF VS RAY-TRACED TRUTH", scale, TEXT, TEXT_BACKGROUND);
    let figures = format!(
        "LEAK {} ({:.3}%) RED, FALSE {} ({:.3}%) BLUE",
        f.leak,
        f.leak_percent(),
        f.false_shadow,
        f.false_shadow_percent()
    );
    canvas.label(right, 4 + line + 2, &figures, 1, TEXT, TEXT_BACKGROUND);
    let bottom = height.saturating_sub(GLYPH.1 + 4);
    let rings = format!("GROSS {}, {} MISMATCHED PX RINGED", f.gross, f.false_shadow + f.leak);
    canvas.label(right, bottom, &rings, 1, RING, TEXT_BACKGROUND);
}
