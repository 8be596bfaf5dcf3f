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

/// Writes every plot there is data for into `out`; returns the files written.
pub fn write_all(msgs: &[TmMessage], out: &Path) -> Result<Vec<PathBuf>, String> {
    let t = |us: u64| us as f64 * 1e-6;
    let mut pos = Vec::new();
    let mut vel = Vec::new();
    let mut sigma: Series = ["pos x", "pos y", "pos z"]
        .iter()
        .map(|n| (n.to_string(), Vec::new()))
        .collect();
    let mut att: Series = ["q0", "q1", "q2", "q3"]
        .iter()
        .map(|n| (n.to_string(), Vec::new()))
        .collect();
    let mut glsdc: Series = vec![
        ("max residual".into(), Vec::new()),
        ("cost".into(), Vec::new()),
    ];
    let mut bias: BTreeMap<u8, (Points, Points)> = BTreeMap::new();
    let mut restarts: BTreeMap<u8, Points> = BTreeMap::new();
    let mut cycle: Series = vec![
        ("cycle time".into(), Vec::new()),
        ("max cycle time".into(), Vec::new()),
    ];
    for m in msgs {
        match m {
            TmMessage::NavSolution(n) => {
                let s = t(n.time_us);
                pos.push((s, n.position_m));
                vel.push((s, n.velocity_mps));
                for (series, var) in sigma.iter_mut().zip(n.cov_diag) {
                    series.1.push((s, f64::from(var).max(0.0).sqrt()));
                }
                for (series, q) in att.iter_mut().zip(n.attitude_q) {
                    series.1.push((s, f64::from(q)));
                }
            }
            TmMessage::GlsdcStatus(g) => {
                glsdc[0].1.push((t(g.time_us), f64::from(g.max_residual)));
                glsdc[1].1.push((t(g.time_us), f64::from(g.cost)));
            }
            TmMessage::SensorHealth(h) => {
                let e = bias.entry(h.sensor).or_default();
                e.0.push((t(h.time_us), f64::from(h.bias_x_raw)));
                e.1.push((t(h.time_us), f64::from(h.bias_y_raw)));
                restarts
                    .entry(h.sensor)
                    .or_default()
                    .push((t(h.time_us), f64::from(h.restart_count)));
            }
            TmMessage::Housekeeping(k) => {
                cycle[0].1.push((t(k.time_us), f64::from(k.cycle_time_us)));
                cycle[1]
                    .1
                    .push((t(k.time_us), f64::from(k.max_cycle_time_us)));
            }
            _ => {}
        }
    }
    let mut w = Vec::new();
    chart(
        out,
        "nav_position.png",
        "Relative position",
        "position [m]",
        xyz("position", &pos),
        &mut w,
    )?;
    chart(
        out,
        "nav_velocity.png",
        "Relative velocity",
        "velocity [m/s]",
        xyz("velocity", &vel),
        &mut w,
    )?;
    chart(
        out,
        "nav_sigma.png",
        "Position one-sigma",
        "sigma [m]",
        sigma,
        &mut w,
    )?;
    chart(
        out,
        "nav_attitude.png",
        "Target attitude quaternion",
        "component",
        att,
        &mut w,
    )?;
    chart(
        out,
        "glsdc.png",
        "GLSDC residual and cost",
        "value",
        glsdc,
        &mut w,
    )?;
    let b: Series = bias
        .into_iter()
        .flat_map(|(s, (x, y))| [(format!("sensor {s} x"), x), (format!("sensor {s} y"), y)])
        .collect();
    chart(
        out,
        "health_bias.png",
        "Power-cycle bias estimate (section V.A.2)",
        "bias [raw]",
        b,
        &mut w,
    )?;
    let r: Series = restarts
        .into_iter()
        .map(|(s, p)| (format!("sensor {s}"), p))
        .collect();
    chart(
        out,
        "health_restarts.png",
        "Sensor restarts",
        "count",
        r,
        &mut w,
    )?;
    chart(
        out,
        "housekeeping_cycle.png",
        "Cycle time",
        "time [us]",
        cycle,
        &mut w,
    )?;
    Ok(w)
}
