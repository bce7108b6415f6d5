//! `shadow-volume compare <MESH> [--light ...] [--camera ...] [--size WxH] [--resolutions ...]
//! [--json] [--plot OUT.svg]`: run time against error for shadow volumes and shadow maps, all
//! against one ray-traced truth at the camera's resolution.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Args;
use glam::Vec3;
use serde_json::json;
use shadow_volume::Light;
use shadow_volume::caster::{ShadowCaster, VolumeOptions, VolumeScratch};
use shadow_volume::mesh::weld::Weld;
use shadow_volume::verify::compare::{Figures, Method, ProjectionKind, View, depth_pass, volume_pass};
use shadow_volume::verify::raster::Framebuffer;
use shadow_volume::verify::run::{
    choose_method, default_camera, default_ground_y, default_light, figures_against_truth, ground_quad, scene_mesh,
    verify_with,
};
use shadow_volume::verify::shadow_map::{
    Bias, DEFAULT_CASCADES, Filter, PRACTICAL_SPLIT_LAMBDA, Pcf, ShadowMap, ShadowMapError,
};
use shadow_volume::verify::truth::{DepthRange, RayScene, TruthParams, shadow_truth};
use shadow_volume::volume::{Caps, VolumeBuffers};

use super::verify::{CameraArg, parse_camera, parse_size};
use super::{CliError, load_and_weld, milliseconds, parse_light};

/// Timed runs per method; the median is reported.
const RUNS: usize = 5;

/// Slope factors tried once per scene (at 1024², no PCF) to pick the shadow maps' bias.
const SLOPE_CANDIDATES: [f32; 6] = [0.5, 1.0, 1.5, 2.0, 3.0, 4.0];

fn parse_resolution(text: &str) -> Result<u32, String> {
    match text.trim().parse::<u32>() {
        Ok(v) if (1..=shadow_volume::verify::shadow_map::MAX_RESOLUTION).contains(&v) => Ok(v),
        _ => Err(format!("resolution {text:?} is not in 1..=8192")),
    }
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The mesh file (.obj, .gltf, .glb or .off), set on a ground plane.
    mesh: PathBuf,
    /// `point:X,Y,Z` or `dir:X,Y,Z` (default: a point light above the mesh).
    #[arg(long, value_parser = parse_light)]
    light: Option<Light>,
    /// `eye=X,Y,Z,target=X,Y,Z[,up=X,Y,Z][,fov=DEG][,near=N]` (default: framed from the bounds).
    #[arg(long, value_parser = parse_camera)]
    camera: Option<CameraArg>,
    #[arg(long, default_value = "512x384", value_parser = parse_size)]
    size: (u32, u32),
    /// Shadow-map resolutions, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "512,1024,2048,4096,8192", value_parser = parse_resolution)]
    resolutions: Vec<u32>,
    #[arg(long)]
    json: bool,
    /// Write time against error as an SVG plot (log scales).
    #[arg(long)]
    plot: Option<PathBuf>,
    #[arg(long, default_value = "exact", value_parser = |s: &str| s.parse::<Weld>().map_err(|e| e.to_string()))]
    weld: Weld,
}

struct Row {
    method: String,
    resolution: Option<u32>,
    pcf: bool,
    time: Duration,
    figures: Figures,
    memory: usize,
}

fn median(mut times: Vec<Duration>) -> Duration {
    times.sort();
    times[times.len() / 2]
}

fn timed(mut run: impl FnMut() -> Result<(), CliError>) -> Result<Duration, CliError> {
    let mut times = Vec::with_capacity(RUNS);
    for _ in 0..RUNS {
        let start = Instant::now();
        run()?;
        times.push(start.elapsed());
    }
    Ok(median(times))
}

fn mismatch_percent(f: &Figures) -> f64 {
    100.0 * (f.false_shadow + f.leak) as f64 / f.covered.max(1) as f64
}

fn gross_percent(f: &Figures) -> f64 {
    100.0 * f.gross as f64 / f.covered.max(1) as f64
}

pub fn run(args: CompareArgs) -> Result<ExitCode, CliError> {
    let loaded = load_and_weld(&args.mesh, args.weld)?;
    let caster = ShadowCaster::new(&loaded.mesh);
    let bounds = loaded.mesh.bounds();
    let radius = (bounds.size().length() * 0.5).max(1e-6);
    let in_file = |e: &dyn std::fmt::Display| CliError(format!("{}: {e}", args.mesh.display()));
    let light = match args.light {
        Some(light) => light,
        None => default_light(&bounds).map_err(|e| in_file(&e))?,
    };
    let (eye, target, up, fov, near) = match args.camera {
        Some(c) => (c.eye, c.target, c.up, c.fov_degrees, c.near.unwrap_or(radius * 0.05)),
        None => {
            let (eye, target) = default_camera(&bounds);
            (eye, target, Vec3::Y, 45.0, radius * 0.05)
        }
    };
    let forward = target - eye;
    if forward.cross(up).length_squared() <= 1e-12 * forward.length_squared() * up.length_squared() {
        return Err(CliError("--camera: eye and target coincide, or up is parallel to the view".into()));
    }
    let (width, height) = args.size;
    let view = View::look_at(
        eye,
        target,
        up,
        fov.to_radians(),
        near,
        radius * 1000.0,
        ProjectionKind::ReverseZ,
        width,
        height,
    );
    let ground = ground_quad(bounds.center(), radius * 60.0, default_ground_y(&bounds)).map_err(|e| in_file(&e))?;
    let scene = scene_mesh(&caster, Some(&ground));
    let indices: Vec<u32> = scene.triangles().iter().flatten().copied().collect();

    let rays = RayScene::new(scene.positions(), scene.triangles()).map_err(|e| in_file(&e))?;
    let params = TruthParams {
        inverse_view_projection: view.view_projection().inverse(),
        depth_range: DepthRange::ZeroToOne,
        width,
        height,
        light: light.homogeneous(),
    };
    let truth = shadow_truth(&rays, &params).map_err(|e| in_file(&e))?;
    let mut rows = Vec::new();

    // Shadow volumes: error from one verified run, time of depth pass + build + stencil pass.
    let auto = choose_method(&caster, Some(&ground), &light, &view).map_err(|e| in_file(&e))?;
    let mut fb = Framebuffer::new(width, height)?;
    let (mut volume, mut scratch) = (VolumeBuffers::new(), VolumeScratch::new());
    for (name, method) in [("volume z-pass", Method::ZPass), ("volume z-fail", Method::ZFail), ("volume auto", auto)] {
        let outcome = verify_with(&caster, Some(&ground), &light, &view, method, &VolumeOptions::default())
            .map_err(|e| in_file(&e))?;
        let caps = if method == Method::ZPass { Caps::ZPass } else { Caps::ZFail };
        let options = VolumeOptions { caps, ..VolumeOptions::default() };
        let time = timed(|| {
            depth_pass(&mut fb, &view, scene.positions(), &indices)?;
            caster.build(&light, &options, &mut scratch, &mut volume).map_err(|e| in_file(&e))?;
            volume_pass(&mut fb, &view, &volume, method)?;
            Ok(())
        })?;
        let memory = size_of_val(volume.vertices()) + size_of_val(volume.indices()) + (width * height * 5) as usize;
        let name = if name == "volume auto" { format!("volume auto ({method:?})") } else { name.to_string() };
        rows.push(Row { method: name, resolution: None, pcf: false, time, figures: outcome.figures, memory });
    }

    // Shadow maps: one map object and camera buffer, reused by every row.
    let mut map = ShadowMap::new();
    let (mut camera_fb, mut mask) = (None, Vec::new());
    let occluders = caster.mesh().bounds();
    let shadow_distance = (bounds.center() - eye).length() + radius * 30.0;
    let render = |map: &mut ShadowMap, cascaded: bool, resolution: u32| -> Result<(), ShadowMapError> {
        if cascaded {
            let (c, l) = (DEFAULT_CASCADES, PRACTICAL_SPLIT_LAMBDA);
            map.render_cascades(
                &light,
                &view,
                shadow_distance,
                c,
                l,
                &occluders,
                scene.positions(),
                &indices,
                resolution,
            )
        } else {
            map.render(&light, &occluders, scene.positions(), &indices, resolution)
        }
    };
    let mut measure = |map: &mut ShadowMap, cascaded: bool, resolution: u32, filter: &Filter, time: bool| {
        let mut run = || -> Result<(), CliError> {
            render(map, cascaded, resolution)?;
            map.shadow_view(&view, scene.positions(), &indices, filter, &mut camera_fb, &mut mask)?;
            Ok(())
        };
        let time = if time { timed(&mut run)? } else { run().map(|_| Duration::ZERO)? };
        let (figures, _, _) = figures_against_truth(&rays, &params, &truth, &mask).map_err(|e| in_file(&e))?;
        Ok::<_, CliError>((time, figures))
    };
    // The bias, tuned once for the scene: the fewest mismatches at 1024² without PCF.
    let mut best = (usize::MAX, Bias::default());
    for slope in SLOPE_CANDIDATES {
        let bias = Bias { constant: 1.0, slope };
        let (_, f) = measure(&mut map, false, 1024, &Filter { bias, pcf: Pcf::Off }, false)?;
        if f.false_shadow + f.leak < best.0 {
            best = (f.false_shadow + f.leak, bias);
        }
    }
    let bias = best.1;
    let kinds: &[(bool, &str)] = if light.is_directional() {
        &[(false, "shadow map"), (true, "cascaded shadow map")]
    } else {
        &[(false, "shadow map")]
    };
    for &(cascaded, name) in kinds {
        for &resolution in &args.resolutions {
            for pcf in [Pcf::Off, Pcf::Box3] {
                // A fresh map per row, so its memory is that of this resolution alone.
                map = ShadowMap::new();
                let (time, figures) = measure(&mut map, cascaded, resolution, &Filter { bias, pcf }, true)?;
                // The camera's depth, stencil and primitive ids.
                let memory = map.memory_bytes() + (width * height * 9) as usize;
                let method = format!("{name} ({:?})", map.layout()).to_lowercase();
                rows.push(Row { method, resolution: Some(resolution), pcf: pcf != Pcf::Off, time, figures, memory });
            }
        }
    }

    let covered = rows[0].figures.covered;
    let truth_shadowed = rows[0].figures.truth_shadowed;
    if let Some(path) = &args.plot {
        plot(path, &rows)?;
    }
    if args.json {
        let rows: Vec<_> = rows
            .iter()
            .map(|r| {
                json!({
                    "method": r.method, "resolution": r.resolution, "pcf": r.pcf,
                    "time_ms": milliseconds(r.time), "mismatch_percent": mismatch_percent(&r.figures),
                    "gross_percent": gross_percent(&r.figures), "leak_percent": r.figures.leak_percent(),
                    "false_shadow_percent": r.figures.false_shadow_percent(), "memory_bytes": r.memory,
                })
            })
            .collect();
        let bias = json!({"constant_texels": bias.constant, "slope_texels": bias.slope});
        println!("{}", json!({"covered": covered, "truth_shadowed": truth_shadowed, "bias": bias, "rows": rows}));
    } else {
        println!(
            "{}: {width}x{height}, covered {covered} px, truth shadowed {truth_shadowed} px; shadow-map bias {} + {} tan(θ) texels (tuned at 1024², no PCF); times are medians of {RUNS}",
            args.mesh.display(),
            bias.constant,
            bias.slope
        );
        println!(
            "{:<34} {:>6} {:>4} {:>10} {:>10} {:>8} {:>8} {:>8} {:>12}",
            "method", "res", "pcf", "time ms", "mismatch%", "gross%", "leak%", "false%", "memory B"
        );
        for r in &rows {
            println!(
                "{:<34} {:>6} {:>4} {:>10.2} {:>10.4} {:>8.4} {:>8.4} {:>8.4} {:>12}",
                r.method,
                r.resolution.map_or("-".to_string(), |v| v.to_string()),
                if r.pcf { "3x3" } else { "-" },
                milliseconds(r.time),
                mismatch_percent(&r.figures),
                gross_percent(&r.figures),
                r.figures.leak_percent(),
                r.figures.false_shadow_percent(),
                r.memory
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Time against mismatch, both on log scales; a zero mismatch is drawn at the floor.
fn plot(path: &std::path::Path, rows: &[Row]) -> Result<(), CliError> {
    use plotters::prelude::*;
    const FLOOR: f64 = 1e-3;
    let point = |r: &Row| (milliseconds(r.time).max(1e-3), mismatch_percent(&r.figures).max(FLOOR));
    let (mut t_max, mut e_max) = (1.0f64, 1.0f64);
    let (mut t_min, mut e_min) = (f64::MAX, FLOOR);
    for r in rows {
        let (t, e) = point(r);
        (t_min, t_max, e_max) = (t_min.min(t), t_max.max(t), e_max.max(e));
        e_min = e_min.min(e);
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 600)).into_drawing_area();
        let fail = |e: &dyn std::fmt::Display| CliError(format!("plot: {e}"));
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Run time against error (vs ray-traced truth)", ("sans-serif", 22))
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d((t_min * 0.7..t_max * 1.4).log_scale(), (e_min * 0.7..e_max * 1.4).log_scale())
            .map_err(|e| fail(&e))?;
        chart
            .configure_mesh()
            .x_desc("time per frame (ms, median)")
            .y_desc("mismatch (% of covered pixels)")
            .draw()
            .map_err(|e| fail(&e))?;
        type Member = fn(&Row) -> bool;
        let groups: [(&str, RGBColor, Member); 4] = [
            ("shadow volumes", RGBColor(200, 30, 30), |r| r.resolution.is_none()),
            ("shadow map", RGBColor(30, 90, 200), |r| {
                r.resolution.is_some() && !r.pcf && !r.method.starts_with("casc")
            }),
            ("shadow map + PCF 3x3", RGBColor(20, 160, 90), |r| {
                r.resolution.is_some() && r.pcf && !r.method.starts_with("casc")
            }),
            ("cascaded (4)", RGBColor(150, 60, 170), |r| r.method.starts_with("casc")),
        ];
        for (label, color, member) in groups {
            let points: Vec<(f64, f64)> = rows.iter().filter(|r| member(r)).map(point).collect();
            if points.is_empty() {
                continue;
            }
            if label != "shadow volumes" {
                chart.draw_series(LineSeries::new(points.clone(), color.stroke_width(2))).map_err(|e| fail(&e))?;
            }
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 5, color.filled())))
                .map_err(|e| fail(&e))?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 8, y), 5, color.filled()));
        }
        for r in rows {
            let text = match r.resolution {
                Some(v) => v.to_string(),
                None => r.method.trim_start_matches("volume ").to_string(),
            };
            let (t, e) = point(r);
            chart
                .draw_series(std::iter::once(Text::new(text, (t * 1.05, e * 1.08), ("sans-serif", 12))))
                .map_err(|e| fail(&e))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    super::write_output(path, |out| out.write_all(svg.as_bytes()))
}
