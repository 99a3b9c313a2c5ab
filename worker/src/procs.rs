//! Process inspection through /proc (Linux): the worker children of a coordinator, whether a
//! process is alive, its resident memory and CPU time, and signals. Used by the stress command and the
//! fault-injection tests, which act on real worker processes.

/// Live (non-zombie) processes named `name` whose parent is `parent`, sorted.
pub fn children_named(parent: u32, name: &str) -> Vec<u32> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in rd.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // pid (comm) state ppid ...
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let comm = &stat[open + 1..close];
        let rest: Vec<&str> = stat[close + 2..].split(' ').collect();
        let ppid = rest.get(1).and_then(|p| p.parse::<u32>().ok());
        let zombie = rest.first() == Some(&"Z");
        if comm == name && ppid == Some(parent) && !zombie {
            out.push(pid);
        }
    }
    out.sort_unstable();
    out
}

/// Whether a process exists (and is not a zombie).
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| s.rfind(')').is_none_or(|c| !s[c + 2..].starts_with('Z')))
        .unwrap_or(false)
}

/// /proc/PID/stat after the command name (which is in parentheses and may hold spaces): the
/// state, the parent, ... separated by single spaces.
fn stat_after_comm(pid: u32) -> Option<String> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let close = stat.rfind(')')?;
    stat.get(close + 2..).map(str::to_owned)
}

/// The parent of a process, from /proc/PID/stat.
pub fn parent_of(pid: u32) -> Option<u32> {
    stat_after_comm(pid)?.split(' ').nth(1)?.parse().ok()
}

/// CPU time a process has used so far (user + system), in clock ticks (`getconf CLK_TCK`),
/// from /proc/PID/stat.
pub fn cpu_ticks(pid: u32) -> Option<u64> {
    let rest = stat_after_comm(pid)?;
    let mut f = rest.split(' ').skip(11);
    Some(f.next()?.parse::<u64>().ok()? + f.next()?.parse::<u64>().ok()?)
}

/// [`cpu_ticks`] in seconds.
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    // SAFETY: `sysconf` reads a constant of the system.
    let tck = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (tck > 0).then(|| cpu_ticks(pid).map(|t| t as f64 / tck as f64))?
}

/// Resident memory of a process (kB), from `VmRSS` in /proc/PID/status.
pub fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// A signal the stress tools send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sig {
    /// SIGKILL.
    Kill,
    /// SIGSTOP.
    Stop,
    /// SIGCONT.
    Cont,
    /// SIGTERM.
    Term,
}

/// Sends `sig` to `pid`; whether it was delivered (the process existed).
pub fn send(pid: u32, sig: Sig) -> bool {
    let s = match sig {
        Sig::Kill => libc::SIGKILL,
        Sig::Stop => libc::SIGSTOP,
        Sig::Cont => libc::SIGCONT,
        Sig::Term => libc::SIGTERM,
    };
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: kill(2) takes plain integers and has no memory effects on this process.
    unsafe { libc::kill(pid, s) == 0 }
}
