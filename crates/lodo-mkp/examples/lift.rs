//! How an MKP's 3D points are lifted from its keypoints, and the pitch bias that follows.
//!
//! `cargo run --release -p lodo-mkp --example lift -- [DATASET_ROOT SEQ [MAX_FRAMES]]` (default: kitti-mini 00
//! and 04). For every pair with ground truth it runs the front end once and lifts each match three ways:
//! `nearest` (the source point of the keypoint's rounded pixel, as the front end always did), `rows` (the 3D
//! points of the two rings around the keypoint's sub-pixel row, interpolated, when both lie on one surface) and
//! `bilinear` (the same over the 2×2 pixels around the sub-pixel position). Per variant: the oracle (rows with a
//! ground-truth residual < 0.3 m) + Kabsch, its mean signed rotation error per axis, and the mean vertical
//! residual ahead. It also prints whether the keypoints' sub-pixel rows follow the physical motion: for oracle
//! rows ahead of the car, the measured row shift `y_next − y_prev` against the shift predicted by the ground truth.
use lodo_kitti::{Sequence, next_from_prev};
use lodo_mkp::{FrameProcessor, FrontEndConfig, match_frames};
use lodo_range::RangeImage;
use nalgebra::{Isometry3, Point3, Vector3};

/// A frame kept for lifting: its range image and points.
struct Frame {
    image: RangeImage,
    points: Vec<[f32; 4]>,
}

impl Frame {
    fn point(&self, row: i64, col: i64) -> Option<Vector3<f64>> {
        let (h, w) = (self.image.height() as i64, self.image.width() as i64);
        if row < 0 || row >= h {
            return None;
        }
        let col = col.rem_euclid(w);
        let i = self.image.index_at(row as usize, col as usize)?;
        let p = self.points[i as usize];
        Some(Vector3::new(p[0].into(), p[1].into(), p[2].into()))
    }

    /// Whether the keypoint's pixel lies on vertical structure: the points of the two rings above and below in
    /// its column (those present) keep its horizontal distance to within 3 % + 5 cm (a wall, pole or trunk), and at
    /// least two of them are present.
    fn on_vertical(&self, x: f32, y: f32) -> bool {
        let (r, c) = (y.round() as i64, x.round() as i64);
        let Some(p) = self.point(r, c) else { return false };
        let d = p.x.hypot(p.y);
        let mut n = 0;
        for dr in [-2, -1, 1, 2] {
            if let Some(q) = self.point(r + dr, c) {
                if (q.x.hypot(q.y) - d).abs() > 0.03 * d + 0.05 {
                    return false;
                }
                n += 1;
            }
        }
        n >= 2
    }

    /// Unit direction in which the 3D point moves along the keypoint's column (rings above and below on the same
    /// surface), `None` without such neighbours.
    fn column_tangent(&self, x: f32, y: f32) -> Option<Vector3<f64>> {
        let (r, c) = (y.round() as i64, x.round() as i64);
        let p = self.point(r, c)?;
        let same = |q: &Vector3<f64>| (q.norm() - p.norm()).abs() < 0.05 * p.norm() + 0.1;
        let up = self.point(r - 1, c).filter(same);
        let down = self.point(r + 1, c).filter(same);
        let d = match (up, down) {
            (Some(a), Some(b)) => b - a,
            (Some(a), None) => p - a,
            (None, Some(b)) => b - p,
            (None, None) => return None,
        };
        (d.norm() > 1e-6).then(|| d.normalize())
    }

    /// Lift the sub-pixel position (x, y) (OpenCV coordinates: pixel centres at integers).
    fn lift(&self, x: f32, y: f32, mode: &str) -> Option<Vector3<f64>> {
        let (r, c) = (y.round() as i64, x.round() as i64);
        let nearest = self.point(r, c)?;
        let same = |p: &Vector3<f64>| (p.norm() - nearest.norm()).abs() < 0.03 * nearest.norm() + 0.1;
        let (r0, fr) = (y.floor() as i64, f64::from(y - y.floor()));
        let (c0, fc) = (x.floor() as i64, f64::from(x - x.floor()));
        match mode {
            "nearest" => Some(nearest),
            "rows" => {
                let (a, b) = (self.point(r0, c), self.point(r0 + 1, c));
                match (a, b) {
                    (Some(a), Some(b)) if same(&a) && same(&b) => Some(a * (1.0 - fr) + b * fr),
                    _ => Some(nearest),
                }
            }
            "bilinear" => {
                let q = [
                    (self.point(r0, c0), (1.0 - fr) * (1.0 - fc)),
                    (self.point(r0, c0 + 1), (1.0 - fr) * fc),
                    (self.point(r0 + 1, c0), fr * (1.0 - fc)),
                    (self.point(r0 + 1, c0 + 1), fr * fc),
                ];
                if q.iter().all(|(p, _)| p.as_ref().is_some_and(same)) {
                    Some(q.iter().map(|(p, w)| p.unwrap_or_default() * *w).sum())
                } else {
                    Some(nearest)
                }
            }
            _ => None,
        }
    }
}

#[derive(Default)]
struct Acc {
    rpy: Vector3<f64>,
    t_cm: f64,
    r_deg: f64,
    pairs: usize,
    dz_ahead: (f64, usize),
    rows: usize,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let jobs: Vec<(std::path::PathBuf, String)> = if args.len() >= 2 {
        vec![(args[0].clone().into(), args[1].clone())]
    } else {
        let root = lodo_kitti::testdata::kitti_mini_dir().ok_or("kitti-mini not found")?;
        vec![(root.clone(), "00".into()), (root, "04".into())]
    };
    let max_frames: usize = args.get(2).map_or(Ok(usize::MAX), |s| s.parse())?;
    let modes = ["nearest", "rows", "bilinear", "zfix", "line", "vline", "zslide", "zsteep", "zslide9"];
    let (mut dz_vert, mut dz_other) = ((0.0f64, 0usize), (0.0f64, 0usize));
    let mut acc: Vec<Acc> = modes.iter().map(|_| Acc::default()).collect();
    let (mut shift_meas, mut shift_pred, mut shift_n) = (0.0f64, 0.0f64, 0usize);
    let (mut shift_abs_err, mut stay_abs_err) = (0.0f64, 0.0f64);
    let cfg = FrontEndConfig::default();
    let range_cfg = cfg.range;
    for (root, id) in &jobs {
        let seq = Sequence::open(root, id)?;
        let gt = next_from_prev(&seq.lidar_poses().ok_or("no poses")?);
        let mut proc = FrameProcessor::new(cfg)?;
        let mut prev: Option<(lodo_mkp::FrameFeatures, Frame)> = None;
        for i in 0..seq.len().min(max_frames) {
            let scan = seq.scan(i)?;
            let f = proc.process(&scan.points)?;
            let frame = Frame { image: proc.range_image().clone(), points: scan.points.clone() };
            if let Some((pf, pframe)) = &prev {
                let truth: Isometry3<f64> = gt[i - 1];
                let pair = match_frames(pf, &f, &cfg)?;
                if let Some(mkps) = pair.mkps() {
                    for (mi, mode) in modes.iter().enumerate() {
                        let mut rows = Vec::new();
                        let mut tangents: Vec<Vector3<f64>> = Vec::new();
                        for info in &mkps.info {
                            let lift_mode =
                                if ["rows", "bilinear"].contains(mode) { mode } else { "nearest" };
                            let (Some(p), Some(mut q)) = (
                                pframe.lift(info.pixel_prev[0], info.pixel_prev[1], lift_mode),
                                frame.lift(info.pixel_next[0], info.pixel_next[1], lift_mode),
                            ) else {
                                continue;
                            };
                            let vertical = pframe.on_vertical(info.pixel_prev[0], info.pixel_prev[1])
                                && frame.on_vertical(info.pixel_next[0], info.pixel_next[1]);
                            if *mode == "zfix" && vertical {
                                q.z = p.z;
                            }
                            let steep = frame
                                .column_tangent(info.pixel_next[0], info.pixel_next[1])
                                .filter(|t| t.z.abs() > 0.8);
                            if *mode == "zslide"
                                && let Some(t) = steep
                            {
                                q += t * ((p.z - q.z) / t.z);
                            }
                            if *mode == "zsteep" && steep.is_some() {
                                q.z = p.z;
                            }
                            if *mode == "zslide9"
                                && let Some(t) = steep.filter(|t| t.z.abs() > 0.9)
                            {
                                q += t * ((p.z - q.z) / t.z);
                            }
                            let res = q - (truth * Point3::from(p)).coords;
                            if mi == 0 && res.norm() < 0.3 && p.x > 5.0 {
                                let slot = if vertical { &mut dz_vert } else { &mut dz_other };
                                slot.0 += res.z;
                                slot.1 += 1;
                            }
                            if res.norm() < 0.3 {
                                rows.push([p.x, p.y, p.z, q.x, q.y, q.z].map(|v| v as f32));
                                let t = frame
                                    .column_tangent(info.pixel_next[0], info.pixel_next[1])
                                    .unwrap_or_else(Vector3::zeros);
                                tangents.push(if *mode == "vline" && t.z.abs() <= 0.8 {
                                    Vector3::zeros()
                                } else {
                                    t
                                });
                                if p.x > 5.0 {
                                    acc[mi].dz_ahead.0 += res.z;
                                    acc[mi].dz_ahead.1 += 1;
                                }
                                if mi == 0 && p.x > 5.0 {
                                    let tp = truth * Point3::from(p);
                                    let (pc, tc) = (
                                        range_cfg.image_coords(p.x as f32, p.y as f32, p.z as f32),
                                        range_cfg.image_coords(tp.x as f32, tp.y as f32, tp.z as f32),
                                    );
                                    if let (Some(pc), Some(tc)) = (pc, tc) {
                                        let pred = f64::from(tc.1 - pc.1);
                                        let meas = f64::from(info.pixel_next[1] - info.pixel_prev[1]);
                                        shift_pred += pred;
                                        shift_meas += meas;
                                        shift_abs_err += (meas - pred).abs();
                                        stay_abs_err += pred.abs();
                                        shift_n += 1;
                                    }
                                }
                            }
                        }
                        let fit = lodo_register::kabsch(&rows, None).map(|r| r.next_from_prev);
                        let fit = if *mode == "line" || *mode == "vline" {
                            fit.map(|t0| point_to_line(&rows, &tangents, t0))
                        } else {
                            fit
                        };
                        if let Ok(reg) = fit {
                            let e = reg.inverse() * truth;
                            let a = &mut acc[mi];
                            a.rpy += (reg.rotation * truth.rotation.inverse()).scaled_axis();
                            a.t_cm += e.translation.vector.norm() * 100.0;
                            a.r_deg += e.rotation.angle().to_degrees();
                            a.pairs += 1;
                            a.rows += rows.len();
                        }
                    }
                }
            }
            prev = Some((f, frame));
        }
    }
    println!(
        "| lifting | pairs | oracle rows/pair | t [cm] | r [°] | bias roll / pitch / yaw [°] | dz ahead [cm] |"
    );
    println!("|---|---:|---:|---:|---:|---|---:|");
    for (mode, a) in modes.iter().zip(&acc) {
        let n = a.pairs.max(1) as f64;
        let b = a.rpy / n * 180.0 / std::f64::consts::PI;
        println!(
            "| {mode} | {} | {:.0} | {:.2} | {:.3} | {:+.4} / {:+.4} / {:+.4} | {:+.2} |",
            a.pairs,
            a.rows as f64 / n,
            a.t_cm / n,
            a.r_deg / n,
            b.x,
            b.y,
            b.z,
            a.dz_ahead.0 / a.dz_ahead.1.max(1) as f64 * 100.0
        );
    }
    println!(
        "\noracle rows ahead, nearest lifting: on vertical structure {} rows, mean dz {:+.2} cm; elsewhere {} rows, mean dz {:+.2} cm",
        dz_vert.1,
        dz_vert.0 / dz_vert.1.max(1) as f64 * 100.0,
        dz_other.1,
        dz_other.0 / dz_other.1.max(1) as f64 * 100.0
    );
    let k = shift_n.max(1) as f64;
    println!(
        "\nsub-pixel row shift of oracle rows ahead ({shift_n}): measured mean {:+.3} px, predicted by the truth {:+.3} px; \
         mean |measured − predicted| {:.3} px, mean |predicted| (error if the keypoint stayed on its row) {:.3} px",
        shift_meas / k,
        shift_pred / k,
        shift_abs_err / k,
        stay_abs_err / k
    );
    Ok(())
}

/// Gauss–Newton on point-to-line residuals: row i constrains `T·p` only across its column tangent `t` at `q`
/// (`(I − t tᵀ)(T·p − q)`); rows without a tangent count fully.
fn point_to_line(rows: &[[f32; 6]], tangents: &[Vector3<f64>], mut t: Isometry3<f64>) -> Isometry3<f64> {
    use nalgebra::{Matrix3, Matrix6, Vector6};
    for _ in 0..10 {
        let (mut h, mut g) = (Matrix6::<f64>::zeros(), Vector6::<f64>::zeros());
        for (r, tv) in rows.iter().zip(tangents) {
            let p = Point3::new(r[0].into(), r[1].into(), r[2].into());
            let q = Vector3::new(r[3].into(), r[4].into(), r[5].into());
            let x = (t * p).coords;
            let a = Matrix3::identity() - tv * tv.transpose();
            let res = a * (x - q);
            let mut j = nalgebra::Matrix3x6::<f64>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-a * x.cross_matrix()));
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&a);
            h += j.transpose() * j;
            g += j.transpose() * res;
        }
        let Some(d) = (h + Matrix6::identity() * 1e-9).lu().solve(&(-g)) else { break };
        let step = Isometry3::new(Vector3::new(d[3], d[4], d[5]), Vector3::new(d[0], d[1], d[2]));
        t = step * t;
        if d.norm() < 1e-9 {
            break;
        }
    }
    t
}
