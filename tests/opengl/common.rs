//! Shared by `tests/gl_reference.rs` and `benches/raster_vs_gl.rs`: the scene file the C
//! harness reads, and building and running the harness.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

use glam::Vec4;
use shadow_volume::verify::raster::{
    ClipControl, CompareFunc, CullMode, Framebuffer, RasterState, StencilFace, StencilOp, rasterize,
};

/// Path of the built reference renderer, or why there is none.
pub fn renderer() -> &'static Result<PathBuf, String> {
    static EXE: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    EXE.get_or_init(|| {
        let exe = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gl_stencil");
        let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/opengl/build.sh");
        let out = Command::new("bash")
            .arg(&script)
            .arg(&exe)
            .output()
            .map_err(|e| format!("cannot run {}: {e}", script.display()))?;
        if !out.status.success() {
            return Err(format!("building the GL harness failed:\n{}", String::from_utf8_lossy(&out.stderr)));
        }
        // A one-pixel probe: is there an llvmpipe context at all?
        let probe = Scene {
            width: 1,
            height: 1,
            clip_control: ClipControl::ZeroToOne,
            depth_clamp: false,
            clear_depth: 1.0,
            clear_stencil: 0,
            draws: vec![],
        };
        run_gl(&exe, &[&probe]).map(|_| exe)
    })
}

/// The renderer, or `None` after a skip notice; panics under CI (`CI` set), where skipping
/// would hide that the comparison never ran.
pub fn gl() -> Option<&'static PathBuf> {
    match renderer() {
        Ok(exe) => Some(exe),
        Err(why) if std::env::var_os("CI").is_some() => {
            panic!("CI is set but OpenGL (llvmpipe via EGL) is unavailable; run `bash .ci/install-gl`.\n{why}")
        }
        Err(why) => {
            eprintln!("SKIPPED: no OpenGL reference (run `bash .ci/install-gl` as root to enable): {why}");
            None
        }
    }
}

/// One draw call: its state and clip-space triangles.
pub struct Draw {
    pub state: RasterState,
    pub tris: Vec<[Vec4; 3]>,
}

/// A framebuffer clear followed by draws. Clip control and depth clamp are per scene (the
/// harness sets them once), so every draw's state must agree with them.
pub struct Scene {
    pub width: u32,
    pub height: u32,
    pub clip_control: ClipControl,
    pub depth_clamp: bool,
    pub clear_depth: f32,
    pub clear_stencil: u8,
    pub draws: Vec<Draw>,
}

pub fn gl_func(f: CompareFunc) -> u32 {
    match f {
        CompareFunc::Never => 0x0200,
        CompareFunc::Less => 0x0201,
        CompareFunc::Equal => 0x0202,
        CompareFunc::LessEqual => 0x0203,
        CompareFunc::Greater => 0x0204,
        CompareFunc::NotEqual => 0x0205,
        CompareFunc::GreaterEqual => 0x0206,
        CompareFunc::Always => 0x0207,
    }
}

pub fn gl_op(op: StencilOp) -> u32 {
    match op {
        StencilOp::Keep => 0x1E00,
        StencilOp::Zero => 0,
        StencilOp::Replace => 0x1E01,
        StencilOp::Incr => 0x1E02,
        StencilOp::Decr => 0x1E03,
        StencilOp::Invert => 0x150A,
        StencilOp::IncrWrap => 0x8507,
        StencilOp::DecrWrap => 0x8508,
    }
}

impl Scene {
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut u = |v: u32| out.extend_from_slice(&v.to_le_bytes());
        u(self.width);
        u(self.height);
        u(u32::from(self.clip_control == ClipControl::NegOneToOne));
        u(u32::from(self.depth_clamp));
        u(self.clear_depth.to_bits());
        u(u32::from(self.clear_stencil));
        u(self.draws.len() as u32);
        for d in &self.draws {
            let s = &d.state;
            // The harness only sets what shadow volumes use; anything else would be ignored there.
            assert_eq!((s.clip_control, s.depth_clamp), (self.clip_control, self.depth_clamp));
            assert!(s.cull == CullMode::None && s.scissor.is_none() && s.depth_bounds.is_none());
            for f in [&s.stencil_front, &s.stencil_back] {
                let plain =
                    StencilFace { sfail: f.sfail, dpfail: f.dpfail, dppass: f.dppass, ..StencilFace::default() };
                assert_eq!(*f, plain, "the harness uses func ALWAYS, ref 0, masks 0xFF");
            }
            for v in
                [u32::from(s.depth_test), gl_func(s.depth_func), u32::from(s.depth_write), u32::from(s.stencil_test)]
            {
                u(v);
            }
            for f in [&s.stencil_front, &s.stencil_back] {
                for op in [f.sfail, f.dpfail, f.dppass] {
                    u(gl_op(op));
                }
            }
            u(d.tris.len() as u32);
            for v in d.tris.iter().flatten() {
                for c in v.to_array() {
                    u(c.to_bits());
                }
            }
        }
    }

    /// The same scene with every triangle of the draws `pick` selects moved by `f`.
    pub fn moved(&self, pick: impl Fn(&Draw) -> bool, f: impl Fn(Vec4) -> Vec4) -> Scene {
        let draws = self
            .draws
            .iter()
            .map(|d| Draw {
                state: d.state,
                tris: if pick(d) { d.tris.iter().map(|t| t.map(&f)).collect() } else { d.tris.clone() },
            })
            .collect();
        Scene { draws, ..*self }
    }

    pub fn cpu(&self) -> Buffers {
        let mut fb = Framebuffer::new(self.width, self.height).unwrap();
        fb.clear_depth(self.clear_depth);
        fb.clear_stencil(self.clear_stencil);
        for d in &self.draws {
            rasterize(&mut fb, &d.state, &d.tris).unwrap();
        }
        Buffers { stencil: fb.stencil().to_vec(), depth: fb.depth().to_vec() }
    }
}

/// Renders scenes in one process (llvmpipe starts once).
pub fn run_gl(exe: &PathBuf, scenes: &[&Scene]) -> Result<Vec<Buffers>, String> {
    run_gl_timed(exe, scenes, 0).map(|(buffers, _)| buffers)
}

/// Like [`run_gl`], and when `repeats > 0` also times each scene's last draw `repeats` more
/// times (after its results are taken) and returns the median nanoseconds per scene.
pub fn run_gl_timed(exe: &PathBuf, scenes: &[&Scene], repeats: u32) -> Result<(Vec<Buffers>, Vec<f64>), String> {
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR")).map_err(|e| e.to_string())?;
    let (input, output) = (dir.path().join("scene.bin"), dir.path().join("out.bin"));
    let mut bytes = b"SVGL".to_vec();
    bytes.extend_from_slice(&1u32.to_le_bytes());
    bytes.extend_from_slice(&(scenes.len() as u32).to_le_bytes());
    for s in scenes {
        s.encode(&mut bytes);
    }
    std::fs::write(&input, bytes).map_err(|e| e.to_string())?;
    let out = Command::new(exe)
        .arg(&input)
        .arg(&output)
        // Software Mesa, surfaceless EGL: the same path on any machine, GPU or not.
        .env("LIBGL_ALWAYS_SOFTWARE", "1")
        .env("GALLIUM_DRIVER", "llvmpipe")
        .env("EGL_PLATFORM", "surfaceless")
        .env("LP_NUM_THREADS", "2")
        .env("GL_STENCIL_TIME_REPEATS", repeats.to_string())
        .output()
        .map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
    if !out.status.success() {
        return Err(format!("{} failed ({}): {}", exe.display(), out.status, String::from_utf8_lossy(&out.stderr)));
    }
    let data = std::fs::read(&output).map_err(|e| e.to_string())?;
    let mut at = 0;
    let mut result = Vec::new();
    for s in scenes {
        let n = (s.width * s.height) as usize;
        let stencil = data[at..at + n].to_vec();
        at += n;
        let depth = data[at..at + 4 * n].chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        at += 4 * n;
        result.push(Buffers { stencil, depth });
    }
    assert_eq!(at, data.len(), "the harness wrote what the scenes ask for");
    let times = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|line| line.strip_prefix("time_ns ")?.trim().parse::<f64>().ok())
        .collect();
    Ok((result, times))
}

/// Final stencil (row 0 at the top) and depth.
pub struct Buffers {
    pub stencil: Vec<u8>,
    pub depth: Vec<f32>,
}

// ---------------------------------------------------------------------------------------------
// Explaining differences between two stencils of one scene (shared with the wgpu example).

/// Per pixel, whether the CPU stencil is sensitive to tiny perturbations (the places where two
/// correct GL implementations may disagree).
pub struct Sensitivity {
    /// Some fragment of a draw that does not write depth changes its depth-test outcome when the
    /// stored depth moves by ±[`TIE_DEPTH`]: it ties the stored depth within rounding noise.
    pub tie: Vec<bool>,
    /// Changes when every vertex moves by [`EDGE_SHIFT`] px along x or y: a pixel centre is
    /// within snapping distance of an edge.
    pub edge: Vec<bool>,
}

/// Window-depth nudge for ties. llvmpipe evaluates depth planes in f32 (set up from the vertices
/// in its own order), the CPU in f64 rounded once; their depths for one surface differ by a few
/// 1e-7 here, and 1e-6 already explains every difference seen.
pub const TIE_DEPTH: f32 = 1e-6;
/// Vertex shift for edges, in pixels: more than a snapping step (1/256 px) in either direction.
pub const EDGE_SHIFT: f32 = 2.0 / 256.0;

impl Sensitivity {
    pub fn of(scene: &Scene, base: &Buffers) -> Sensitivity {
        let n = base.stencil.len();
        let mut s = Sensitivity { tie: vec![false; n], edge: vec![false; n] };
        let scale = if scene.clip_control == ClipControl::NegOneToOne { 2.0 } else { 1.0 };
        // Move the stored depth (the draws that write depth: finite scene geometry) rather than
        // the volume, whose points at infinity sit within 2^-20 of the far plane and would be
        // clipped. Count failed depth tests instead of running the ops: moving every stored depth
        // one way only turns fails into passes (or back), so counts cannot cancel as +1 and -1 do.
        let count_fails = StencilFace { dpfail: StencilOp::IncrWrap, ..StencilFace::default() };
        let fails = |dz: f32| {
            let mut probe = scene.moved(|d| d.state.depth_write, |p| p + Vec4::new(0.0, 0.0, dz * scale * p.w, 0.0));
            for d in probe.draws.iter_mut().filter(|d| !d.state.depth_write) {
                d.state = d.state.with_stencil_test(true).with_stencil(count_fails);
            }
            probe.cpu().stencil
        };
        s.tie = fails(TIE_DEPTH).iter().zip(fails(-TIE_DEPTH)).map(|(a, b)| *a != b).collect();
        let (sx, sy) = (2.0 * EDGE_SHIFT / scene.width as f32, 2.0 * EDGE_SHIFT / scene.height as f32);
        for (dx, dy) in [(sx, 0.0), (-sx, 0.0), (0.0, sy), (0.0, -sy)] {
            let v = scene.moved(|_| true, |p| p + Vec4::new(dx * p.w, dy * p.w, 0.0, 0.0)).cpu();
            s.edge.iter_mut().zip(&v.stencil).zip(&base.stencil).for_each(|((e, a), b)| *e |= a != b);
        }
        s
    }
}

// ---------------------------------------------------------------------------------------------
// Comparison.

/// How a CPU image and a GL image of one scene agree.
#[derive(Debug, Default, Clone, Copy)]
pub struct Agreement {
    pub pixels: usize,
    pub stencil_exact: usize,
    /// Differing stencils at tie-sensitive pixels (see [`Sensitivity`]).
    pub differ_tie: usize,
    /// Differing stencils at edge-sensitive pixels that are not tie-sensitive.
    pub differ_edge: usize,
    /// Differing stencils at pixels sensitive to neither.
    pub differ_unexplained: usize,
    /// Pixels whose shadow masks (stencil != 0) differ.
    pub mask_differ: usize,
    /// Of those, pixels that are not tie-sensitive and lie more than 1 px from a mask boundary
    /// in both images.
    pub mask_gross: usize,
    pub depth_exact: usize,
    /// Depths within 1e-6 of each other.
    pub depth_close: usize,
}

impl Agreement {
    pub fn of(width: u32, height: u32, cpu: &Buffers, gl: &Buffers, sens: &Sensitivity) -> Agreement {
        let (w, h) = (width as usize, height as usize);
        let mask = |b: &Buffers| b.stencil.iter().map(|&s| s != 0).collect::<Vec<_>>();
        let (mc, mg) = (mask(cpu), mask(gl));
        // A pixel is near a boundary of `m` when its 3×3 neighbourhood is not uniform.
        let near_boundary = |m: &[bool], x: usize, y: usize| {
            (y.saturating_sub(1)..(y + 2).min(h))
                .any(|ny| (x.saturating_sub(1)..(x + 2).min(w)).any(|nx| m[ny * w + nx] != m[y * w + x]))
        };
        let mut a = Agreement { pixels: w * h, ..Agreement::default() };
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if cpu.stencil[i] == gl.stencil[i] {
                    a.stencil_exact += 1;
                } else if sens.tie[i] {
                    a.differ_tie += 1;
                } else if sens.edge[i] {
                    a.differ_edge += 1;
                } else {
                    a.differ_unexplained += 1;
                }
                if mc[i] != mg[i] {
                    a.mask_differ += 1;
                    if !sens.tie[i] && !near_boundary(&mc, x, y) && !near_boundary(&mg, x, y) {
                        a.mask_gross += 1;
                    }
                }
                let (dc, dg) = (cpu.depth[i], gl.depth[i]);
                a.depth_exact += usize::from(dc.to_bits() == dg.to_bits());
                a.depth_close += usize::from((dc - dg).abs() <= 1e-6);
            }
        }
        a
    }

    pub fn add(&mut self, o: &Agreement) {
        self.pixels += o.pixels;
        self.stencil_exact += o.stencil_exact;
        self.differ_tie += o.differ_tie;
        self.differ_edge += o.differ_edge;
        self.differ_unexplained += o.differ_unexplained;
        self.mask_differ += o.mask_differ;
        self.mask_gross += o.mask_gross;
        self.depth_exact += o.depth_exact;
        self.depth_close += o.depth_close;
    }

    pub fn differ(&self) -> usize {
        self.pixels - self.stencil_exact
    }
}
