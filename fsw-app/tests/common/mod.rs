//! Bench harness of the end-to-end tests: pseudo-terminals, emulated Northstar sensors
//! bridged onto them in real time, the `fsw-app run` process, and a UDP telemetry receiver
//! decoding with the ground library.
#![allow(dead_code)] // each test file uses part of the harness

use nalgebra::Vector3;
use nav_types::SensitivityLevel;
use nix::sys::termios::{self, BaudRate, SetArg};
use northstar_emulator::{BeaconInView, Emulator, EmulatorConfig, Fault, SensorSettings};
use northstar_model::LedEmitter;
use std::fs::File;
use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::UdpSocket;
use std::os::fd::{AsFd, OwnedFd};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use telemetry::TmMessage;

/// One pseudo-terminal: the test holds the master and keeps the slave open (so the master
/// never sees a hang-up while the app opens and reopens it).
pub struct Pty {
    /// Master side, non-blocking.
    pub master: File,
    /// The slave's device path, handed to the app.
    pub path: String,
    _slave: OwnedFd,
}

/// Opens a pty pair with the slave in raw mode (no echo, no line discipline) from the
/// start, as the app will set it: bytes sent before the app opens it must not be echoed.
pub fn open_pty() -> Pty {
    let pty = nix::pty::openpty(None, None).expect("openpty");
    let mut t = termios::tcgetattr(pty.slave.as_fd()).expect("tcgetattr");
    termios::cfmakeraw(&mut t);
    termios::tcsetattr(pty.slave.as_fd(), SetArg::TCSANOW, &t).expect("tcsetattr");
    let path = nix::unistd::ttyname(pty.slave.as_fd())
        .expect("ttyname")
        .to_string_lossy()
        .into_owned();
    let flags = nix::fcntl::fcntl(pty.master.as_fd(), nix::fcntl::FcntlArg::F_GETFL).unwrap();
    let flags = nix::fcntl::OFlag::from_bits_truncate(flags) | nix::fcntl::OFlag::O_NONBLOCK;
    nix::fcntl::fcntl(pty.master.as_fd(), nix::fcntl::FcntlArg::F_SETFL(flags)).unwrap();
    Pty {
        master: File::from(pty.master),
        path,
        _slave: pty.slave,
    }
}

/// The baud of a termios speed (Table XI rates).
pub fn speed_baud(speed: BaudRate) -> Option<u32> {
    use BaudRate::*;
    Some(match speed {
        B1200 => 1200,
        B2400 => 2400,
        B4800 => 4800,
        B9600 => 9600,
        B19200 => 19200,
        B38400 => 38400,
        B57600 => 57600,
        B115200 => 115_200,
        _ => return None,
    })
}

/// The beacons each sensor of `cfg` sees with the target at `target_m` (chaser frame,
/// target attitude identity): eq 6.2, beacon in the chaser frame = target position + R_i,
/// in the sensor N frame minus X_d (A_d is applied, identity in the case study). LED power
/// gives about `intensity_raw` on axis (the case study's servo to 5000, section VI.B).
pub fn beacon_views(
    cfg: &fsw_core::AppConfig,
    target_m: Vector3<f64>,
    intensity_raw: f64,
) -> Vec<Vec<BeaconInView>> {
    cfg.sensors
        .iter()
        .map(|s| {
            let a_d = s.attitude().to_dcm();
            cfg.beacons
                .iter()
                .map(|b| {
                    let p_chaser = target_m + Vector3::from(b.position_m);
                    let p_n = a_d * (p_chaser - Vector3::from(s.position_m));
                    let axis_n = cfg
                        .nav
                        .led_axis_target
                        .map_or(-p_n.normalize(), |a| a_d * Vector3::from(a));
                    let power = sil::truth::power_for_intensity(
                        intensity_raw,
                        p_n.norm(),
                        SensitivityLevel::L1,
                    );
                    BeaconInView {
                        frequency: b.frequency,
                        position_n_m: p_n,
                        led: LedEmitter { power, axis_n },
                    }
                })
                .collect()
        })
        .collect()
}

/// Ground truth the bridge publishes for each emulator.
#[derive(Clone, Debug)]
pub struct EmuTruth {
    /// Its settings (what the app configured).
    pub settings: SensorSettings,
    /// Reports it sent.
    pub reports_sent: u64,
    /// Powered and running.
    pub on: bool,
}

/// Emulators stepped in real time on their own thread, bridged byte for byte onto the pty
/// masters. The bridge follows the baud the app sets on each slave (read back through the
/// master's termios) so a rate mismatch garbles bytes as on a real UART.
pub struct EmuBridge {
    stop: Arc<AtomicBool>,
    faults: mpsc::Sender<(usize, Fault)>,
    truth: Arc<Mutex<Vec<EmuTruth>>>,
    handle: Option<JoinHandle<()>>,
}

impl EmuBridge {
    /// Starts one emulator per pty, with `views[k]` static beacons for emulator `k`.
    pub fn start(ptys: Vec<File>, views: Vec<Vec<BeaconInView>>, seed: u64) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel::<(usize, Fault)>();
        let mut emus: Vec<Emulator> = (0..ptys.len())
            .map(|k| Emulator::new(EmulatorConfig::appendix_b(seed + k as u64)).unwrap())
            .collect();
        let truth = Arc::new(Mutex::new(
            emus.iter()
                .map(|e| EmuTruth {
                    settings: e.settings().clone(),
                    reports_sent: 0,
                    on: false,
                })
                .collect::<Vec<_>>(),
        ));
        let handle = {
            let stop = stop.clone();
            let truth = truth.clone();
            std::thread::spawn(move || {
                use embedded_io::Write as _;
                let mut masters = ptys;
                let mut hosts: Vec<_> = emus.iter().map(|e| e.host_port()).collect();
                let mut pending: Vec<Vec<u8>> = vec![Vec::new(); masters.len()];
                let mut buf = [0u8; 4096];
                let start = Instant::now();
                while !stop.load(Ordering::SeqCst) {
                    let now_us = start.elapsed().as_micros() as u64;
                    while let Ok((k, f)) = rx.try_recv() {
                        if let Some(e) = emus.get_mut(k) {
                            e.inject(f, now_us);
                        }
                    }
                    for k in 0..masters.len() {
                        let (master, host) = (&mut masters[k], &mut hosts[k]);
                        if let Ok(t) = termios::tcgetattr(master.as_fd()) {
                            if let Some(b) = speed_baud(termios::cfgetospeed(&t)) {
                                if host.baud() != b {
                                    host.set_baud(b);
                                }
                            }
                        }
                        loop {
                            match master.read(&mut buf) {
                                Ok(n) if n > 0 => {
                                    let _ = host.write_all(&buf[..n]);
                                }
                                _ => break,
                            }
                        }
                        emus[k].step(now_us, &views[k]);
                        pending[k].extend(host.drain());
                        while !pending[k].is_empty() {
                            match master.write(&pending[k]) {
                                Ok(n) if n > 0 => {
                                    pending[k].drain(..n);
                                }
                                _ => break,
                            }
                        }
                    }
                    if let Ok(mut t) = truth.lock() {
                        for (t, e) in t.iter_mut().zip(&emus) {
                            t.settings = e.settings().clone();
                            t.reports_sent = e.stats().reports_sent;
                            t.on = e.is_on();
                        }
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
            })
        };
        Self {
            stop,
            faults: tx,
            truth,
            handle: Some(handle),
        }
    }

    /// Injects a fault into emulator `k` now.
    pub fn inject(&self, k: usize, fault: Fault) {
        self.faults.send((k, fault)).expect("bridge running");
    }

    /// Ground truth of emulator `k`.
    pub fn truth(&self, k: usize) -> EmuTruth {
        self.truth.lock().unwrap()[k].clone()
    }
}

impl Drop for EmuBridge {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The `fsw-app run` process with its stderr collected line by line.
pub struct AppProcess {
    child: Option<Child>,
    stderr: Arc<Mutex<Vec<String>>>,
    reader: Option<JoinHandle<()>>,
}

impl AppProcess {
    /// Starts `fsw-app run ARGS`.
    pub fn spawn(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_fsw-app"))
            .arg("run")
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn fsw-app");
        let stderr = Arc::new(Mutex::new(Vec::new()));
        let pipe = child.stderr.take().unwrap();
        let reader = {
            let stderr = stderr.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                    stderr.lock().unwrap().push(line);
                }
            })
        };
        Self {
            child: Some(child),
            stderr,
            reader: Some(reader),
        }
    }

    /// Lines written to stderr so far.
    pub fn stderr(&self) -> Vec<String> {
        self.stderr.lock().unwrap().clone()
    }

    /// Waits for a stderr line containing `needle`.
    pub fn wait_stderr(&self, needle: &str, timeout: Duration) -> Option<String> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Some(l) = self.stderr().into_iter().find(|l| l.contains(needle)) {
                return Some(l);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }

    /// Sends SIGINT (as Ctrl-C on the bench would).
    pub fn interrupt(&self) {
        let pid = self.child.as_ref().unwrap().id();
        let ok = Command::new("kill")
            .args(["-INT", &pid.to_string()])
            .status()
            .expect("kill")
            .success();
        assert!(ok, "kill -INT {pid}");
    }

    /// Waits for the process to exit; kills it after `timeout`.
    pub fn wait(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let child = self.child.as_mut()?;
        let end = Instant::now() + timeout;
        let status = loop {
            if let Ok(Some(s)) = child.try_wait() {
                break Some(s);
            }
            if Instant::now() >= end {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        self.child = None;
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        status
    }
}

impl Drop for AppProcess {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// One verified telemetry packet.
#[derive(Clone, Copy, Debug)]
pub struct Tm {
    /// When the test received it.
    pub at: Instant,
    /// The message.
    pub message: TmMessage,
}

/// The ground side: a UDP socket on loopback decoded with `ground::decode`.
pub struct Ground {
    socket: UdpSocket,
    decoder: ground::decode::Decoder,
    /// Everything received so far, in order.
    pub packets: Vec<Tm>,
}

impl Ground {
    /// Binds 127.0.0.1 on a free port.
    pub fn bind(framing: telemetry::Framing) -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(20)))
            .unwrap();
        Self {
            socket,
            decoder: ground::decode::Decoder::new(framing, None),
            packets: Vec::new(),
        }
    }

    /// The `--telemetry` argument for this receiver.
    pub fn url(&self) -> String {
        format!("udp://{}", self.socket.local_addr().unwrap())
    }

    /// Receives what has arrived (waiting at most one read timeout).
    pub fn poll(&mut self) {
        let mut buf = [0u8; 2048];
        loop {
            match self.socket.recv(&mut buf) {
                Ok(n) => {
                    let at = Instant::now();
                    let packets = &mut self.packets;
                    self.decoder.push(&buf[..n], &mut |d| {
                        if let ground::decode::Item::Tm {
                            message: Some(message),
                            ..
                        } = d.item
                        {
                            packets.push(Tm { at, message });
                        }
                    });
                    self.socket.set_nonblocking(true).unwrap();
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::TimedOut => {
                    break
                }
                Err(e) => panic!("telemetry socket: {e}"),
            }
        }
        self.socket.set_nonblocking(false).unwrap();
    }

    /// Polls until `pred` holds over the packets received, or `timeout` passes.
    pub fn wait_until(&mut self, timeout: Duration, mut pred: impl FnMut(&[Tm]) -> bool) -> bool {
        let end = Instant::now() + timeout;
        loop {
            self.poll();
            if pred(&self.packets) {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
        }
    }

    /// Decoder statistics (bad CRC, gaps).
    pub fn summary(&self) -> &ground::decode::Summary {
        &self.decoder.summary
    }
}

/// Also drain a pty master nobody else reads (a sensor port with nothing behind it).
pub fn drain(master: &mut File) {
    let mut buf = [0u8; 4096];
    while matches!(master.read(&mut buf), Ok(n) if n > 0) {}
    let _ = master.flush();
}
