//! Stack high water: cortex-m-rt paints the whole stack (`_stack_end` to `_stack_start`)
//! with [`cortex_m_rt::STACK_PAINT_VALUE`] at reset (feature `paint-stack`); the deepest
//! word no longer holding the paint is the high-water mark. [`repaint`] paints again below
//! the current stack pointer, so the boot (which moves the 15 KB `App` by value) and the
//! cycle can be measured apart.

use cortex_m_rt::STACK_PAINT_VALUE;

extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

/// Bytes kept unpainted below the stack pointer of [`repaint`]'s caller (its own frame).
const MARGIN: usize = 256;

fn bounds() -> (usize, usize) {
    // Only the addresses of the linker's symbols are taken, never their contents.
    (
        core::ptr::addr_of!(_stack_end) as usize,
        core::ptr::addr_of!(_stack_start) as usize,
    )
}

/// Stack bytes used since reset or the last [`repaint`]: from the top of the stack down to
/// the deepest word that lost its paint.
pub fn high_water_bytes() -> usize {
    let (bottom, top) = bounds();
    let mut at = bottom;
    while at < top {
        // SAFETY: `at` is a word-aligned address inside the stack region, which is RAM.
        if unsafe { core::ptr::read_volatile(at as *const u32) } != STACK_PAINT_VALUE {
            break;
        }
        at += 4;
    }
    top - at
}

/// Paints the free stack again (with interrupts masked: nothing is pushed meanwhile).
pub fn repaint() {
    cortex_m::interrupt::free(|_| {
        let (bottom, _) = bounds();
        let sp = cortex_m::register::msp::read() as usize;
        let end = sp.saturating_sub(MARGIN) & !3;
        let mut at = bottom;
        while at < end {
            // SAFETY: `[bottom, sp - MARGIN)` is free stack below this frame: no live
            // object is there, and no interrupt can push a frame while they are masked.
            unsafe { core::ptr::write_volatile(at as *mut u32, STACK_PAINT_VALUE) };
            at += 4;
        }
    });
}
