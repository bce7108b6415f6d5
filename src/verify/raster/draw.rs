//! The draw loop: clip and set up triangles in chunks, then run the per-fragment pipeline over
//! horizontal bands, one or several threads.

use glam::Vec4;

use super::clip::{Clipped, Clipper};
use super::setup::{self, Rect, RowSpans, Triangle, Viewport};
use super::{CompareFunc, DrawStats, Framebuffer, MAX_SUBPIXEL_BITS, RasterError, RasterState, StencilFace};

/// Triangles set up at a time (bounds the setup buffer).
const CHUNK: usize = 8192;
/// Image rows per band. Bands are dealt to threads round-robin to spread the load.
const BAND_ROWS: usize = 32;
/// Below this many bounding-box pixels in a chunk, threads cost more than they save.
const PARALLEL_WORK: u64 = 1 << 16;

pub(super) fn draw<F: Fn(usize) -> [Vec4; 3]>(
    fb: &mut Framebuffer,
    state: &RasterState,
    count: usize,
    fetch: F,
) -> Result<DrawStats, RasterError> {
    let pipeline = Pipeline::new(state)?;
    let clipper = Clipper::new(state.clip_control, state.depth_clamp);
    let viewport = Viewport::new(fb.width, fb.height, state.clip_control, state.subpixel_bits);
    let rect = draw_rect(fb, state);
    let mut stats = DrawStats { triangles: count as u64, ..DrawStats::default() };
    let mut tris = Vec::with_capacity(CHUNK.min(count));
    let mut start = 0;
    while start < count {
        let end = count.min(start + CHUNK);
        tris.clear();
        for i in start..end {
            let tri = fetch(i);
            if !tri.iter().all(|v| v.is_finite()) {
                stats.non_finite += 1;
                continue;
            }
            let id = state.primitive_id_base.wrapping_add(i as u32);
            match clipper.clip(&tri) {
                Clipped::Outside => stats.clipped_away += 1,
                Clipped::Inside => match tri.map(|p| viewport.window(p)) {
                    [Some(a), Some(b), Some(c)] => {
                        setup::setup([a, b, c], viewport.bits, id, state.cull, rect, &mut tris, &mut stats)
                    }
                    _ => stats.clipped_away += 1,
                },
                Clipped::Polygon(poly) => {
                    let mut win = [None; super::clip::MAX_POLY];
                    for (w, &p) in win.iter_mut().zip(&poly.vertices[..poly.len]) {
                        *w = viewport.window(p);
                    }
                    let win = &win[..poly.len];
                    if win.iter().any(Option::is_none) {
                        stats.clipped_away += 1;
                        continue;
                    }
                    // A fan from the first vertex, each piece set up (and faced) on its own.
                    for k in 1..win.len() - 1 {
                        if let (Some(a), Some(b), Some(c)) = (win[0], win[k], win[k + 1]) {
                            setup::setup([a, b, c], viewport.bits, id, state.cull, rect, &mut tris, &mut stats);
                        }
                    }
                }
            }
        }
        rasterize_chunk(fb, &pipeline, &tris, &mut stats);
        start = end;
    }
    Ok(stats)
}

/// Framebuffer ∩ scissor, in columns and GL (y-up) rows. May be empty (x0 > x1 or j0 > j1).
fn draw_rect(fb: &Framebuffer, state: &RasterState) -> Rect {
    let (w, h) = (fb.width as i64, fb.height as i64);
    let (mut x0, mut x1, mut r0, mut r1) = (0, w - 1, 0, h - 1);
    if let Some(s) = state.scissor {
        x0 = x0.max(i64::from(s.x));
        x1 = x1.min(i64::from(s.x) + i64::from(s.width) - 1);
        r0 = r0.max(i64::from(s.y));
        r1 = r1.min(i64::from(s.y) + i64::from(s.height) - 1);
    }
    // Image row r is GL row h - 1 - r. Clamp so an empty scissor stays an empty i32 range.
    let c = |v: i64| v.clamp(-1, w.max(h)) as i32;
    Rect { x0: c(x0), x1: c(x1), j0: c(h - 1 - r1), j1: c(h - 1 - r0) }
}

/// Stencil state of one face as lookup tables over the stored value, write mask included.
/// With the stencil test disabled every value passes and every op leaves it unchanged.
#[derive(Debug, Clone)]
struct FaceTables {
    pass: [bool; 256],
    sfail: [u8; 256],
    dpfail: [u8; 256],
    dppass: [u8; 256],
    /// `(pass, fail)` when the test passes every value and both depth-outcome ops add a
    /// constant (KEEP, INCR_WRAP, DECR_WRAP through a full write mask: z-pass/z-fail counting),
    /// which allows a branch-free inner loop.
    additive: Option<(u8, u8)>,
}

impl FaceTables {
    fn new(face: &StencilFace, enabled: bool) -> FaceTables {
        let mut t =
            FaceTables { pass: [true; 256], sfail: [0; 256], dpfail: [0; 256], dppass: [0; 256], additive: None };
        for s in 0..=255u8 {
            let i = usize::from(s);
            if enabled {
                t.pass[i] = face.test(s);
                t.sfail[i] = face.update(face.sfail, s);
                t.dpfail[i] = face.update(face.dpfail, s);
                t.dppass[i] = face.update(face.dppass, s);
            } else {
                (t.sfail[i], t.dpfail[i], t.dppass[i]) = (s, s, s);
            }
        }
        let adds = |table: &[u8; 256]| (0..=255u8).all(|s| table[usize::from(s)] == s.wrapping_add(table[0]));
        if t.pass.iter().all(|&p| p) && adds(&t.dppass) && adds(&t.dpfail) {
            t.additive = Some((t.dppass[0], t.dpfail[0]));
        }
        t
    }
}

/// The per-fragment state of a draw.
#[derive(Debug, Clone)]
struct Pipeline {
    /// Indexed by `front as usize`.
    faces: [FaceTables; 2],
    depth_test: bool,
    depth_func: CompareFunc,
    depth_write: bool,
    bounds: Option<(f32, f32)>,
}

impl Pipeline {
    fn new(state: &RasterState) -> Result<Pipeline, RasterError> {
        if !(1..=MAX_SUBPIXEL_BITS).contains(&state.subpixel_bits) {
            return Err(RasterError::InvalidSubpixelBits(state.subpixel_bits));
        }
        let bounds = match state.depth_bounds {
            Some(b) if !(b.min.is_finite() && b.max.is_finite() && b.min <= b.max) => {
                return Err(RasterError::InvalidDepthBounds { min: b.min, max: b.max });
            }
            Some(b) => Some((b.min.clamp(0.0, 1.0), b.max.clamp(0.0, 1.0))),
            None => None,
        };
        Ok(Pipeline {
            faces: [
                FaceTables::new(&state.stencil_back, state.stencil_test),
                FaceTables::new(&state.stencil_front, state.stencil_test),
            ],
            depth_test: state.depth_test,
            depth_func: state.depth_func,
            depth_write: state.depth_write,
            bounds,
        })
    }

    /// The additive fragment loop for `tri`, if the draw allows it: no depth bounds, no
    /// primitive ids, and the triangle's face counts (see [`FaceTables::additive`]).
    #[inline]
    fn additive(&self, tri: &Triangle, ids: bool) -> Option<Additive> {
        let (add_pass, add_fail) = self.faces[usize::from(tri.front)].additive?;
        (self.bounds.is_none() && !ids).then_some(Additive { dzdx: tri.dzdx, add_pass, add_fail })
    }

    /// Draws `tri`'s rows `first..=last` of `band` with the additive loop, through the depth
    /// test and write chosen here once per triangle. Returns (rasterized, passed).
    fn additive_rows(
        &self,
        add: Additive,
        tri: &Triangle,
        rows: RowSpans,
        band: &mut Band<'_>,
        span: RowRange,
    ) -> (u64, u64) {
        if !self.depth_test {
            return add.rows::<false>(tri, rows, band, span, |_, _| true);
        }
        match (self.depth_func, self.depth_write) {
            (CompareFunc::Never, _) => add.rows::<false>(tri, rows, band, span, |_, _| false),
            (CompareFunc::Less, true) => add.rows::<true>(tri, rows, band, span, |z, d| z < d),
            (CompareFunc::Less, false) => add.rows::<false>(tri, rows, band, span, |z, d| z < d),
            (CompareFunc::Equal, true) => add.rows::<true>(tri, rows, band, span, |z, d| z == d),
            (CompareFunc::Equal, false) => add.rows::<false>(tri, rows, band, span, |z, d| z == d),
            (CompareFunc::LessEqual, true) => add.rows::<true>(tri, rows, band, span, |z, d| z <= d),
            (CompareFunc::LessEqual, false) => add.rows::<false>(tri, rows, band, span, |z, d| z <= d),
            (CompareFunc::Greater, true) => add.rows::<true>(tri, rows, band, span, |z, d| z > d),
            (CompareFunc::Greater, false) => add.rows::<false>(tri, rows, band, span, |z, d| z > d),
            (CompareFunc::NotEqual, true) => add.rows::<true>(tri, rows, band, span, |z, d| z != d),
            (CompareFunc::NotEqual, false) => add.rows::<false>(tri, rows, band, span, |z, d| z != d),
            (CompareFunc::GreaterEqual, true) => add.rows::<true>(tri, rows, band, span, |z, d| z >= d),
            (CompareFunc::GreaterEqual, false) => add.rows::<false>(tri, rows, band, span, |z, d| z >= d),
            (CompareFunc::Always, true) => add.rows::<true>(tri, rows, band, span, |_, _| true),
            (CompareFunc::Always, false) => add.rows::<false>(tri, rows, band, span, |_, _| true),
        }
    }

    /// Runs one span of fragments (consecutive columns from `x_start` on GL row `j`) through
    /// the general per-fragment pipeline and returns how many passed every test.
    #[inline]
    fn span(&self, tri: &Triangle, j: i32, x_start: i32, px: Pixels<'_>) -> u64 {
        if !self.depth_test {
            return self.span_with(tri, j, x_start, px, None::<fn(f32, f32) -> bool>);
        }
        // One instance per depth function keeps the compare out of the inner loop's branches.
        match self.depth_func {
            CompareFunc::Never => self.span_with(tri, j, x_start, px, Some(|_: f32, _: f32| false)),
            CompareFunc::Less => self.span_with(tri, j, x_start, px, Some(|z: f32, d: f32| z < d)),
            CompareFunc::Equal => self.span_with(tri, j, x_start, px, Some(|z: f32, d: f32| z == d)),
            CompareFunc::LessEqual => self.span_with(tri, j, x_start, px, Some(|z: f32, d: f32| z <= d)),
            CompareFunc::Greater => self.span_with(tri, j, x_start, px, Some(|z: f32, d: f32| z > d)),
            CompareFunc::NotEqual => self.span_with(tri, j, x_start, px, Some(|z: f32, d: f32| z != d)),
            CompareFunc::GreaterEqual => self.span_with(tri, j, x_start, px, Some(|z: f32, d: f32| z >= d)),
            CompareFunc::Always => self.span_with(tri, j, x_start, px, Some(|_: f32, _: f32| true)),
        }
    }

    /// `depth`: the depth compare, or `None` when the depth test is disabled (then it passes
    /// and depth is neither computed nor written).
    #[inline(always)]
    fn span_with<D: Fn(f32, f32) -> bool>(
        &self,
        tri: &Triangle,
        j: i32,
        x_start: i32,
        px: Pixels<'_>,
        depth: Option<D>,
    ) -> u64 {
        let face = &self.faces[usize::from(tri.front)];
        let z_row = tri.z_row(j);
        let x_start = f64::from(x_start);
        let mut passed = 0;
        let Pixels { depth: depths, stencil, mut ids } = px;
        for k in 0..stencil.len() {
            let (s, stored) = (stencil[k], depths[k]);
            if let Some((lo, hi)) = self.bounds
                && !(lo <= stored && stored <= hi)
            {
                continue;
            }
            let si = usize::from(s);
            if !face.pass[si] {
                stencil[k] = face.sfail[si];
                continue;
            }
            if let Some(test) = &depth {
                // Clamped to the depth range: the GL depth clamp, and a no-op up to rounding
                // without it (clipping already bounds z).
                let z = ((z_row + tri.dzdx * (x_start + k as f64)) as f32).clamp(0.0, 1.0);
                if !test(z, stored) {
                    stencil[k] = face.dpfail[si];
                    continue;
                }
                if self.depth_write {
                    depths[k] = z;
                }
            }
            stencil[k] = face.dppass[si];
            if let Some(ids) = ids.as_deref_mut() {
                ids[k] = tri.id;
            }
            passed += 1;
        }
        passed
    }
}

/// Rows where the stencil test always passes and both depth outcomes add a constant to the
/// stencil: a branch-free loop over fixed blocks that the compiler vectorises. Same results
/// as the general path.
#[derive(Debug, Clone, Copy)]
struct Additive {
    dzdx: f64,
    add_pass: u8,
    add_fail: u8,
}

/// Image rows `first..=last` of a triangle within a band, and the frame's size.
#[derive(Debug, Clone, Copy)]
struct RowRange {
    first: usize,
    last: usize,
    width: usize,
    height: usize,
}

/// Pixels per block of [`Additive::run`]: fixed-size loops over arrays, which the compiler
/// vectorises (the per-pixel formula is unchanged, so results are too). Volume spans are often
/// short, so a half block follows the full ones before single pixels.
const BLOCK: usize = 8;

impl Additive {
    /// Rows `span` of `tri` in `band`, from `rows` on. Returns (rasterized, passed).
    fn rows<const WRITE: bool>(
        self,
        tri: &Triangle,
        mut rows: RowSpans,
        band: &mut Band<'_>,
        span: RowRange,
        test: impl Fn(f32, f32) -> bool,
    ) -> (u64, u64) {
        let RowRange { first, last, width, height } = span;
        let (mut rasterized, mut passed) = (0, 0);
        for r in first..=last {
            let Some((x0, x1)) = rows.next_row() else { continue };
            let (x0, end) = (x0 as usize, x1 as usize + 1);
            let row = (r - band.row0) * width;
            let z_row = tri.z_row((height - 1 - r) as i32);
            rasterized += (end - x0) as u64;
            passed += self.run::<WRITE>(
                z_row,
                &mut band.depth[row + x0..row + end],
                &mut band.stencil[row + x0..row + end],
                x0,
                &test,
            );
        }
        (rasterized, passed)
    }

    /// One span of a row whose depth at column 0 is `z_row`: `depths` and `stencil` are its
    /// pixels, from column `x_start` on.
    #[inline(always)]
    fn run<const WRITE: bool>(
        self,
        z_row: f64,
        depths: &mut [f32],
        stencil: &mut [u8],
        x_start: usize,
        test: &impl Fn(f32, f32) -> bool,
    ) -> u64 {
        let n = depths.len();
        let (mut depths, mut stencil) = (depths, &mut stencil[..n]);
        let mut passed = 0u64;
        // Spans are at most MAX_DIMENSION long, so every column fits i32.
        let mut x = x_start as i32;
        while depths.len() >= BLOCK {
            let (d, d_rest) = std::mem::take(&mut depths).split_at_mut(BLOCK);
            let (s, s_rest) = std::mem::take(&mut stencil).split_at_mut(BLOCK);
            passed += self.block::<WRITE, BLOCK>(z_row, d, s, x, test);
            (depths, stencil, x) = (d_rest, s_rest, x + BLOCK as i32);
        }
        if depths.len() >= BLOCK / 2 {
            let (d, d_rest) = std::mem::take(&mut depths).split_at_mut(BLOCK / 2);
            let (s, s_rest) = std::mem::take(&mut stencil).split_at_mut(BLOCK / 2);
            passed += self.block::<WRITE, { BLOCK / 2 }>(z_row, d, s, x, test);
            (depths, stencil, x) = (d_rest, s_rest, x + (BLOCK / 2) as i32);
        }
        for (k, (d, s)) in depths.iter_mut().zip(stencil.iter_mut()).enumerate() {
            let z = self.depth_at(z_row, x + k as i32);
            let pass = test(z, *d);
            *s = s.wrapping_add(if pass { self.add_pass } else { self.add_fail });
            if WRITE && pass {
                *d = z;
            }
            passed += u64::from(pass);
        }
        passed
    }

    /// The fragment depth at column `x` of a row whose depth at column 0 is `z_row`.
    #[inline(always)]
    fn depth_at(self, z_row: f64, x: i32) -> f32 {
        ((z_row + self.dzdx * f64::from(x)) as f32).clamp(0.0, 1.0)
    }

    /// `N` pixels from column `x` on: depths, then tests, then stencil and depth updates, each
    /// a loop of one type.
    #[inline(always)]
    fn block<const WRITE: bool, const N: usize>(
        self,
        z_row: f64,
        depths: &mut [f32],
        stencil: &mut [u8],
        x: i32,
        test: &impl Fn(f32, f32) -> bool,
    ) -> u64 {
        let (depths, stencil) = (&mut depths[..N], &mut stencil[..N]);
        let mut z = [0f32; N];
        for (l, z) in z.iter_mut().enumerate() {
            *z = self.depth_at(z_row, x + l as i32);
        }
        let mut pass = [0u8; N];
        for ((p, &z), &d) in pass.iter_mut().zip(&z).zip(depths.iter()) {
            *p = u8::from(test(z, d));
        }
        let step = self.add_pass.wrapping_sub(self.add_fail);
        for (s, &p) in stencil.iter_mut().zip(&pass) {
            *s = s.wrapping_add(self.add_fail.wrapping_add(step & p.wrapping_neg()));
        }
        if WRITE {
            for ((d, &z), &p) in depths.iter_mut().zip(&z).zip(&pass) {
                *d = if p != 0 { z } else { *d };
            }
        }
        u64::from(pass.iter().map(|&p| u32::from(p)).sum::<u32>())
    }
}

/// The pixels of one span.
#[derive(Debug)]
struct Pixels<'a> {
    depth: &'a mut [f32],
    stencil: &'a mut [u8],
    ids: Option<&'a mut [u32]>,
}

/// Consecutive image rows `row0..row0 + rows` of the framebuffer.
#[derive(Debug)]
struct Band<'a> {
    row0: usize,
    rows: usize,
    depth: &'a mut [f32],
    stencil: &'a mut [u8],
    ids: Option<&'a mut [u32]>,
}

#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    rasterized: u64,
    tested: u64,
    passed: u64,
}

/// Image rows `(first, last)` a triangle covers (its bounding rectangle flipped).
fn image_rows(tri: &Triangle, height: usize) -> (usize, usize) {
    (height - 1 - tri.rect.j1 as usize, height - 1 - tri.rect.j0 as usize)
}

fn draw_in_band(
    pipeline: &Pipeline,
    tri: &Triangle,
    band: &mut Band<'_>,
    width: usize,
    height: usize,
    counts: &mut Counts,
) {
    let (first, last) = image_rows(tri, height);
    let (first, last) = (first.max(band.row0), last.min(band.row0 + band.rows - 1));
    if first > last {
        return;
    }
    let rows = tri.rows_down((height - 1 - first) as i32);
    if let Some(add) = pipeline.additive(tri, band.ids.is_some()) {
        let (rasterized, passed) =
            pipeline.additive_rows(add, tri, rows, band, RowRange { first, last, width, height });
        counts.rasterized += rasterized;
        counts.tested += rasterized;
        counts.passed += passed;
        return;
    }
    let mut rows = rows;
    for r in first..=last {
        let j = (height - 1 - r) as i32;
        let Some((x0, x1)) = rows.next_row() else { continue };
        let (start, end) = ((r - band.row0) * width + x0 as usize, (r - band.row0) * width + x1 as usize + 1);
        counts.rasterized += (end - start) as u64;
        // Before the span: the depth-bounds test reads the depth stored ahead of its writes.
        counts.tested += pipeline.bounds.map_or((end - start) as u64, |(lo, hi)| {
            band.depth[start..end].iter().filter(|&&d| lo <= d && d <= hi).count() as u64
        });
        let px = Pixels {
            depth: &mut band.depth[start..end],
            stencil: &mut band.stencil[start..end],
            ids: band.ids.as_deref_mut().map(|ids| &mut ids[start..end]),
        };
        counts.passed += pipeline.span(tri, j, x0, px);
    }
}

fn rasterize_chunk(fb: &mut Framebuffer, pipeline: &Pipeline, tris: &[Triangle], stats: &mut DrawStats) {
    if tris.is_empty() {
        return;
    }
    let (width, height) = (fb.width as usize, fb.height as usize);
    let bands = height.div_ceil(BAND_ROWS);
    let wanted = match fb.threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let work: u64 = tris.iter().map(Triangle::area_estimate).sum();
    let threads = if work < PARALLEL_WORK { 1 } else { wanted.min(bands) };
    let mut counts = Counts::default();
    if threads <= 1 {
        let mut band = Band {
            row0: 0,
            rows: height,
            depth: &mut fb.depth,
            stencil: &mut fb.stencil,
            ids: fb.primitive_ids.as_deref_mut(),
        };
        for tri in tris {
            draw_in_band(pipeline, tri, &mut band, width, height, &mut counts);
        }
    } else {
        let band_len = BAND_ROWS * width;
        let mut ids: Vec<Option<&mut [u32]>> = match fb.primitive_ids.as_deref_mut() {
            Some(ids) => ids.chunks_mut(band_len).map(Some).collect(),
            None => (0..bands).map(|_| None).collect(),
        };
        let mut per_thread: Vec<Vec<Band<'_>>> = (0..threads).map(|_| Vec::new()).collect();
        let layers = fb.depth.chunks_mut(band_len).zip(fb.stencil.chunks_mut(band_len)).zip(ids.drain(..));
        for (b, ((depth, stencil), ids)) in layers.enumerate() {
            let rows = stencil.len() / width;
            per_thread[b % threads].push(Band { row0: b * BAND_ROWS, rows, depth, stencil, ids });
        }
        let results: Vec<Counts> = std::thread::scope(|scope| {
            let handles: Vec<_> = per_thread
                .into_iter()
                .enumerate()
                .map(|(t, mut mine)| {
                    scope.spawn(move || {
                        let mut counts = Counts::default();
                        for tri in tris {
                            let (first, last) = image_rows(tri, height);
                            let (b0, b1) = (first / BAND_ROWS, last / BAND_ROWS);
                            // First band at or after b0 that belongs to thread t.
                            let mut b = b0 + (t + threads - b0 % threads) % threads;
                            while b <= b1 {
                                draw_in_band(pipeline, tri, &mut mine[b / threads], width, height, &mut counts);
                                b += threads;
                            }
                        }
                        counts
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))).collect()
        });
        for c in results {
            counts.rasterized += c.rasterized;
            counts.tested += c.tested;
            counts.passed += c.passed;
        }
    }
    stats.fragments_rasterized += counts.rasterized;
    stats.fragments_tested += counts.tested;
    stats.fragments_passed += counts.passed;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`Additive::run`] against the per-pixel formula, for spans anywhere in rows of several
    /// widths: full and half blocks and single pixels, one-pixel spans, and neighbours of the
    /// span that must stay as they were.
    #[test]
    fn blocks_match_pixel_by_pixel_rows() {
        let mut seed = 7u64;
        let mut rnd = move |n: usize| {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 33) as usize) % n
        };
        let mut checked = 0;
        for width in [1, 5, 7, 8, 9, 16, 23, 67] {
            for round in 0..400 {
                let start = rnd(width);
                let end = start + 1 + rnd(width - start);
                let add = Additive {
                    dzdx: (rnd(2001) as f64 - 1000.0) * 1e-4,
                    add_pass: rnd(256) as u8,
                    add_fail: rnd(256) as u8,
                };
                let z_row = rnd(1200) as f64 * 1e-3 - 0.1;
                let depths: Vec<f32> = (0..width).map(|_| rnd(1000) as f32 * 1e-3).collect();
                let stencil: Vec<u8> = (0..width).map(|_| rnd(256) as u8).collect();
                let write = round % 2 == 0;
                let (mut d, mut s) = (depths.clone(), stencil.clone());
                let test = |z: f32, d: f32| z < d;
                let (span_d, span_s) = (&mut d[start..end], &mut s[start..end]);
                let passed = if write {
                    add.run::<true>(z_row, span_d, span_s, start, &test)
                } else {
                    add.run::<false>(z_row, span_d, span_s, start, &test)
                };
                let (mut want_d, mut want_s, mut want_passed) = (depths, stencil, 0);
                for x in start..end {
                    let z = ((z_row + add.dzdx * x as f64) as f32).clamp(0.0, 1.0);
                    let pass = test(z, want_d[x]);
                    want_s[x] = want_s[x].wrapping_add(if pass { add.add_pass } else { add.add_fail });
                    if pass && write {
                        want_d[x] = z;
                    }
                    want_passed += u64::from(pass);
                }
                assert_eq!((&d, &s, passed), (&want_d, &want_s, want_passed), "width {width}, span {start}..{end}");
                checked += end - start;
            }
        }
        assert!(checked > 10_000, "only {checked} pixels");
    }
}
