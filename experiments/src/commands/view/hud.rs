//! The heads-up text drawn into the viewer's frame: a 5×7 bitmap font of our own for the
//! printable ASCII the viewer writes (lower case is drawn as upper case; anything else as `?`),
//! drawn on a darkened band so it reads over any image. Pixels are `0x00RRGGBB` words, the
//! framebuffer's format.

/// One glyph: 7 rows of 5 bits, the leftmost pixel in bit 4.
type Glyph = [u8; 7];

/// The glyphs, by character.
const GLYPHS: &[(char, Glyph)] = &[
    (' ', [0, 0, 0, 0, 0, 0, 0]),
    ('!', [4, 4, 4, 4, 4, 0, 4]),
    ('"', [10, 10, 0, 0, 0, 0, 0]),
    ('#', [10, 10, 31, 10, 31, 10, 10]),
    ('%', [24, 25, 2, 4, 8, 19, 3]),
    ('\'', [4, 4, 0, 0, 0, 0, 0]),
    ('(', [2, 4, 8, 8, 8, 4, 2]),
    (')', [8, 4, 2, 2, 2, 4, 8]),
    ('*', [0, 4, 21, 14, 21, 4, 0]),
    ('+', [0, 4, 4, 31, 4, 4, 0]),
    (',', [0, 0, 0, 0, 12, 4, 8]),
    ('-', [0, 0, 0, 31, 0, 0, 0]),
    ('.', [0, 0, 0, 0, 0, 12, 12]),
    ('/', [0, 1, 2, 4, 8, 16, 0]),
    ('0', [14, 17, 19, 21, 25, 17, 14]),
    ('1', [4, 12, 4, 4, 4, 4, 14]),
    ('2', [14, 17, 1, 2, 4, 8, 31]),
    ('3', [31, 2, 4, 2, 1, 17, 14]),
    ('4', [2, 6, 10, 18, 31, 2, 2]),
    ('5', [31, 16, 30, 1, 1, 17, 14]),
    ('6', [6, 8, 16, 30, 17, 17, 14]),
    ('7', [31, 1, 2, 4, 8, 8, 8]),
    ('8', [14, 17, 17, 14, 17, 17, 14]),
    ('9', [14, 17, 17, 15, 1, 2, 12]),
    (':', [0, 12, 12, 0, 12, 12, 0]),
    (';', [0, 12, 12, 0, 12, 4, 8]),
    ('<', [2, 4, 8, 16, 8, 4, 2]),
    ('=', [0, 0, 31, 0, 31, 0, 0]),
    ('>', [8, 4, 2, 1, 2, 4, 8]),
    ('?', [14, 17, 1, 2, 4, 0, 4]),
    ('A', [14, 17, 17, 31, 17, 17, 17]),
    ('B', [30, 17, 17, 30, 17, 17, 30]),
    ('C', [14, 17, 16, 16, 16, 17, 14]),
    ('D', [30, 17, 17, 17, 17, 17, 30]),
    ('E', [31, 16, 16, 30, 16, 16, 31]),
    ('F', [31, 16, 16, 30, 16, 16, 16]),
    ('G', [14, 17, 16, 23, 17, 17, 15]),
    ('H', [17, 17, 17, 31, 17, 17, 17]),
    ('I', [14, 4, 4, 4, 4, 4, 14]),
    ('J', [7, 2, 2, 2, 2, 18, 12]),
    ('K', [17, 18, 20, 24, 20, 18, 17]),
    ('L', [16, 16, 16, 16, 16, 16, 31]),
    ('M', [17, 27, 21, 21, 17, 17, 17]),
    ('N', [17, 17, 25, 21, 19, 17, 17]),
    ('O', [14, 17, 17, 17, 17, 17, 14]),
    ('P', [30, 17, 17, 30, 16, 16, 16]),
    ('Q', [14, 17, 17, 17, 21, 18, 13]),
    ('R', [30, 17, 17, 30, 20, 18, 17]),
    ('S', [15, 16, 16, 14, 1, 1, 30]),
    ('T', [31, 4, 4, 4, 4, 4, 4]),
    ('U', [17, 17, 17, 17, 17, 17, 14]),
    ('V', [17, 17, 17, 17, 17, 10, 4]),
    ('W', [17, 17, 17, 21, 21, 21, 10]),
    ('X', [17, 17, 10, 4, 10, 17, 17]),
    ('Y', [17, 17, 10, 4, 4, 4, 4]),
    ('Z', [31, 1, 2, 4, 8, 16, 31]),
    ('[', [14, 8, 8, 8, 8, 8, 14]),
    (']', [14, 2, 2, 2, 2, 2, 14]),
    ('^', [4, 10, 17, 0, 0, 0, 0]),
    ('_', [0, 0, 0, 0, 0, 0, 31]),
    ('|', [4, 4, 4, 4, 4, 4, 4]),
];

/// The glyph of `c` (`?` for a character the font lacks).
fn glyph(c: char) -> Glyph {
    let c = c.to_ascii_uppercase();
    GLYPHS
        .iter()
        .find(|g| g.0 == c)
        .or_else(|| GLYPHS.iter().find(|g| g.0 == '?'))
        .map(|g| g.1)
        .unwrap_or([0; 7])
}

/// A character cell is 6×9 font pixels (a column and two rows of space).
const CELL_W: usize = 6;
const CELL_H: usize = 9;

/// The font scale for a frame `width` pixels wide: 1, or 2 on wide frames.
pub fn scale_for(width: usize) -> usize {
    if width >= 1200 {
        2
    } else {
        1
    }
}

/// Characters that fit on a line of a frame `width` pixels wide at `scale`.
pub fn columns(width: usize, scale: usize) -> usize {
    (width.saturating_sub(4) / (CELL_W * scale)).max(1)
}

/// Break `text` into lines of at most `cols` characters, at `sep` where it can.
pub fn wrap(text: &str, sep: &str, cols: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for (k, part) in text.split(sep).enumerate() {
        let line = lines.last_mut().expect("never empty");
        let joined = if k == 0 || line.is_empty() {
            part.to_string()
        } else {
            format!("{line}{sep}{part}")
        };
        if joined.chars().count() <= cols || line.is_empty() {
            *line = joined;
        } else {
            lines.push(part.to_string());
        }
    }
    lines
        .into_iter()
        .flat_map(|l| {
            let cs: Vec<char> = l.chars().collect();
            if cs.is_empty() {
                return vec![String::new()];
            }
            cs.chunks(cols)
                .map(|c| c.iter().collect::<String>())
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Draw `lines` into `buf` (`width × height`, row-major) from row `top`: a darkened band
/// behind them, the text in `colour`. Returns the row below the band. Lines past the bottom
/// are cut.
pub fn draw_lines(
    buf: &mut [u32],
    (width, height): (usize, usize),
    top: usize,
    lines: &[String],
    colour: u32,
) -> usize {
    let s = scale_for(width);
    let band = (lines.len() * CELL_H * s + 2).min(height.saturating_sub(top));
    for y in top..top + band {
        for p in &mut buf[y * width..(y + 1) * width] {
            // Halve every channel: a translucent black band.
            *p = (*p >> 1) & 0x007f_7f7f;
        }
    }
    for (row, line) in lines.iter().enumerate() {
        let y0 = top + 1 + row * CELL_H * s + s;
        for (col, c) in line.chars().enumerate() {
            let x0 = 2 + col * CELL_W * s;
            draw_glyph(buf, (width, height), (x0, y0), glyph(c), s, colour);
        }
    }
    top + band
}

fn draw_glyph(
    buf: &mut [u32],
    (width, height): (usize, usize),
    (x0, y0): (usize, usize),
    g: Glyph,
    s: usize,
    colour: u32,
) {
    for (gy, bits) in g.iter().enumerate() {
        for gx in 0..5 {
            if bits & (16 >> gx) == 0 {
                continue;
            }
            for dy in 0..s {
                for dx in 0..s {
                    let (x, y) = (x0 + gx * s + dx, y0 + gy * s + dy);
                    if x < width && y < height {
                        buf[y * width + x] = colour;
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
    fn every_glyph_is_five_pixels_wide_and_distinct() {
        for (c, g) in GLYPHS {
            assert!(g.iter().all(|&r| r < 32), "{c}: a row wider than 5 pixels");
        }
        for (i, a) in GLYPHS.iter().enumerate() {
            for b in &GLYPHS[i + 1..] {
                assert!(a.0 != b.0 && a.1 != b.1, "{} and {} are the same", a.0, b.0);
            }
        }
        assert_eq!(glyph('a'), glyph('A'));
        assert_eq!(glyph('\u{b3}'), glyph('?'));
    }

    #[test]
    fn text_is_drawn_inside_its_band_and_the_frame() {
        let (w, h) = (40, 12);
        let mut buf = vec![0x00ff_ffffu32; w * h];
        let below = draw_lines(&mut buf, (w, h), 0, &["HI".to_string()], 0x0000_ff00);
        assert_eq!(below, 11);
        // The band is darkened, the glyphs are green, and nothing below the band changed.
        assert!(buf[..w * below].contains(&0x0000_ff00));
        assert!(buf[..w * below].contains(&0x007f_7f7f));
        assert!(buf[w * below..].iter().all(|&p| p == 0x00ff_ffff));
        // `H`'s left column, one pixel in from the band's edge.
        assert_eq!(buf[2 * w + 2], 0x0000_ff00);
    }

    #[test]
    fn lines_wrap_at_separators_then_anywhere() {
        assert_eq!(wrap("ab | cd | ef", " | ", 7), vec!["ab | cd", "ef"]);
        assert_eq!(wrap("abcdefgh", " | ", 3), vec!["abc", "def", "gh"]);
        assert_eq!(wrap("", " | ", 3), vec![""]);
    }
}
