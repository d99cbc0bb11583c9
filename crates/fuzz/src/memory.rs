//! Heap accounting for the memory property: a global allocator that counts live bytes and
//! their peak, and the bound each target's peak must stay under.

use std::alloc::{GlobalAlloc, Layout, System};
use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static USED: AtomicBool = AtomicBool::new(false);

/// The system allocator, counting. Install it in each binary that runs targets:
/// `#[global_allocator] static ALLOC: hava_fuzz::PeakAlloc = hava_fuzz::PeakAlloc;`
pub struct PeakAlloc;

fn grew(bytes: usize) {
    let live = LIVE.fetch_add(bytes, Ordering::Relaxed) + bytes;
    PEAK.fetch_max(live, Ordering::Relaxed);
}

fn shrank(bytes: usize) {
    LIVE.fetch_sub(bytes, Ordering::Relaxed);
}

// SAFETY: every call is forwarded to `System` unchanged; the counters only observe.
unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded with the caller's layout.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            USED.store(true, Ordering::Relaxed);
            grew(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded with the caller's layout.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            USED.store(true, Ordering::Relaxed);
            grew(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator with `layout`.
        unsafe { System.dealloc(ptr, layout) };
        shrank(layout.size());
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: forwarded unchanged.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            if new_size >= layout.size() {
                grew(new_size - layout.size());
            } else {
                shrank(layout.size() - new_size);
            }
        }
        p
    }
}

/// The peak of live heap bytes from [`Watch::start`] on, above what was live then.
pub struct Watch {
    baseline: usize,
}

impl Watch {
    /// Starts watching; panics when [`PeakAlloc`] is not the global allocator.
    pub fn start() -> Self {
        // Allocating here proves the counters see this binary's allocations.
        drop(std::hint::black_box(vec![0u8; 16]));
        assert!(
            USED.load(Ordering::Relaxed),
            "hava_fuzz::PeakAlloc is not this binary's global allocator: memory would go unmeasured"
        );
        let baseline = LIVE.load(Ordering::Relaxed);
        PEAK.store(baseline, Ordering::Relaxed);
        Watch { baseline }
    }

    pub fn peak_bytes(&self) -> usize {
        PEAK.load(Ordering::Relaxed).saturating_sub(self.baseline)
    }
}

/// How much heap a target may hold at once: `per_input_byte` times the input's length plus
/// `fixed` (buffers every call makes whatever the input: decoder state, a mesh template).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryBound {
    pub per_input_byte: usize,
    pub fixed: usize,
}

impl MemoryBound {
    pub const fn new(per_input_byte: usize, fixed_mib: usize) -> Self {
        MemoryBound {
            per_input_byte,
            fixed: fixed_mib << 20,
        }
    }

    pub fn bytes_for(&self, input_len: usize) -> usize {
        self.per_input_byte
            .saturating_mul(input_len)
            .saturating_add(self.fixed)
    }
}

impl fmt::Display for MemoryBound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} x input + {} MiB",
            self.per_input_byte,
            self.fixed >> 20
        )
    }
}
