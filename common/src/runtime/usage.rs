//! What a stage process costs the machine: resident memory and CPU time, read from
//! the kernel about the calling process.

/// Resident set size now, in KiB (`/proc/self/statm`; 0 if unreadable).
pub fn rss_kb() -> u64 {
    let page_kb = (page_size() / 1024).max(1);
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<u64>().ok())
        .map_or(0, |pages| pages * page_kb)
}

/// Peak resident set size (KiB) and CPU time used (user + system, seconds).
/// The kernel updates `ru_maxrss` lazily, so it can trail the current size by a few
/// pages; the peak is never reported below the size now.
pub fn peak_rss_kb_and_cpu_s() -> (u64, f64) {
    // SAFETY: `usage` is a valid out-pointer for getrusage.
    let mut usage: libc::rusage = unsafe { core::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return (0, 0.0);
    }
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (
        (usage.ru_maxrss.max(0) as u64).max(rss_kb()),
        seconds(usage.ru_utime) + seconds(usage.ru_stime),
    )
}

fn page_size() -> u64 {
    // SAFETY: sysconf has no preconditions.
    let size = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    if size > 0 {
        size as u64
    } else {
        4096
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_and_cpu_of_this_process_are_read() {
        let before = rss_kb();
        // Touch 64 MiB so the resident size must grow.
        let block = vec![1u8; 64 << 20];
        let after = rss_kb();
        assert!(block.iter().map(|&b| b as u64).sum::<u64>() == 64 << 20);
        assert!(after >= before + 60 * 1024, "{before} -> {after} KiB");
        let (peak, cpu) = peak_rss_kb_and_cpu_s();
        assert!(peak >= after, "peak {peak} < now {after}");
        assert!(cpu > 0.0);
    }
}
