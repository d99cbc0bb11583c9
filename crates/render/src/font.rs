//! A tiny built-in bitmap font (5 x 7 pixel glyphs with a 2-row descender, printable
//! ASCII), drawn by our own code, so charts and legends need no font files or C
//! libraries. Glyphs are written below as pictures ('#' = ink) and packed at compile time.

use crate::image::RgbaImage;

/// Glyph width in font pixels.
pub const GLYPH_WIDTH: u32 = 5;
/// Glyph height in font pixels: 7 rows down to the baseline plus 2 descender rows.
pub const GLYPH_HEIGHT: u32 = 9;
/// Horizontal advance per character (glyph plus one column of spacing).
pub const ADVANCE: u32 = GLYPH_WIDTH + 1;
/// Height of a cap letter (rows above and on the baseline).
pub const CAP_HEIGHT: u32 = 7;

const FIRST: u8 = b' ';
const LAST: u8 = b'~';

/// Pictures of every printable ASCII glyph, in code order from ' ' to '~'. Rows not given
/// (descender rows for most glyphs) are empty.
const GLYPH_PICTURES: [&[&str]; (LAST - FIRST + 1) as usize] = [
    &[], // ' '
    &[
        "..#..", "..#..", "..#..", "..#..", "..#..", ".....", "..#..",
    ], // !
    &[".#.#.", ".#.#.", ".#.#."], // "
    &[
        ".#.#.", ".#.#.", "#####", ".#.#.", "#####", ".#.#.", ".#.#.",
    ], // #
    &[
        "..#..", ".####", "#.#..", ".###.", "..#.#", "####.", "..#..",
    ], // $
    &[
        "##...", "##..#", "...#.", "..#..", ".#...", "#..##", "...##",
    ], // %
    &[
        ".##..", "#..#.", "#.#..", ".#...", "#.#.#", "#..#.", ".##.#",
    ], // &
    &["..#..", "..#..", ".#..."], // '
    &[
        "...#.", "..#..", ".#...", ".#...", ".#...", "..#..", "...#.",
    ], // (
    &[
        ".#...", "..#..", "...#.", "...#.", "...#.", "..#..", ".#...",
    ], // )
    &[
        ".....", "..#..", "#.#.#", ".###.", "#.#.#", "..#..", ".....",
    ], // *
    &[
        ".....", "..#..", "..#..", "#####", "..#..", "..#..", ".....",
    ], // +
    &[
        ".....", ".....", ".....", ".....", ".....", ".##..", "..#..", ".#...",
    ], // ,
    &[".....", ".....", ".....", "#####"], // -
    &[
        ".....", ".....", ".....", ".....", ".....", ".##..", ".##..",
    ], // .
    &[
        "....#", "....#", "...#.", "..#..", ".#...", "#....", "#....",
    ], // /
    &[
        ".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###.",
    ], // 0
    &[
        "..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###.",
    ], // 1
    &[
        ".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####",
    ], // 2
    &[
        "#####", "...#.", "..#..", "...#.", "....#", "#...#", ".###.",
    ], // 3
    &[
        "...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#.",
    ], // 4
    &[
        "#####", "#....", "####.", "....#", "....#", "#...#", ".###.",
    ], // 5
    &[
        "..##.", ".#...", "#....", "####.", "#...#", "#...#", ".###.",
    ], // 6
    &[
        "#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#...",
    ], // 7
    &[
        ".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###.",
    ], // 8
    &[
        ".###.", "#...#", "#...#", ".####", "....#", "...#.", ".##..",
    ], // 9
    &[
        ".....", ".##..", ".##..", ".....", ".##..", ".##..", ".....",
    ], // :
    &[
        ".....", ".##..", ".##..", ".....", ".##..", "..#..", ".#...",
    ], // ;
    &[
        "...#.", "..#..", ".#...", "#....", ".#...", "..#..", "...#.",
    ], // <
    &[".....", ".....", "#####", ".....", "#####"], // =
    &[
        ".#...", "..#..", "...#.", "....#", "...#.", "..#..", ".#...",
    ], // >
    &[
        ".###.", "#...#", "....#", "...#.", "..#..", ".....", "..#..",
    ], // ?
    &[
        ".###.", "#...#", "....#", ".##.#", "#.#.#", "#.#.#", ".###.",
    ], // @
    &[
        ".###.", "#...#", "#...#", "#####", "#...#", "#...#", "#...#",
    ], // A
    &[
        "####.", "#...#", "#...#", "####.", "#...#", "#...#", "####.",
    ], // B
    &[
        ".###.", "#...#", "#....", "#....", "#....", "#...#", ".###.",
    ], // C
    &[
        "###..", "#..#.", "#...#", "#...#", "#...#", "#..#.", "###..",
    ], // D
    &[
        "#####", "#....", "#....", "####.", "#....", "#....", "#####",
    ], // E
    &[
        "#####", "#....", "#....", "####.", "#....", "#....", "#....",
    ], // F
    &[
        ".###.", "#...#", "#....", "#.###", "#...#", "#...#", ".####",
    ], // G
    &[
        "#...#", "#...#", "#...#", "#####", "#...#", "#...#", "#...#",
    ], // H
    &[
        ".###.", "..#..", "..#..", "..#..", "..#..", "..#..", ".###.",
    ], // I
    &[
        "..###", "...#.", "...#.", "...#.", "...#.", "#..#.", ".##..",
    ], // J
    &[
        "#...#", "#..#.", "#.#..", "##...", "#.#..", "#..#.", "#...#",
    ], // K
    &[
        "#....", "#....", "#....", "#....", "#....", "#....", "#####",
    ], // L
    &[
        "#...#", "##.##", "#.#.#", "#.#.#", "#...#", "#...#", "#...#",
    ], // M
    &[
        "#...#", "#...#", "##..#", "#.#.#", "#..##", "#...#", "#...#",
    ], // N
    &[
        ".###.", "#...#", "#...#", "#...#", "#...#", "#...#", ".###.",
    ], // O
    &[
        "####.", "#...#", "#...#", "####.", "#....", "#....", "#....",
    ], // P
    &[
        ".###.", "#...#", "#...#", "#...#", "#.#.#", "#..#.", ".##.#",
    ], // Q
    &[
        "####.", "#...#", "#...#", "####.", "#.#..", "#..#.", "#...#",
    ], // R
    &[
        ".####", "#....", "#....", ".###.", "....#", "....#", "####.",
    ], // S
    &[
        "#####", "..#..", "..#..", "..#..", "..#..", "..#..", "..#..",
    ], // T
    &[
        "#...#", "#...#", "#...#", "#...#", "#...#", "#...#", ".###.",
    ], // U
    &[
        "#...#", "#...#", "#...#", "#...#", "#...#", ".#.#.", "..#..",
    ], // V
    &[
        "#...#", "#...#", "#...#", "#.#.#", "#.#.#", "#.#.#", ".#.#.",
    ], // W
    &[
        "#...#", "#...#", ".#.#.", "..#..", ".#.#.", "#...#", "#...#",
    ], // X
    &[
        "#...#", "#...#", ".#.#.", "..#..", "..#..", "..#..", "..#..",
    ], // Y
    &[
        "#####", "....#", "...#.", "..#..", ".#...", "#....", "#####",
    ], // Z
    &[
        ".###.", ".#...", ".#...", ".#...", ".#...", ".#...", ".###.",
    ], // [
    &[
        "#....", "#....", ".#...", "..#..", "...#.", "....#", "....#",
    ], // \
    &[
        ".###.", "...#.", "...#.", "...#.", "...#.", "...#.", ".###.",
    ], // ]
    &["..#..", ".#.#.", "#...#"], // ^
    &[
        ".....", ".....", ".....", ".....", ".....", ".....", ".....", "#####",
    ], // _
    &[".#...", "..#.."], // `
    &[
        ".....", ".....", ".###.", "....#", ".####", "#...#", ".####",
    ], // a
    &[
        "#....", "#....", "####.", "#...#", "#...#", "#...#", "####.",
    ], // b
    &[
        ".....", ".....", ".###.", "#....", "#....", "#...#", ".###.",
    ], // c
    &[
        "....#", "....#", ".####", "#...#", "#...#", "#...#", ".####",
    ], // d
    &[
        ".....", ".....", ".###.", "#...#", "#####", "#....", ".###.",
    ], // e
    &[
        "..##.", ".#..#", ".#...", "###..", ".#...", ".#...", ".#...",
    ], // f
    &[
        ".....", ".....", ".####", "#...#", "#...#", "#...#", ".####", "....#", ".###.",
    ], // g
    &[
        "#....", "#....", "#.##.", "##..#", "#...#", "#...#", "#...#",
    ], // h
    &[
        "..#..", ".....", ".##..", "..#..", "..#..", "..#..", ".###.",
    ], // i
    &[
        "...#.", ".....", "..##.", "...#.", "...#.", "...#.", "...#.", "#..#.", ".##..",
    ], // j
    &[
        "#....", "#....", "#..#.", "#.#..", "##...", "#.#..", "#..#.",
    ], // k
    &[
        ".##..", "..#..", "..#..", "..#..", "..#..", "..#..", ".###.",
    ], // l
    &[
        ".....", ".....", "##.#.", "#.#.#", "#.#.#", "#.#.#", "#.#.#",
    ], // m
    &[
        ".....", ".....", "#.##.", "##..#", "#...#", "#...#", "#...#",
    ], // n
    &[
        ".....", ".....", ".###.", "#...#", "#...#", "#...#", ".###.",
    ], // o
    &[
        ".....", ".....", "####.", "#...#", "#...#", "#...#", "####.", "#....", "#....",
    ], // p
    &[
        ".....", ".....", ".####", "#...#", "#...#", "#...#", ".####", "....#", "....#",
    ], // q
    &[
        ".....", ".....", "#.##.", "##..#", "#....", "#....", "#....",
    ], // r
    &[
        ".....", ".....", ".####", "#....", ".###.", "....#", "####.",
    ], // s
    &[
        ".#...", ".#...", "###..", ".#...", ".#...", ".#..#", "..##.",
    ], // t
    &[
        ".....", ".....", "#...#", "#...#", "#...#", "#..##", ".##.#",
    ], // u
    &[
        ".....", ".....", "#...#", "#...#", "#...#", ".#.#.", "..#..",
    ], // v
    &[
        ".....", ".....", "#...#", "#...#", "#.#.#", "#.#.#", ".#.#.",
    ], // w
    &[
        ".....", ".....", "#...#", ".#.#.", "..#..", ".#.#.", "#...#",
    ], // x
    &[
        ".....", ".....", "#...#", "#...#", "#...#", "#...#", ".####", "....#", ".###.",
    ], // y
    &[
        ".....", ".....", "#####", "...#.", "..#..", ".#...", "#####",
    ], // z
    &[
        "...#.", "..#..", "..#..", ".#...", "..#..", "..#..", "...#.",
    ], // {
    &[
        "..#..", "..#..", "..#..", "..#..", "..#..", "..#..", "..#..",
    ], // |
    &[
        ".#...", "..#..", "..#..", "...#.", "..#..", "..#..", ".#...",
    ], // }
    &[".....", ".....", ".#...", "#.#.#", "...#."], // ~
];

/// One glyph: a bit mask per row, bit 4 = leftmost column.
type Glyph = [u8; GLYPH_HEIGHT as usize];

const GLYPHS: [Glyph; GLYPH_PICTURES.len()] = pack_glyphs();

const fn pack_glyphs() -> [Glyph; GLYPH_PICTURES.len()] {
    let mut out = [[0u8; GLYPH_HEIGHT as usize]; GLYPH_PICTURES.len()];
    let mut g = 0;
    while g < GLYPH_PICTURES.len() {
        let rows = GLYPH_PICTURES[g];
        assert!(
            rows.len() <= GLYPH_HEIGHT as usize,
            "glyph has too many rows"
        );
        let mut r = 0;
        while r < rows.len() {
            let row = rows[r].as_bytes();
            assert!(
                row.len() == GLYPH_WIDTH as usize,
                "glyph row must be 5 wide"
            );
            let mut bits = 0u8;
            let mut c = 0;
            while c < row.len() {
                assert!(
                    row[c] == b'#' || row[c] == b'.',
                    "glyph rows use '#' and '.'"
                );
                bits = (bits << 1) | (row[c] == b'#') as u8;
                c += 1;
            }
            out[g][r] = bits;
            r += 1;
        }
        g += 1;
    }
    out
}

/// The glyph of `c`; characters outside printable ASCII draw as '?'.
fn glyph(c: char) -> &'static Glyph {
    let code = if (FIRST as char..=LAST as char).contains(&c) {
        c as u8
    } else {
        b'?'
    };
    &GLYPHS[(code - FIRST) as usize]
}

/// Whether font pixel (`col`, `row`) of `c` is ink.
pub fn is_ink(c: char, col: u32, row: u32) -> bool {
    col < GLYPH_WIDTH
        && row < GLYPH_HEIGHT
        && glyph(c)[row as usize] & (1 << (GLYPH_WIDTH - 1 - col)) != 0
}

/// Width in image pixels of `text` drawn at integer `scale` (no trailing spacing).
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    if n == 0 { 0 } else { (n * ADVANCE - 1) * scale }
}

/// Height in image pixels of a line of text (cap height plus descender) at `scale`.
pub fn text_height(scale: u32) -> u32 {
    GLYPH_HEIGHT * scale
}

/// Draws `text` with its top-left corner at (`x`, `y`), each font pixel a
/// `scale` x `scale` block. Clips at the image border.
pub fn draw_text(image: &mut RgbaImage, x: i64, y: i64, text: &str, colour: [u8; 4], scale: u32) {
    let s = i64::from(scale.max(1));
    for (i, c) in text.chars().enumerate() {
        let gx = x + i as i64 * i64::from(ADVANCE) * s;
        for row in 0..GLYPH_HEIGHT {
            for col in 0..GLYPH_WIDTH {
                if is_ink(c, col, row) {
                    image.fill_rect(
                        gx + i64::from(col) * s,
                        y + i64::from(row) * s,
                        s,
                        s,
                        colour,
                    );
                }
            }
        }
    }
}

/// Draws `text` rotated 90 degrees counter-clockwise (reading bottom to top), as a y-axis
/// label; (`x`, `y`) is the top-left of the rotated text's bounding box.
pub fn draw_text_vertical(
    image: &mut RgbaImage,
    x: i64,
    y: i64,
    text: &str,
    colour: [u8; 4],
    scale: u32,
) {
    let s = i64::from(scale.max(1));
    let length = i64::from(text_width(text, scale.max(1)));
    for (i, c) in text.chars().enumerate() {
        let along = i as i64 * i64::from(ADVANCE) * s;
        for row in 0..GLYPH_HEIGHT {
            for col in 0..GLYPH_WIDTH {
                if is_ink(c, col, row) {
                    // Unrotated (u, v) = (along + col, row) maps to (v, length - 1 - u).
                    let px = x + i64::from(row) * s;
                    let py = y + length - (along + i64::from(col) * s) - s;
                    image.fill_rect(px, py, s, s, colour);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_printable_glyph_but_space_has_ink() {
        for code in FIRST + 1..=LAST {
            let c = code as char;
            let inked = (0..GLYPH_HEIGHT)
                .flat_map(|r| (0..GLYPH_WIDTH).map(move |col| (col, r)))
                .any(|(col, r)| is_ink(c, col, r));
            assert!(inked, "glyph {c:?} is empty");
        }
    }

    #[test]
    fn digits_are_distinct_glyphs() {
        for a in b'0'..=b'9' {
            for b in a + 1..=b'9' {
                assert_ne!(
                    glyph(a as char),
                    glyph(b as char),
                    "{} vs {}",
                    a as char,
                    b as char
                );
            }
        }
    }

    #[test]
    fn unknown_characters_draw_as_question_mark() {
        assert_eq!(glyph('µ'), glyph('?'));
    }

    #[test]
    fn text_is_drawn_inside_its_measured_box() {
        let mut image = RgbaImage::new(100, 40, [255; 4]).unwrap();
        let (x, y, scale) = (3, 4, 2);
        draw_text(&mut image, x, y, "Ag1", [0, 0, 0, 255], scale);
        let (w, h) = (text_width("Ag1", scale), text_height(scale));
        let mut inside = 0;
        for py in 0..40 {
            for px in 0..100 {
                if image.pixel(px, py) != [255; 4] {
                    let within = (x as u32..x as u32 + w).contains(&px)
                        && (y as u32..y as u32 + h).contains(&py);
                    assert!(within, "ink at ({px}, {py}) outside the text box");
                    inside += 1;
                }
            }
        }
        assert!(inside > 0);
    }
}
