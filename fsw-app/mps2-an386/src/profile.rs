//! Where the cycle goes (feature `profile`, QEMU measurement only): TIMER1 interrupts
//! every [`PERIOD_COUNTS`] timer counts while sampling is on, and each interrupt keeps the
//! interrupted program counter from the exception frame. Under `-icount shift=0` the
//! samples are evenly spaced in instructions, so their shares are the instruction mix by
//! function (the function executing, not its callers: that would need a stack walk).
//! `tests/pil/profile.py` maps them to symbols. The sampling adds 0.15 % to the measured
//! instructions; the figures of record come from the build without this feature.

use crate::board;
use core::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Timer counts between samples (40 instructions a count: 20,000 instructions).
pub const PERIOD_COUNTS: u32 = 500;
/// Samples kept (the rest are counted as dropped).
pub const MAX_SAMPLES: usize = 200_000;

static ON: AtomicBool = AtomicBool::new(false);
static COUNT: AtomicUsize = AtomicUsize::new(0);
static mut SAMPLES: [u32; MAX_SAMPLES] = [0; MAX_SAMPLES];

// Every device interrupt lands here (cortex-m-rt's default vector table); the exception
// frame is on the main stack at entry, so its address goes to the Rust side as is.
core::arch::global_asm!(
    ".section .text.DefaultHandler,\"ax\",%progbits",
    ".global DefaultHandler",
    ".type DefaultHandler,%function",
    ".thumb_func",
    "DefaultHandler:",
    "mrs r0, msp",
    "b pil_profile_sample",
);

#[no_mangle]
extern "C" fn pil_profile_sample(frame: *const u32) {
    board::ack_sample_timer();
    if !ON.load(Ordering::Relaxed) {
        return;
    }
    // SAFETY: `frame` is the basic exception frame the core pushed: r0-r3, r12, lr, pc,
    // xpsr; word 6 is the interrupted PC.
    let pc = unsafe { frame.add(6).read_volatile() };
    let i = COUNT.fetch_add(1, Ordering::Relaxed);
    if i < MAX_SAMPLES {
        // SAFETY: only this handler writes SAMPLES, and the handler does not nest.
        unsafe { (*core::ptr::addr_of_mut!(SAMPLES))[i] = pc };
    }
}

/// Starts TIMER1; samples are kept only while [`set_sampling`] is on.
pub fn start() {
    board::start_sample_timer(PERIOD_COUNTS);
}

/// Keeps samples (around `App::tick` only: the idle wait is not the app's).
pub fn set_sampling(on: bool) {
    ON.store(on, Ordering::Relaxed);
}

/// Writes every sample as `PIL-SAMPLE pc` (hex), then `PIL-SAMPLES kept=N dropped=N`.
pub fn dump(w: &mut impl core::fmt::Write) {
    set_sampling(false);
    let n = COUNT.load(Ordering::Relaxed);
    let kept = n.min(MAX_SAMPLES);
    for i in 0..kept {
        // SAFETY: sampling is off, so the handler no longer writes SAMPLES.
        let pc = unsafe { (*core::ptr::addr_of!(SAMPLES))[i] };
        let _ = writeln!(w, "PIL-SAMPLE {pc:08x}");
    }
    let _ = writeln!(w, "PIL-SAMPLES kept={kept} dropped={}", n - kept);
}
