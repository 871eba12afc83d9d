//! What a stage process costs the machine: resident memory and CPU time, read from
//! the kernel about the calling process.

/// Resident memory now, KiB (`/proc/self/statm`; 0 if unreadable).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Memory {
    /// The whole resident set.
    pub rss_kb: u64,
    /// Its private part (`RssAnon`: heap, stacks), where a leak shows. The rest is
    /// mapped files and the shared-memory pools' pages, resident once touched.
    pub private_kb: u64,
}

pub fn memory() -> Memory {
    let page_kb = (page_size() / 1024).max(1);
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    // Fields in pages: size, resident, shared (file and shmem), ...
    let mut pages = statm
        .split_whitespace()
        .skip(1)
        .map(|v| v.parse::<u64>().unwrap_or(0));
    let (resident, shared) = (pages.next().unwrap_or(0), pages.next().unwrap_or(0));
    Memory {
        rss_kb: resident * page_kb,
        private_kb: resident.saturating_sub(shared) * page_kb,
    }
}

/// Resident set size now, in KiB (0 if unreadable).
pub fn rss_kb() -> u64 {
    memory().rss_kb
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
        let before = memory();
        // Touch 64 MiB of heap so the resident size and its private part must grow.
        let block = vec![1u8; 64 << 20];
        let m = memory();
        let after = m.rss_kb;
        assert!(block.iter().map(|&b| b as u64).sum::<u64>() == 64 << 20);
        assert!(after >= before.rss_kb + 60 * 1024, "{before:?} -> {m:?}");
        assert!(
            m.private_kb >= before.private_kb + 60 * 1024,
            "{before:?} -> {m:?}"
        );
        assert!(m.private_kb <= m.rss_kb, "{m:?}");
        let (peak, cpu) = peak_rss_kb_and_cpu_s();
        assert!(peak >= after, "peak {peak} < now {after}");
        assert!(cpu > 0.0);
    }
}
