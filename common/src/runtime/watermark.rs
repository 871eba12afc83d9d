//! What a stage has published, kept across its restarts: the last seq of every
//! output port, in one shared page the launcher creates per stage (a memfd) and
//! hands to each of the stage's processes.
//!
//! A restarted stage receives its inputs' history, the latest message of each. Its
//! predecessor may have handled that very message already; without the page the
//! new process would publish its result a second time. With it, a port never
//! carries a seq at or below one already published on it, by this process, the one
//! before it, or one running side by side during a swap.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::sync::atomic::{AtomicU64, Ordering};

use super::RuntimeError;

/// The file descriptor of the stage's page, inherited from the launcher.
pub const ENV_WATERMARKS_FD: &str = "PYLONLOC_WATERMARKS_FD";

/// One page: room for the output ports of any stage.
const PAGE: usize = 4096;
const SLOTS: usize = PAGE / std::mem::size_of::<u64>();

/// The launcher's side: creates the page of one stage, which lives as long as the
/// launcher (and no longer: nothing is left in /dev/shm).
pub fn create_page(stage: &str) -> std::io::Result<OwnedFd> {
    let name = std::ffi::CString::new(format!("pylonloc-{stage}-watermarks"))
        .map_err(std::io::Error::other)?;
    // SAFETY: a valid C string; the returned descriptor is owned below.
    let fd = unsafe { libc::memfd_create(name.as_ptr(), libc::MFD_CLOEXEC) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `fd` was just created and is owned by nobody else.
    let fd = unsafe { OwnedFd::from_raw_fd(fd) };
    // SAFETY: plain syscall on an owned descriptor.
    if unsafe { libc::ftruncate(fd.as_raw_fd(), PAGE as libc::off_t) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(fd)
}

/// Makes `fd` survive the exec of a stage. Only async-signal-safe calls: for
/// `Command::pre_exec`.
pub fn inherit(fd: RawFd) -> std::io::Result<()> {
    // SAFETY: plain syscall; the launcher keeps `fd` open.
    if unsafe { libc::fcntl(fd, libc::F_SETFD, 0) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// The stage's side: the mapped page.
pub struct Watermarks {
    slots: &'static [AtomicU64; SLOTS],
}

impl Watermarks {
    /// The page named by `$PYLONLOC_WATERMARKS_FD`, or `None` for a stage started
    /// without a launcher.
    pub fn from_env() -> Result<Option<Self>, RuntimeError> {
        match std::env::var(ENV_WATERMARKS_FD) {
            Ok(value) => Self::open(&value).map(Some),
            Err(_) => Ok(None),
        }
    }

    /// Maps the page of descriptor `value` (decimal) and closes the descriptor.
    fn open(value: &str) -> Result<Self, RuntimeError> {
        let env = |reason: String| RuntimeError::Env {
            var: ENV_WATERMARKS_FD,
            reason,
        };
        let fd: RawFd = value
            .parse()
            .map_err(|e| env(format!("`{value}` is not a file descriptor: {e}")))?;
        // SAFETY: maps a shared page of a descriptor we only read and write as u64
        // atomics; a bad descriptor makes mmap fail, which is reported.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                PAGE,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                fd,
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            return Err(env(format!(
                "descriptor {fd}: {}",
                std::io::Error::last_os_error()
            )));
        }
        // The mapping outlives the descriptor; a child of the stage need not inherit it.
        // SAFETY: the descriptor is this process's own copy.
        unsafe { libc::close(fd) };
        // SAFETY: page-aligned, PAGE bytes, shared for the life of the process
        // (never unmapped), and only ever accessed atomically.
        let slots = unsafe { &*(ptr as *const [AtomicU64; SLOTS]) };
        Ok(Self { slots })
    }

    /// The last seq published on output `port` by any process of the stage.
    #[cfg(test)]
    fn get(&self, port: usize) -> Option<u64> {
        let slot = self.slots.get(port)?.load(Ordering::Acquire);
        slot.checked_sub(1)
    }

    /// Claims `seq` on `port`: false when it (or a later one) was published already.
    pub fn claim(&self, port: usize, seq: u64) -> bool {
        let Some(slot) = self.slots.get(port) else {
            return true;
        };
        let mut current = slot.load(Ordering::Acquire);
        loop {
            if current > seq {
                return false;
            }
            match slot.compare_exchange_weak(current, seq + 1, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => return true,
                Err(now) => current = now,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The page as an exec'd stage maps it: from its own copy of the descriptor.
    fn map(fd: &OwnedFd) -> Watermarks {
        // SAFETY: duplicates an open descriptor; `open` closes the copy.
        let copy = unsafe { libc::dup(fd.as_raw_fd()) };
        Watermarks::open(&copy.to_string()).unwrap()
    }

    #[test]
    fn a_seq_is_claimed_once_per_port_and_never_below_the_last() {
        let fd = create_page("test").unwrap();
        let first = map(&fd);
        assert_eq!(first.get(0), None);
        assert!(first.claim(0, 0));
        assert!(first.claim(0, 5));
        assert!(!first.claim(0, 5), "the same seq twice");
        assert!(!first.claim(0, 3), "a seq below the last");
        assert!(first.claim(1, 2), "ports are independent");

        // The next process of the stage sees the marks of the one before.
        let second = map(&fd);
        assert_eq!((second.get(0), second.get(1)), (Some(5), Some(2)));
        assert!(!second.claim(0, 5));
        assert!(second.claim(0, 6));
        assert_eq!(first.get(0), Some(6));
    }

    #[test]
    fn a_bad_descriptor_is_an_error_naming_the_variable() {
        for value in ["not-a-number", "987654"] {
            let e = Watermarks::open(value).err().unwrap().to_string();
            assert!(e.contains(ENV_WATERMARKS_FD), "{e}");
        }
    }
}
