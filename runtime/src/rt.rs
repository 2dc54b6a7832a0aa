//! Real-time settings of a process, as cyclictest takes them: a SCHED_FIFO priority
//! (`-p`), a CPU list (`-a`) and locked memory (`-m`).
//!
//! A process applies its settings to itself first thing, before it starts a thread, so
//! every thread it starts inherits them. The supervisor checks them before it starts
//! anything ([`RtSettings::check`]), so a setting the machine refuses ends the run with
//! one line instead of a clock or an agent failing half-way through start-up.

use std::fmt;
use std::str::FromStr;

use swarmrt_scenario::InputError;

/// A set of CPUs: `0`, `0,2`, `1-3`, `0,2-3`.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CpuList(Vec<usize>);

impl CpuList {
    pub fn cpus(&self) -> &[usize] {
        &self.0
    }
}

/// The list of one CPU.
impl From<usize> for CpuList {
    fn from(cpu: usize) -> Self {
        CpuList(vec![cpu])
    }
}

impl FromStr for CpuList {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let err = || format!("`{s}`: expected a CPU list such as 0, 0,2 or 1-3");
        let mut cpus = Vec::new();
        for part in s.split(',') {
            let (a, b) = part.split_once('-').unwrap_or((part, part));
            let a: usize = a.trim().parse().map_err(|_| err())?;
            let b: usize = b.trim().parse().map_err(|_| err())?;
            if a > b || b >= libc::CPU_SETSIZE as usize {
                return Err(err());
            }
            cpus.extend(a..=b);
        }
        cpus.sort_unstable();
        cpus.dedup();
        Ok(CpuList(cpus))
    }
}

impl fmt::Display for CpuList {
    /// Ranges folded back: `0-2,5`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        let mut i = 0;
        while i < self.0.len() {
            let mut j = i;
            while j + 1 < self.0.len() && self.0[j + 1] == self.0[j] + 1 {
                j += 1;
            }
            parts.push(if i == j {
                self.0[i].to_string()
            } else {
                format!("{}-{}", self.0[i], self.0[j])
            });
            i = j + 1;
        }
        f.write_str(&parts.join(","))
    }
}

/// What one process is to set for itself.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RtSettings {
    /// SCHED_FIFO at this priority (1..=99); `None` keeps the default policy.
    pub priority: Option<u8>,
    /// Run only on these CPUs.
    pub affinity: Option<CpuList>,
    /// Lock every page, now and future, in RAM (`mlockall`).
    pub mlockall: bool,
}

impl RtSettings {
    /// Applies the settings to the calling process. `flag` names the priority flag in
    /// errors (`--priority` or `--agent-priority`).
    pub fn apply(&self, flag: &str, affinity_flag: &str) -> Result<(), InputError> {
        if let Some(cpus) = &self.affinity {
            set_affinity(0, cpus).map_err(|e| affinity_error(affinity_flag, cpus, e))?;
        }
        if let Some(p) = self.priority {
            set_fifo(p).map_err(|e| priority_error(flag, p, e))?;
        }
        if self.mlockall {
            // SAFETY: plain syscall on this process.
            if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
                return Err(mlock_error(std::io::Error::last_os_error()));
            }
        }
        Ok(())
    }

    /// Whether this machine would accept the settings, checked on a throwaway thread so
    /// the caller's own scheduling is untouched.
    pub fn check(&self, flag: &str, affinity_flag: &str) -> Result<(), InputError> {
        if let Some(cpus) = &self.affinity {
            let allowed = allowed_cpus();
            if let Some(&bad) = cpus.cpus().iter().find(|c| !allowed.contains(c)) {
                return Err(InputError::range(
                    affinity_flag,
                    cpus,
                    format!(
                        "CPU {bad} is not one this process may use ({})",
                        CpuList(allowed)
                    ),
                ));
            }
        }
        if let Some(p) = self.priority {
            let tried = std::thread::spawn(move || set_fifo(p)).join();
            match tried {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return Err(priority_error(flag, p, e)),
                Err(_) => return Err(InputError::Other(format!("{flag}: the check panicked"))),
            }
        }
        if self.mlockall {
            try_mlockall().map_err(mlock_error)?;
        }
        Ok(())
    }
}

/// clap value parser for a SCHED_FIFO priority.
pub fn parse_priority(s: &str) -> Result<u8, String> {
    match s.trim().parse::<u8>() {
        Ok(p) if (1..=99).contains(&p) => Ok(p),
        _ => Err(format!("`{s}`: expected a SCHED_FIFO priority in 1..=99")),
    }
}

fn set_fifo(priority: u8) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: plain syscall; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

fn set_affinity(pid: libc::pid_t, cpus: &CpuList) -> std::io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_SET stays in bounds (parse checked it).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus.cpus() {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
}

/// The CPUs this process may run on.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: as above; the set is only read through CPU_ISSET in bounds.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Locks this process's memory in a forked child that exits at once: what a process
/// of the run would meet, without locking the caller.
fn try_mlockall() -> std::io::Result<()> {
    // SAFETY: the child calls only async-signal-safe functions (mlockall, _exit).
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        return Err(std::io::Error::last_os_error());
    }
    if pid == 0 {
        // SAFETY: as above.
        unsafe {
            let failed = libc::mlockall(libc::MCL_CURRENT) != 0;
            let errno = if failed { *libc::__errno_location() } else { 0 };
            libc::_exit(errno.clamp(0, 255));
        }
    }
    let mut status = 0;
    // SAFETY: waits for our own child only.
    unsafe { libc::waitpid(pid, &mut status, 0) };
    match libc::WEXITSTATUS(status) {
        0 => Ok(()),
        errno => Err(std::io::Error::from_raw_os_error(errno)),
    }
}

fn mlock_error(e: std::io::Error) -> InputError {
    InputError::Other(format!(
        "--mlockall: {e} (RLIMIT_MEMLOCK here is {}; raise it with `ulimit -l unlimited` or run with CAP_IPC_LOCK)",
        limit_text(libc::RLIMIT_MEMLOCK, " bytes")
    ))
}

fn priority_error(flag: &str, p: u8, e: std::io::Error) -> InputError {
    if e.kind() != std::io::ErrorKind::PermissionDenied {
        return InputError::Other(format!("{flag} {p}: SCHED_FIFO refused: {e}"));
    }
    InputError::Other(format!(
        "{flag} {p}: SCHED_FIFO refused: it needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {p} (here {})",
        limit_text(libc::RLIMIT_RTPRIO, "")
    ))
}

fn affinity_error(flag: &str, cpus: &CpuList, e: std::io::Error) -> InputError {
    InputError::Other(format!("{flag} {cpus}: {e}"))
}

fn limit_text(resource: libc::__rlimit_resource_t, unit: &str) -> String {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: plain syscall into a local.
    if unsafe { libc::getrlimit(resource, &mut lim) } != 0 {
        return "unknown".into();
    }
    if lim.rlim_cur == libc::RLIM_INFINITY {
        "unlimited".into()
    } else {
        format!("{}{unit}", lim.rlim_cur)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_and_fold_back() {
        let c: CpuList = "3,0-1, 1".parse().unwrap();
        assert_eq!(c.cpus(), &[0, 1, 3]);
        assert_eq!(c.to_string(), "0-1,3");
        assert!("2-1".parse::<CpuList>().is_err());
        assert!("x".parse::<CpuList>().is_err());
        assert!("99999".parse::<CpuList>().is_err());
    }

    #[test]
    fn priorities_outside_fifo_range_are_refused() {
        assert_eq!(parse_priority("80"), Ok(80));
        assert!(parse_priority("0").is_err());
        assert!(parse_priority("100").is_err());
    }

    #[test]
    fn a_cpu_this_process_cannot_use_is_named() {
        let s = RtSettings {
            affinity: Some("1000".parse().unwrap()),
            ..Default::default()
        };
        let e = s.check("--priority", "--affinity").unwrap_err().to_string();
        assert!(
            e.starts_with("--affinity = 1000: CPU 1000 is not one"),
            "{e}"
        );
    }
}
