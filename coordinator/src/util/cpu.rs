//! The machine's CPU time over an interval, read from Linux's `/proc/stat`: what the benches
//! need to tell a slow or poorly scaling run of ours from a virtual machine whose hypervisor
//! ran someone else on our CPUs ("steal" time). On the 2-vCPU machine this project ran on in
//! 2026-12-21 the hypervisor kept 4–18 % of the CPU time a main job asked for, moving from one run
//! to the next. It is no exact correction of a rate: steal accrues mostly where a vCPU wakes
//! from idle (a pool of one worker, whose coordinator sleeps and wakes at every message, lost
//! 4.6 CPU-s of a 12 s run; the in-process job 0.8 s; two busy workers 0.6 s), so the benches
//! report it beside their ratios and leave the ratios as measured.

/// The cores this process may use, at least one: one worker, training or render thread a core
/// is the default everywhere. The CPU affinity, and a cgroup's CPU quota rounded up: a
/// Kubernetes limit of 1.5 CPUs is two cores here. std's `available_parallelism` takes the
/// smallest quota of the process's group and its parents but rounds it down (under 1.5 CPUs
/// the main job then ran one worker in 3.84–4.23 s where two took 2.72–2.91 s, 2026-12-22);
/// `num_cpus` rounds up but reads only the process's own group. So: `num_cpus`'s count, and
/// never more than one above std's. A whole quota set on a parent group only, with more CPUs
/// in the affinity, gets one worker more than it holds; they time-share (0.95–1.02× of one a
/// core, 2026-12-21).
pub fn cores() -> usize {
    let floor = std::thread::available_parallelism().map_or(1, |n| n.get());
    num_cpus::get().clamp(1, floor + 1)
}

/// Cumulative CPU time of all CPUs, in the kernel's clock ticks (`USER_HZ`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CpuTimes {
    /// Time running anything: user, nice, system, irq and softirq.
    pub busy: u64,
    /// Idle and waiting for I/O.
    pub idle: u64,
    /// Time a CPU wanted to run and the hypervisor ran another guest instead.
    pub steal: u64,
}

/// CPU time spent between two readings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CpuInterval {
    /// Ticks running anything.
    pub busy: u64,
    /// Ticks idle or waiting for I/O.
    pub idle: u64,
    /// Ticks stolen by the hypervisor.
    pub steal: u64,
}

impl CpuTimes {
    /// This machine's counters now; `None` where `/proc/stat` is missing or unreadable (not
    /// Linux, a sandbox without procfs): the benches then report no steal instead of failing.
    pub fn now() -> Option<Self> {
        Self::parse(&std::fs::read_to_string("/proc/stat").ok()?)
    }

    /// Parses the aggregate `cpu` line of a `/proc/stat` text: `cpu user nice system idle
    /// iowait irq softirq steal [guest guest_nice]` (guest time is already inside user).
    pub fn parse(text: &str) -> Option<Self> {
        let line = text.lines().find(|l| l.starts_with("cpu "))?;
        let v: Vec<u64> = line
            .split_whitespace()
            .skip(1)
            .map(str::parse)
            .collect::<Result<_, _>>()
            .ok()?;
        let at = |i: usize| v.get(i).copied().unwrap_or(0);
        if v.len() < 4 {
            return None;
        }
        Some(Self {
            busy: at(0) + at(1) + at(2) + at(5) + at(6),
            idle: at(3) + at(4),
            steal: at(7),
        })
    }

    /// The time spent since `earlier` (counters that went backwards count as zero).
    pub fn since(&self, earlier: &Self) -> CpuInterval {
        CpuInterval {
            busy: self.busy.saturating_sub(earlier.busy),
            idle: self.idle.saturating_sub(earlier.idle),
            steal: self.steal.saturating_sub(earlier.steal),
        }
    }
}

impl CpuInterval {
    /// The share of the CPU time the machine's work asked for that the hypervisor kept:
    /// steal / (busy + steal). An idle vCPU asks for nothing and accrues no steal, so this is
    /// the same for one busy CPU of two as for two. NaN over an interval with neither.
    pub fn steal_share(&self) -> f64 {
        let asked = self.busy + self.steal;
        if asked == 0 {
            f64::NAN
        } else {
            self.steal as f64 / asked as f64
        }
    }
}

/// The readings at the start of an interval, for what the machine and this process spent
/// since: the steal share and this process's CPU time.
#[derive(Debug, Clone, Copy)]
pub struct CpuMeter {
    machine: Option<CpuTimes>,
    own: Option<f64>,
    thread: Option<f64>,
}

impl CpuMeter {
    /// Starts an interval now.
    pub fn start() -> Self {
        Self {
            machine: CpuTimes::now(),
            own: process_seconds(),
            thread: thread_seconds(),
        }
    }

    /// The steal share since [`Self::start`] (NaN where the counters cannot be read).
    pub fn steal_share(&self) -> f64 {
        match (self.machine, CpuTimes::now()) {
            (Some(a), Some(b)) => b.since(&a).steal_share(),
            _ => f64::NAN,
        }
    }

    /// This process's CPU seconds since [`Self::start`] (`None` if unknown).
    pub fn own_seconds(&self) -> Option<f64> {
        Some(process_seconds()? - self.own?)
    }

    /// The calling thread's CPU seconds since [`Self::start`] (call from the thread that
    /// started it; `None` if unknown).
    pub fn thread_seconds(&self) -> Option<f64> {
        Some(thread_seconds()? - self.thread?)
    }
}

/// Runs `f` and returns its result with the steal share of the interval it ran in (NaN where
/// the counters cannot be read).
pub fn steal_during<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let m = CpuMeter::start();
    let out = f();
    (out, m.steal_share())
}

/// CPU time this process has used so far (user + system, all its threads, not its children), s:
/// the coordinator's own share of a pool's run. `None` if the call fails.
pub fn process_seconds() -> Option<f64> {
    rusage_seconds(libc::RUSAGE_SELF)
}

/// CPU time the calling thread has used so far, s (Linux; `None` elsewhere or if the call
/// fails). The coordinator's loop — merging, compressing, hashing — is one thread, and it bounds
/// how many workers one coordinator can feed; the threads that render camera images grow with
/// the workers and are not part of that bound.
pub fn thread_seconds() -> Option<f64> {
    #[cfg(target_os = "linux")]
    {
        rusage_seconds(libc::RUSAGE_THREAD)
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// Seconds each side of [`spin_ratio`] runs.
pub const SPIN_SECONDS: f64 = 0.3;

/// A loop that touches only registers (a multiply-add and a xor-shift a step, each step
/// depending on the last): no memory traffic, no shared state, nothing a program could do
/// better. Returns its last value so that it is not optimised away.
pub fn spin(iterations: u64, seed: u64) -> u64 {
    let mut x = seed | 1;
    for _ in 0..iterations {
        x = x
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        x ^= x >> 29;
    }
    std::hint::black_box(x)
}

/// What `n` threads of [`spin`] at once get against one, in work a second: the parallelism
/// this machine gives `n` jobs that share nothing at this moment. On a VM whose virtual cores
/// land on hyperthreads of one physical core, or whose host is busy, it falls below `n`, from
/// minute to minute, and no pool of `n` can beat it. One thread before and after the `n`, as
/// `bench pool` brackets its pool runs: the machine's speed drifts within seconds.
pub fn spin_ratio(n: usize, seconds: f64) -> f64 {
    let rate = |k: usize, iterations: u64| {
        let t = std::time::Instant::now();
        std::thread::scope(|s| {
            for i in 0..k {
                s.spawn(move || spin(iterations, i as u64));
            }
        });
        (k as u64 * iterations) as f64 / t.elapsed().as_secs_f64()
    };
    // The count that takes `seconds` on one thread, from a short run (a debug build is slower).
    let iterations = ((rate(1, 1 << 20) * seconds) as u64).max(1 << 20);
    let before = rate(1, iterations);
    let many = rate(n, iterations);
    many / (0.5 * (before + rate(1, iterations)))
}

fn rusage_seconds(who: libc::c_int) -> Option<f64> {
    // SAFETY: an all-zero `rusage` is a valid value of the plain C struct.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `getrusage` writes one `rusage` through the pointer, which points at one.
    let rc = unsafe { libc::getrusage(who, &mut ru) };
    let secs = |t: libc::timeval| t.tv_sec as f64 + 1e-6 * t.tv_usec as f64;
    (rc == 0).then(|| secs(ru.ru_utime) + secs(ru.ru_stime))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spin_depends_on_every_step_and_its_ratio_is_a_rate() {
        // Each step feeds the next: another count or seed gives another value.
        assert_ne!(spin(1000, 1), spin(1001, 1));
        assert_ne!(spin(1000, 1), spin(1000, 2));
        let r = spin_ratio(2, 0.01);
        assert!(r.is_finite() && r > 0.0, "{r}");
    }

    const STAT: &str = "cpu  1616659 10 100641 814264 9385 3 2601 56002 7 0\n\
                        cpu0 808000 5 50000 407000 4000 1 1300 28000 0 0\n\
                        intr 1 2 3\n";

    #[test]
    fn parses_the_aggregate_line_and_not_a_single_cpus() {
        let t = CpuTimes::parse(STAT).expect("parses");
        assert_eq!(t.busy, 1616659 + 10 + 100641 + 3 + 2601);
        assert_eq!(t.idle, 814264 + 9385);
        assert_eq!(t.steal, 56002);
    }

    #[test]
    fn a_kernel_without_the_steal_column_reads_as_no_steal() {
        let t = CpuTimes::parse("cpu 10 0 5 100\n").expect("parses");
        assert_eq!((t.busy, t.idle, t.steal), (15, 100, 0));
        assert!(CpuTimes::parse("cpu 10 x 5 100\n").is_none());
        assert!(CpuTimes::parse("cpu 10 0\n").is_none());
        assert!(CpuTimes::parse("intr 1\n").is_none());
    }

    #[test]
    fn steal_share_is_of_the_time_asked_for_not_of_the_idle_cpus() {
        let a = CpuTimes {
            busy: 100,
            idle: 50,
            steal: 10,
        };
        // One CPU busy for 85 ticks, 15 stolen from it; the other idle throughout.
        let b = CpuTimes {
            busy: 185,
            idle: 150,
            steal: 25,
        };
        let d = b.since(&a);
        assert_eq!((d.busy, d.idle, d.steal), (85, 100, 15));
        assert!((d.steal_share() - 0.15).abs() < 1e-12);
        assert!(CpuInterval::default().steal_share().is_nan());
    }

    #[test]
    fn process_time_grows_with_work_done_here() {
        let a = process_seconds().expect("getrusage");
        let t = std::time::Instant::now();
        let mut x = 1u64;
        while t.elapsed() < std::time::Duration::from_millis(200) {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        let b = process_seconds().expect("getrusage");
        // 200 ms of wall time spinning on this thread: some of it on a CPU, even on a VM whose
        // hypervisor keeps a share, and no more than the wall time of the process's threads.
        assert!(b - a > 0.02 && b - a < 5.0, "{a} -> {b}");
    }

    #[test]
    fn this_machine_has_counters_that_only_grow() {
        // Linux is where the benches run; elsewhere there is nothing to read.
        if let Some(a) = CpuTimes::now() {
            let (_, share) = steal_during(|| (0..2_000_000u64).fold(0u64, |s, i| s ^ i));
            let b = CpuTimes::now().expect("read once, read again");
            assert!(b.busy >= a.busy && b.idle >= a.idle && b.steal >= a.steal);
            assert!(share.is_nan() || (0.0..=1.0).contains(&share));
        }
    }

    /// The coordinator's bound is read from its loop's thread: another thread's work counts for
    /// the process, not for the thread that waited for it.
    #[test]
    fn a_threads_cpu_time_leaves_out_the_work_of_the_threads_it_waits_for() {
        let Some(t0) = thread_seconds() else {
            return; // not Linux
        };
        let p0 = process_seconds().expect("getrusage");
        std::thread::spawn(|| {
            let start = thread_seconds().expect("getrusage");
            let mut x = 1u64;
            while thread_seconds().expect("getrusage") - start < 0.05 {
                for _ in 0..10_000 {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            }
        })
        .join()
        .expect("worker thread");
        let (dt, dp) = (
            thread_seconds().expect("getrusage") - t0,
            process_seconds().expect("getrusage") - p0,
        );
        assert!(dp >= 0.05, "process {dp}");
        assert!(dt < 0.5 * dp, "thread {dt} of process {dp}");
    }
}
