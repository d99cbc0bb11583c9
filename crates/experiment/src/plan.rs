//! The corpus of the experiment and its split: who speaks what, and which sequences each
//! condition holds out.
//!
//! Each language's sentences are split once (seeded) into a training pool and a held-out
//! pool. Training subjects (the training voices, each on its own head shape) read
//! training-pool sentences for `train` and `val`. Every test condition reads held-out
//! sentences only, and differs from `test_sentences` by one factor:
//!
//! | split            | speakers                                   | differs by          |
//! |------------------|--------------------------------------------|---------------------|
//! | `test_sentences` | the training subjects                      | (new sentences)     |
//! | `test_voices`    | English voices never trained on, new heads | voice (and head)    |
//! | `test_languages` | French/German/Japanese/Spanish voices never trained on, new heads | language voice |
//! | `test_templates` | training voices (same prosody) on new heads | head shape only    |

use std::collections::BTreeSet;
use std::fmt::Write as _;

use hava_synth::{SubjectPlan, corpus, subject_voice};
use serde::Serialize;

use crate::error::{ExperimentError, Result};

/// Training voices, English and others, in the order the sizes take them (so a small
/// corpus still mixes languages). Identical to hava-synth's default voices.
pub const TRAIN_VOICES: [&str; 10] = [
    "en-us",
    "fr-fr+m1",
    "en-gb+m3",
    "ja+f1",
    "en-us+f3",
    "de+f2",
    "en-gb-x-rp+f2",
    "es+m2",
    "en-us+m7",
    "en-gb-scotland+f4",
];
/// English voices never trained on: other accents and voice variants.
pub const HELD_OUT_VOICES: [&str; 3] = ["en-029+m4", "en-us-nyc+f5", "en-gb-x-gbclan+m2"];
/// French, German, Japanese and Spanish voices never trained on: other accents (fr-be,
/// es-419) where espeak-ng has them, else other voice variants (it has one German and one
/// Japanese voice).
pub const CROSS_LANGUAGE_VOICES: [&str; 4] = ["fr-be+f4", "de+m5", "ja+m3", "es-419+f3"];

/// One held-out condition: a split of the corpus evaluated on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Condition {
    HeldOutSentences,
    HeldOutVoices,
    CrossLanguage,
    UnseenTemplate,
}

impl Condition {
    pub const ALL: [Condition; 4] = [
        Condition::HeldOutVoices,
        Condition::HeldOutSentences,
        Condition::CrossLanguage,
        Condition::UnseenTemplate,
    ];

    /// The split's name in the split file.
    pub fn split(self) -> &'static str {
        match self {
            Condition::HeldOutSentences => "test_sentences",
            Condition::HeldOutVoices => "test_voices",
            Condition::CrossLanguage => "test_languages",
            Condition::UnseenTemplate => "test_templates",
        }
    }

    /// Folder name.
    pub fn slug(self) -> &'static str {
        match self {
            Condition::HeldOutSentences => "held-out-sentences",
            Condition::HeldOutVoices => "held-out-voices",
            Condition::CrossLanguage => "cross-language",
            Condition::UnseenTemplate => "unseen-template",
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Condition::HeldOutSentences => "held-out sentences (training subjects)",
            Condition::HeldOutVoices => "held-out English voices",
            Condition::CrossLanguage => "cross-language voices",
            Condition::UnseenTemplate => "unseen templates (training voices, new heads)",
        }
    }
}

/// How big the corpus and the schedule are.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sizes {
    /// The first this many of [`TRAIN_VOICES`].
    pub train_voices: usize,
    /// Training sentences per training subject.
    pub train_sentences: usize,
    /// Validation sentences per training subject (training-pool sentences).
    pub val_sentences: usize,
    /// Held-out sentences per training subject (`test_sentences`).
    pub test_sentences: usize,
    /// The first this many of [`HELD_OUT_VOICES`], and sentences each.
    pub held_out_voices: usize,
    pub held_out_voice_sentences: usize,
    /// Sentences per cross-language voice (all four voices are always used).
    pub cross_language_sentences: usize,
    /// Training voices re-made on new heads, and sentences each.
    pub template_subjects: usize,
    pub template_sentences: usize,
    /// Mesh frame rate of the corpus.
    pub fps: f64,
    pub stage1_epochs: usize,
    /// Frames per stage-1 batch.
    pub stage1_batch: usize,
    pub stage1_lr: f64,
    pub stage2_epochs: usize,
    pub stage2_lr: f64,
}

impl Sizes {
    /// The full experiment (about an hour on the project's 2-core machine, release build).
    ///
    /// Stage-1 training runs at roughly 10-40 mesh frames per second here, so an hour holds
    /// a few thousand training frames for a few epochs per variant, not the paper's 50
    /// epochs over VOCASET's ~100k frames: the corpus is at 30 fps (the paper's second
    /// dataset's rate), and the schedule trades the paper's batch 64 at lr 1e-4 for more,
    /// smaller steps at a higher rate (as hava-train's learning tests found short runs
    /// need). Stage 2 is cheap (thousands of frames per second) but its corpus holds only
    /// ~15 batches per epoch, so it gets many epochs; at lr 1e-3 hava's PsM stays at the
    /// zero predictor, at 3e-4 it learns (the default model's stage-2 runs).
    pub fn full() -> Self {
        Sizes {
            train_voices: 10,
            train_sentences: 4,
            val_sentences: 1,
            test_sentences: 1,
            held_out_voices: 3,
            held_out_voice_sentences: 3,
            cross_language_sentences: 2,
            template_subjects: 2,
            template_sentences: 3,
            fps: 30.0,
            stage1_epochs: 3,
            stage1_batch: 32,
            stage1_lr: 1e-3,
            stage2_epochs: 100,
            stage2_lr: 3e-4,
        }
    }

    /// Every condition, tiny: what CI runs (a few minutes).
    pub fn quick() -> Self {
        Sizes {
            train_voices: 3,
            train_sentences: 1,
            val_sentences: 1,
            test_sentences: 1,
            held_out_voices: 1,
            held_out_voice_sentences: 1,
            cross_language_sentences: 1,
            template_subjects: 1,
            template_sentences: 1,
            fps: 30.0,
            stage1_epochs: 2,
            stage1_batch: 32,
            stage1_lr: 3e-4,
            stage2_epochs: 1,
            stage2_lr: 3e-4,
        }
    }

    fn check(&self) -> Result<()> {
        let bad = |what: &str| {
            Err(ExperimentError::Options(format!(
                "{what} must be at least 1"
            )))
        };
        let counts = [
            (self.train_voices, "training voices"),
            (self.train_sentences, "training sentences"),
            (self.val_sentences, "validation sentences"),
            (self.test_sentences, "held-out sentences"),
            (self.held_out_voices, "held-out voices"),
            (self.held_out_voice_sentences, "held-out voice sentences"),
            (self.cross_language_sentences, "cross-language sentences"),
            (self.template_subjects, "unseen-template subjects"),
            (self.template_sentences, "unseen-template sentences"),
            (self.stage1_epochs, "stage-1 epochs"),
            (self.stage1_batch, "stage-1 batch"),
            (self.stage2_epochs, "stage-2 epochs"),
        ];
        for (n, what) in counts {
            if n == 0 {
                return bad(what);
            }
        }
        if self.train_voices > TRAIN_VOICES.len() || self.held_out_voices > HELD_OUT_VOICES.len() {
            return Err(ExperimentError::Options(format!(
                "at most {} training and {} held-out voices",
                TRAIN_VOICES.len(),
                HELD_OUT_VOICES.len()
            )));
        }
        if self.template_subjects > self.train_voices {
            return Err(ExperimentError::Options(
                "unseen-template subjects re-use training voices: no more of them than training voices"
                    .into(),
            ));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(ExperimentError::Options(format!(
                "fps {} must be positive",
                self.fps
            )));
        }
        Ok(())
    }
}

/// One subject of the corpus and the splits its sentences go to.
#[derive(Debug, Clone, Serialize)]
pub struct PlannedSubject {
    #[serde(flatten)]
    pub plan: SubjectPlan,
    pub language: String,
    /// `(split, first sentence number, last)`, numbers as in `sentenceNN`.
    pub ranges: Vec<(String, usize, usize)>,
}

/// The whole corpus plan.
#[derive(Debug, Clone, Serialize)]
pub struct CorpusPlan {
    pub subjects: Vec<PlannedSubject>,
    /// Sentences in each language's held-out pool (never read in `train` or `val`).
    pub held_out_pool: Vec<(String, usize)>,
}

/// A seeded split of one language's corpus: (training pool, held-out pool).
fn pools(language: &str, held_out: usize, seed: u64) -> Result<(Vec<String>, Vec<String>)> {
    let mut sentences = corpus::sentences(language, None)?;
    // Shuffle by a hash of (seed, sentence): stable under edits elsewhere in the corpus.
    sentences.sort_by_key(|s| fnv1a(seed, s));
    if held_out >= sentences.len() {
        return Err(ExperimentError::Options(format!(
            "the {language} corpus has {} sentences, too few to hold out {held_out}",
            sentences.len()
        )));
    }
    let train = sentences.split_off(held_out);
    Ok((train, sentences))
}

/// FNV-1a of `text`, started from `seed`.
fn fnv1a(seed: u64, text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325u64 ^ seed, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// `count` sentences from `pool`, starting at `offset` and wrapping around.
fn take(pool: &[String], offset: usize, count: usize) -> Vec<String> {
    (0..count)
        .map(|i| pool[(offset + i) % pool.len()].clone())
        .collect()
}

/// Subjects as [`CorpusPlan::new`] adds them, each with the next identity.
struct Planner {
    subjects: Vec<PlannedSubject>,
    identity: usize,
    seed: u64,
}

impl Planner {
    /// Adds subject `{prefix}{number:02}_{voice}` speaking `parts` (split name, sentences)
    /// with the voice `voice` drawn for identity `voice_identity` (the subject's own but
    /// for the new-head subjects, who keep their training subject's voice).
    fn add(
        &mut self,
        prefix: &str,
        number: usize,
        voice: &str,
        voice_identity: usize,
        parts: Vec<(&str, Vec<String>)>,
    ) {
        let mut sentences = Vec::new();
        let mut ranges = Vec::new();
        for (split, texts) in parts {
            let first = sentences.len() + 1;
            sentences.extend(texts);
            ranges.push((split.to_string(), first, sentences.len()));
        }
        self.subjects.push(PlannedSubject {
            plan: SubjectPlan {
                name: format!(
                    "{prefix}{number:02}_{}",
                    hava_synth::generate::sanitize_voice(voice)
                ),
                voice: subject_voice(voice, self.seed, voice_identity),
                identity_index: self.identity,
                sentences,
            },
            language: corpus::language_of_voice(voice),
            ranges,
        });
        self.identity += 1;
    }
}

/// Per language, its (training, held-out) sentence pools.
type SentencePools = std::collections::BTreeMap<String, (Vec<String>, Vec<String>)>;

/// Per language of `voices`: its (training, held-out) sentence pools, the held-out one
/// large enough for every test speaker of the language to read different sentences where
/// the corpus allows.
fn sentence_pools<'a>(
    voices: impl Iterator<Item = &'a &'a str>,
    seed: u64,
) -> Result<SentencePools> {
    let languages: BTreeSet<String> = voices.map(|v| corpus::language_of_voice(v)).collect();
    let mut pool = std::collections::BTreeMap::new();
    for lang in &languages {
        let total = corpus::builtin(lang).map_or(0, |s| s.len());
        let want = if lang == "en" { 40 } else { 8 };
        pool.insert(lang.clone(), pools(lang, want.min(total / 4).max(1), seed)?);
    }
    Ok(pool)
}

impl CorpusPlan {
    /// Lays the corpus out for `sizes` and `seed`.
    pub fn new(sizes: &Sizes, seed: u64) -> Result<Self> {
        sizes.check()?;
        let train_voices = &TRAIN_VOICES[..sizes.train_voices];
        let held_voices = &HELD_OUT_VOICES[..sizes.held_out_voices];
        let pool = sentence_pools(
            train_voices
                .iter()
                .chain(held_voices)
                .chain(&CROSS_LANGUAGE_VOICES),
            seed,
        )?;
        let held_pool = |v: &str| &pool[&corpus::language_of_voice(v)].1;
        let mut planner = Planner {
            subjects: Vec::new(),
            identity: 0,
            seed,
        };
        let per_train = sizes.train_sentences + sizes.val_sentences;
        for (i, v) in train_voices.iter().enumerate() {
            let train_pool = &pool[&corpus::language_of_voice(v)].0;
            let mine = take(train_pool, i * per_train, per_train);
            let test = sizes.test_sentences;
            planner.add(
                "Train",
                i + 1,
                v,
                planner.identity,
                vec![
                    ("train", mine[..sizes.train_sentences].to_vec()),
                    ("val", mine[sizes.train_sentences..].to_vec()),
                    (
                        Condition::HeldOutSentences.split(),
                        take(held_pool(v), i * test, test),
                    ),
                ],
            );
        }
        for (i, v) in held_voices.iter().enumerate() {
            let n = sizes.held_out_voice_sentences;
            let sentences = take(held_pool(v), i * n, n);
            planner.add(
                "Voice",
                i + 1,
                v,
                planner.identity,
                vec![(Condition::HeldOutVoices.split(), sentences)],
            );
        }
        for (i, v) in CROSS_LANGUAGE_VOICES.iter().enumerate() {
            let n = sizes.cross_language_sentences;
            let sentences = take(held_pool(v), i * n, n);
            planner.add(
                "Lang",
                i + 1,
                v,
                planner.identity,
                vec![(Condition::CrossLanguage.split(), sentences)],
            );
        }
        for (i, v) in train_voices
            .iter()
            .take(sizes.template_subjects)
            .enumerate()
        {
            let n = sizes.template_sentences;
            let sentences = take(held_pool(v), i * n, n);
            // The training subject's voice and prosody exactly; only the head is new.
            planner.add(
                "Head",
                i + 1,
                v,
                i,
                vec![(Condition::UnseenTemplate.split(), sentences)],
            );
        }
        Ok(CorpusPlan {
            subjects: planner.subjects,
            held_out_pool: pool
                .iter()
                .map(|(l, (_, h))| (l.clone(), h.len()))
                .collect(),
        })
    }

    /// The subjects for hava-synth.
    pub fn synth_plan(&self) -> Vec<SubjectPlan> {
        self.subjects.iter().map(|s| s.plan.clone()).collect()
    }

    /// The split file (hava-data's text format): one line per split and subject.
    pub fn split_file(&self) -> String {
        let mut out = String::from(
            "# hava experiment synth: splits of the synthetic corpus (hava-data text format)\n",
        );
        for split in ["train", "val"]
            .into_iter()
            .chain(Condition::ALL.iter().map(|c| c.split()))
        {
            for s in &self.subjects {
                for (name, first, last) in &s.ranges {
                    if name == split && last >= first {
                        let _ = writeln!(out, "{split}: {}:{first}-{last}", s.plan.name);
                    }
                }
            }
        }
        out
    }

    /// Sentence texts of split `split`.
    pub fn texts(&self, split: &str) -> BTreeSet<&str> {
        let mut out = BTreeSet::new();
        for s in &self.subjects {
            for (name, first, last) in &s.ranges {
                if name == split {
                    for t in &s.plan.sentences[first - 1..*last] {
                        out.insert(t.as_str());
                    }
                }
            }
        }
        out
    }

    /// Subjects with sequences in `split`.
    pub fn subjects_in(&self, split: &str) -> Vec<&PlannedSubject> {
        self.subjects
            .iter()
            .filter(|s| s.ranges.iter().any(|(n, a, b)| n == split && b >= a))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    #[test]
    fn held_out_sentences_are_never_trained_on_and_each_condition_is_present() {
        for sizes in [Sizes::quick(), Sizes::full()] {
            let plan = CorpusPlan::new(&sizes, 3).unwrap();
            let trained: BTreeSet<&str> = plan
                .texts("train")
                .union(&plan.texts("val"))
                .copied()
                .collect();
            for c in Condition::ALL {
                let texts = plan.texts(c.split());
                assert!(!texts.is_empty(), "{c:?}");
                assert!(
                    texts.is_disjoint(&trained),
                    "{c:?} reads training sentences"
                );
            }
            let names: BTreeSet<&str> =
                plan.subjects.iter().map(|s| s.plan.name.as_str()).collect();
            assert_eq!(names.len(), plan.subjects.len(), "unique subject names");
            // Every identity (head shape) is used by exactly one subject.
            let heads: BTreeSet<usize> = plan
                .subjects
                .iter()
                .map(|s| s.plan.identity_index)
                .collect();
            assert_eq!(heads.len(), plan.subjects.len());
            // Cross-language: the four languages, by voices no training subject has.
            let langs: BTreeSet<&str> = plan
                .subjects_in(Condition::CrossLanguage.split())
                .iter()
                .map(|s| s.language.as_str())
                .collect();
            assert_eq!(langs, BTreeSet::from(["de", "es", "fr", "ja"]));
            let train_voices: BTreeSet<&str> = plan
                .subjects_in("train")
                .iter()
                .map(|s| s.plan.voice.name.as_str())
                .collect();
            for c in [Condition::CrossLanguage, Condition::HeldOutVoices] {
                for s in plan.subjects_in(c.split()) {
                    assert!(
                        !train_voices.contains(s.plan.voice.name.as_str()),
                        "{}",
                        s.plan.name
                    );
                }
            }
            assert!(train_voices.iter().any(|v| v.starts_with("en")));
            assert!(
                train_voices.iter().any(|v| !v.starts_with("en")),
                "English and others"
            );
            // Unseen templates: a training subject's exact voice, a new head.
            for s in plan.subjects_in(Condition::UnseenTemplate.split()) {
                let twin = plan
                    .subjects_in("train")
                    .into_iter()
                    .find(|t| t.plan.voice == s.plan.voice)
                    .expect("a training subject with the same voice");
                assert_ne!(twin.plan.identity_index, s.plan.identity_index);
            }
        }
    }

    #[test]
    fn the_split_file_selects_what_the_plan_says() {
        let plan = CorpusPlan::new(&Sizes::quick(), 0).unwrap();
        let spec =
            hava_data::SplitSpec::parse_text(&plan.split_file(), Path::new("split.txt")).unwrap();
        for s in &plan.subjects {
            for (split, first, last) in &s.ranges {
                for n in 1..=s.plan.sentences.len() {
                    let sentence = format!("sentence{n:02}");
                    let inside = n >= *first && n <= *last;
                    assert_eq!(
                        spec.contains(split, &s.plan.name, &sentence).unwrap(),
                        inside,
                        "{} {sentence} in {split}",
                        s.plan.name
                    );
                }
            }
        }
        // No subject's sequences leak into another subject's split (prefix names).
        assert!(
            !spec
                .contains("train", "Voice01_en-029-m4", "sentence01")
                .unwrap()
        );
        assert_eq!(
            spec.names(),
            [
                "train",
                "val",
                "test_voices",
                "test_sentences",
                "test_languages",
                "test_templates"
            ]
        );
    }
}
