//! The monotonic clock and pacing on absolute deadlines.
//!
//! A host-paced loop sleeps with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` to the
//! next deadline `t0 + k·Ts` (never a relative sleep, which would accumulate the wake-up
//! latency), optionally wakes `spin` early and busy-waits the rest, and on an overrun skips
//! ahead to the next deadline still in the future, counting the periods it missed instead
//! of running them late (as ros2_control's loop does).

/// Nanoseconds of `CLOCK_MONOTONIC`.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `deadline_ns` (absolute), resuming after signals.
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Asks the kernel for 1 ns timer slack for this thread (the default 50 µs would make
/// every absolute-deadline wake-up up to 50 µs late); harmless if refused.
pub fn precise_timers() {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
    }
}

/// What one wait on the pacer found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// The index k of the deadline this tick is for (deadline `t0 + k·Ts`).
    pub index: u64,
    /// How late the loop woke after the deadline (ns).
    pub lateness_ns: u64,
    /// Deadlines skipped because the loop overran them.
    pub missed: u64,
}

/// Absolute-deadline pacing (see the module docs).
#[derive(Debug, Clone)]
pub struct Pacer {
    period_ns: u64,
    spin_ns: u64,
    start_ns: u64,
    next: u64,
}

impl Pacer {
    /// A pacer whose deadline 0 is `start_ns`, period `period_ns` (> 0) and spin window
    /// `spin_ns` before each deadline (0: sleep only).
    pub fn new(start_ns: u64, period_ns: u64, spin_ns: u64) -> Self {
        Pacer {
            period_ns: period_ns.max(1),
            spin_ns: spin_ns.min(period_ns),
            start_ns,
            next: 0,
        }
    }

    /// The absolute time of deadline `k`.
    pub fn deadline(&self, k: u64) -> u64 {
        self.start_ns + k * self.period_ns
    }

    /// Waits for the next deadline not yet passed and returns it. When the loop is already
    /// past deadline `next`, the deadlines it can no longer meet are skipped (the latest one
    /// that has passed is returned at once, late) and counted in [`Tick::missed`].
    pub fn wait(&mut self) -> Tick {
        let now = now_ns();
        let due = self.deadline(self.next);
        let mut missed = 0;
        if now > due + self.period_ns {
            // Overrun by more than a period: skip to the last deadline that has passed.
            let behind = (now - due) / self.period_ns;
            missed = behind;
            self.next += behind;
        }
        let due = self.deadline(self.next);
        if now < due {
            if self.spin_ns > 0 {
                if due - now > self.spin_ns {
                    sleep_until(due - self.spin_ns);
                }
                while now_ns() < due {
                    std::hint::spin_loop();
                }
            } else {
                sleep_until(due);
            }
        }
        let woke = now_ns();
        let tick = Tick {
            index: self.next,
            lateness_ns: woke.saturating_sub(due),
            missed,
        };
        self.next += 1;
        tick
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadlines_are_absolute_and_never_early() {
        let period = 2_000_000;
        let start = now_ns() + period;
        let mut p = Pacer::new(start, period, 0);
        let mut last = None;
        for _ in 0..20 {
            let t = p.wait();
            // Never before its deadline; indices increase (a loaded machine may make the
            // pacer skip some, and then counts them).
            assert!(
                now_ns() >= p.deadline(t.index),
                "woke before deadline {}",
                t.index
            );
            if let Some(l) = last {
                assert_eq!(t.index, l + 1 + t.missed, "{t:?} after {l}");
            }
            last = Some(t.index);
        }
        // The 20 waits reached deadline 19 or later: no deadline was shortened.
        assert!(now_ns() >= start + 19 * period);
    }

    #[test]
    fn an_overrun_skips_ahead_and_counts_the_missed_periods() {
        let period = 1_000_000;
        let start = now_ns();
        let mut p = Pacer::new(start, period, 0);
        p.wait();
        std::thread::sleep(std::time::Duration::from_millis(12));
        let t = p.wait();
        // At least ten deadlines passed during the 12 ms stall (loose: a loaded machine
        // only makes the stall longer).
        assert!(t.missed >= 10, "{t:?}");
        assert!(t.index >= 11, "{t:?}");
        let next = p.wait();
        assert_eq!(next.index, t.index + 1);
    }

    #[test]
    fn spinning_wakes_on_time_or_later() {
        let period = 1_000_000;
        let mut p = Pacer::new(now_ns() + period, period, 200_000);
        for k in 0..10 {
            p.wait();
            assert!(now_ns() >= p.deadline(k));
        }
    }
}
