//! The plain-text tables: t_rel / r_rel in the layout of the paper's Table 1, and RPE / ATE.

use std::fmt::Write;

use crate::Evaluation;

fn cell(v: Option<f64>, width: usize, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:>width$.decimals$}"),
        _ => format!("{:>width$}", "-"),
    }
}

fn centred(text: &str, width: usize) -> String {
    format!("{text:^width$}")
}

/// Both tables, as printed by `lodo eval` and written to `table.txt`.
pub fn format_tables(eval: &Evaluation) -> String {
    let mut out = format_drift_table(eval);
    out.push('\n');
    out.push_str(&format_rpe_table(eval));
    out
}

/// Table 1 layout: one row per sequence, t_rel [%] and r_rel [deg/100 m] per method, then the mean of the rows
/// (as the paper's "average" row) and the devkit's pooled figure over all segments.
pub fn format_drift_table(eval: &Evaluation) -> String {
    const T: usize = 8;
    const R: usize = 15;
    let method_w = eval.methods.iter().map(|m| m.chars().count()).max().unwrap_or(0).max(T + 1 + R);
    let seq_w = eval.sequences.iter().map(|s| s.input.name.chars().count()).max().unwrap_or(0).max(6);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "KITTI odometry drift (devkit: 100-800 m segments every 10 frames; t_rel in %, r_rel in deg/100 m)"
    );
    let mut head1 = format!("{:<seq_w$}", "seq");
    let mut head2 = format!("{:<seq_w$}", "");
    for m in &eval.methods {
        let _ = write!(head1, " | {}", centred(m, method_w));
        let _ = write!(
            head2,
            " | {}",
            centred(&format!("{:>T$} {:>R$}", "t_rel[%]", "r_rel[deg/100m]"), method_w)
        );
    }
    let rule = "-".repeat(head1.chars().count().max(head2.chars().count()));
    let _ = writeln!(out, "{head1}\n{head2}\n{rule}");
    let mut missing = false;
    for s in &eval.sequences {
        let mut line = format!("{:<seq_w$}", s.input.name);
        for m in &s.metrics {
            missing |= m.drift.t_rel_pct.is_none();
            let c = format!("{} {}", cell(m.drift.t_rel_pct, T, 2), cell(m.drift.r_rel_deg_per_100m, R, 2));
            let _ = write!(line, " | {c:>method_w$}");
        }
        let _ = writeln!(out, "{line}");
    }
    let _ = writeln!(out, "{rule}");
    let mut mean = format!("{:<seq_w$}", "mean");
    let mut pooled = format!("{:<seq_w$}", "pooled");
    for p in &eval.pooled {
        let c = format!(
            "{} {}",
            cell(p.mean_of_sequences.t_rel_pct, T, 2),
            cell(p.mean_of_sequences.r_rel_deg_per_100m, R, 2)
        );
        let _ = write!(mean, " | {c:>method_w$}");
        let c = format!("{} {}", cell(p.drift.t_rel_pct, T, 2), cell(p.drift.r_rel_deg_per_100m, R, 2));
        let _ = write!(pooled, " | {c:>method_w$}");
    }
    let _ = writeln!(out, "{mean}\n{pooled}");
    let _ = writeln!(
        out,
        "mean: mean of the sequence rows (the paper's average row); pooled: mean over all segments of all sequences \
         (the devkit's figure)."
    );
    if missing {
        let _ = writeln!(out, "-: no segment of 100 m or more in that sequence (see the RPE / ATE table).");
    }
    out
}

/// Frame-to-frame RPE (translation in cm, rotation in degrees) and ATE after rigid alignment (metres).
pub fn format_rpe_table(eval: &Evaluation) -> String {
    const W: usize = 7;
    let fields = ["t_mean", "t_med", "t_rmse", "r_mean", "ATE"];
    let inner = fields.len() * (W + 1) - 1;
    let method_w = eval.methods.iter().map(|m| m.chars().count()).max().unwrap_or(0).max(inner);
    let seq_w = eval.sequences.iter().map(|s| s.input.name.chars().count()).max().unwrap_or(0).max(6);
    let mut out = String::new();
    let _ =
        writeln!(out, "Frame-to-frame RPE (t_* in cm, r_mean in deg) and ATE RMSE after SE(3) alignment (m)");
    let mut head1 = format!("{:<seq_w$}", "seq");
    let mut head2 = format!("{:<seq_w$}", "");
    for m in &eval.methods {
        let _ = write!(head1, " | {}", centred(m, method_w));
        let h: Vec<String> = fields.iter().map(|f| format!("{f:>W$}")).collect();
        let _ = write!(head2, " | {:>method_w$}", h.join(" "));
    }
    let rule = "-".repeat(head1.chars().count().max(head2.chars().count()));
    let _ = writeln!(out, "{head1}\n{head2}\n{rule}");
    let row = |rpe: Option<lodo_metrics::Rpe>, ate: Option<f64>| -> String {
        [
            rpe.map(|r| r.t_mean_cm),
            rpe.map(|r| r.t_median_cm),
            rpe.map(|r| r.t_rmse_cm),
            rpe.map(|r| r.r_mean_deg),
        ]
        .iter()
        .map(|v| cell(*v, W, if v.is_some_and(|x| x.abs() < 1.0) { 3 } else { 2 }))
        .chain(std::iter::once(cell(ate, W, 3)))
        .collect::<Vec<_>>()
        .join(" ")
    };
    for s in &eval.sequences {
        let mut line = format!("{:<seq_w$}", s.input.name);
        for m in &s.metrics {
            let _ = write!(line, " | {:>method_w$}", row(m.rpe, Some(m.ate.rmse_m)));
        }
        let _ = writeln!(out, "{line}");
    }
    let _ = writeln!(out, "{rule}");
    let mut pooled = format!("{:<seq_w$}", "pooled");
    for p in &eval.pooled {
        let _ = write!(pooled, " | {:>method_w$}", row(p.rpe, p.ate.map(|a| a.rmse_m)));
    }
    let _ = writeln!(out, "{pooled}");
    out
}
