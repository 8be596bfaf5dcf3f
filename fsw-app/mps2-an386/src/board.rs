//! The board: QEMU's `mps2-an386` (ARM AN386 FPGA image, Cortex-M4F at 25 MHz), and every
//! `fsw-core` hardware seam on it. This is the one module a port to another board replaces
//! (docs/port.md): everything else in the image talks to the board only through
//! [`Board`] and the `fsw_core::hal` traits.
//!
//! | seam | here | registers |
//! | --- | --- | --- |
//! | `TelemetrySink` | UART0 TX ([`TelemetryUart`]) | CMSDK APB UART at 0x4000_4000 |
//! | `TelecommandSource` | UART0 RX, CCSDS packets delimited by their length field ([`CommandUart`]) | same |
//! | `SensorPort` x3 | UART1-3 ([`SensorUart`]) | 0x4000_5000, 0x4000_6000, 0x4000_7000 |
//! | console (boot, panic, PIL figures) | UART4 ([`Console`]) | 0x4000_9000 |
//! | `MonotonicClock` | TIMER0 free-running, 25 MHz ([`Clock`]) | CMSDK APB timer at 0x4000_0000 |
//! | `Watchdog` | CMSDK APB watchdog, 1 s ([`BoardWatchdog`]) | 0x4000_8000 |
//! | base tick (rate groups) | SysTick at the base rate ([`BaseTick`]) | core |
//! | `ChaserRateSource` | none: the board has no gyro (`fsw_core::hal::NoChaserRate`) | |
//!
//! Register layouts: ARM CoreLink SDK (CMSDK) technical reference, the APB UART, timer and
//! watchdog chapters; the map is QEMU's `hw/arm/mps2.c` (AN385 and AN386 share it).

use core::cell::Cell;
use core::convert::Infallible;
use core::fmt;
use core::sync::atomic::{AtomicBool, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::exception;
use fsw_core::hal::{MonotonicClock, TelecommandSource, TelemetrySink, Watchdog};

/// The peripheral clock of every CMSDK block and of SysTick, Hz (AN386: SYSCLK 25 MHz).
pub const SYSCLK_HZ: u32 = 25_000_000;
/// Sensor UARTs on this board.
pub const SENSOR_PORTS: usize = 3;

const UART0: usize = 0x4000_4000;
const UART1: usize = 0x4000_5000;
const UART2: usize = 0x4000_6000;
const UART3: usize = 0x4000_7000;
const UART4: usize = 0x4000_9000;
const TIMER0: usize = 0x4000_0000;
#[cfg(feature = "profile")]
const TIMER1: usize = 0x4000_1000;
const WATCHDOG: usize = 0x4000_8000;

// CMSDK APB UART registers and bits.
const UART_DATA: usize = 0x00;
const UART_STATE: usize = 0x04;
const UART_CTRL: usize = 0x08;
const UART_BAUDDIV: usize = 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
/// The CMSDK UART refuses a divider below 16.
const MIN_BAUDDIV: u32 = 16;

// CMSDK APB timer registers.
const TIMER_CTRL: usize = 0x00;
const TIMER_VALUE: usize = 0x04;
const TIMER_RELOAD: usize = 0x08;
#[cfg(feature = "profile")]
const TIMER_INTCLEAR: usize = 0x0C;
const TIMER_ENABLE: u32 = 1 << 0;
#[cfg(feature = "profile")]
const TIMER_IRQ_ENABLE: u32 = 1 << 3;

// CMSDK APB watchdog registers.
const WDOG_LOAD: usize = 0x000;
const WDOG_CTRL: usize = 0x008;
const WDOG_INTCLR: usize = 0x00C;
const WDOG_LOCK: usize = 0xC00;
const WDOG_UNLOCK_KEY: u32 = 0x1ACC_E551;
const WDOG_INTEN_RESEN: u32 = 0b11;

fn read(base: usize, offset: usize) -> u32 {
    // SAFETY: `base + offset` is one of the memory-mapped registers listed above, always
    // mapped on this board; a volatile 32-bit read has no side effect beyond the device's.
    unsafe { core::ptr::read_volatile((base + offset) as *const u32) }
}

fn write(base: usize, offset: usize, value: u32) {
    // SAFETY: as in `read`; the device registers accept any 32-bit write.
    unsafe { core::ptr::write_volatile((base + offset) as *mut u32, value) }
}

/// One CMSDK APB UART (8N1; its receive and transmit holding registers are one byte each).
#[derive(Debug)]
struct Uart {
    base: usize,
}

impl Uart {
    fn new(base: usize, baud: u32) -> Self {
        let u = Self { base };
        u.set_baud(baud);
        write(base, UART_CTRL, CTRL_TX_EN | CTRL_RX_EN);
        u
    }

    fn set_baud(&self, baud: u32) {
        let div = SYSCLK_HZ.checked_div(baud).unwrap_or(u32::MAX);
        write(self.base, UART_BAUDDIV, div.max(MIN_BAUDDIV));
    }

    fn rx_ready(&self) -> bool {
        read(self.base, UART_STATE) & STATE_RX_FULL != 0
    }

    fn try_read(&self) -> Option<u8> {
        self.rx_ready()
            .then(|| (read(self.base, UART_DATA) & 0xFF) as u8)
    }

    fn write_all(&self, bytes: &[u8]) {
        for &b in bytes {
            while read(self.base, UART_STATE) & STATE_TX_FULL != 0 {}
            write(self.base, UART_DATA, u32::from(b));
        }
    }
}

/// Telemetry out of UART0.
#[derive(Debug)]
pub struct TelemetryUart(Uart);

impl TelemetrySink for TelemetryUart {
    fn send(&mut self, packet: &[u8]) -> bool {
        self.0.write_all(packet);
        true
    }
}

/// Largest telecommand packet the link takes (the catalog's largest, headers included).
pub const MAX_TC_LEN: usize = telemetry::tc::MAX_TC_PACKET_LEN;
const CCSDS_HEADER_LEN: usize = 6;

/// Telecommands from UART0 RX: CCSDS Space Packets, each delimited by its primary header's
/// length field (the app checks everything else). A header claiming more than
/// [`MAX_TC_LEN`] is refused and its first byte dropped to find the next one.
#[derive(Debug)]
pub struct CommandUart {
    uart: Uart,
    buf: [u8; MAX_TC_LEN],
    len: usize,
    refused: u32,
}

impl CommandUart {
    /// Length of the packet at the front of the buffer, once its header is in.
    fn packet_len(&self) -> Option<usize> {
        let h = self.buf.get(..CCSDS_HEADER_LEN)?;
        (self.len >= CCSDS_HEADER_LEN)
            .then(|| CCSDS_HEADER_LEN + usize::from(u16::from_be_bytes([h[4], h[5]])) + 1)
    }

    fn drop_front(&mut self, n: usize) {
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
    }
}

impl TelecommandSource for CommandUart {
    fn poll(&mut self, out: &mut [u8]) -> Option<usize> {
        while self.len < MAX_TC_LEN {
            let Some(b) = self.uart.try_read() else {
                break;
            };
            self.buf[self.len] = b;
            self.len += 1;
            if self.packet_len().is_some_and(|n| self.len >= n) {
                break;
            }
        }
        let n = self.packet_len()?;
        if n > MAX_TC_LEN || n > out.len() {
            self.refused = self.refused.saturating_add(1);
            self.drop_front(1);
            return None;
        }
        if self.len < n {
            return None;
        }
        out[..n].copy_from_slice(&self.buf[..n]);
        self.drop_front(n);
        Some(n)
    }

    fn rejected_count(&self) -> u32 {
        self.refused
    }
}

/// A sensor link on UART1-3. The app polls it every base tick; this UART holds one byte,
/// so a flight board puts a DMA or interrupt-fed FIFO behind it (docs/port.md).
#[derive(Debug)]
pub struct SensorUart(Uart);

impl embedded_io::ErrorType for SensorUart {
    type Error = Infallible;
}

impl embedded_io::Read for SensorUart {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        let mut n = 0;
        for slot in buf.iter_mut() {
            let Some(b) = self.0.try_read() else {
                break;
            };
            *slot = b;
            n += 1;
        }
        Ok(n)
    }
}

impl embedded_io::ReadReady for SensorUart {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(self.0.rx_ready())
    }
}

impl embedded_io::Write for SensorUart {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        self.0.write_all(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

impl fsw_core::SensorPort for SensorUart {
    fn set_baud(&mut self, baud: u32) {
        self.0.set_baud(baud);
    }
}

/// UART4: boot messages, the panic report and the PIL figures.
#[derive(Debug)]
pub struct Console(Uart);

impl fmt::Write for Console {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.0.write_all(s.as_bytes());
        Ok(())
    }
}

/// Time from TIMER0, a 32-bit down-counter at [`SYSCLK_HZ`] (40 ns a count), extended to
/// 64 bits on every reading: it must be read at least once per wrap (171.8 s), which the
/// app's every-tick reading guarantees.
#[derive(Debug)]
pub struct Clock {
    last: Cell<u32>,
    total: Cell<u64>,
}

impl Clock {
    /// Counts of [`SYSCLK_HZ`] since [`Board::take`].
    pub fn ticks(&self) -> u64 {
        let now = read(TIMER0, TIMER_VALUE);
        let elapsed = self.last.get().wrapping_sub(now);
        self.last.set(now);
        let total = self.total.get().wrapping_add(u64::from(elapsed));
        self.total.set(total);
        total
    }
}

impl MonotonicClock for Clock {
    fn now_us(&self) -> u64 {
        self.ticks() / u64::from(SYSCLK_HZ / 1_000_000)
    }
}

/// The CMSDK watchdog: an NMI after 1 s without a kick, a reset after 2 s.
#[derive(Debug)]
pub struct BoardWatchdog(());

impl Watchdog for BoardWatchdog {
    fn kick(&mut self) {
        // The lock guards every register, this one too; clearing the interrupt reloads
        // the counter.
        write(WATCHDOG, WDOG_LOCK, WDOG_UNLOCK_KEY);
        write(WATCHDOG, WDOG_INTCLR, 1);
        write(WATCHDOG, WDOG_LOCK, 0);
    }
}

static TICK_DUE: AtomicBool = AtomicBool::new(false);

#[exception]
fn SysTick() {
    TICK_DUE.store(true, Ordering::Release);
}

#[exception]
unsafe fn NonMaskableInt() {
    // The watchdog's first timeout: say so; its second resets the board. (Nothing here
    // relies on the interrupted code's state, so it is sound in any context.)
    use fmt::Write as _;
    let _ = writeln!(console(), "watchdog: no kick for 1 s, reset follows");
}

/// A base rate SysTick cannot produce at [`SYSCLK_HZ`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BaseRateError {
    /// The rate asked for, Hz.
    pub rate_hz: u16,
}

impl fmt::Display for BaseRateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "base rate {} Hz: SysTick's 24-bit reload at {} MHz allows {} Hz and above",
            self.rate_hz,
            SYSCLK_HZ / 1_000_000,
            SYSCLK_HZ.div_ceil(0x0100_0000),
        )
    }
}

/// The base tick: SysTick at the base rate; [`BaseTick::wait`] sleeps until it fires.
pub struct BaseTick {
    syst: cortex_m::peripheral::SYST,
}

impl BaseTick {
    /// Starts the tick at `rate_hz`, if SysTick's 24-bit reload can count its period.
    pub fn start(&mut self, rate_hz: u16) -> Result<(), BaseRateError> {
        let reload = match SYSCLK_HZ.checked_div(u32::from(rate_hz)) {
            Some(period) if (2..=0x0100_0000).contains(&period) => period - 1,
            _ => return Err(BaseRateError { rate_hz }),
        };
        self.syst.set_clock_source(SystClkSource::Core);
        self.syst.set_reload(reload);
        self.syst.clear_current();
        self.syst.enable_interrupt();
        self.syst.enable_counter();
        Ok(())
    }

    /// Sleeps until the next tick (returns at once if one came while the app ran: an
    /// overrun does not stack ticks).
    pub fn wait(&mut self) {
        loop {
            // Checking and sleeping with interrupts masked: a tick between the two still
            // wakes the WFI, and its handler runs when they are unmasked.
            let due = cortex_m::interrupt::free(|_| {
                let due = TICK_DUE.swap(false, Ordering::AcqRel);
                if !due {
                    cortex_m::asm::wfi();
                }
                due
            });
            if due {
                return;
            }
        }
    }
}

/// Everything the image uses of the board.
pub struct Board {
    /// Telemetry out (UART0 TX).
    pub telemetry: TelemetryUart,
    /// Telecommands in (UART0 RX).
    pub commands: CommandUart,
    /// The sensor links (UART1-3), at the driver's probing baud until it sets one.
    pub sensors: [SensorUart; SENSOR_PORTS],
    /// Console (UART4).
    pub console: Console,
    /// The monotonic clock (TIMER0).
    pub clock: Clock,
    /// The watchdog, running from [`Board::take`] on.
    pub watchdog: BoardWatchdog,
    /// The base tick, started by the caller once it knows the rate.
    pub base_tick: BaseTick,
}

/// Telemetry and console baud (the link's; QEMU ignores it).
const LINK_BAUD: u32 = 115_200;
/// The Northstar's power-on baud, before the driver's handshake (section IV.C).
const SENSOR_BOOT_BAUD: u32 = 1_200;

/// (Re)starts a CMSDK timer counting down from `reload` with control bits `ctrl`.
fn start_timer(base: usize, reload: u32, ctrl: u32) {
    write(base, TIMER_CTRL, 0);
    write(base, TIMER_RELOAD, reload);
    write(base, TIMER_VALUE, reload);
    write(base, TIMER_CTRL, ctrl);
}

/// TIMER1's interrupt line (QEMU hw/arm/mps2.c).
#[cfg(feature = "profile")]
#[derive(Clone, Copy)]
struct Timer1Irq;

// SAFETY: 9 is TIMER1's interrupt number on mps2-an386.
#[cfg(feature = "profile")]
unsafe impl cortex_m::interrupt::InterruptNumber for Timer1Irq {
    fn number(self) -> u16 {
        9
    }
}

/// TIMER1 interrupting every `counts` timer counts (the profiler's sampler); its
/// interrupt reaches `DefaultHandler`.
#[cfg(feature = "profile")]
pub fn start_sample_timer(counts: u32) {
    start_timer(TIMER1, counts.max(2) - 1, TIMER_ENABLE | TIMER_IRQ_ENABLE);
    // SAFETY: unmasking TIMER1's line only lets its interrupt run DefaultHandler, which
    // the profiler defines and which shares no state with interrupted code but atomics.
    unsafe { cortex_m::peripheral::NVIC::unmask(Timer1Irq) };
}

/// Acknowledges TIMER1's interrupt.
#[cfg(feature = "profile")]
pub fn ack_sample_timer() {
    write(TIMER1, TIMER_INTCLEAR, 1);
}

impl Board {
    /// The board, once; `None` on a second call.
    pub fn take() -> Option<Self> {
        let cp = cortex_m::Peripherals::take()?;
        start_timer(TIMER0, u32::MAX, TIMER_ENABLE);
        write(WATCHDOG, WDOG_LOCK, WDOG_UNLOCK_KEY);
        write(WATCHDOG, WDOG_LOAD, SYSCLK_HZ);
        write(WATCHDOG, WDOG_CTRL, WDOG_INTEN_RESEN);
        write(WATCHDOG, WDOG_LOCK, 0);
        Some(Self {
            telemetry: TelemetryUart(Uart::new(UART0, LINK_BAUD)),
            commands: CommandUart {
                uart: Uart { base: UART0 },
                buf: [0; MAX_TC_LEN],
                len: 0,
                refused: 0,
            },
            sensors: [UART1, UART2, UART3].map(|b| SensorUart(Uart::new(b, SENSOR_BOOT_BAUD))),
            console: Console(Uart::new(UART4, LINK_BAUD)),
            clock: Clock {
                last: Cell::new(u32::MAX),
                total: Cell::new(0),
            },
            watchdog: BoardWatchdog(()),
            base_tick: BaseTick { syst: cp.SYST },
        })
    }
}

/// The console without the board (the panic and NMI handlers, which cannot borrow it).
pub fn console() -> Console {
    Console(Uart { base: UART4 })
}

/// Whether the FPU is on (CPACR grants CP10 and CP11 full access; cortex-m-rt's reset
/// handler enables it on eabihf targets).
pub fn fpu_enabled() -> bool {
    const CPACR: usize = 0xE000_ED88;
    read(CPACR, 0) & (0xF << 20) == 0xF << 20
}

/// Ends the run: on QEMU through semihosting (`-semihosting-config enable=on`), with the
/// exit status; a flight board would reset instead.
pub fn exit(success: bool) -> ! {
    use cortex_m_semihosting::debug;
    debug::exit(if success {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    // No panic is expected (the flight crates never panic on input); if one comes, say
    // where on the console and stop. The location only: formatting the message would
    // link core's float formatting, 23 KB of flash.
    cortex_m::interrupt::disable();
    use fmt::Write as _;
    match info.location() {
        Some(l) => {
            let _ = writeln!(console(), "PANIC at {}:{}", l.file(), l.line());
        }
        None => {
            let _ = writeln!(console(), "PANIC");
        }
    }
    exit(false)
}
