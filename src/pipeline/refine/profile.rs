//! Wall-clock and CPU time per refinement step, summed over the rounds, for
//! `blockscan bench detect`: which steps use every core and which run on one.

use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Time spent in one step of refinement, summed over its calls.
#[derive(Clone, Debug, PartialEq)]
pub struct StepTime {
    /// The step's name.
    pub step: &'static str,
    /// Wall-clock time.
    pub wall: Duration,
    /// CPU time of the whole process (all threads) while the step ran (s); 0 where the
    /// process's CPU time cannot be read.
    pub cpu_s: f64,
    /// Times the step ran.
    pub calls: usize,
}

/// A collector of [`StepTime`]s, in the order the steps first ran. Shared by reference;
/// steps timed from several threads at once each count the CPU time of all of them.
#[derive(Debug, Default)]
pub struct StepTimes {
    steps: Mutex<Vec<StepTime>>,
}

impl StepTimes {
    /// An empty collector.
    pub fn new() -> StepTimes {
        StepTimes::default()
    }

    /// Runs `f` and adds its wall-clock and CPU time to `step`.
    pub fn time<T>(&self, step: &'static str, f: impl FnOnce() -> T) -> T {
        let cpu = crate::clock::process_cpu_s();
        let t = Instant::now();
        let out = f();
        let wall = t.elapsed();
        let cpu_s = match (cpu, crate::clock::process_cpu_s()) {
            (Some(a), Some(b)) => (b - a).max(0.0),
            _ => 0.0,
        };
        self.add(&[StepTime { step, wall, cpu_s, calls: 1 }]);
        out
    }

    /// Adds times measured elsewhere (another run or tile) step by step.
    pub fn add(&self, times: &[StepTime]) {
        let Ok(mut steps) = self.steps.lock() else { return };
        for t in times {
            match steps.iter_mut().find(|s| s.step == t.step) {
                Some(s) => {
                    s.wall += t.wall;
                    s.cpu_s += t.cpu_s;
                    s.calls += t.calls;
                }
                None => steps.push(t.clone()),
            }
        }
    }

    /// The times so far.
    pub fn snapshot(&self) -> Vec<StepTime> {
        self.steps.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_add_up_in_first_run_order() {
        let t = StepTimes::new();
        assert_eq!(t.time("b", || 2), 2);
        t.time("a", || ());
        t.time("b", || ());
        let s = t.snapshot();
        assert_eq!(s.iter().map(|x| (x.step, x.calls)).collect::<Vec<_>>(), vec![("b", 2), ("a", 1)]);
        let other = StepTimes::new();
        other.add(&s);
        other.add(&s);
        assert_eq!(other.snapshot()[0].calls, 4);
    }
}
