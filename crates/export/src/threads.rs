//! How many worker threads an exporter uses.

/// Worker threads to use: `requested`, or the machine's parallelism when 0, never more than
/// `work` items.
pub(crate) fn thread_count(requested: usize, work: usize) -> usize {
    let available = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = if requested == 0 { available } else { requested };
    threads.clamp(1, work.max(1))
}
