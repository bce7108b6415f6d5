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
