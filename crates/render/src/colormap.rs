//! Perceptual colour maps for per-vertex scalars (error maps), a [`ColourScale`] that maps
//! a value through one with a fixed range chosen by the caller (so every frame and every
//! model share one legend), and a colour bar legend with labels.
//!
//! The tables are matplotlib's 256-entry 8-bit lookup tables: viridis (by van der Walt and
//! Smith, CC0) and turbo (by Mikhailov, Google, Apache-2.0). Values between entries are
//! interpolated linearly.

use crate::error::{RenderError, Result};
use crate::font;
use crate::image::RgbaImage;

/// A perceptual colour map from [0, 1] to sRGB.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Colormap {
    /// Perceptually uniform, dark purple to yellow; readable in greyscale and by
    /// colour-blind readers. The default.
    #[default]
    Viridis,
    /// Rainbow-like but smooth, dark blue through green to dark red; high contrast, the
    /// look of many published error maps.
    Turbo,
}

const VIRIDIS_HEX: [&str; 16] = [
    "44015444025544035745055845065a45085b46095c460b5e460c5f460e61470f62471163471265471466471567471669",
    "47186a48196b481a6c481c6e481d6f481e70482071482172482273482374472575472676472777472878472a79472b7a",
    "472c7b462d7c462f7c46307d46317e45327f45347f453580453681443781443982433a83433b83433c84423d84423e85",
    "4240854141864142864043874044873f45873f47883e48883e49893d4a893d4b893d4c893c4d8a3c4e8a3b508a3b518a",
    "3a528b3a538b39548b39558b38568b38578c37588c37598c365a8c365b8c355c8c355d8c345e8d345f8d33608d33618d",
    "32628d32638d31648d31658d31668d30678d30688d2f698d2f6a8d2e6b8e2e6c8e2e6d8e2d6e8e2d6f8e2c708e2c718e",
    "2c728e2b738e2b748e2a758e2a768e2a778e29788e29798e287a8e287a8e287b8e277c8e277d8e277e8e267f8e26808e",
    "26818e25828e25838d24848d24858d24868d23878d23888d23898d22898d228a8d228b8d218c8d218d8c218e8c208f8c",
    "20908c20918c1f928c1f938b1f948b1f958b1f968b1e978a1e988a1e998a1e998a1e9a891e9b891e9c891e9d881e9e88",
    "1e9f881ea0871fa1871fa2861fa38620a48520a58521a68521a78422a78423a88323a98224aa8225ab8126ac8127ad80",
    "28ae7f29af7f2ab07e2bb17d2cb17d2eb27c2fb37b30b47a32b57a33b67935b77836b87738b97639b9763bba753dbb74",
    "3ebc7340bd7242be7144be7045bf6f47c06e49c16d4bc26c4dc26b4fc36951c46853c56755c66657c66559c7645bc862",
    "5ec96160c96062ca5f64cb5d67cc5c69cc5b6bcd596dce5870ce5672cf5574d05477d05279d1517cd24f7ed24e81d34c",
    "83d34b86d44988d5478bd5468dd64490d64392d74195d73f97d83e9ad83c9dd93a9fd938a2da37a5da35a7db33aadb32",
    "addc30afdc2eb2dd2cb5dd2bb7dd29bade27bdde26bfdf24c2df22c5df21c7e01fcae01ecde01dcfe11cd2e11bd4e11a",
    "d7e219dae218dce218dfe318e1e318e4e318e7e419e9e419ece41aeee51bf1e51cf3e51ef6e61ff8e621fae622fde724",
];

const TURBO_HEX: [&str; 16] = [
    "30123b31154232184a341b51351e5836215f37236538266c3929723a2c793b2f7f3c32853c358b3d37913e3a963f3d9c",
    "4040a14043a64145ab4148b0424bb5434eba4350be4353c24456c74458cb455bce455ed24560d64563d94666dd4668e0",
    "466be3466de64670e84673eb4675ed4678f0467af2467df4467ff64682f84584f94587fb4589fc448cfd438efd4291fe",
    "4193fe4096fe3f98fe3e9bfe3c9dfd3ba0fc39a2fc38a5fb36a8f934aaf833acf631aff52fb1f32db4f12bb6ef2ab9ed",
    "28bbeb26bde925c0e623c2e421c4e120c6df1ec9dc1dcbda1ccdd71bcfd41ad1d219d3cf18d5cc18d7ca17d9c717dac4",
    "17dcc217debf18e0bd18e1ba19e3b81ae4b61be5b41de7b11ee8af20e9ac22eba924eca627eda329eea02cef9d2ff09a",
    "32f19735f39438f4913bf48d3ff58a42f68746f7834af8804df97c51f97955fa7659fb725dfb6f61fc6c65fc6869fd65",
    "6dfd6271fd5f74fe5c78fe597cfe5680fe5384fe5087fe4d8bfe4b8efe4892fe4695fe4498fe429bfd409efd3ea1fc3d",
    "a4fc3ba6fb3aa9fb39acfa37aef937b1f836b3f835b6f735b9f534bbf434bef334c0f233c3f133c5ef33c8ee33caed33",
    "cdeb34cfea34d1e834d4e735d6e535d8e335dae236dde036dfde36e1dc37e3da37e5d838e7d738e8d538ead339ecd139",
    "edcf39efcd39f0cb3af2c83af3c63af4c43af6c23af7c039f8be39f9bc39f9ba38fab737fbb537fbb336fcb035fcae34",
    "fdab33fda932fda631fda330fea12ffe9e2efe9b2dfe982cfd952bfd9229fd8f28fd8c27fc8926fc8624fb8323fb8022",
    "fa7d20fa7a1ff9771ef8741cf7711bf76e1af66b18f56817f46516f36315f26014f15d13ef5a11ee5810ed550fec520e",
    "ea500de94d0de84b0ce6490be5460ae3440ae24209e04008de3e08dd3c07db3a07d93806d73606d63405d43205d23005",
    "d02f04ce2d04cb2b03c92903c72803c52602c32402c02302be2102bb1f01b91e01b61c01b41b01b11901ae1801ac1601",
    "a91501a61401a31201a011019d10019a0e01970d01940c01910b018e0a018b09018708018407018106027d05027a0402",
];

const fn hex_digit(c: u8) -> u8 {
    match c {
        b'0'..=b'9' => c - b'0',
        b'a'..=b'f' => c - b'a' + 10,
        _ => panic!("colour table holds lower-case hex digits only"),
    }
}

const fn unpack(lines: [&str; 16]) -> [[u8; 3]; 256] {
    let mut out = [[0u8; 3]; 256];
    let mut line = 0;
    while line < 16 {
        let bytes = lines[line].as_bytes();
        assert!(bytes.len() == 96, "each table line holds 16 colours");
        let mut i = 0;
        while i < 48 {
            out[line * 16 + i / 3][i % 3] =
                hex_digit(bytes[2 * i]) * 16 + hex_digit(bytes[2 * i + 1]);
            i += 1;
        }
        line += 1;
    }
    out
}

const VIRIDIS: [[u8; 3]; 256] = unpack(VIRIDIS_HEX);
const TURBO: [[u8; 3]; 256] = unpack(TURBO_HEX);

impl Colormap {
    /// The 256-entry table.
    pub fn table(self) -> &'static [[u8; 3]; 256] {
        match self {
            Self::Viridis => &VIRIDIS,
            Self::Turbo => &TURBO,
        }
    }

    /// The colour at `t` in [0, 1] (clamped; NaN reads as 0), interpolated between
    /// the table's entries, which sit at t = i / 255.
    pub fn rgb(self, t: f32) -> [u8; 3] {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let table = self.table();
        let x = t * 255.0;
        let i = (x.floor() as usize).min(254);
        let f = x - i as f32;
        let (a, b) = (table[i], table[i + 1]);
        [0, 1, 2].map(|k| (f32::from(a[k]) + (f32::from(b[k]) - f32::from(a[k])) * f).round() as u8)
    }

    /// Lower-case name, as a command line would spell it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Viridis => "viridis",
            Self::Turbo => "turbo",
        }
    }

    /// Parses `viridis` or `turbo` (case-insensitive).
    pub fn from_name(name: &str) -> Result<Self> {
        match name.to_ascii_lowercase().as_str() {
            "viridis" => Ok(Self::Viridis),
            "turbo" => Ok(Self::Turbo),
            other => Err(RenderError::invalid(format!(
                "unknown colour map {other:?} (expected viridis or turbo)"
            ))),
        }
    }
}

/// A colour map with a fixed value range: `min` maps to the map's start, `max` to its
/// end, values outside are clamped (so a legend stays honest across frames).
#[derive(Debug, Clone, PartialEq)]
pub struct ColourScale {
    pub colormap: Colormap,
    min: f32,
    max: f32,
}

/// Colour given to a non-finite scalar (missing data): neutral grey.
pub const MISSING_COLOUR: [u8; 3] = [128, 128, 128];

impl ColourScale {
    /// Error when a bound is not finite or `min >= max`.
    pub fn new(colormap: Colormap, min: f32, max: f32) -> Result<Self> {
        if !(min.is_finite() && max.is_finite() && min < max) {
            return Err(RenderError::invalid(format!(
                "colour scale range [{min}, {max}] must be finite with min < max"
            )));
        }
        Ok(Self { colormap, min, max })
    }

    pub fn min(&self) -> f32 {
        self.min
    }

    pub fn max(&self) -> f32 {
        self.max
    }

    /// Position of `value` in the range, clamped to [0, 1]; `None` for non-finite values.
    pub fn normalise(&self, value: f32) -> Option<f32> {
        value
            .is_finite()
            .then(|| ((value - self.min) / (self.max - self.min)).clamp(0.0, 1.0))
    }

    /// The colour of `value`; [`MISSING_COLOUR`] when it is not finite.
    pub fn rgb(&self, value: f32) -> [u8; 3] {
        self.normalise(value)
            .map_or(MISSING_COLOUR, |t| self.colormap.rgb(t))
    }
}

/// Formats a legend or tick value compactly: up to 3 significant decimals, no trailing
/// zeros, scientific notation for very large or small magnitudes.
pub fn format_value(value: f64) -> String {
    if value == 0.0 {
        return "0".to_string();
    }
    let magnitude = value.abs();
    if !(1e-3..1e5).contains(&magnitude) {
        let s = format!("{value:.2e}");
        // "1.00e-4" -> "1e-4"
        return match s.split_once('e') {
            Some((mantissa, exp)) => {
                let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
                format!("{mantissa}e{exp}")
            }
            None => s,
        };
    }
    let decimals = (3 - magnitude.log10().floor() as i32).clamp(0, 6) as usize;
    let s = format!("{value:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Where a colour bar goes and how it is labelled.
#[derive(Debug, Clone, PartialEq)]
pub struct ColourBar {
    /// Left edge of the bar in pixels.
    pub x: i64,
    /// Top edge of the bar in pixels.
    pub y: i64,
    pub width: u32,
    pub height: u32,
    /// Unit or caption drawn above the bar, e.g. "mm"; empty for none.
    pub caption: String,
    pub text_colour: [u8; 4],
    pub text_scale: u32,
}

impl ColourBar {
    /// A bar along the right edge of an image of the given size, leaving room for labels.
    pub fn right_edge(image_width: u32, image_height: u32, caption: &str, dark_text: bool) -> Self {
        let text_scale = if image_height >= 400 { 2 } else { 1 };
        let label_room = font::text_width("0.000", text_scale) + 8;
        let width = (image_width / 40).clamp(8, 24);
        let height = image_height * 3 / 5;
        Self {
            x: i64::from(image_width) - i64::from(width + label_room + 6),
            y: i64::from((image_height - height) / 2),
            width,
            height,
            caption: caption.to_string(),
            text_colour: if dark_text {
                [20, 20, 20, 255]
            } else {
                [235, 235, 235, 255]
            },
            text_scale,
        }
    }

    /// Draws the bar (max at the top), a frame, and labels for max, middle and min to its
    /// right, plus the caption above.
    pub fn draw(&self, image: &mut RgbaImage, scale: &ColourScale) {
        let h = self.height.max(2);
        for row in 0..h {
            let t = 1.0 - row as f32 / (h - 1) as f32;
            let [r, g, b] = scale.colormap.rgb(t);
            image.fill_rect(
                self.x,
                self.y + i64::from(row),
                i64::from(self.width),
                1,
                [r, g, b, 255],
            );
        }
        image.stroke_rect(
            self.x - 1,
            self.y - 1,
            i64::from(self.width) + 2,
            i64::from(h) + 2,
            self.text_colour,
        );
        let s = self.text_scale.max(1);
        let text_h = i64::from(font::CAP_HEIGHT * s);
        let label_x = self.x + i64::from(self.width) + 9;
        let mid = 0.5 * (f64::from(scale.min()) + f64::from(scale.max()));
        for (value, y_centre) in [
            (f64::from(scale.max()), self.y),
            (mid, self.y + i64::from(h) / 2),
            (f64::from(scale.min()), self.y + i64::from(h) - 1),
        ] {
            image.fill_rect(label_x - 8, y_centre, 5, 1, self.text_colour);
            font::draw_text(
                image,
                label_x,
                y_centre - text_h / 2,
                &format_value(value),
                self.text_colour,
                s,
            );
        }
        if !self.caption.is_empty() {
            let caption_y = self.y - text_h - 8;
            font::draw_text(image, self.x, caption_y, &self.caption, self.text_colour, s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_entries_are_hit_exactly_at_their_positions() {
        for map in [Colormap::Viridis, Colormap::Turbo] {
            for i in [0usize, 1, 77, 128, 254, 255] {
                assert_eq!(
                    map.rgb(i as f32 / 255.0),
                    map.table()[i],
                    "{map:?} entry {i}"
                );
            }
        }
    }

    #[test]
    fn out_of_range_and_nan_are_clamped() {
        let map = Colormap::Turbo;
        assert_eq!(map.rgb(-3.0), map.table()[0]);
        assert_eq!(map.rgb(7.0), map.table()[255]);
        assert_eq!(map.rgb(f32::NAN), map.table()[0]);
        let scale = ColourScale::new(map, 1.0, 3.0).unwrap();
        assert_eq!(scale.rgb(0.0), map.rgb(0.0));
        assert_eq!(scale.rgb(2.0), map.rgb(0.5));
        assert_eq!(scale.rgb(f32::INFINITY), MISSING_COLOUR);
    }

    #[test]
    fn bad_ranges_are_rejected() {
        for (lo, hi) in [
            (1.0, 1.0),
            (2.0, 1.0),
            (f32::NAN, 1.0),
            (0.0, f32::INFINITY),
        ] {
            assert!(
                ColourScale::new(Colormap::Viridis, lo, hi).is_err(),
                "[{lo}, {hi}]"
            );
        }
    }

    #[test]
    fn names_round_trip() {
        for map in [Colormap::Viridis, Colormap::Turbo] {
            assert_eq!(
                Colormap::from_name(&map.name().to_uppercase()).unwrap(),
                map
            );
        }
        assert!(Colormap::from_name("jet").is_err());
    }

    #[test]
    fn values_format_compactly_and_parse_back() {
        for v in [0.0, 1.0, 2.5, 0.125, 12.75, 1234.5, 1e-5, -3.25, 2e7] {
            let s = format_value(v);
            let back: f64 = s.parse().unwrap();
            assert!((back - v).abs() <= v.abs() * 5e-3, "{v} -> {s}");
            assert!(s.len() <= 8, "{v} -> {s} too long");
        }
    }
}
