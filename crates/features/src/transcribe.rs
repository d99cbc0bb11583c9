//! The check that the Whisper weights and our network are the real thing: greedy decoding
//! of English speech with Whisper's decoder, and the word error rate of the transcript.
//! A test of the model, not a product feature (features use the encoder only).

use candle_core::{IndexOp, Tensor};

use crate::error::{Error, Result};
use crate::whisper::{SAMPLES_PER_FRAME, WhisperModel, check_samples};

/// Result of transcribing one clip.
#[derive(Debug, Clone, PartialEq)]
pub struct Transcript {
    pub text: String,
    /// Text tokens per 30-second segment, specials excluded.
    pub tokens: Vec<Vec<u32>>,
}

/// Greedy transcription of 16 kHz English speech, 30 s segment by segment (no timestamps).
pub fn transcribe(model: &WhisperModel, samples_16k: &[f32]) -> Result<Transcript> {
    check_samples(samples_16k)?;
    let window_frames = model.dims.n_audio_ctx;
    let segment = window_frames * SAMPLES_PER_FRAME;
    let mut texts = Vec::new();
    let mut tokens = Vec::new();
    for chunk in samples_16k.chunks(segment) {
        let states = model.encode_window(chunk, window_frames)?;
        let (t, d) = states.shape();
        let audio = Tensor::from_vec(states.into_vec(), (1, t, d), model.device())?;
        let ids = greedy_decode(model, &audio)?;
        texts.push(model.vocabulary.decode(&ids).trim().to_string());
        tokens.push(ids);
    }
    Ok(Transcript {
        text: texts.join(" "),
        tokens,
    })
}

/// Greedy decoding of one segment's encoder states `(1, T, D)`.
pub fn greedy_decode(model: &WhisperModel, audio: &Tensor) -> Result<Vec<u32>> {
    let special = model.vocabulary.special();
    let context = model.net.decoder.audio_context(audio)?;
    let prompt = [
        special.start_of_transcript,
        special.english,
        special.transcribe,
        special.no_timestamps,
    ];
    let mut tokens = prompt.to_vec();
    let max_tokens = model.dims.n_text_ctx / 2;
    let n_vocab = model.dims.n_vocab;
    // Suppressed everywhere: config's list and every special token except end-of-text.
    let mut suppress = vec![false; n_vocab];
    for id in 0..n_vocab as u32 {
        suppress[id as usize] = model.vocabulary.is_special(id) && id != special.end_of_text;
    }
    for &id in &model.decoding.suppress_ids {
        if let Some(s) = suppress.get_mut(id as usize) {
            *s = true;
        }
    }
    while tokens.len() - prompt.len() < max_tokens && tokens.len() < model.dims.n_text_ctx {
        let logits = model.net.decoder.next_logits(&tokens, &context)?;
        let mut logits: Vec<f32> = logits.i(..n_vocab)?.to_vec1()?;
        for (l, &s) in logits.iter_mut().zip(&suppress) {
            if s {
                *l = f32::NEG_INFINITY;
            }
        }
        if tokens.len() == prompt.len() {
            // Whisper's SuppressBlank: no leading space-only token, no immediate end.
            for &id in &model.decoding.suppress_ids_begin {
                if let Some(l) = logits.get_mut(id as usize) {
                    *l = f32::NEG_INFINITY;
                }
            }
        }
        let next = argmax(&logits)
            .ok_or_else(|| Error::Input("decoder produced no finite logit".into()))?;
        if next == special.end_of_text {
            break;
        }
        tokens.push(next);
    }
    Ok(tokens[prompt.len()..].to_vec())
}

fn argmax(values: &[f32]) -> Option<u32> {
    values
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i as u32)
}

/// Words for scoring: lower case, letters/digits/apostrophes kept, other characters split.
pub fn normalise_words(text: &str) -> Vec<String> {
    text.to_lowercase()
        .split(|c: char| !(c.is_alphanumeric() || c == '\''))
        .map(|w| w.trim_matches('\''))
        .filter(|w| !w.is_empty())
        .map(str::to_owned)
        .collect()
}

/// Word error rate: (substitutions + deletions + insertions) / reference words, after
/// [`normalise_words`]. An empty reference gives 0 for an empty hypothesis, else 1.
pub fn word_error_rate(reference: &str, hypothesis: &str) -> f64 {
    let (r, h) = (normalise_words(reference), normalise_words(hypothesis));
    if r.is_empty() {
        return if h.is_empty() { 0.0 } else { 1.0 };
    }
    // Levenshtein distance over words, one row at a time.
    let mut previous: Vec<usize> = (0..=h.len()).collect();
    for (i, rw) in r.iter().enumerate() {
        let mut current = vec![i + 1; h.len() + 1];
        for (j, hw) in h.iter().enumerate() {
            let substitution = previous[j] + usize::from(rw != hw);
            current[j + 1] = substitution.min(previous[j + 1] + 1).min(current[j] + 1);
        }
        previous = current;
    }
    previous[h.len()] as f64 / r.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wer_counts_each_edit_kind() {
        assert_eq!(word_error_rate("the cat sat", "the cat sat"), 0.0);
        assert_eq!(word_error_rate("the cat sat", "The cat, sat."), 0.0);
        assert!((word_error_rate("the cat sat", "the dog sat") - 1.0 / 3.0).abs() < 1e-12);
        assert!((word_error_rate("the cat sat", "the sat") - 1.0 / 3.0).abs() < 1e-12);
        assert!((word_error_rate("the cat sat", "the big cat sat down") - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(word_error_rate("a b", ""), 1.0);
        assert_eq!(word_error_rate("", ""), 0.0);
        assert_eq!(normalise_words("Don't STOP—now!"), ["don't", "stop", "now"]);
    }
}
