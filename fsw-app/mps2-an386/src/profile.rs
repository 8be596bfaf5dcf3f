//! Where the cycle goes (feature `profile`, QEMU measurement only): TIMER1 interrupts
//! every [`PERIOD_COUNTS`] timer counts while sampling is on, and each interrupt keeps the
//! interrupted program counter from the exception frame. Under `-icount shift=0` the
//! samples are evenly spaced in instructions, so their shares are the instruction mix by
//! function (the function executing, not its callers: that would need a stack walk).
//! `tests/pil/profile.py` maps them to symbols. The interrupt adds about 30 instructions a
//! sample (0.1 %); the figures of record come from the build without this feature.

use core::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use cortex_m::interrupt::InterruptNumber;
use cortex_m::peripheral::NVIC;

/// Timer counts between samples (40 instructions a count: 20,000 instructions).
pub const PERIOD_COUNTS: u32 = 500;
/// Samples kept (the rest are counted as dropped).
pub const MAX_SAMPLES: usize = 200_000;

const TIMER1: usize = 0x4000_1000;
const TIMER_CTRL: usize = 0x00;
const TIMER_VALUE: usize = 0x04;
const TIMER_RELOAD: usize = 0x08;
const TIMER_INTCLEAR: usize = 0x0C;
/// Enable and interrupt enable.
const TIMER_RUN_IRQ: u32 = 0b1001;

#[derive(Clone, Copy)]
struct Timer1Irq;

// SAFETY: 9 is TIMER1's interrupt line on mps2-an386 (QEMU hw/arm/mps2.c).
unsafe impl InterruptNumber for Timer1Irq {
    fn number(self) -> u16 {
        9
    }
}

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
    // SAFETY: TIMER1's interrupt-clear register; the write only acknowledges it.
    unsafe { core::ptr::write_volatile((TIMER1 + TIMER_INTCLEAR) as *mut u32, 1) };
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
    // SAFETY: TIMER1 registers; the timer is used by nothing else in the image.
    unsafe {
        core::ptr::write_volatile((TIMER1 + TIMER_CTRL) as *mut u32, 0);
        core::ptr::write_volatile((TIMER1 + TIMER_RELOAD) as *mut u32, PERIOD_COUNTS - 1);
        core::ptr::write_volatile((TIMER1 + TIMER_VALUE) as *mut u32, PERIOD_COUNTS - 1);
        core::ptr::write_volatile((TIMER1 + TIMER_CTRL) as *mut u32, TIMER_RUN_IRQ);
        NVIC::unmask(Timer1Irq);
    }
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
