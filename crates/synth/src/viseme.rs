//! From espeak-ng phonemes to per-frame mouth parameters.
//!
//! espeak-ng's phoneme mnemonics differ per language (`aI`, `A~`, `l^`, `t_s\`, `R2`, ...),
//! so a phoneme is mapped by its *articulatory class* ([`classify`]): the mnemonic's base
//! symbol (stress marks and length / variant modifiers stripped) is looked up among the
//! consonant symbols espeak uses across its languages, and vowels are read from their
//! quality letters (height and rounding). Anything unknown falls back to
//! [`PhonemeClass::Other`], a mid, neutral, weakly dominant target that simply follows its
//! neighbours. Diphthongs (`aI`, `OY`, `@U`) are split into their two qualities.
//!
//! Each class has target values of the five [`Viseme`] parameters (the table in
//! [`PhonemeClass::target`]), and a dominance; per-frame values are blended with
//! Cohen & Massaro's (1993) dominance functions: each segment s contributes
//! `D_s(t) = alpha_s * exp(-max(0, |t - c_s| - h_s) / tau_s)` around its centre `c_s`, and a
//! parameter is `sum_s D_s T_s / sum_s D_s`. Bilabial closure and labiodental contact have a
//! high alpha on their own parameter, so they are reached even between open vowels (as
//! speakers do), while alveolars and velars, whose lip shape is free, take their neighbours'.
//!
//! | class | jaw | round | spread | close | bite | notes |
//! |---|---|---|---|---|---|---|
//! | Pause | 0 | 0 | 0 | 0 | 0 | rest, plateau over the pause |
//! | Bilabial p b m B p\ | 0.10 | 0 | 0 | **1** | 0 | closure dominant |
//! | Labiodental f v | 0.12 | 0 | 0.1 | 0 | **1** | lower lip to upper teeth |
//! | Dental T D | 0.22 | 0 | 0.25 | 0 | 0 | |
//! | Alveolar t d n l s z r ts dz | 0.18 | 0 | 0.1 | 0 | 0 | weak: takes context |
//! | Postalveolar S Z tS dZ s\ z\ | 0.16 | 0.55 | 0 | 0 | 0 | protruded |
//! | Palatal j C J l^ n^ c | 0.15 | 0 | 0.4 | 0 | 0 | |
//! | Velar k g N x G Q X q | 0.25 | 0 | 0 | 0 | 0 | weak |
//! | Glottal h ? | 0.3 | 0 | 0 | 0 | 0 | very weak |
//! | Labiovelar w H W(approx.) | 0.10 | 0.95 | 0 | 0 | 0 | |
//! | Rhotic r (English) R (uvular) | 0.2 | 0.3 | 0 | 0 | 0 | |
//! | OpenVowel a A & { | 0.9 | 0 | 0.2 | 0 | 0 | |
//! | OpenRoundedVowel 0 Q(vowel) | 0.75 | 0.45 | 0 | 0 | 0 | |
//! | MidVowel e E @ 3 V | 0.45 | 0 | 0.3 | 0 | 0 | |
//! | MidRoundedVowel o O 2 9 W | 0.45 | 0.75 | 0 | 0 | 0 | |
//! | CloseVowel i I | 0.15 | 0 | 0.8 | 0 | 0 | |
//! | CloseRoundedVowel u U y Y | 0.15 | 1.0 | 0 | 0 | 0 | |
//! | Other | 0.3 | 0 | 0 | 0 | 0 | fallback, weak |

use serde::{Deserialize, Serialize};

use crate::espeak::PhonemeTiming;

/// The mouth parameters, each in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Viseme {
    /// Jaw opening (fraction of the rig's maximum jaw angle).
    pub jaw: f64,
    /// Lip rounding and protrusion.
    pub round: f64,
    /// Lip spreading (corners outward).
    pub spread: f64,
    /// Lip closure (bilabials): the lips meet whatever the jaw does.
    pub close: f64,
    /// Lower lip to upper teeth (labiodentals).
    pub bite: f64,
}

impl Viseme {
    pub const PARAMETERS: [&'static str; 5] = ["jaw", "round", "spread", "close", "bite"];

    pub fn to_array(self) -> [f64; 5] {
        [self.jaw, self.round, self.spread, self.close, self.bite]
    }

    pub fn from_array(a: [f64; 5]) -> Viseme {
        Viseme {
            jaw: a[0],
            round: a[1],
            spread: a[2],
            close: a[3],
            bite: a[4],
        }
    }

    /// How far the lips are apart, 0 (touching) to 1: jaw opening not cancelled by closure
    /// or labiodental contact.
    pub fn lip_opening(self) -> f64 {
        self.jaw * (1.0 - self.close) * (1.0 - 0.8 * self.bite)
    }
}

/// Articulatory classes of phonemes, the key of the viseme table (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PhonemeClass {
    Pause,
    Bilabial,
    Labiodental,
    Dental,
    Alveolar,
    Postalveolar,
    Palatal,
    Velar,
    Glottal,
    Labiovelar,
    Rhotic,
    OpenVowel,
    OpenRoundedVowel,
    MidVowel,
    MidRoundedVowel,
    CloseVowel,
    CloseRoundedVowel,
    Other,
}

impl PhonemeClass {
    pub const ALL: [PhonemeClass; 18] = [
        PhonemeClass::Pause,
        PhonemeClass::Bilabial,
        PhonemeClass::Labiodental,
        PhonemeClass::Dental,
        PhonemeClass::Alveolar,
        PhonemeClass::Postalveolar,
        PhonemeClass::Palatal,
        PhonemeClass::Velar,
        PhonemeClass::Glottal,
        PhonemeClass::Labiovelar,
        PhonemeClass::Rhotic,
        PhonemeClass::OpenVowel,
        PhonemeClass::OpenRoundedVowel,
        PhonemeClass::MidVowel,
        PhonemeClass::MidRoundedVowel,
        PhonemeClass::CloseVowel,
        PhonemeClass::CloseRoundedVowel,
        PhonemeClass::Other,
    ];

    pub fn index(self) -> usize {
        PhonemeClass::ALL
            .iter()
            .position(|&c| c == self)
            .expect("ALL lists every class")
    }

    pub fn is_vowel(self) -> bool {
        matches!(
            self,
            PhonemeClass::OpenVowel
                | PhonemeClass::OpenRoundedVowel
                | PhonemeClass::MidVowel
                | PhonemeClass::MidRoundedVowel
                | PhonemeClass::CloseVowel
                | PhonemeClass::CloseRoundedVowel
        )
    }

    /// Target parameters (module docs' table).
    pub fn target(self) -> Viseme {
        let v = |jaw, round, spread, close, bite| Viseme {
            jaw,
            round,
            spread,
            close,
            bite,
        };
        match self {
            PhonemeClass::Pause => v(0.0, 0.0, 0.0, 0.0, 0.0),
            PhonemeClass::Bilabial => v(0.10, 0.0, 0.0, 1.0, 0.0),
            PhonemeClass::Labiodental => v(0.12, 0.0, 0.1, 0.0, 1.0),
            PhonemeClass::Dental => v(0.22, 0.0, 0.25, 0.0, 0.0),
            PhonemeClass::Alveolar => v(0.18, 0.0, 0.1, 0.0, 0.0),
            PhonemeClass::Postalveolar => v(0.16, 0.55, 0.0, 0.0, 0.0),
            PhonemeClass::Palatal => v(0.15, 0.0, 0.4, 0.0, 0.0),
            PhonemeClass::Velar => v(0.25, 0.0, 0.0, 0.0, 0.0),
            PhonemeClass::Glottal => v(0.3, 0.0, 0.0, 0.0, 0.0),
            PhonemeClass::Labiovelar => v(0.10, 0.95, 0.0, 0.0, 0.0),
            PhonemeClass::Rhotic => v(0.2, 0.3, 0.0, 0.0, 0.0),
            PhonemeClass::OpenVowel => v(0.9, 0.0, 0.2, 0.0, 0.0),
            PhonemeClass::OpenRoundedVowel => v(0.75, 0.45, 0.0, 0.0, 0.0),
            PhonemeClass::MidVowel => v(0.45, 0.0, 0.3, 0.0, 0.0),
            PhonemeClass::MidRoundedVowel => v(0.45, 0.75, 0.0, 0.0, 0.0),
            PhonemeClass::CloseVowel => v(0.15, 0.0, 0.8, 0.0, 0.0),
            PhonemeClass::CloseRoundedVowel => v(0.15, 1.0, 0.0, 0.0, 0.0),
            PhonemeClass::Other => v(0.3, 0.0, 0.0, 0.0, 0.0),
        }
    }

    /// Dominance magnitude per parameter: how strongly this segment imposes its target.
    fn dominance(self) -> [f64; 5] {
        match self {
            // Lips must meet: closure overrides everything nearby.
            PhonemeClass::Bilabial => [1.0, 1.0, 1.0, 25.0, 1.0],
            PhonemeClass::Labiodental => [1.0, 1.0, 1.0, 1.0, 20.0],
            PhonemeClass::Labiovelar => [1.0, 4.0, 2.0, 1.0, 1.0],
            PhonemeClass::Postalveolar => [0.6, 3.0, 1.0, 1.0, 1.0],
            PhonemeClass::Pause => [1.2, 1.2, 1.2, 1.2, 1.2],
            PhonemeClass::Alveolar | PhonemeClass::Velar | PhonemeClass::Rhotic => [0.35; 5],
            PhonemeClass::Glottal | PhonemeClass::Other => [0.15; 5],
            PhonemeClass::Palatal | PhonemeClass::Dental => [0.5, 0.5, 1.0, 0.5, 0.5],
            _ if self.is_vowel() => [1.0, 1.5, 1.5, 1.0, 1.0],
            _ => [1.0; 5],
        }
    }
}

/// Strips stress and length marks that do not change the mouth shape.
fn base_symbol(name: &str) -> &str {
    name.trim_start_matches(['\'', ',', '%', '='])
}

/// Whether the mnemonic is a pause (`_`, `_:`, `_!`, `_|`, `||`, empty).
fn is_pause(name: &str) -> bool {
    let s = base_symbol(name);
    s.is_empty()
        || (s.starts_with('_')
            && s[1..]
                .chars()
                .all(|c| matches!(c, ':' | '!' | '|' | '^' | '_')))
        || s.chars().all(|c| c == '|')
}

/// Consonant symbols espeak-ng uses across its languages, longest first within a class.
const CONSONANTS: &[(&str, PhonemeClass)] = &[
    ("tS", PhonemeClass::Postalveolar),
    ("dZ", PhonemeClass::Postalveolar),
    ("t_s\\", PhonemeClass::Postalveolar),
    ("d_z\\", PhonemeClass::Postalveolar),
    ("s\\", PhonemeClass::Postalveolar),
    ("z\\", PhonemeClass::Postalveolar),
    ("S", PhonemeClass::Postalveolar),
    ("Z", PhonemeClass::Postalveolar),
    ("p\\", PhonemeClass::Bilabial),
    ("p", PhonemeClass::Bilabial),
    ("b", PhonemeClass::Bilabial),
    ("m", PhonemeClass::Bilabial),
    ("B", PhonemeClass::Bilabial),
    ("f", PhonemeClass::Labiodental),
    ("v", PhonemeClass::Labiodental),
    ("F", PhonemeClass::Labiodental),
    ("T", PhonemeClass::Dental),
    ("D", PhonemeClass::Dental),
    ("l^", PhonemeClass::Palatal),
    ("n^", PhonemeClass::Palatal),
    ("_j", PhonemeClass::Palatal),
    ("j", PhonemeClass::Palatal),
    ("C", PhonemeClass::Palatal),
    ("J", PhonemeClass::Palatal),
    ("c", PhonemeClass::Palatal),
    ("ts", PhonemeClass::Alveolar),
    ("dz", PhonemeClass::Alveolar),
    ("t", PhonemeClass::Alveolar),
    ("d", PhonemeClass::Alveolar),
    ("n", PhonemeClass::Alveolar),
    ("l", PhonemeClass::Alveolar),
    ("L", PhonemeClass::Alveolar),
    ("s", PhonemeClass::Alveolar),
    ("z", PhonemeClass::Alveolar),
    ("*", PhonemeClass::Alveolar),
    ("r`", PhonemeClass::Alveolar),
    ("N\\", PhonemeClass::Velar),
    ("k", PhonemeClass::Velar),
    ("g", PhonemeClass::Velar),
    ("N", PhonemeClass::Velar),
    ("x", PhonemeClass::Velar),
    ("G", PhonemeClass::Velar),
    ("Q", PhonemeClass::Velar),
    ("X", PhonemeClass::Velar),
    ("q", PhonemeClass::Velar),
    ("h", PhonemeClass::Glottal),
    ("?", PhonemeClass::Glottal),
    ("w", PhonemeClass::Labiovelar),
    ("H", PhonemeClass::Labiovelar),
    ("R", PhonemeClass::Rhotic),
    ("r", PhonemeClass::Rhotic),
];

/// The class of one vowel quality letter.
fn vowel_class(c: char) -> Option<PhonemeClass> {
    Some(match c {
        'a' | 'A' | '&' | '{' => PhonemeClass::OpenVowel,
        '0' => PhonemeClass::OpenRoundedVowel,
        'e' | 'E' | '@' | '3' | 'V' => PhonemeClass::MidVowel,
        'o' | 'O' | '2' | '9' | 'W' => PhonemeClass::MidRoundedVowel,
        'i' | 'I' => PhonemeClass::CloseVowel,
        'u' | 'U' | 'y' | 'Y' => PhonemeClass::CloseRoundedVowel,
        _ => return None,
    })
}

/// The class of each part of a phoneme: one for most, two for diphthongs (`aI` ->
/// open, close). Fallback [`PhonemeClass::Other`].
pub fn classify_parts(name: &str) -> Vec<PhonemeClass> {
    if is_pause(name) {
        return vec![PhonemeClass::Pause];
    }
    let s = base_symbol(name);
    if let Some(first) = s.chars().next()
        && vowel_class(first).is_some()
    {
        let mut parts: Vec<PhonemeClass> = s.chars().filter_map(vowel_class).collect();
        // Syllabic consonants written after schwa (`@L`, `@n`) stay one vowel.
        parts.dedup();
        parts.truncate(2);
        return parts;
    }
    for (symbol, class) in CONSONANTS {
        if s.starts_with(symbol) {
            return vec![*class];
        }
    }
    vec![PhonemeClass::Other]
}

/// The class of a phoneme mnemonic (a diphthong's first part).
pub fn classify(name: &str) -> PhonemeClass {
    classify_parts(name)[0]
}

/// One coarticulation segment: a class over a time span.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub class: PhonemeClass,
    pub start_s: f64,
    pub end_s: f64,
}

/// Segments from phoneme timings: diphthongs split 55/45, modifier-only events (`;`, `:`)
/// merged into their predecessor.
pub fn segments(phonemes: &[PhonemeTiming]) -> Vec<Segment> {
    let mut out: Vec<Segment> = Vec::with_capacity(phonemes.len() + 8);
    for p in phonemes {
        if p.end_s <= p.start_s {
            continue;
        }
        let modifier_only =
            !p.name.is_empty() && p.name.chars().all(|c| matches!(c, ';' | ':' | '|' | '#'));
        if modifier_only && let Some(last) = out.last_mut() {
            last.end_s = p.end_s;
            continue;
        }
        let parts = classify_parts(&p.name);
        if parts.len() == 2 {
            let mid = p.start_s + 0.55 * (p.end_s - p.start_s);
            out.push(Segment {
                class: parts[0],
                start_s: p.start_s,
                end_s: mid,
            });
            out.push(Segment {
                class: parts[1],
                start_s: mid,
                end_s: p.end_s,
            });
        } else {
            out.push(Segment {
                class: parts[0],
                start_s: p.start_s,
                end_s: p.end_s,
            });
        }
    }
    out
}

/// Weight of the implicit rest pose everywhere, so values are defined far from any segment.
const REST_DOMINANCE: f64 = 1e-3;
/// Segments further than this from a frame are ignored (their dominance is < 1e-6).
const REACH_S: f64 = 0.6;

/// Per-frame viseme parameters at `fps` for `frames` frames (frame `i` at `i / fps` s),
/// blended by dominance functions (module docs).
pub fn blend(segments: &[Segment], fps: f64, frames: usize) -> Vec<Viseme> {
    let shapes: Vec<(f64, f64, f64)> = segments
        .iter()
        .map(|s| {
            let d = s.end_s - s.start_s;
            let centre = 0.5 * (s.start_s + s.end_s);
            let (half_plateau, tau) = if s.class == PhonemeClass::Pause {
                ((0.5 * d - 0.03).max(0.0), 0.035)
            } else {
                (0.2 * d, 0.3 * d.min(0.2) + 0.012)
            };
            (centre, half_plateau, tau)
        })
        .collect();
    let mut first = 0usize;
    (0..frames)
        .map(|i| {
            let t = i as f64 / fps;
            while first < segments.len() && segments[first].end_s < t - REACH_S {
                first += 1;
            }
            let mut num = [0.0f64; 5];
            let mut den = [REST_DOMINANCE; 5];
            for (s, &(centre, half, tau)) in segments[first..].iter().zip(&shapes[first..]) {
                if s.start_s > t + REACH_S {
                    break;
                }
                let falloff = (-((t - centre).abs() - half).max(0.0) / tau).exp();
                let target = s.class.target().to_array();
                let alpha = s.class.dominance();
                for p in 0..5 {
                    let d = alpha[p] * falloff;
                    num[p] += d * target[p];
                    den[p] += d;
                }
            }
            Viseme::from_array(std::array::from_fn(|p| num[p] / den[p]))
        })
        .collect()
}

/// The class of the segment covering each frame (Pause outside all segments), for
/// analysis and tests.
pub fn frame_classes(segments: &[Segment], fps: f64, frames: usize) -> Vec<PhonemeClass> {
    let mut k = 0usize;
    (0..frames)
        .map(|i| {
            let t = i as f64 / fps;
            while k < segments.len() && segments[k].end_s <= t {
                k += 1;
            }
            match segments.get(k) {
                Some(s) if s.start_s <= t => s.class,
                _ => PhonemeClass::Pause,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mnemonics_of_several_languages_map_to_articulatory_classes() {
        use PhonemeClass::*;
        let cases = [
            ("p", Bilabial),
            ("m", Bilabial),
            ("B", Bilabial),
            ("p\\", Bilabial),
            ("f", Labiodental),
            ("v", Labiodental),
            ("tS", Postalveolar),
            ("t_s\\", Postalveolar),
            ("t", Alveolar),
            ("l^", Palatal),
            ("_j", Palatal),
            ("k", Velar),
            ("N\\", Velar),
            ("w", Labiovelar),
            ("_:", Pause),
            ("_", Pause),
            ("a", OpenVowel),
            ("A~", OpenVowel),
            ("A:", OpenVowel),
            ("0", OpenRoundedVowel),
            ("@2", MidVowel),
            ("3:", MidVowel),
            ("O~", MidRoundedVowel),
            ("W~", MidRoundedVowel),
            ("i:", CloseVowel),
            ("y:", CloseRoundedVowel),
            ("u", CloseRoundedVowel),
            ("R2", Rhotic),
            ("**", Alveolar),
            ("%$", Other),
        ];
        for (name, class) in cases {
            assert_eq!(classify(name), class, "{name}");
        }
        assert_eq!(classify_parts("aI"), vec![OpenVowel, CloseVowel]);
        assert_eq!(
            classify_parts("OY"),
            vec![MidRoundedVowel, CloseRoundedVowel]
        );
        assert_eq!(classify_parts("i:"), vec![CloseVowel]);
    }

    fn seg(class: PhonemeClass, a: f64, b: f64) -> Segment {
        Segment {
            class,
            start_s: a,
            end_s: b,
        }
    }

    #[test]
    fn closure_is_reached_between_open_vowels_and_rest_in_pauses() {
        use PhonemeClass::*;
        let s = [
            seg(Pause, 0.0, 0.5),
            seg(OpenVowel, 0.5, 0.65),
            seg(Bilabial, 0.65, 0.71),
            seg(OpenVowel, 0.71, 0.86),
            seg(Pause, 0.86, 1.5),
        ];
        let v = blend(&s, 100.0, 150);
        let at = |t: f64| v[(t * 100.0).round() as usize];
        assert!(at(0.68).close > 0.9, "{:?}", at(0.68));
        assert!(at(0.68).lip_opening() < 0.06, "{:?}", at(0.68));
        assert!(at(0.58).jaw > 0.6, "{:?}", at(0.58));
        assert!(at(0.2).jaw.abs() < 0.01 && at(1.3).lip_opening() < 0.01);
        assert!(v.iter().all(|x| x.to_array().iter().all(|c| c.is_finite())));
    }
}
