//! Speech and phoneme timings from espeak-ng's C API, loaded at run time.
//!
//! The workspace must build and test on machines without espeak-ng, so nothing links
//! against it: `libespeak-ng.so.1` is opened with `libloading` on first use and the few
//! functions needed are declared here by hand (layouts from espeak-ng 1.51's
//! `speak_lib.h`). When the library is absent, [`SynthError::EspeakUnavailable`] says which
//! Debian package to install. `HAVA_ESPEAK_LIB` overrides the library path.
//!
//! espeak-ng keeps global state (one current voice, one callback, one set of parameters),
//! so every use goes through one process-wide mutex. Synthesis is synchronous
//! (`AUDIO_OUTPUT_SYNCHRONOUS`) with phoneme events enabled; each `espeakEVENT_PHONEME`
//! gives a phoneme mnemonic and its start in ms; a phoneme ends where the next begins.
//!
//! Determinism: espeak-ng carries state from one utterance to the next (the wave
//! generator's phase, a little of the previously loaded voice), so the same text can come
//! out a few samples (and, after a voice switch, a few ms of pause) different within one
//! process. A fixed sequence of calls from a fresh process is exactly reproducible, which
//! is what [`crate::generate()`] relies on.

use std::ffi::{CString, c_char, c_int, c_short, c_uint, c_void};
use std::sync::{Mutex, OnceLock};

use crate::error::SynthError;

const AUDIO_OUTPUT_SYNCHRONOUS: c_int = 2;
const INITIALIZE_PHONEME_EVENTS: c_int = 0x0001;
const CHARS_UTF8: c_uint = 1;
const ENDPAUSE: c_uint = 0x1000;
const POS_CHARACTER: c_int = 1;
const PARAM_RATE: c_int = 1;
const PARAM_VOLUME: c_int = 2;
const PARAM_PITCH: c_int = 3;
const PARAM_RANGE: c_int = 4;
const EVENT_LIST_TERMINATED: c_int = 0;
const EVENT_WORD: c_int = 1;
const EVENT_PHONEME: c_int = 7;
const EE_OK: c_int = 0;

/// espeak-ng's `espeak_EVENT` (speak_lib.h, revision 12); every field is declared so the
/// layout matches, though only some are read.
#[repr(C)]
#[allow(dead_code)]
struct EspeakEvent {
    kind: c_int,
    unique_identifier: c_uint,
    text_position: c_int,
    length: c_int,
    audio_position: c_int,
    sample: c_int,
    user_data: *mut c_void,
    id: EventId,
}

#[repr(C)]
#[allow(dead_code)]
union EventId {
    number: c_int,
    name: *const c_char,
    string: [u8; 8],
}

/// espeak-ng's `espeak_VOICE`, used as a selection filter.
#[repr(C)]
#[allow(dead_code)]
struct VoiceSpec {
    name: *const c_char,
    languages: *const c_char,
    identifier: *const c_char,
    gender: u8,
    age: u8,
    variant: u8,
    xx1: u8,
    score: c_int,
    spare: *mut c_void,
}

unsafe extern "C" {
    fn srand(seed: c_uint);
}

type SynthCallback = unsafe extern "C" fn(*mut c_short, c_int, *mut EspeakEvent) -> c_int;

/// The library names tried, in order, unless `HAVA_ESPEAK_LIB` is set.
const LIBRARY_NAMES: [&str; 2] = ["libespeak-ng.so.1", "libespeak-ng.so"];

struct Api {
    // Keeps the library mapped for the process's lifetime; the fn pointers below point into it.
    _library: libloading::Library,
    set_synth_callback: unsafe extern "C" fn(Option<SynthCallback>),
    set_voice_by_name: unsafe extern "C" fn(*const c_char) -> c_int,
    set_voice_by_properties: unsafe extern "C" fn(*mut VoiceSpec) -> c_int,
    get_current_voice: unsafe extern "C" fn() -> *mut VoiceSpec,
    set_parameter: unsafe extern "C" fn(c_int, c_int, c_int) -> c_int,
    synth: unsafe extern "C" fn(
        *const c_void,
        usize,
        c_uint,
        c_int,
        c_uint,
        c_uint,
        *mut c_uint,
        *mut c_void,
    ) -> c_int,
    synchronize: unsafe extern "C" fn() -> c_int,
    initialize: unsafe extern "C" fn(c_int, c_int, *const c_char, c_int) -> c_int,
    sample_rate: u32,
}

// SAFETY: the raw function pointers are only called while holding `ESPEAK`, the process-wide
// lock that serialises all access to the library's global state.
unsafe impl Send for Api {}
unsafe impl Sync for Api {}

/// What the synth callback collects during one `espeak_Synth` call.
#[derive(Default)]
struct Sink {
    samples: Vec<i16>,
    /// (mnemonic, start ms)
    phonemes: Vec<(String, i64)>,
    /// (start ms, text position)
    words: Vec<(i64, usize)>,
}

static API: OnceLock<Result<Api, String>> = OnceLock::new();
/// Serialises every use of the library (its voice, parameters and callback are global).
static ESPEAK: Mutex<()> = Mutex::new(());
/// Written by the callback during synthesis (under `ESPEAK`).
static SINK: Mutex<Option<Sink>> = Mutex::new(None);

unsafe extern "C" fn collect(wav: *mut c_short, count: c_int, events: *mut EspeakEvent) -> c_int {
    let Ok(mut guard) = SINK.lock() else {
        return 1; // abort synthesis rather than panic across the FFI boundary
    };
    let Some(sink) = guard.as_mut() else {
        return 0;
    };
    if !wav.is_null() && count > 0 {
        // SAFETY: espeak passes `count` valid samples at `wav` for the duration of the call.
        let samples = unsafe { std::slice::from_raw_parts(wav, count as usize) };
        sink.samples.extend_from_slice(samples);
    }
    let mut event = events;
    while !event.is_null() {
        // SAFETY: espeak terminates the event array with espeakEVENT_LIST_TERMINATED.
        let e = unsafe { &*event };
        match e.kind {
            EVENT_LIST_TERMINATED => break,
            EVENT_PHONEME => {
                // SAFETY: phoneme events use the `string` member, zero-terminated unless all
                // 8 bytes are used.
                let bytes = unsafe { e.id.string };
                let len = bytes.iter().position(|&b| b == 0).unwrap_or(8);
                let name = String::from_utf8_lossy(&bytes[..len]).into_owned();
                sink.phonemes.push((name, i64::from(e.audio_position)));
            }
            EVENT_WORD => {
                sink.words
                    .push((i64::from(e.audio_position), e.text_position.max(0) as usize));
            }
            _ => {}
        }
        // SAFETY: still inside the terminated array.
        event = unsafe { event.add(1) };
    }
    0
}

fn load() -> Result<Api, String> {
    let candidates: Vec<String> = match std::env::var("HAVA_ESPEAK_LIB") {
        Ok(path) if !path.is_empty() => vec![path],
        _ => LIBRARY_NAMES.iter().map(|s| s.to_string()).collect(),
    };
    load_from(&candidates)
}

fn load_from(candidates: &[String]) -> Result<Api, String> {
    let mut reasons = Vec::new();
    for name in candidates {
        // SAFETY: loading espeak-ng runs no initialisers beyond its C runtime setup.
        match unsafe { libloading::Library::new(name) } {
            Ok(library) => return bind(library).map_err(|e| format!("{name}: {e}")),
            Err(e) => reasons.push(format!("{name}: {e}")),
        }
    }
    Err(reasons.join("; "))
}

fn bind(library: libloading::Library) -> Result<Api, String> {
    macro_rules! sym {
        ($name:literal, $ty:ty) => {{
            // SAFETY: the declared type matches speak_lib.h's prototype for this symbol.
            let s: libloading::Symbol<$ty> = unsafe { library.get($name) }
                .map_err(|e| format!("missing symbol {}: {e}", String::from_utf8_lossy($name)))?;
            *s
        }};
    }
    let initialize = sym!(
        b"espeak_Initialize",
        unsafe extern "C" fn(c_int, c_int, *const c_char, c_int) -> c_int
    );
    let api = Api {
        set_synth_callback: sym!(
            b"espeak_SetSynthCallback",
            unsafe extern "C" fn(Option<SynthCallback>)
        ),
        set_voice_by_name: sym!(
            b"espeak_SetVoiceByName",
            unsafe extern "C" fn(*const c_char) -> c_int
        ),
        set_voice_by_properties: sym!(
            b"espeak_SetVoiceByProperties",
            unsafe extern "C" fn(*mut VoiceSpec) -> c_int
        ),
        get_current_voice: sym!(
            b"espeak_GetCurrentVoice",
            unsafe extern "C" fn() -> *mut VoiceSpec
        ),
        set_parameter: sym!(
            b"espeak_SetParameter",
            unsafe extern "C" fn(c_int, c_int, c_int) -> c_int
        ),
        synth: sym!(
            b"espeak_Synth",
            unsafe extern "C" fn(
                *const c_void,
                usize,
                c_uint,
                c_int,
                c_uint,
                c_uint,
                *mut c_uint,
                *mut c_void,
            ) -> c_int
        ),
        initialize,
        synchronize: sym!(b"espeak_Synchronize", unsafe extern "C" fn() -> c_int),
        sample_rate: 0,
        _library: library,
    };
    // espeakINITIALIZE_DONT_EXIT (0x8000) keeps espeak from calling exit() when its data
    // directory is missing; it returns an error instead.
    // SAFETY: called once, under OnceLock, before any other espeak function.
    let rate = unsafe { start(&api) }?;
    Ok(Api {
        sample_rate: rate,
        ..api
    })
}

/// The fallback `espeak-ng -v` uses when a name is not a voice file (`fr-fr`, `en-gb+f3`):
/// select by language, then load the `+variant` by name. Caller holds `ESPEAK`.
fn select_by_language(api: &Api, name: &str) -> bool {
    let (language, variant) = match name.split_once('+') {
        Some((l, v)) => (l, Some(v)),
        None => (name, None),
    };
    let Ok(c_language) = CString::new(language) else {
        return false;
    };
    let mut spec = VoiceSpec {
        name: std::ptr::null(),
        languages: c_language.as_ptr(),
        identifier: std::ptr::null(),
        gender: 0,
        age: 0,
        variant: 0,
        xx1: 0,
        score: 0,
        spare: std::ptr::null_mut(),
    };
    // SAFETY: `spec` and its string outlive the call; caller holds ESPEAK.
    if unsafe { (api.set_voice_by_properties)(&mut spec) } != EE_OK {
        return false;
    }
    // espeak falls back to some voice for any language; accept it only if it speaks the
    // requested language (primary subtag), so a typo is an error, not a surprise voice.
    // SAFETY: espeak returns its current voice (or null); its strings are C strings it owns;
    // `languages` is a priority byte followed by a NUL-terminated name.
    let (identifier, spoken) = unsafe {
        let current = (api.get_current_voice)();
        if current.is_null() || (*current).identifier.is_null() || (*current).languages.is_null() {
            return false;
        }
        (
            std::ffi::CStr::from_ptr((*current).identifier)
                .to_string_lossy()
                .into_owned(),
            std::ffi::CStr::from_ptr((*current).languages.add(1))
                .to_string_lossy()
                .into_owned(),
        )
    };
    let primary = |l: &str| {
        l.split(['-', '_'])
            .next()
            .unwrap_or("")
            .to_ascii_lowercase()
    };
    if primary(&spoken) != primary(language) {
        return false;
    }
    let Some(variant) = variant else {
        return true;
    };
    let Ok(with_variant) = CString::new(format!("{identifier}+{variant}")) else {
        return false;
    };
    // SAFETY: as above.
    unsafe { (api.set_voice_by_name)(with_variant.as_ptr()) == EE_OK }
}

/// Initialises espeak-ng (synchronous, phoneme events) and installs the callback; returns
/// the sample rate. Done once per process: espeak-ng 1.51 hangs in espeak_Synth after
/// espeak_Terminate and a second espeak_Initialize.
///
/// # Safety
/// Only the one-time loader calls this.
unsafe fn start(api: &Api) -> Result<u32, String> {
    // espeakINITIALIZE_DONT_EXIT (0x8000) keeps espeak from calling exit() when its data
    // directory is missing; it returns an error instead.
    let rate = unsafe {
        (api.initialize)(
            AUDIO_OUTPUT_SYNCHRONOUS,
            0,
            std::ptr::null(),
            INITIALIZE_PHONEME_EVENTS | 0x8000,
        )
    };
    if rate <= 0 {
        return Err(format!(
            "espeak_Initialize failed ({rate}); is espeak-ng-data installed?"
        ));
    }
    // SAFETY: `collect` matches t_espeak_callback.
    unsafe { (api.set_synth_callback)(Some(collect)) };
    Ok(rate as u32)
}

fn api() -> Result<&'static Api, SynthError> {
    API.get_or_init(load)
        .as_ref()
        .map_err(|reason| SynthError::EspeakUnavailable {
            reason: reason.clone(),
        })
}

/// Whether espeak-ng can be loaded and initialised on this machine.
pub fn is_available() -> bool {
    api().is_ok()
}

/// The output sample rate of espeak-ng (22050 Hz for its standard voices).
pub fn sample_rate() -> Result<u32, SynthError> {
    Ok(api()?.sample_rate)
}

/// How to speak: an espeak-ng voice name (`en-us`, `fr-fr+m3`, `de+f2`: language, then an
/// optional `+variant`) and the prosody parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Voice {
    pub name: String,
    /// Words per minute, 80..=450 (espeak's normal is 175).
    pub rate_wpm: u32,
    /// Base pitch, 0..=99 (espeak's normal 50).
    pub pitch: u32,
    /// Pitch range, 0..=99 (0 is monotone, normal 50).
    pub range: u32,
}

/// One phoneme with its time span in the audio.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhonemeTiming {
    /// espeak-ng's phoneme mnemonic (e.g. `aI`, `tS`, `_:` for a pause).
    pub name: String,
    pub start_s: f64,
    pub end_s: f64,
}

/// Synthesised speech: mono 16-bit samples and phoneme timings.
#[derive(Debug, Clone, PartialEq)]
pub struct Utterance {
    pub sample_rate: u32,
    pub samples: Vec<i16>,
    pub phonemes: Vec<PhonemeTiming>,
    /// Start time (s) of each word.
    pub word_starts_s: Vec<f64>,
}

impl Utterance {
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 / f64::from(self.sample_rate)
    }
}

/// Speaks `text` (UTF-8) with `voice`. Errors: the library is missing, the voice is unknown,
/// the parameters are out of range, or synthesis fails.
pub fn synthesize(text: &str, voice: &Voice) -> Result<Utterance, SynthError> {
    let api = api()?;
    if !(80..=450).contains(&voice.rate_wpm) || voice.pitch > 99 || voice.range > 99 {
        return Err(SynthError::InvalidOptions(format!(
            "voice {:?}: rate {} must be in 80..=450, pitch {} and range {} in 0..=99",
            voice.name, voice.rate_wpm, voice.pitch, voice.range
        )));
    }
    let c_voice = CString::new(voice.name.as_str()).map_err(|_| {
        SynthError::InvalidOptions(format!("voice name {:?} has a NUL", voice.name))
    })?;
    let c_text = CString::new(text)
        .map_err(|_| SynthError::InvalidOptions(format!("text {text:?} has a NUL")))?;
    let _lock = ESPEAK.lock().unwrap_or_else(|p| p.into_inner());
    // SAFETY: all calls below happen under ESPEAK, after a successful espeak_Initialize.
    unsafe {
        if (api.set_voice_by_name)(c_voice.as_ptr()) != EE_OK
            && !select_by_language(api, &voice.name)
        {
            return Err(SynthError::EspeakFailed(format!(
                "unknown voice {:?} (see `espeak-ng --voices`; variants as `+m1`..`+m7`, `+f1`..`+f5`)",
                voice.name
            )));
        }
        // Voice selection resets nothing else; set every parameter explicitly each time.
        (api.set_parameter)(PARAM_RATE, voice.rate_wpm as c_int, 0);
        (api.set_parameter)(PARAM_PITCH, voice.pitch as c_int, 0);
        (api.set_parameter)(PARAM_RANGE, voice.range as c_int, 0);
        (api.set_parameter)(PARAM_VOLUME, 100, 0);
    }
    *SINK.lock().unwrap_or_else(|p| p.into_inner()) = Some(Sink::default());
    // espeak-ng's noise sources draw from libc's rand(): reseed it so that a run's audio does
    // not depend on other rand() users.
    // SAFETY: srand has no preconditions.
    unsafe { srand(0x5eed) };
    let bytes = c_text.as_bytes_with_nul();
    // SAFETY: text is NUL-terminated UTF-8 of the given size; no identifier or user data.
    let status = unsafe {
        let s = (api.synth)(
            bytes.as_ptr().cast(),
            bytes.len(),
            0,
            POS_CHARACTER,
            0,
            CHARS_UTF8 | ENDPAUSE,
            std::ptr::null_mut(),
            std::ptr::null_mut(),
        );
        // Synchronous mode returns when done; synchronise anyway so no event can still be
        // in flight when the sink is taken.
        (api.synchronize)();
        s
    };
    let sink = SINK
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .take()
        .unwrap_or_default();
    if status != EE_OK {
        return Err(SynthError::EspeakFailed(format!(
            "espeak_Synth returned {status} for {text:?}"
        )));
    }
    Ok(assemble(api.sample_rate, sink))
}

/// Turns phoneme start events into spans: each ends where the next begins, the last at the
/// end of the audio; zero-length and out-of-order events are dropped.
fn assemble(sample_rate: u32, sink: Sink) -> Utterance {
    let duration_ms = sink.samples.len() as f64 * 1000.0 / f64::from(sample_rate);
    let mut starts: Vec<(String, f64)> = Vec::with_capacity(sink.phonemes.len());
    for (name, ms) in sink.phonemes {
        let ms = (ms as f64).clamp(0.0, duration_ms);
        if let Some(last) = starts.last()
            && ms < last.1
        {
            continue;
        }
        starts.push((name, ms));
    }
    let mut phonemes = Vec::with_capacity(starts.len() + 1);
    if let Some(first) = starts.first()
        && first.1 > 0.0
    {
        phonemes.push(PhonemeTiming {
            name: "_".into(),
            start_s: 0.0,
            end_s: first.1 / 1000.0,
        });
    }
    for (i, (name, ms)) in starts.iter().enumerate() {
        let end = starts.get(i + 1).map_or(duration_ms, |n| n.1);
        if end > *ms {
            phonemes.push(PhonemeTiming {
                name: name.clone(),
                start_s: ms / 1000.0,
                end_s: end / 1000.0,
            });
        }
    }
    Utterance {
        sample_rate,
        samples: sink.samples,
        phonemes,
        word_starts_s: sink.words.iter().map(|w| w.0 as f64 / 1000.0).collect(),
    }
}

/// The library's name for display (first candidate).
pub fn library_name() -> &'static str {
    LIBRARY_NAMES[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phonemes_come_with_contiguous_timings_covering_the_audio() {
        if !is_available() {
            eprintln!("SKIPPED: espeak-ng not available; install the Debian package espeak-ng");
            return;
        }
        let v = |name: &str| Voice {
            name: name.into(),
            rate_wpm: 170,
            pitch: 40,
            range: 60,
        };
        let a = synthesize("Hello there, how are you?", &v("en-us")).unwrap();
        assert_eq!(a.sample_rate, 22050);
        let names: Vec<&str> = a.phonemes.iter().map(|p| p.name.as_str()).collect();
        assert!(names.starts_with(&["_", "h", "@", "l", "oU"]), "{names:?}");
        assert!(
            a.phonemes
                .windows(2)
                .all(|w| w[0].end_s == w[1].start_s && w[0].start_s < w[0].end_s)
        );
        assert!((a.phonemes.last().unwrap().end_s - a.duration_s()).abs() < 1e-9);
        // Voices selected by language (not a voice file) and with a variant work too, and
        // switching back gives the same phonemes.
        synthesize("Bonjour à tous.", &v("fr-fr+m1")).unwrap();
        let b = synthesize("Hello there, how are you?", &v("en-us")).unwrap();
        let names_b: Vec<&str> = b.phonemes.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, names_b);
        assert!(synthesize("x", &v("no-such-voice")).is_err());
    }

    #[test]
    fn a_missing_library_names_the_package_to_install() {
        let reason = load_from(&["/nonexistent/libespeak-ng.so.1".to_string()])
            .err()
            .unwrap();
        let message = SynthError::EspeakUnavailable { reason }.to_string();
        assert!(
            message.contains("libespeak-ng1") && message.contains("/nonexistent/libespeak-ng.so.1"),
            "{message}"
        );
    }
}
