//! `ground plot`: PNG time plots of the navigation solution, GLSDC status, sensor health and
//! housekeeping, drawn with the workspace's `plot` crate.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plot::LineChart;
use telemetry::TmMessage;

type Points = Vec<(f64, f64)>;
type Series = Vec<(String, Points)>;

fn chart(
    out: &Path,
    file: &str,
    title: &str,
    y: &str,
    series: Series,
    written: &mut Vec<PathBuf>,
) -> Result<(), String> {
    if series.iter().all(|(_, p)| p.is_empty()) {
        return Ok(());
    }
    let mut c = LineChart::new(title).x_label("time [s]").y_label(y);
    for (name, pts) in &series {
        let pts: Vec<(f64, f64)> = pts
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        if !pts.is_empty() {
            c = c.series(name.clone(), &pts);
        }
    }
    let path = out.join(file);
    c.write_png(&path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    written.push(path);
    Ok(())
}

fn xyz(name: &str, pts: &[(f64, [f32; 3])]) -> Series {
    ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(i, a)| {
            (
                format!("{name} {a}"),
                pts.iter().map(|(t, v)| (*t, f64::from(v[i]))).collect(),
            )
        })
        .collect()
}

/// The series of every plot, gathered in one pass over the telemetry.
struct Collected {
    pos: Vec<(f64, [f32; 3])>,
    vel: Vec<(f64, [f32; 3])>,
    sigma: Series,
    att: Series,
    glsdc: Series,
    bias: BTreeMap<u8, (Points, Points)>,
    restarts: BTreeMap<u8, Points>,
    cycle: Series,
}

/// Empty series under these names.
fn named(names: &[&str]) -> Series {
    names.iter().map(|n| (n.to_string(), Vec::new())).collect()
}

/// App time in seconds.
fn seconds(us: u64) -> f64 {
    us as f64 * 1e-6
}

impl Collected {
    fn new() -> Self {
        Self {
            pos: Vec::new(),
            vel: Vec::new(),
            sigma: named(&["pos x", "pos y", "pos z"]),
            att: named(&["q0", "q1", "q2", "q3"]),
            glsdc: named(&["max residual", "cost"]),
            bias: BTreeMap::new(),
            restarts: BTreeMap::new(),
            cycle: named(&["cycle time", "max cycle time"]),
        }
    }

    fn add(&mut self, m: &TmMessage) {
        match m {
            TmMessage::NavSolution(n) => {
                let s = seconds(n.time_us);
                self.pos.push((s, n.position_m));
                self.vel.push((s, n.velocity_mps));
                for (series, var) in self.sigma.iter_mut().zip(n.cov_diag) {
                    series.1.push((s, f64::from(var).max(0.0).sqrt()));
                }
                for (series, q) in self.att.iter_mut().zip(n.attitude_q) {
                    series.1.push((s, f64::from(q)));
                }
            }
            TmMessage::GlsdcStatus(g) => {
                let s = seconds(g.time_us);
                self.glsdc[0].1.push((s, f64::from(g.max_residual)));
                self.glsdc[1].1.push((s, f64::from(g.cost)));
            }
            TmMessage::SensorHealth(h) => {
                let s = seconds(h.time_us);
                let e = self.bias.entry(h.sensor).or_default();
                e.0.push((s, f64::from(h.bias_x_raw)));
                e.1.push((s, f64::from(h.bias_y_raw)));
                let r = self.restarts.entry(h.sensor).or_default();
                r.push((s, f64::from(h.restart_count)));
            }
            TmMessage::Housekeeping(k) => {
                let s = seconds(k.time_us);
                self.cycle[0].1.push((s, f64::from(k.cycle_time_us)));
                self.cycle[1].1.push((s, f64::from(k.max_cycle_time_us)));
            }
            _ => {}
        }
    }

    /// (file, title, y label, series) of every plot, in the order they are written.
    fn charts(self) -> Vec<(&'static str, &'static str, &'static str, Series)> {
        let bias: Series = self
            .bias
            .into_iter()
            .flat_map(|(s, (x, y))| [(format!("sensor {s} x"), x), (format!("sensor {s} y"), y)])
            .collect();
        let restarts: Series = self
            .restarts
            .into_iter()
            .map(|(s, p)| (format!("sensor {s}"), p))
            .collect();
        vec![
            (
                "nav_position.png",
                "Relative position",
                "position [m]",
                xyz("position", &self.pos),
            ),
            (
                "nav_velocity.png",
                "Relative velocity",
                "velocity [m/s]",
                xyz("velocity", &self.vel),
            ),
            (
                "nav_sigma.png",
                "Position one-sigma",
                "sigma [m]",
                self.sigma,
            ),
            (
                "nav_attitude.png",
                "Target attitude quaternion",
                "component",
                self.att,
            ),
            ("glsdc.png", "GLSDC residual and cost", "value", self.glsdc),
            (
                "health_bias.png",
                "Power-cycle bias estimate (section V.A.2)",
                "bias [raw]",
                bias,
            ),
            ("health_restarts.png", "Sensor restarts", "count", restarts),
            (
                "housekeeping_cycle.png",
                "Cycle time",
                "time [us]",
                self.cycle,
            ),
        ]
    }
}

/// Writes every plot there is data for into `out`; returns the files written.
pub fn write_all(msgs: &[TmMessage], out: &Path) -> Result<Vec<PathBuf>, String> {
    let mut c = Collected::new();
    for m in msgs {
        c.add(m);
    }
    let mut written = Vec::new();
    for (file, title, y, series) in c.charts() {
        chart(out, file, title, y, series, &mut written)?;
    }
    Ok(written)
}
