#![no_main]

#[global_allocator]
static ALLOC: hava_fuzz::PeakAlloc = hava_fuzz::PeakAlloc;

libfuzzer_sys::fuzz_target!(|data: &[u8]| hava_fuzz::run_named("video_frames", data));
