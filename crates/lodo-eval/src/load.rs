//! Finding and reading the pose files that `lodo eval` evaluates.
//!
//! Two forms:
//! - **pairs** ([`load_pairs`]): `G` ground-truth files and `E = M·G` estimate files, `M` methods. Estimates are
//!   taken in the order given, method by method: estimate `m·G + g` is method `m` on ground truth `g`. So
//!   `--gt a --est a1 --gt b --est b1` is one method on two sequences, `--gt a --est x --est y` is two methods on
//!   one sequence, and `--gt a --gt b --est x/a --est x/b --est y/a --est y/b` two methods on two sequences.
//!   Sequence names are the ground-truth file stems.
//! - **dataset** ([`load_dataset`]): ground truth `KITTI/poses/XX.txt` (or `KITTI/XX.txt`), and per method a results
//!   folder holding `XX.txt` (or `data/XX.txt`, the devkit's result layout). A results folder without pose files
//!   of its own but with subfolders that have them is a folder of methods: each subfolder is one method, named after
//!   it (sorted by name).
//!
//! Labels: either none (names are derived: the results folder name, the estimate's folder or file name, else
//! "method N") or exactly one per method.

use std::path::{Path, PathBuf};

use lodo_kitti::read_poses;

use crate::{EvalError, SequenceInput};

/// Methods and sequences ready for [`crate::evaluate`].
pub type Loaded = (Vec<String>, Vec<SequenceInput>);

fn stem(p: &Path) -> String {
    p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| p.display().to_string())
}

fn parent_name(p: &Path) -> Option<String> {
    let parent = p.parent()?;
    let name = parent.file_name()?.to_string_lossy().into_owned();
    (!name.is_empty() && name != "." && name != "..").then_some(name)
}

fn all_distinct(names: &[String]) -> bool {
    let mut v: Vec<&String> = names.iter().collect();
    v.sort();
    v.dedup();
    v.len() == names.len()
}

fn check_labels(labels: &[String], methods: usize) -> Result<(), EvalError> {
    if !labels.is_empty() && labels.len() != methods {
        return Err(EvalError::Input(format!(
            "{} labels for {methods} methods: give one --label per method, or none",
            labels.len()
        )));
    }
    Ok(())
}

/// The pairs form: see the module documentation.
pub fn load_pairs(gt: &[PathBuf], est: &[PathBuf], labels: &[String]) -> Result<Loaded, EvalError> {
    let g = gt.len();
    if g == 0 {
        return Err(EvalError::Input(
            "no ground truth: give --gt FILE (or --kitti DIR --results DIR)".into(),
        ));
    }
    if est.is_empty() || !est.len().is_multiple_of(g) {
        return Err(EvalError::Input(format!(
            "{} estimate files for {g} ground-truth files: give one --est per --gt for each method \
             (method by method, in the order of the --gt files)",
            est.len()
        )));
    }
    let m = est.len() / g;
    check_labels(labels, m)?;
    let methods: Vec<String> = if !labels.is_empty() {
        labels.to_vec()
    } else if m == 1 {
        vec![parent_name(&est[0]).filter(|_| g > 1).unwrap_or_else(|| "estimate".into())]
    } else {
        let by_dir: Option<Vec<String>> = (0..m).map(|k| parent_name(&est[k * g])).collect();
        let by_stem: Vec<String> = (0..m).map(|k| stem(&est[k * g])).collect();
        match by_dir {
            Some(d) if all_distinct(&d) => d,
            _ if g == 1 && all_distinct(&by_stem) => by_stem,
            _ => (1..=m).map(|k| format!("method {k}")).collect(),
        }
    };
    let mut names: Vec<String> = gt.iter().map(|p| stem(p)).collect();
    if !all_distinct(&names) {
        names = names.iter().enumerate().map(|(i, n)| format!("{n}#{}", i + 1)).collect();
    }
    let mut sequences = Vec::with_capacity(g);
    for (gi, (gt_path, name)) in gt.iter().zip(names).enumerate() {
        let gt_poses = read_poses(gt_path)?;
        let estimates = (0..m).map(|k| read_poses(&est[k * g + gi])).collect::<Result<Vec<_>, _>>()?;
        sequences.push(SequenceInput { name, gt: gt_poses, estimates });
    }
    Ok((methods, sequences))
}

/// Pose files `XX.txt` directly in `dir`, by stem (sorted).
fn pose_files(dir: &Path) -> Result<Vec<String>, EvalError> {
    let rd = std::fs::read_dir(dir).map_err(|source| EvalError::Io { path: dir.to_path_buf(), source })?;
    let mut out = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|source| EvalError::Io { path: dir.to_path_buf(), source })?;
        let p = entry.path();
        if p.is_file() && p.extension().is_some_and(|e| e == "txt") {
            out.push(stem(&p));
        }
    }
    out.sort();
    Ok(out)
}

/// Where a method's file for sequence `id` is: `dir/id.txt` or `dir/data/id.txt`.
fn result_file(dir: &Path, id: &str) -> Option<PathBuf> {
    [dir.join(format!("{id}.txt")), dir.join("data").join(format!("{id}.txt"))]
        .into_iter()
        .find(|p| p.is_file())
}

fn has_results(dir: &Path) -> bool {
    pose_files(dir).is_ok_and(|f| !f.is_empty()) || pose_files(&dir.join("data")).is_ok_and(|f| !f.is_empty())
}

/// `7` → `07` (the devkit's `%02d`); other ids unchanged.
fn normalise_id(id: &str) -> String {
    if id.len() == 1 && id.chars().all(|c| c.is_ascii_digit()) { format!("0{id}") } else { id.to_string() }
}

/// The dataset form: see the module documentation. `sequences` empty means every ground-truth sequence that
/// every method has a file for.
pub fn load_dataset(
    kitti: &Path,
    results: &[PathBuf],
    labels: &[String],
    sequences: &[String],
) -> Result<Loaded, EvalError> {
    let gt_dir = if kitti.join("poses").is_dir() { kitti.join("poses") } else { kitti.to_path_buf() };
    if results.is_empty() {
        return Err(EvalError::Input("no --results DIR given".into()));
    }
    // Methods: (label, folder).
    let mut found: Vec<(String, PathBuf)> = Vec::new();
    for r in results {
        if !r.is_dir() {
            return Err(EvalError::Input(format!("{}: results folder does not exist", r.display())));
        }
        if has_results(r) {
            let name = r
                .canonicalize()
                .ok()
                .and_then(|c| c.file_name().map(|n| n.to_string_lossy().into_owned()))
                .unwrap_or_else(|| r.display().to_string());
            found.push((name, r.clone()));
            continue;
        }
        let rd = std::fs::read_dir(r).map_err(|source| EvalError::Io { path: r.clone(), source })?;
        let mut subs: Vec<PathBuf> =
            rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_dir() && has_results(p)).collect();
        subs.sort();
        if subs.is_empty() {
            return Err(EvalError::Input(format!(
                "{}: no pose files (XX.txt or data/XX.txt), and no subfolder with them (one per method)",
                r.display()
            )));
        }
        found.extend(subs.into_iter().map(|p| (stem(&p), p)));
    }
    check_labels(labels, found.len())?;
    if !labels.is_empty() {
        for (f, l) in found.iter_mut().zip(labels) {
            f.0 = l.clone();
        }
    }
    let ids: Vec<String> = if sequences.is_empty() {
        let ids: Vec<String> = pose_files(&gt_dir)?
            .into_iter()
            .filter(|id| found.iter().all(|(_, dir)| result_file(dir, id).is_some()))
            .collect();
        if ids.is_empty() {
            return Err(EvalError::Input(format!(
                "no sequence has both ground truth in {} and a result file for every method",
                gt_dir.display()
            )));
        }
        ids
    } else {
        sequences.iter().map(|s| normalise_id(s.trim())).collect()
    };
    let mut out = Vec::with_capacity(ids.len());
    for id in ids {
        let gt_path = gt_dir.join(format!("{id}.txt"));
        if !gt_path.is_file() {
            return Err(EvalError::Input(format!("sequence {id}: no ground truth {}", gt_path.display())));
        }
        let gt = read_poses(&gt_path)?;
        let mut estimates = Vec::with_capacity(found.len());
        for (label, dir) in &found {
            let p = result_file(dir, &id).ok_or_else(|| {
                EvalError::Input(format!("sequence {id}: method {label} has no {}/{id}.txt", dir.display()))
            })?;
            estimates.push(read_poses(&p)?);
        }
        out.push(SequenceInput { name: id, gt, estimates });
    }
    Ok((found.into_iter().map(|f| f.0).collect(), out))
}
