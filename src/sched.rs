//! Where and how urgently a stage runs: the CPUs it may use (`cpus`) and its
//! scheduling (`priority` for the real-time policies, or `nice`), as launch.toml
//! asks. The launcher applies them to the stage's own process between fork and
//! exec, so they hold from the stage's first instruction, and again at every
//! restart and swap (each is a new spawn of the same spec).
//!
//! Whether the machine grants them is found before any stage starts
//! ([`Placement::probe`]): a CPU it lacks, or a real-time policy without
//! CAP_SYS_NICE, is an error naming the stage and line, or, with
//! `sched_required = false`, a warning and the stage runs without that part.

use std::fmt;
use std::str::FromStr;

use pylonloc_common::invalid::{self, Invalid};

/// Highest CPU number accepted (the kernel's `cpu_set_t` holds 1024).
pub const MAX_CPU: usize = 1023;

/// A set of CPU numbers, written `"1-3,5"` or `[1, 2, 3, 5]`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CpuSet(Vec<usize>);

impl CpuSet {
    pub fn new(mut cpus: Vec<usize>) -> Result<Self, String> {
        cpus.sort_unstable();
        cpus.dedup();
        if cpus.is_empty() {
            return Err("an empty CPU set".into());
        }
        if let Some(&c) = cpus.iter().find(|&&c| c > MAX_CPU) {
            return Err(format!("CPU {c} is beyond {MAX_CPU}"));
        }
        Ok(Self(cpus))
    }

    pub fn cpus(&self) -> &[usize] {
        &self.0
    }

    /// The CPUs this process may run on: the machine's, less any the launcher was
    /// itself confined from (a container, `taskset`).
    pub fn available() -> Self {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; the call fills it.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        let ok =
            unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
        let cpus = if ok == 0 {
            (0..=MAX_CPU)
                .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
                .collect()
        } else {
            (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect()
        };
        Self(cpus)
    }

    fn raw(&self) -> libc::cpu_set_t {
        // SAFETY: as above; every CPU is at most MAX_CPU, within the set.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &c in &self.0 {
            unsafe { libc::CPU_SET(c, &mut set) };
        }
        set
    }
}

impl FromStr for CpuSet {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let mut cpus = Vec::new();
        for part in s.split(',').map(str::trim) {
            let num = |t: &str| {
                t.trim()
                    .parse::<usize>()
                    .map_err(|_| format!("`{t}` in `{s}` is not a CPU number"))
            };
            match part.split_once('-') {
                Some((a, b)) => {
                    let (a, b) = (num(a)?, num(b)?);
                    if a > b {
                        return Err(format!("`{part}` in `{s}` runs backwards"));
                    }
                    if b > MAX_CPU {
                        return Err(format!("CPU {b} is beyond {MAX_CPU}"));
                    }
                    cpus.extend(a..=b);
                }
                None => cpus.push(num(part)?),
            }
        }
        Self::new(cpus)
    }
}

impl fmt::Display for CpuSet {
    /// As the kernel lists them: `0-2,5`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        let mut i = 0;
        while i < self.0.len() {
            let mut j = i;
            while j + 1 < self.0.len() && self.0[j + 1] == self.0[j] + 1 {
                j += 1;
            }
            if !first {
                f.write_str(",")?;
            }
            first = false;
            if j > i {
                write!(f, "{}-{}", self.0[i], self.0[j])?;
            } else {
                write!(f, "{}", self.0[i])?;
            }
            i = j + 1;
        }
        Ok(())
    }
}

/// The real-time scheduling policies (`SCHED_FIFO`, `SCHED_RR`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    Fifo,
    Rr,
}

impl Policy {
    fn raw(self) -> libc::c_int {
        match self {
            Policy::Fifo => libc::SCHED_FIFO,
            Policy::Rr => libc::SCHED_RR,
        }
    }
}

/// `priority = { policy = "fifo", level = 10 }`
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Priority {
    pub policy: Policy,
    /// 1 (lowest) to 99.
    pub level: i32,
}

impl Priority {
    pub fn validate(&self) -> Result<(), Invalid> {
        invalid::within("level", self.level, 1..=99).map_err(|e| e.under("priority"))
    }
}

/// What launch.toml asks for one stage.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Placement {
    pub cpus: Option<CpuSet>,
    pub priority: Option<Priority>,
    /// -20 (most favoured) to 19; the normal policy only.
    pub nice: Option<i32>,
    /// A part the machine refuses is an error (true) or a warning (false).
    pub required: bool,
}

/// One part of a placement, as the probe and the warnings name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Cpus,
    Priority,
    Nice,
}

impl Placement {
    /// The refusal's key is the part the launch file spells (`priority.level`, `nice`).
    pub fn validate(&self) -> Result<(), Invalid> {
        if let Some(p) = &self.priority {
            p.validate()?;
        }
        if let Some(n) = self.nice {
            invalid::within("nice", n, -20..=19)?;
            if self.priority.is_some() {
                let why = "excludes a priority (nice is for the normal policy)";
                return Err(Invalid::other("nice", "", why));
            }
        }
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        self.cpus.is_none() && self.priority.is_none() && self.nice.is_none()
    }

    /// What the machine refuses of this placement, part by part, each tried in a
    /// child process (the launcher's own scheduling is left alone).
    pub fn probe(&self) -> Vec<(Part, String)> {
        let mut refused = Vec::new();
        if let Some(cpus) = &self.cpus {
            let available = CpuSet::available();
            let missing: Vec<usize> = cpus
                .cpus()
                .iter()
                .copied()
                .filter(|c| !available.cpus().contains(c))
                .collect();
            if !missing.is_empty() {
                refused.push((
                    Part::Cpus,
                    format!(
                        "cpus = \"{cpus}\": CPU {missing:?} not available (this machine's: \"{available}\")"
                    ),
                ));
            }
        }
        // Each policy part alone, so a refusal names the one that was refused.
        let parts = [
            (
                Part::Priority,
                Placement {
                    priority: self.priority,
                    ..Placement::default()
                },
            ),
            (
                Part::Nice,
                Placement {
                    nice: self.nice,
                    ..Placement::default()
                },
            ),
        ];
        for (part, alone) in parts.into_iter().filter(|(_, p)| !p.is_empty()) {
            if let Err(e) = alone.prepare().try_in_child() {
                refused.push((
                    part,
                    format!("{alone}: refused by the machine ({e}; real-time policies and negative nice need CAP_SYS_NICE or an RLIMIT_RTPRIO/RLIMIT_NICE)"),
                ));
            }
        }
        refused
    }

    /// This placement without `part` (the fallback of a refused one).
    pub fn without(&self, part: Part) -> Self {
        let mut p = self.clone();
        match part {
            Part::Cpus => p.cpus = None,
            Part::Priority => p.priority = None,
            Part::Nice => p.nice = None,
        }
        p
    }

    /// The system-call arguments, ready for [`Prepared::apply`] between fork and
    /// exec, where nothing may allocate.
    pub fn prepare(&self) -> Prepared {
        Prepared {
            cpus: self.cpus.as_ref().map(CpuSet::raw),
            policy: self.priority.map(|p| (p.policy.raw(), p.level)),
            nice: self.nice,
        }
    }
}

impl fmt::Display for Placement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        if let Some(c) = &self.cpus {
            parts.push(format!("cpus {c}"));
        }
        if let Some(p) = &self.priority {
            parts.push(format!("{:?} {}", p.policy, p.level).to_lowercase());
        }
        if let Some(n) = self.nice {
            parts.push(format!("nice {n}"));
        }
        if parts.is_empty() {
            parts.push("-".into());
        }
        f.write_str(&parts.join(" "))
    }
}

/// A placement as system-call arguments (plain data: `Copy`, no heap).
#[derive(Clone, Copy, Default)]
pub struct Prepared {
    cpus: Option<libc::cpu_set_t>,
    policy: Option<(libc::c_int, libc::c_int)>,
    nice: Option<i32>,
}

impl Prepared {
    /// Applies to the calling process. Async-signal-safe: only system calls.
    pub fn apply(&self) -> std::io::Result<()> {
        // SAFETY: plain system calls on this process with initialised arguments.
        unsafe {
            if let Some(set) = &self.cpus {
                if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            if let Some((policy, level)) = self.policy {
                let param = libc::sched_param {
                    sched_priority: level,
                };
                if libc::sched_setscheduler(0, policy, &param) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            if let Some(n) = self.nice {
                if libc::setpriority(libc::PRIO_PROCESS, 0, n) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
        }
        Ok(())
    }

    /// [`Prepared::apply`] in a forked child that exits at once: whether the
    /// machine grants it, without changing the caller.
    fn try_in_child(&self) -> std::io::Result<()> {
        // SAFETY: the child calls only async-signal-safe functions (`apply` makes
        // system calls; `_exit`), as a fork of a threaded process must.
        unsafe {
            match libc::fork() {
                -1 => Err(std::io::Error::last_os_error()),
                0 => {
                    let code = match self.apply() {
                        Ok(()) => 0,
                        Err(e) => e.raw_os_error().unwrap_or(255).clamp(1, 255),
                    };
                    libc::_exit(code)
                }
                pid => {
                    let mut status = 0;
                    if libc::waitpid(pid, &mut status, 0) != pid {
                        return Err(std::io::Error::last_os_error());
                    }
                    match libc::WEXITSTATUS(status) {
                        0 => Ok(()),
                        errno => Err(std::io::Error::from_raw_os_error(errno)),
                    }
                }
            }
        }
    }
}

/// What the kernel says of process `pid`: its CPUs and its scheduling, as
/// `pylonloc status` shows them (`cpus 1 fifo 10`, `cpus 0-1 nice 0`).
pub fn describe(pid: u32) -> Option<String> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let cpus = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .map(str::trim)?
        .to_owned();
    let pid = pid as libc::pid_t;
    // SAFETY: plain queries of another process; errors come back as -1.
    let (policy, param, nice) = unsafe {
        let policy = libc::sched_getscheduler(pid);
        let mut param = libc::sched_param { sched_priority: 0 };
        libc::sched_getparam(pid, &mut param);
        *libc::__errno_location() = 0;
        let nice = libc::getpriority(libc::PRIO_PROCESS, pid as libc::id_t);
        (policy, param.sched_priority, nice)
    };
    let sched = match policy & !libc::SCHED_RESET_ON_FORK {
        libc::SCHED_FIFO => format!("fifo {param}"),
        libc::SCHED_RR => format!("rr {param}"),
        -1 => return None,
        _ => format!("nice {nice}"),
    };
    Some(format!("cpus {cpus} {sched}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_sets_read_and_print_as_the_kernel_lists_them() {
        let s: CpuSet = "3, 0-1,5,1".parse().unwrap();
        assert_eq!(s.cpus(), &[0, 1, 3, 5]);
        assert_eq!(s.to_string(), "0-1,3,5");
        assert!("2-1".parse::<CpuSet>().unwrap_err().contains("backwards"));
        assert!("1,x".parse::<CpuSet>().unwrap_err().contains("`x`"));
        assert!("4096".parse::<CpuSet>().unwrap_err().contains("beyond"));
    }

    #[test]
    fn a_cpu_the_machine_lacks_is_refused_by_name() {
        let available = CpuSet::available();
        let beyond = available.cpus().last().copied().unwrap_or(0) + 1;
        let p = Placement {
            cpus: Some(CpuSet::new(vec![beyond]).unwrap()),
            required: true,
            ..Placement::default()
        };
        let refused = p.probe();
        assert_eq!(refused.len(), 1, "{refused:?}");
        assert_eq!(refused[0].0, Part::Cpus);
        assert!(refused[0].1.contains(&format!("[{beyond}]")), "{refused:?}");
        // One the machine has passes.
        let ok = Placement {
            cpus: Some(CpuSet::new(vec![available.cpus()[0]]).unwrap()),
            ..p
        };
        assert!(ok.probe().is_empty());
    }

    #[test]
    fn priority_and_nice_are_checked_and_exclusive() {
        let p = Placement {
            priority: Some(Priority {
                policy: Policy::Fifo,
                level: 100,
            }),
            ..Placement::default()
        };
        assert_eq!(
            p.validate().unwrap_err().to_string(),
            "priority.level = 100 must be within 1..=99"
        );
        let both = Placement {
            priority: Some(Priority {
                policy: Policy::Rr,
                level: 5,
            }),
            nice: Some(-5),
            ..Placement::default()
        };
        let e = both.validate().unwrap_err();
        assert_eq!(e.key, "nice");
        assert!(e.to_string().contains("excludes a priority"), "{e}");
        assert_eq!(both.without(Part::Nice).to_string(), "rr 5");
    }
}
