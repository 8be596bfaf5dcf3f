//! Instruction counts of the processor-in-the-loop run.
//!
//! Under `qemu-system-arm -icount shift=0` the virtual clock advances one nanosecond per
//! instruction, so the board timer's [`SYSCLK_HZ`] counts around each `App::tick` give the
//! tick's instructions, to one timer count (40 instructions). The figures go to the
//! console, never into the telemetry.

use crate::board::SYSCLK_HZ;
use core::fmt;

/// Instructions per timer count under `-icount shift=0` (1 ns per instruction).
pub const INSNS_PER_COUNT: u64 = 1_000_000_000 / SYSCLK_HZ as u64;

/// Count, sum, least and most of one kind of tick, instructions, and the tick of the most.
#[derive(Clone, Copy, Debug, Default)]
pub struct Spread {
    count: u32,
    sum: u64,
    min: u64,
    max: u64,
    max_tick: u32,
}

impl Spread {
    fn add(&mut self, tick: u32, insns: u64) {
        self.min = if self.count == 0 {
            insns
        } else {
            self.min.min(insns)
        };
        if insns > self.max {
            self.max = insns;
            self.max_tick = tick;
        }
        self.sum += insns;
        self.count += 1;
    }

    fn mean(&self) -> u64 {
        self.sum.checked_div(u64::from(self.count)).unwrap_or(0)
    }

    fn write(&self, f: &mut fmt::Formatter<'_>, name: &str) -> fmt::Result {
        write!(
            f,
            " {name}_count={} {name}_mean_insns={} {name}_min_insns={} {name}_max_insns={} {name}_max_tick={}",
            self.count,
            self.mean(),
            self.min,
            self.max,
            self.max_tick
        )
    }
}

/// What a tick did, for sorting its instruction count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TickKind {
    /// A navigation tick begun in Track whose GLSDC ran (a warm start): the navigation
    /// cycle of the budget.
    TrackNav,
    /// A navigation tick begun in any other mode whose GLSDC ran (cold starts, Acquire).
    OtherNav,
    /// Any other tick (sensor links, housekeeping).
    Other,
}

/// The run's figures.
#[derive(Clone, Copy, Debug, Default)]
pub struct Figures {
    track_nav: Spread,
    other_nav: Spread,
    other: Spread,
    worst_insns: u64,
    worst_tick: u32,
    worst_mode: u8,
    /// Stack bytes of the boot (`App::new` and the move into its static).
    pub boot_stack_bytes: usize,
    /// Stack bytes of the cycle (high water of every tick after boot).
    pub tick_stack_bytes: usize,
    /// Bytes the app's sensor traffic differed from the recording (0: same run).
    pub divergence: u32,
    /// FPU enabled.
    pub fpu: bool,
}

impl Figures {
    /// Adds one tick of `counts` timer counts.
    pub fn add(&mut self, tick: u32, kind: TickKind, mode: u8, counts: u64) {
        let insns = counts * INSNS_PER_COUNT;
        match kind {
            TickKind::TrackNav => self.track_nav.add(tick, insns),
            TickKind::OtherNav => self.other_nav.add(tick, insns),
            TickKind::Other => self.other.add(tick, insns),
        }
        if insns > self.worst_insns {
            self.worst_insns = insns;
            self.worst_tick = tick;
            self.worst_mode = mode;
        }
    }
}

/// One console line, `PIL-FIGURES key=value ...`, read by tests/pil/run.sh.
impl fmt::Display for Figures {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "PIL-FIGURES")?;
        self.track_nav.write(f, "nav_cycle")?;
        self.other_nav.write(f, "cold_nav")?;
        self.other.write(f, "other_tick")?;
        write!(
            f,
            " worst_tick_insns={} worst_tick={} worst_tick_mode={} boot_stack_bytes={} stack_bytes={} divergence={} fpu={}",
            self.worst_insns,
            self.worst_tick,
            self.worst_mode,
            self.boot_stack_bytes,
            self.tick_stack_bytes,
            self.divergence,
            if self.fpu { "on" } else { "off" }
        )
    }
}
