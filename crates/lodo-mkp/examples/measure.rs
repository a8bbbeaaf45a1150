//! Measure the front end on the kitti-mini pairs: per pair keypoints, matches, real MKPs, good MKPs (GT residual
//! < 0.3 m) and per-stage times. Parameters can be overridden for tuning:
//! `cargo run --release -p lodo-mkp --example measure -- [preset] [key=value ...]`
//! keys: sigma, ct (contrast threshold), edge, layers, nfeat, ratio, wc, wr, scale (max SIFT size ratio), mutual (0/1), mask (0/1),
//! ground (off|det|static), slope (deg), base (min baseline m), shift (columns, for ground=static).
//! Data: root (a KITTI-layout folder; default kitti-mini), seqs (comma list; default 00,04), frames (at most this
//! many per sequence), search (0 = no guided search).
use std::time::Instant;

use lodo_kitti::{Sequence, next_from_prev};
use lodo_mkp::{
    DEFAULT_RESIDUAL_THRESHOLD_M, FrameProcessor, FrontEndConfig, GroundConfig, GroundExclusion, Preset,
    match_frames,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let preset: Preset = args.next().unwrap_or_else(|| "default".into()).parse()?;
    let mut cfg = FrontEndConfig::preset(preset);
    let (mut ground_mode, mut seg, mut shift) = (None::<String>, GroundConfig::default(), 1.0f32);
    let (mut root, mut seqs, mut max_frames) =
        (None::<std::path::PathBuf>, vec!["00".to_string(), "04".into()], usize::MAX);
    for kv in args {
        let (k, v) = kv.split_once('=').ok_or("key=value")?;
        match k {
            "sigma" => cfg.sift.sigma = v.parse()?,
            "ct" => cfg.sift.contrast_threshold = v.parse()?,
            "edge" => cfg.sift.edge_threshold = v.parse()?,
            "layers" => cfg.sift.n_octave_layers = v.parse()?,
            "nfeat" => cfg.sift.n_features = v.parse()?,
            "ratio" => cfg.matching.ratio = v.parse()?,
            "wc" => cfg.matching.window_cols = v.parse()?,
            "wr" => cfg.matching.window_rows = v.parse()?,
            "scale" => cfg.matching.max_scale_ratio = v.parse()?,
            "mutual" => cfg.matching.mutual = v == "1",
            "mask" => cfg.sift_on_real_pixels_only = v == "1",
            "ground" => ground_mode = Some(v.to_string()),
            "slope" => seg.max_slope_deg = v.parse()?,
            "shift" => shift = v.parse()?,
            "base" => seg.min_baseline_m = v.parse()?,
            "root" => root = Some(v.into()),
            "seqs" => seqs = v.split(',').map(String::from).collect(),
            "frames" => max_frames = v.parse()?,
            "sweep" => {
                if let (Some(g), "0") = (cfg.guided.as_mut(), v) {
                    g.sweep_steps_m.step_m = 0.0
                }
            }
            "margin" => {
                if let Some(g) = cfg.guided.as_mut() {
                    g.rival_margin = v.parse()?
                }
            }
            "rivals" => {
                if let Some(g) = cfg.guided.as_mut() {
                    g.rivals = v.parse()?
                }
            }
            "guided" => {
                if v == "0" {
                    cfg.guided = None
                }
            }
            "search" => {
                if v == "0" {
                    cfg.search = None
                }
            }
            _ => return Err(format!("unknown key {k}").into()),
        }
    }
    if let Some(g) = cfg.exclude_ground.segmentation()
        && seg == GroundConfig::default()
    {
        seg = *g;
    }
    cfg.exclude_ground = match ground_mode.as_deref() {
        None => match cfg.exclude_ground {
            GroundExclusion::Off => GroundExclusion::Off,
            GroundExclusion::Detection(_) => GroundExclusion::Detection(seg),
            GroundExclusion::StaticMatches { .. } => {
                GroundExclusion::StaticMatches { segmentation: seg, min_col_shift_px: shift }
            }
        },
        Some("off") => GroundExclusion::Off,
        Some("det") => GroundExclusion::Detection(seg),
        Some("static") => GroundExclusion::StaticMatches { segmentation: seg, min_col_shift_px: shift },
        Some(o) => return Err(format!("ground={o}: off|det|static").into()),
    };
    println!("ground: {:?}\n", cfg.exclude_ground);
    let root = match root {
        Some(r) => r,
        None => lodo_kitti::testdata::kitti_mini_dir().ok_or("kitti-mini not found")?,
    };
    let mut proc = FrameProcessor::new(cfg)?;
    println!("| seq | pair | kp i | kp i+1 | matches | real MKPs | good | good % |");
    println!("|---|---|---|---|---|---|---|---|");
    let (mut tot_real, mut tot_good, mut n_pairs, mut min_real, mut min_good) =
        (0, 0, 0, usize::MAX, usize::MAX);
    let (mut t_proj, mut t_comp, mut t_eq, mut t_sift, mut t_match, mut n_frames, mut kps) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0usize, 0usize);
    let (mut t_ground, mut ground_px, mut valid_px) = (0.0, 0usize, 0usize);
    let (mut n_guided, mut n_rival) = (0usize, 0usize);
    let t_all = Instant::now();
    let cpu0 = cpu_s();
    for id in &seqs {
        let seq = Sequence::open(&root, id)?;
        let gt = next_from_prev(&seq.lidar_poses().ok_or("no poses")?);
        let mut prev = None;
        for i in 0..seq.len().min(max_frames) {
            let scan = seq.scan(i)?;
            let f = proc.process(&scan.points)?;
            t_proj += f.timing.project_s;
            t_comp += f.timing.complete_s;
            t_eq += f.timing.equalize_s;
            t_sift += f.timing.sift_s;
            t_ground += f.timing.ground_s;
            ground_px += f.n_ground_pixels;
            valid_px += f.project.n_valid_pixels;
            n_frames += 1;
            kps += f.features.len();
            if let Some(p) = &prev {
                let r = match_frames(p, &f, &cfg)?;
                t_match += r.stats.match_s;
                let good = r.mkps().map_or(0, |m| m.count_good(&gt[i - 1], DEFAULT_RESIDUAL_THRESHOLD_M));
                let real = r.stats.real_mkps;
                if let (Some(m), true) = (r.mkps(), std::env::var_os("DISP").is_some()) {
                    let res = m.residuals_m(&gt[i - 1]);
                    for (k, inf) in m.info.iter().enumerate() {
                        let mut du = inf.pixel_next[0] - inf.pixel_prev[0];
                        if du > 512.0 {
                            du -= 1024.0
                        }
                        if du < -512.0 {
                            du += 1024.0
                        }
                        let dv = inf.pixel_next[1] - inf.pixel_prev[1];
                        eprintln!(
                            "D {id} {} {du:.1} {dv:.1} {:.3} {:.3} {:.1} {:.1} {:.2} {:.2} {:.2} {:.2} {:.2} {:.2}",
                            u8::from(res[k] < 0.3),
                            res[k],
                            inf.ratio,
                            inf.pixel_prev[1],
                            inf.pixel_prev[0],
                            m.rows[k][0],
                            m.rows[k][1],
                            m.rows[k][2],
                            m.rows[k][3],
                            m.rows[k][4],
                            m.rows[k][5]
                        );
                    }
                }
                let gs = r.stats.guided;
                n_guided += usize::from(gs.replaced);
                n_rival += usize::from(gs.rival_won);
                println!(
                    "| {id} | {}-{} | {} | {} | {} | {} | {} | {:.0} |{}{}{}{}",
                    i - 1,
                    i,
                    r.stats.keypoints_prev,
                    r.stats.keypoints_next,
                    r.stats.matches,
                    real,
                    good,
                    100.0 * good as f64 / real.max(1) as f64,
                    if gs.rival_won { " rival" } else { "" },
                    if gs.sweep_won { " sweep" } else { "" },
                    if gs.replaced { " guided" } else { "" },
                    if gs.ran { format!(" {:.2} m", gs.translation_m) } else { String::new() }
                );
                tot_real += real;
                tot_good += good;
                min_real = min_real.min(real);
                min_good = min_good.min(good);
                n_pairs += 1;
            }
            prev = Some(f);
        }
    }
    let nf = n_frames as f64;
    let cpu = cpu_s() - cpu0;
    println!(
        "\npairs {n_pairs}: mean real {:.0} (min {min_real}), mean good {:.0} (min {min_good}), good share {:.0}%",
        tot_real as f64 / n_pairs as f64,
        tot_good as f64 / n_pairs as f64,
        100.0 * tot_good as f64 / tot_real.max(1) as f64
    );
    println!("guided MKPs in {n_guided} pairs, the rival motion won in {n_rival}");
    println!(
        "ground: {:.0} % of valid pixels, segmentation {:.2} ms/frame",
        100.0 * ground_px as f64 / valid_px.max(1) as f64,
        1e3 * t_ground / nf
    );
    println!(
        "per frame (1 core): keypoints {:.0}; project {:.2} ms, complete {:.2} ms, equalize {:.2} ms, SIFT {:.1} ms, match {:.2} ms/pair; total incl. I/O {:.1} ms/frame wall, {:.1} ms/frame CPU => {:.1} frames/s on 2 cores",
        kps as f64 / nf,
        1e3 * t_proj / nf,
        1e3 * t_comp / nf,
        1e3 * t_eq / nf,
        1e3 * t_sift / nf,
        1e3 * t_match / n_pairs as f64,
        1e3 * t_all.elapsed().as_secs_f64() / nf,
        1e3 * cpu / nf,
        2.0 * nf / cpu
    );
    Ok(())
}

/// Process CPU time (user + system) from /proc/self/stat, seconds: robust to other load on the machine.
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}
