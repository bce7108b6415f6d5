//! Labels and marks for the command line's pictures: a tiny 5 × 7 bitmap font (just the glyphs
//! the labels use, drawn by hand here) and rings around single pixels that would be invisible
//! at 1:1.

/// Glyph width and height in font pixels; glyphs are drawn one pixel apart.
pub const GLYPH: (usize, usize) = (5, 7);

/// The 5 × 7 pattern of `c` (`#` set), `None` for a character the font lacks. Lower case is
/// drawn as upper case.
fn glyph(c: char) -> Option<[&'static str; 7]> {
    Some(match c.to_ascii_uppercase() {
        'A' => [" ### ", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"],
        'B' => ["#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### "],
        'C' => [" ### ", "#   #", "#    ", "#    ", "#    ", "#   #", " ### "],
        'D' => ["#### ", "#   #", "#   #", "#   #", "#   #", "#   #", "#### "],
        'E' => ["#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####"],
        'F' => ["#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    "],
        'G' => [" ### ", "#   #", "#    ", "# ###", "#   #", "#   #", " ####"],
        'H' => ["#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"],
        'I' => [" ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "],
        'J' => ["  ###", "   # ", "   # ", "   # ", "   # ", "#  # ", " ##  "],
        'K' => ["#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #"],
        'L' => ["#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####"],
        'M' => ["#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #"],
        'N' => ["#   #", "##  #", "# # #", "#  ##", "#   #", "#   #", "#   #"],
        'O' => [" ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "],
        'P' => ["#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    "],
        'Q' => [" ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #"],
        'R' => ["#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #"],
        'S' => [" ####", "#    ", "#    ", " ### ", "    #", "    #", "#### "],
        'T' => ["#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "],
        'U' => ["#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "],
        'V' => ["#   #", "#   #", "#   #", "#   #", "#   #", " # # ", "  #  "],
        'W' => ["#   #", "#   #", "#   #", "# # #", "# # #", "## ##", "#   #"],
        'X' => ["#   #", "#   #", " # # ", "  #  ", " # # ", "#   #", "#   #"],
        'Y' => ["#   #", "#   #", " # # ", "  #  ", "  #  ", "  #  ", "  #  "],
        'Z' => ["#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####"],
        '0' => [" ### ", "#   #", "#  ##", "# # #", "##  #", "#   #", " ### "],
        '1' => ["  #  ", " ##  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "],
        '2' => [" ### ", "#   #", "    #", "   # ", "  #  ", " #   ", "#####"],
        '3' => ["#####", "   # ", "  #  ", "   # ", "    #", "#   #", " ### "],
        '4' => ["   # ", "  ## ", " # # ", "#  # ", "#####", "   # ", "   # "],
        '5' => ["#####", "#    ", "#### ", "    #", "    #", "#   #", " ### "],
        '6' => ["  ## ", " #   ", "#    ", "#### ", "#   #", "#   #", " ### "],
        '7' => ["#####", "    #", "   # ", "  #  ", " #   ", " #   ", " #   "],
        '8' => [" ### ", "#   #", "#   #", " ### ", "#   #", "#   #", " ### "],
        '9' => [" ### ", "#   #", "#   #", " ####", "    #", "   # ", " ##  "],
        '.' => ["     ", "     ", "     ", "     ", "     ", " ##  ", " ##  "],
        ',' => ["     ", "     ", "     ", "     ", " ##  ", "  #  ", " #   "],
        ':' => ["     ", " ##  ", " ##  ", "     ", " ##  ", " ##  ", "     "],
        '%' => ["##   ", "##  #", "   # ", "  #  ", " #   ", "#  ##", "   ##"],
        '-' => ["     ", "     ", "     ", "#####", "     ", "     ", "     "],
        '+' => ["     ", "  #  ", "  #  ", "#####", "  #  ", "  #  ", "     "],
        '=' => ["     ", "     ", "#####", "     ", "#####", "     ", "     "],
        '/' => ["     ", "    #", "   # ", "  #  ", " #   ", "#    ", "     "],
        '(' => ["   # ", "  #  ", " #   ", " #   ", " #   ", "  #  ", "   # "],
        ')' => [" #   ", "  #  ", "   # ", "   # ", "   # ", "  #  ", " #   "],
        ' ' => ["     "; 7],
        _ => return None,
    })
}

/// An RGB image to draw on: `width` pixels a row, row 0 at the top.
pub struct Canvas<'a> {
    pub rgb: &'a mut [u8],
    pub width: usize,
}

impl Canvas<'_> {
    fn height(&self) -> usize {
        self.rgb.len() / 3 / self.width.max(1)
    }

    fn set(&mut self, x: i64, y: i64, color: [u8; 3]) {
        let (w, h) = (self.width as i64, self.height() as i64);
        if (0..w).contains(&x) && (0..h).contains(&y) {
            let i = (y * w + x) as usize * 3;
            self.rgb[i..i + 3].copy_from_slice(&color);
        }
    }

    /// The width in pixels of `text` at `scale`.
    pub fn text_width(text: &str, scale: usize) -> usize {
        text.chars().count() * (GLYPH.0 + 1) * scale
    }

    /// Draws `text` with its top-left corner at (`x`, `y`), each font pixel `scale` × `scale`,
    /// on a `background` box one font pixel wider on every side (so it reads on any image).
    /// Characters the font lacks are drawn as blanks. Clipped to the image.
    pub fn label(&mut self, x: usize, y: usize, text: &str, scale: usize, color: [u8; 3], background: [u8; 3]) {
        let (bw, bh) = (Self::text_width(text, scale) + scale, (GLYPH.1 + 2) * scale);
        for dy in 0..bh {
            for dx in 0..bw {
                self.set((x + dx) as i64 - scale as i64, (y + dy) as i64 - scale as i64, background);
            }
        }
        for (n, c) in text.chars().enumerate() {
            let Some(rows) = glyph(c) else { continue };
            let left = x + n * (GLYPH.0 + 1) * scale;
            for (row, bits) in rows.iter().enumerate() {
                for (column, bit) in bits.bytes().enumerate() {
                    if bit != b'#' {
                        continue;
                    }
                    for sy in 0..scale {
                        for sx in 0..scale {
                            let (px, py) = (left + column * scale + sx, y + row * scale + sy);
                            self.set(px as i64, py as i64, color);
                        }
                    }
                }
            }
        }
    }

    /// Rings of `radius` pixels around every marked pixel of a `panel` (x, y, width, height) of
    /// the canvas, `marks` one flag per panel pixel (row 0 at the top): the ring pixels take
    /// `color`, except marked pixels themselves, which keep theirs.
    pub fn ring_marks(&mut self, panel: (usize, usize, usize, usize), marks: &[bool], radius: f32, color: [u8; 3]) {
        let (px, py, pw, ph) = panel;
        let reach = radius.ceil() as i64 + 1;
        let ring: Vec<(i64, i64)> = (-reach..=reach)
            .flat_map(|dy| (-reach..=reach).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f32).sqrt().round() == radius.round())
            .collect();
        let marked = |x: i64, y: i64| {
            (0..pw as i64).contains(&x) && (0..ph as i64).contains(&y) && marks[y as usize * pw + x as usize]
        };
        for y in 0..ph as i64 {
            for x in 0..pw as i64 {
                if !marked(x, y) {
                    continue;
                }
                for &(dx, dy) in &ring {
                    let (rx, ry) = (x + dx, y + dy);
                    if (0..pw as i64).contains(&rx) && (0..ph as i64).contains(&ry) && !marked(rx, ry) {
                        self.set(px as i64 + rx, py as i64 + ry, color);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_glyph_is_five_by_seven() {
        let text = "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.,:%-+=/() ";
        for c in text.chars() {
            let rows = glyph(c).unwrap();
            assert!(rows.iter().all(|r| r.len() == GLYPH.0), "{c:?}");
        }
        assert!(glyph('~').is_none());
    }

    #[test]
    fn a_label_sets_its_glyph_pixels_on_its_background() {
        let (w, h) = (40, 12);
        let mut rgb = vec![9u8; w * h * 3];
        let mut canvas = Canvas { rgb: &mut rgb, width: w };
        canvas.label(2, 2, "L1", 1, [255; 3], [0; 3]);
        let at = |x: usize, y: usize| [rgb[(y * w + x) * 3], rgb[(y * w + x) * 3 + 1], rgb[(y * w + x) * 3 + 2]];
        // 'L': the left column and the bottom row set, the rest of its box background.
        assert!((0..7).all(|r| at(2, 2 + r) == [255; 3]));
        assert!((0..5).all(|c| at(2 + c, 8) == [255; 3]));
        assert_eq!(at(4, 4), [0; 3]);
        // '1' starts a glyph and a space later: its stem in column 2.
        assert_eq!(at(8 + 2, 4), [255; 3]);
        // Outside the background box the image is untouched.
        assert_eq!(at(30, 5), [9; 3]);
        assert_eq!(at(2, 11), [9; 3]);
    }

    #[test]
    fn a_single_marked_pixel_gets_a_ring() {
        let (w, h) = (15, 15);
        let mut rgb = vec![0u8; w * h * 3];
        let mut marks = vec![false; w * h];
        marks[7 * w + 7] = true;
        let mut canvas = Canvas { rgb: &mut rgb, width: w };
        canvas.ring_marks((0, 0, w, h), &marks, 4.0, [255, 255, 0]);
        let ringed = |x: usize, y: usize| rgb[(y * w + x) * 3] == 255;
        // At distance 4 in the four directions and on the diagonals, not at the centre or
        // next to it, nor in the corners.
        for (x, y) in [(11, 7), (3, 7), (7, 11), (7, 3), (10, 10), (4, 4)] {
            assert!(ringed(x, y), "({x}, {y})");
        }
        for (x, y) in [(7, 7), (8, 7), (7, 9), (0, 0), (14, 14)] {
            assert!(!ringed(x, y), "({x}, {y})");
        }
        let count = (0..w * h).filter(|&i| rgb[i * 3] == 255).count();
        assert!((20..=40).contains(&count), "a thin ring: {count} pixels");
    }
}
