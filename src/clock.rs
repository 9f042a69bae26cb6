//! CPU time of this process and how busy the machine was otherwise, for benchmark tables:
//! wall-clock times swing with other processes and, on a shared virtual machine, with the
//! host's load (the hypervisor's "steal"), so a table says how much of the machine the run
//! had. Linux only (read from `/proc`); elsewhere the readings are `None`.

/// Clock ticks per second of `/proc` times (Linux's USER_HZ, 100 on every common build).
const TICKS_PER_SECOND: f64 = 100.0;

/// CPU seconds (user + system, all threads) this process has used so far; `None` where
/// `/proc/self/stat` cannot be read (not Linux).
pub fn process_cpu_s() -> Option<f64> {
    let own = std::fs::read_to_string("/proc/self/stat").ok()?;
    let (_, rest) = own.rsplit_once(')')?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) as f64 / TICKS_PER_SECOND)
}

/// One reading of the clocks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CpuReading {
    /// User + system time of all threads of this process (ticks).
    process: u64,
    /// Time of all CPUs of the machine (ticks), and of it the idle time and the time
    /// stolen by the host.
    machine: u64,
    idle: u64,
    steal: u64,
}

/// What a stretch of time between two readings says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CpuUse {
    /// CPU seconds of this process (all threads).
    pub process_s: f64,
    /// Share of the machine's time the host took (0–1).
    pub steal: f64,
    /// Share of the machine's time other processes used (0–1).
    pub others: f64,
}

impl CpuReading {
    /// The clocks now; `None` where `/proc` cannot be read or parsed.
    pub fn now() -> Option<CpuReading> {
        let own = std::fs::read_to_string("/proc/self/stat").ok()?;
        let all = std::fs::read_to_string("/proc/stat").ok()?;
        parse(&own, &all)
    }

    /// The use of the machine since `earlier`.
    pub fn since(&self, earlier: &CpuReading) -> CpuUse {
        let own = self.process.saturating_sub(earlier.process);
        let machine = self.machine.saturating_sub(earlier.machine);
        let idle = self.idle.saturating_sub(earlier.idle);
        let steal = self.steal.saturating_sub(earlier.steal);
        let share = |t: u64| if machine > 0 { t as f64 / machine as f64 } else { 0.0 };
        let others = machine.saturating_sub(idle + steal + own);
        CpuUse { process_s: own as f64 / TICKS_PER_SECOND, steal: share(steal), others: share(others) }
    }
}

/// A reading from the text of `/proc/self/stat` and `/proc/stat`.
fn parse(own: &str, all: &str) -> Option<CpuReading> {
    // The command name in parentheses may hold spaces: fields count from after it.
    let (_, rest) = own.rsplit_once(')')?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // After the name: state (field 3) … utime (14), stime (15).
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    let cpu = all.lines().next()?.strip_prefix("cpu ")?;
    // user nice system idle iowait irq softirq steal (guest time is inside user).
    let ticks: Vec<u64> = cpu.split_whitespace().take(8).map(|v| v.parse().ok()).collect::<Option<_>>()?;
    if ticks.len() < 8 {
        return None;
    }
    Some(CpuReading { process: utime + stime, machine: ticks.iter().sum(), idle: ticks[3] + ticks[4], steal: ticks[7] })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_parse_and_subtract() {
        let own = |u: u64, s: u64| format!("4242 (my (odd) name) R 1 2 3 4 5 6 7 8 9 10 {u} {s} 0 0 20 0 4 0 100");
        let all = |steal: u64, idle: u64| format!("cpu  1000 0 200 {idle} 5 0 3 {steal} 0 0\ncpu0 1 2 3\n");
        let a = parse(&own(150, 50), &all(100, 800)).unwrap();
        let b = parse(&own(450, 150), &all(300, 1400)).unwrap();
        let u = b.since(&a);
        assert!((u.process_s - 4.0).abs() < 1e-9, "{u:?}");
        assert!((u.steal - 200.0 / 800.0).abs() < 1e-9, "{u:?}");
        // 800 ticks: 600 idle, 200 stolen, 400 this process's — nothing left for others.
        assert_eq!(u.others, 0.0, "{u:?}");
        assert_eq!(parse("garbage", "cpu 1 2"), None);
        assert_eq!(parse(&own(1, 1), "intr 5"), None);
    }

    #[test]
    fn this_machine_reads_where_it_has_proc() {
        if std::path::Path::new("/proc/self/stat").exists() {
            let a = CpuReading::now().expect("a reading");
            let mut x = 0u64;
            for i in 0..20_000_000u64 {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
            }
            std::hint::black_box(x);
            let u = CpuReading::now().expect("a reading").since(&a);
            assert!(u.process_s >= 0.0 && (0.0..=1.0).contains(&u.steal) && (0.0..=1.0).contains(&u.others), "{u:?}");
        }
    }
}
