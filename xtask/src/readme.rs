//! The README's results table, written by a command so it cannot go stale.
//!
//! `cargo xtask demo` writes `report/readme-results.md` beside its report ([`write_snippet`]): the demo's table
//! (one row per method, the peer marked) with the run's date, commit and machine. `cargo xtask readme` adopts a
//! snippet: it copies it to `docs/results.md` (committed) and puts it into `README.md` between the markers
//! [`BEGIN`] and [`END`]. `cargo xtask readme --check` (run by `cargo xtask test`, so by CI) fails when the README's
//! block is not `docs/results.md` to the byte, so a hand edit of the table, or a new snippet adopted into one file
//! only, is caught without running the 28-minute demo.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::report::{MethodCost, write_atomic};

/// The line before the README's results block.
pub const BEGIN: &str =
    "<!-- results:begin (written by `cargo xtask readme` from docs/results.md; do not edit) -->";
/// The line after the README's results block.
pub const END: &str = "<!-- results:end -->";
/// The committed snippet, relative to the workspace root.
pub const COMMITTED: &str = "docs/results.md";
/// The snippet a demo run writes, relative to its report folder.
pub const SNIPPET: &str = "readme-results.md";

/// A figure of metrics.json with `digits` decimals, "–" when missing.
fn fixed(v: &serde_json::Value, digits: usize) -> String {
    v.as_f64().map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "–".into())
}

/// r_rel and other small figures: 3 decimals below 0.1, else 2 (as many digits as the figure has meaning).
fn small(v: &serde_json::Value) -> String {
    match v.as_f64() {
        Some(x) if x.abs() < 0.1 => format!("{x:.3}"),
        _ => fixed(v, 2),
    }
}

/// The row label shown for a method of the demo.
fn shown(label: &str) -> String {
    match label {
        crate::peer::KISS_ICP_LABEL => format!("{label} (KISS-ICP 1.3.0, the peer)"),
        "cv-prior" => "cv-prior (no sensor)".to_string(),
        _ => label.to_string(),
    }
}

/// Today's date in UTC, `YYYY-MM-DD` (civil date from the Unix day number).
fn utc_date() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

/// The checkout's commit, short, with `-dirty` when the work tree has changes ("unknown" without git).
fn commit() -> String {
    let root = crate::workspace_root();
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(&root)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "--short=7", "HEAD"]) {
        Some(hash) => {
            let dirty =
                git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            if dirty { format!("{hash}-dirty") } else { hash }
        }
        None => "unknown".into(),
    }
}

/// The snippet for a demo run: a provenance line, the test drive, the table (from `lodo eval`'s metrics.json and
/// the methods' costs), and how to read frames/s. `flags` are the demo's flags (empty for the full demo).
pub fn snippet(
    metrics: &Path,
    costs: &[MethodCost],
    flags: &str,
    date: &str,
    commit: &str,
) -> Result<String> {
    let (json, methods) = crate::report::read_metrics(metrics)?;
    let sequences = json["sequences"].as_array().cloned().unwrap_or_default();
    let drive = sequences
        .iter()
        .map(|s| {
            format!("sequence {}, {} m", s["name"].as_str().unwrap_or("?"), fixed(&s["path_length_m"], 0))
        })
        .collect::<Vec<_>>()
        .join("; ");
    let frames = costs.iter().map(|c| c.frames).max().unwrap_or(0);
    let mut md = String::new();
    writeln!(
        md,
        "`cargo xtask demo{flags}` on {date}, commit {commit} ({}). Test drive: simulated, {frames} frames, \
         {drive}, in a world style no training sequence uses. `lodonet`: the model the demo trains on three \
         simulated worlds; `-shipped`: the model in `crates/lodo/models/lodonet-sim` (30 worlds); the peer ran in the same run.\n",
        crate::report::machine_description()
    )?;
    writeln!(
        md,
        "| method | t_rel [%] | r_rel [deg/100 m] | per pair t mean / median [cm] | r mean [deg] | ATE [m] | frames/s |"
    )?;
    writeln!(md, "|---|---:|---:|---:|---:|---:|---:|")?;
    for m in &methods {
        let p = &json["pooled"][m];
        let fps = costs
            .iter()
            .find(|c| &c.label == m)
            .and_then(|c| c.wall_s.filter(|w| *w > 0.0).map(|w| c.frames as f64 / w))
            .map_or("–".into(), |f| format!("{f:.1}"));
        writeln!(
            md,
            "| {} | {} | {} | {} / {} | {} | {} | {fps} |",
            shown(m),
            fixed(&p["t_rel_pct"], 2),
            small(&p["r_rel_deg_per_100m"]),
            fixed(&p["rpe"]["t_mean_cm"], 2),
            fixed(&p["rpe"]["t_median_cm"], 2),
            fixed(&p["rpe"]["r_mean_deg"], 3),
            fixed(&p["ate"]["rmse_m"], 2)
        )?;
    }
    writeln!(
        md,
        "\nt_rel / r_rel: KITTI devkit drift over 100–800 m segments; per pair: frame-to-frame error against the \
         exact ground truth; ATE: RMSE after rigid alignment. frames/s: frames over the method's wall time, start-up, \
         front end and scan reading included; compare it within one run only."
    )?;
    Ok(md)
}

/// Write `report/readme-results.md` for a finished demo run (called after its report).
pub fn write_snippet(report_dir: &Path, costs: &[MethodCost], flags: &str) -> Result<PathBuf> {
    let md = snippet(&report_dir.join("metrics.json"), costs, flags, &utc_date(), &commit())?;
    let path = report_dir.join(SNIPPET);
    write_atomic(&path, &md)?;
    Ok(path)
}

/// The README with its results block replaced by `block` (the markers stay; an error when they are missing or
/// out of order).
pub fn splice(readme: &str, block: &str) -> Result<String> {
    let (Some(b), Some(e)) = (readme.find(BEGIN), readme.find(END)) else {
        bail!("README.md has no results block: the lines `{BEGIN}` and `{END}` are missing");
    };
    if e < b {
        bail!("README.md: `{END}` comes before `{BEGIN}`");
    }
    Ok(format!("{}{BEGIN}\n{}{}", &readme[..b], block, &readme[e..]))
}

/// The README's results block (what lies between the markers).
pub fn block(readme: &str) -> Result<&str> {
    let (Some(b), Some(e)) = (readme.find(BEGIN), readme.find(END)) else {
        bail!("README.md has no results block: the lines `{BEGIN}` and `{END}` are missing");
    };
    let start = b + BEGIN.len() + 1;
    if e < start {
        bail!("README.md: `{END}` comes before `{BEGIN}`");
    }
    Ok(&readme[start..e])
}

/// `cargo xtask readme [--check | --from SNIPPET]`.
pub fn run(args: &[String]) -> Result<()> {
    let root = crate::workspace_root();
    let readme_path = root.join("README.md");
    let committed_path = root.join(COMMITTED);
    let mut check = false;
    let mut from = root.join("out/demo/report").join(SNIPPET);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--check" => check = true,
            "--from" => from = PathBuf::from(it.next().context("--from needs a file")?),
            other => bail!("cargo xtask readme: unknown argument `{other}` (use --check or --from FILE)"),
        }
    }
    let readme = std::fs::read_to_string(&readme_path)
        .with_context(|| format!("reading {}", readme_path.display()))?;
    if check {
        let committed = std::fs::read_to_string(&committed_path)
            .with_context(|| format!("reading {}", committed_path.display()))?;
        if block(&readme)? != committed {
            bail!(
                "README.md's results table is not {COMMITTED}: run `cargo xtask readme --from {COMMITTED}` to put \
                 the committed table back, or `cargo xtask readme` after a `cargo xtask demo` to adopt the new run"
            );
        }
        eprintln!("xtask: README.md's results table is {COMMITTED}");
        return Ok(());
    }
    let snippet = std::fs::read_to_string(&from).with_context(|| {
        format!("reading {} (run `cargo xtask demo` first, or name a snippet with --from)", from.display())
    })?;
    let first = snippet.lines().next().unwrap_or("");
    if first.contains("--tiny") || first.contains("--quick") {
        bail!(
            "{} comes from `cargo xtask demo --tiny/--quick`; the README shows the full demo only",
            from.display()
        );
    }
    if from != committed_path {
        write_atomic(&committed_path, &snippet)?;
    }
    write_atomic(&readme_path, &splice(&readme, &snippet)?)?;
    eprintln!("xtask: README.md's results table and {COMMITTED} are {}", from.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splice_then_block_round_trips_and_keeps_the_rest() {
        let readme = format!("# t\n\nbefore\n{BEGIN}\nold\n{END}\nafter\n");
        let new = splice(&readme, "| a |\n").unwrap();
        assert_eq!(block(&new).unwrap(), "| a |\n");
        assert!(new.starts_with("# t\n\nbefore\n") && new.ends_with(&format!("{END}\nafter\n")));
        assert!(block("no markers").is_err());
        assert!(splice(&format!("{END}\n{BEGIN}\n"), "x").is_err());
    }

    #[test]
    fn the_snippet_has_one_row_per_method_with_the_peer_marked() {
        let dir = std::env::temp_dir().join(format!("xtask-readme-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let metrics = dir.join("metrics.json");
        let rpe = r#"{"t_mean_cm": 0.29, "t_median_cm": 0.26, "r_mean_deg": 0.005}"#;
        std::fs::write(
            &metrics,
            format!(
                r#"{{"methods": ["icp-po2pl", "kiss-icp-peer"],
                "sequences": [{{"name": "12", "path_length_m": 2147.2}}],
                "pooled": {{"icp-po2pl": {{"t_rel_pct": 0.061, "r_rel_deg_per_100m": 0.0301, "rpe": {rpe}, "ate": {{"rmse_m": 0.63}}}},
                            "kiss-icp-peer": {{"t_rel_pct": 0.14, "r_rel_deg_per_100m": 1.634, "rpe": {rpe}, "ate": {{"rmse_m": 0.67}}}}}}}}"#
            ),
        )
        .unwrap();
        let mut cost = MethodCost::new("icp-po2pl", 2700);
        cost.wall_s = Some(36.0);
        let md = snippet(&metrics, &[cost], "", "2026-12-21", "abc1234").unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(md.starts_with("`cargo xtask demo` on 2026-12-21, commit abc1234 ("), "{md}");
        assert!(md.contains("sequence 12, 2147 m"), "{md}");
        assert!(md.contains("| icp-po2pl | 0.06 | 0.030 | 0.29 / 0.26 | 0.005 | 0.63 | 75.0 |"), "{md}");
        assert!(md.contains("| kiss-icp-peer (KISS-ICP 1.3.0, the peer) | 0.14 | 1.63 |"), "{md}");
        assert!(md.contains("| 0.67 | – |"), "{md}");
    }

    #[test]
    fn utc_date_is_a_date() {
        let d = utc_date();
        assert_eq!(d.len(), 10);
        assert!(d.starts_with("20") && d.as_bytes()[4] == b'-' && d.as_bytes()[7] == b'-');
    }
}
