//! Processes and what they leave behind: signals, liveness, a sink's seq log,
//! shared-memory files of a domain.

use std::path::Path;

pub fn read_seq_log(path: &Path) -> Vec<u64> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.split_whitespace().next()?.parse().ok())
        .collect()
}

/// Asserts that `seqs` is strictly increasing by one: nothing lost, nothing twice.
pub fn assert_contiguous(seqs: &[u64]) {
    assert!(!seqs.is_empty(), "no scan arrived");
    for w in seqs.windows(2) {
        assert!(w[1] != w[0], "scan {} arrived twice", w[0]);
        assert_eq!(w[1], w[0] + 1, "scans {}..{} lost", w[0] + 1, w[1]);
    }
}

pub fn signal(pid: u32, sig: i32) {
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

pub fn alive(pid: u32) -> bool {
    // Zombies count as gone: /proc/<pid>/stat state Z.
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .rsplit(')')
            .next()
            .unwrap_or("")
            .trim_start()
            .starts_with('Z'),
        Err(_) => false,
    }
}

/// Files of `domain` in /dev/shm and in iceoryx2's root directory, except the
/// domain's management segment, which iceoryx2 keeps by design and reuses.
pub fn stale_files(domain: &str) -> Vec<String> {
    let prefix = format!("pyl_{domain}_");
    let mut found = Vec::new();
    let mut scan = |dir: &Path| {
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                if e.path().is_dir() {
                    stack.push(e.path());
                } else if name.starts_with(&prefix) && !name.ends_with(".global_mgmt") {
                    found.push(e.path().display().to_string());
                }
            }
        }
    };
    scan(Path::new("/dev/shm"));
    scan(&std::env::temp_dir().join("iceoryx2"));
    found
}
