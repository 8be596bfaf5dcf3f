//! Prints the near-field error table of docs/model.md: the worst direction error of the
//! simplified inverse (eqs 5.27-5.40) on the detailed forward model (eqs 5.10-5.18) versus
//! range in units of D = 0.3 in (section III.C), for bands of angle off the boresight.
//!
//! `cargo run --release -p northstar-model --example near_field_table`

use nalgebra::{Matrix2, Vector3};
use northstar_model::SensitivityLevel;
use northstar_model::{forward_in, inverse, CalibrationTable, InverseOptions, LedEmitter};

fn main() {
    let bands = [10.0, 30.0, 45.0, 55.0];
    println!("| level | range (D) | range (in) | theta <= 10 | <= 30 | <= 45 | <= 55 deg |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for level in SensitivityLevel::ALL {
        let t = CalibrationTable::appendix_b(level);
        for range_d in [5.0, 10.0, 30.0, 100.0, 1000.0, 1.0e4, 3.0e4, 1.0e5] {
            let mut cells = Vec::new();
            for &band in &bands {
                let mut worst: f64 = 0.0;
                let mut failures = 0;
                let mut theta = 0.0;
                while theta <= band + 1e-9 {
                    for az in (0..360).step_by(15) {
                        let (th, a) = (f64::to_radians(theta), f64::to_radians(f64::from(az)));
                        let u = Vector3::new(th.sin() * a.cos(), th.sin() * a.sin(), th.cos());
                        let b = t.head_position_in() + u * (range_d * 0.3);
                        let led = LedEmitter {
                            power: 1.0,
                            axis_n: -u,
                        };
                        let Ok(raw) = forward_in(&t, &b, &led) else {
                            failures += 1;
                            continue;
                        };
                        match inverse(
                            &t,
                            [raw.x, raw.y],
                            &(Matrix2::identity() * 100.0),
                            &InverseOptions::default(),
                        ) {
                            Ok(los) => {
                                let e = los.unit_n.cross(&u).norm().atan2(los.unit_n.dot(&u));
                                worst = worst.max(e.to_degrees());
                            }
                            Err(_) => failures += 1,
                        }
                    }
                    theta += 2.5;
                }
                cells.push(if failures > 0 {
                    format!("{worst:.3} ({failures} out of range)")
                } else {
                    format!("{worst:.4}")
                });
            }
            println!(
                "| {} | {range_d:.0} | {:.1} | {} |",
                level.number(),
                range_d * 0.3,
                cells.join(" | ")
            );
        }
    }
}
