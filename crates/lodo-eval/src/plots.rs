//! The report's plots, drawn with `plotters` into memory and written atomically as PNG and SVG:
//! - `trajectory_<seq>`: bird's-eye view (x–z of the camera-frame poses, equal axes) of ground truth and every
//!   method, the start marked, as the devkit's `plot_path`;
//! - `drift_summary`: one bar per method, t_rel [%] and r_rel [deg/100 m] pooled over all sequences, on a log
//!   scale with the value printed, so 0.2 % and 0.8 % stand apart as clearly as 2 % and 8 %;
//! - `errors_<seq>` and `errors_pooled`: translation [%] and rotation [deg/100 m] error against path length \[m\]
//!   and against speed [km/h], as the devkit's `plot_error` (`tl`, `rl`, `ts`, `rs`), every method in one panel,
//!   the error axis logarithmic (methods a factor of 100 apart share a panel); `errors_pooled` only when there
//!   is more than one sequence (with one it is the same picture);
//! - `rpe_<seq>`: frame-to-frame translation \[cm\] and rotation \[deg\] error against the frame index (useful on
//!   sequences too short for the devkit's segments).

use std::path::{Path, PathBuf};

use lodo_metrics::DriftBin;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{EvalError, Evaluation};

/// Colours for the methods (Tableau 10, readable on white and for most colour-blind readers); ground truth is black.
const METHOD_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The colour of method `i`.
pub fn method_colour(i: usize) -> RGBColor {
    METHOD_COLOURS[i % METHOD_COLOURS.len()]
}

const FONT: &str = "sans-serif";

/// A labelled series of (x, y) points, with the method index for its colour.
type Series<'a> = (usize, &'a str, Vec<(f64, f64)>);

/// Per method: label and (frame, translation error in cm, rotation error in degrees).
type PairSeries = (String, Vec<(f64, f64, f64)>);

type DrawResult = Result<(), String>;

fn de<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// The legend every plot here uses: a translucent white box with a grey border, at `position`.
fn draw_legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    font_px: u32,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font((FONT, font_px))
        .draw()
        .map_err(de)
}

/// Tick labels without trailing zeros: "100", "2.5", "0.05".
fn tick(v: &f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// Tick labels of a log axis: only at 1, 2 and 5 times a power of ten (the other grid lines stay unlabelled, or
/// their labels would run into each other).
fn log_tick(v: &f64) -> String {
    if !(v.is_finite() && *v > 0.0) {
        return String::new();
    }
    let mantissa = v / 10f64.powf(v.log10().floor());
    if [1.0, 2.0, 5.0, 10.0].iter().any(|m| (mantissa - m).abs() < 1e-6 * m) {
        // Rounded to a millionth so 0.05 prints as 0.05, not 0.05000000000000001.
        format!("{}", (v * 1e6).round() / 1e6)
    } else {
        String::new()
    }
}

/// Check that plotters finds a font for the labels (fontconfig's sans-serif); the plots need one.
pub fn check_font() -> Result<(), EvalError> {
    FontDesc::new(FontFamily::SansSerif, 14.0, FontStyle::Normal)
        .box_size("Ag 0.5 %")
        .map(|_| ())
        .map_err(|e| EvalError::NoFont { message: e.to_string() })
}

/// A file-name-safe version of a sequence name.
pub fn file_stem(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// A generic drawing function, instantiated for both backends.
trait Drawing {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> DrawResult;
}

/// Draw `d` into `dir/<stem>.png` and `dir/<stem>.svg` (in memory first, then written atomically).
fn render_drawing<D: Drawing>(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    d: &D,
) -> Result<Vec<PathBuf>, EvalError> {
    let png_path = dir.join(format!("{stem}.png"));
    let svg_path = dir.join(format!("{stem}.svg"));
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    d.draw(BitMapBackend::with_buffer(&mut buf, size).into_drawing_area())
        .map_err(|message| EvalError::Plot { path: png_path.clone(), message })?;
    let img = image::RgbImage::from_raw(size.0, size.1, buf).ok_or_else(|| EvalError::Plot {
        path: png_path.clone(),
        message: "pixel buffer has the wrong size".into(),
    })?;
    let mut png = std::io::Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| EvalError::Plot { path: png_path.clone(), message: e.to_string() })?;
    lodo_kitti::write_atomic(&png_path, png.get_ref())?;
    let mut svg = String::new();
    d.draw(SVGBackend::with_string(&mut svg, size).into_drawing_area())
        .map_err(|message| EvalError::Plot { path: svg_path.clone(), message })?;
    lodo_kitti::write_atomic(&svg_path, svg.as_bytes())?;
    Ok(vec![png_path, svg_path])
}

/// Write every plot of the evaluation into `dir` (created if missing); returns the files written.
pub fn write_plots(eval: &Evaluation, dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    check_font()?;
    std::fs::create_dir_all(dir).map_err(|source| EvalError::Io { path: dir.to_path_buf(), source })?;
    let mut files = Vec::new();
    for s in &eval.sequences {
        let stem = file_stem(&s.input.name);
        let traj = Trajectory {
            title: format!("Sequence {}: bird's-eye view", s.input.name),
            gt: s.input.gt.iter().map(|p| (p.translation.vector.x, p.translation.vector.z)).collect(),
            methods: eval
                .methods
                .iter()
                .zip(&s.input.estimates)
                .map(|(m, e)| {
                    (m.clone(), e.iter().map(|p| (p.translation.vector.x, p.translation.vector.z)).collect())
                })
                .collect(),
        };
        files.extend(render_drawing(dir, &format!("trajectory_{stem}"), (900, 900), &traj)?);
        let errors = ErrorPanels {
            title: format!("Sequence {}: drift (KITTI devkit segments)", s.input.name),
            methods: eval
                .methods
                .iter()
                .enumerate()
                .map(|(i, m)| (m.clone(), s.by_length(i), s.by_speed(i)))
                .collect(),
        };
        if errors.has_data() {
            files.extend(render_drawing(dir, &format!("errors_{stem}"), (1200, 800), &errors)?);
        }
        let rpe = RpePanels {
            title: format!("Sequence {}: frame-to-frame error", s.input.name),
            methods: eval
                .methods
                .iter()
                .zip(&s.metrics)
                .map(|(m, met)| {
                    (
                        m.clone(),
                        met.pair_errors
                            .iter()
                            .map(|p| (p.frame as f64, p.t_err_m * 100.0, p.r_err_rad.to_degrees()))
                            .collect(),
                    )
                })
                .collect(),
        };
        if rpe.methods.iter().any(|m| !m.1.is_empty()) {
            files.extend(render_drawing(dir, &format!("rpe_{stem}"), (1200, 700), &rpe)?);
        }
    }
    let motion = MotionScatter {
        title: format!(
            "Frame-to-frame error against the motion of the pair ({})",
            eval.sequences.iter().map(|s| s.input.name.as_str()).collect::<Vec<_>>().join(", ")
        ),
        methods: eval
            .methods
            .iter()
            .enumerate()
            .map(|(m, label)| {
                let pts = eval
                    .sequences
                    .iter()
                    .flat_map(|s| {
                        let gt = &s.input.gt;
                        s.metrics[m].pair_errors.iter().map(move |p| {
                            let delta = gt[p.frame].inverse() * gt[p.frame + 1];
                            (delta.translation.vector.norm(), p.t_err_m * 100.0, p.r_err_rad.to_degrees())
                        })
                    })
                    .collect();
                (label.clone(), pts)
            })
            .collect(),
    };
    if motion.methods.iter().any(|m| !m.1.is_empty()) {
        files.extend(render_drawing(dir, "error_vs_motion", (1200, 700), &motion)?);
    }
    let summary = DriftSummary {
        title: format!(
            "Drift per method (KITTI devkit segments, {}: {})",
            if eval.sequences.len() == 1 { "sequence" } else { "pooled over sequences" },
            eval.sequences.iter().map(|s| s.input.name.as_str()).collect::<Vec<_>>().join(", ")
        ),
        methods: eval
            .pooled
            .iter()
            .map(|p| (p.label.clone(), p.drift.t_rel_pct, p.drift.r_rel_deg_per_100m))
            .collect(),
    };
    if summary.methods.iter().any(|m| m.1.is_some() || m.2.is_some()) {
        let h = 140 + 34 * summary.methods.len() as u32;
        files.extend(render_drawing(dir, "drift_summary", (1200, h.max(300)), &summary)?);
    }
    let pooled = ErrorPanels {
        title: format!(
            "All sequences ({}): drift (KITTI devkit segments, pooled)",
            eval.sequences.iter().map(|s| s.input.name.as_str()).collect::<Vec<_>>().join(", ")
        ),
        methods: eval
            .pooled
            .iter()
            .map(|p| (p.label.clone(), p.by_length.clone(), p.by_speed.clone()))
            .collect(),
    };
    if eval.sequences.len() > 1 && pooled.has_data() {
        files.extend(render_drawing(dir, "errors_pooled", (1200, 800), &pooled)?);
    }
    Ok(files)
}

struct Trajectory {
    title: String,
    gt: Vec<(f64, f64)>,
    methods: Vec<(String, Vec<(f64, f64)>)>,
}

impl Drawing for Trajectory {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> DrawResult {
        root.fill(&WHITE).map_err(de)?;
        // The devkit's region: a square around all points, 10 % larger than their extent.
        let all = self.gt.iter().chain(self.methods.iter().flat_map(|m| m.1.iter()));
        let (mut x0, mut x1, mut z0, mut z1) =
            (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for &(x, z) in all {
            x0 = x0.min(x);
            x1 = x1.max(x);
            z0 = z0.min(z);
            z1 = z1.max(z);
        }
        if !(x0.is_finite() && z0.is_finite()) {
            return Err("no finite position to plot".into());
        }
        let (mx, mz) = (0.5 * (x0 + x1), 0.5 * (z0 + z1));
        let half = (0.55 * (x1 - x0).max(z1 - z0)).max(1.0);
        // Equal axes: the plotting area is not square (labels, caption), so widen the shorter range to match.
        let (w, h) = root.dim_in_pixel();
        let (plot_w, plot_h) = (w as f64 - 20.0 - 75.0, h as f64 - 20.0 - 55.0 - 40.0);
        let (hx, hz) =
            if plot_w >= plot_h { (half * plot_w / plot_h, half) } else { (half, half * plot_h / plot_w) };
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, (FONT, 24))
            .margin(10)
            .x_label_area_size(55)
            .y_label_area_size(75)
            .build_cartesian_2d((mx - hx)..(mx + hx), (mz - hz)..(mz + hz))
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("z [m]")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .axis_desc_style((FONT, 18))
            .label_style((FONT, 15))
            .max_light_lines(4)
            .light_line_style(RGBColor(238, 238, 238))
            .draw()
            .map_err(de)?;
        chart
            // Wider than the methods' lines and drawn first, so an estimate on top of it leaves a black outline.
            .draw_series(LineSeries::new(self.gt.iter().copied(), BLACK.stroke_width(5)))
            .map_err(de)?
            .label("ground truth")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(5)));
        for (i, (label, pts)) in self.methods.iter().enumerate() {
            let c = method_colour(i);
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(de)?
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
        }
        if let Some(&start) = self.gt.first() {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [
                        (start.0 - half * 0.012, start.1 - half * 0.012),
                        (start.0 + half * 0.012, start.1 + half * 0.012),
                    ],
                    BLACK.stroke_width(2),
                )))
                .map_err(de)?
                .label("sequence start")
                .legend(|(x, y)| Rectangle::new([(x + 7, y - 5), (x + 17, y + 5)], BLACK.stroke_width(2)));
        }
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 16)?;
        root.present().map_err(de)
    }
}

struct ErrorPanels {
    title: String,
    /// (label, by length, by speed in m/s)
    methods: Vec<(String, Vec<DriftBin>, Vec<DriftBin>)>,
}

impl ErrorPanels {
    fn has_data(&self) -> bool {
        self.methods.iter().any(|m| !m.1.is_empty() || !m.2.is_empty())
    }
}

/// Which quantity a panel shows.
#[derive(Clone, Copy)]
enum Quantity {
    Translation,
    Rotation,
}

impl Drawing for ErrorPanels {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> DrawResult {
        root.fill(&WHITE).map_err(de)?;
        let root = root.titled(&self.title, (FONT, 24)).map_err(de)?;
        let panels = root.split_evenly((2, 2));
        let layout = [
            (Quantity::Translation, false, "Translation error [%]"),
            (Quantity::Rotation, false, "Rotation error [deg/100 m]"),
            (Quantity::Translation, true, "Translation error [%]"),
            (Quantity::Rotation, true, "Rotation error [deg/100 m]"),
        ];
        for (area, (q, by_speed, y_desc)) in panels.iter().zip(layout) {
            let series: Vec<Series<'_>> = self
                .methods
                .iter()
                .enumerate()
                .map(|(i, (label, len, speed))| {
                    let bins = if by_speed { speed } else { len };
                    let pts = bins
                        .iter()
                        .map(|b| {
                            let x = if by_speed { b.center * 3.6 } else { b.center };
                            let y = match q {
                                Quantity::Translation => b.t_rel_pct,
                                Quantity::Rotation => b.r_rel_deg_per_100m,
                            };
                            (x, y)
                        })
                        // The error axis is logarithmic: a zero error cannot be drawn on it.
                        .filter(|p| p.0.is_finite() && p.1.is_finite() && p.1 > 0.0)
                        .collect();
                    (i, label.as_str(), pts)
                })
                .collect();
            let x_desc = if by_speed { "Speed [km/h]" } else { "Path length [m]" };
            let x_range = if by_speed {
                let xs = series.iter().flat_map(|s| s.2.iter().map(|p| p.0));
                let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
                if lo.is_finite() { (lo - 5.0).max(0.0)..(hi + 5.0) } else { 0.0..90.0 }
            } else {
                50.0..850.0
            };
            let (y_min, y_max) = log_range(series.iter().flat_map(|s| s.2.iter().map(|p| p.1)));
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .x_label_area_size(48)
                .y_label_area_size(62)
                .build_cartesian_2d(x_range, (y_min..y_max).log_scale())
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_desc(x_desc)
                .y_desc(y_desc)
                .x_label_formatter(&tick)
                .y_label_formatter(&log_tick)
                .axis_desc_style((FONT, 16))
                .label_style((FONT, 13))
                .max_light_lines(4)
                .light_line_style(RGBColor(238, 238, 238))
                .draw()
                .map_err(de)?;
            for (i, label, pts) in &series {
                let c = method_colour(*i);
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                    .map_err(de)?
                    .label(*label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
                chart
                    .draw_series(pts.iter().map(|&p| {
                        EmptyElement::at(p) + Rectangle::new([(-4, -4), (4, 4)], c.stroke_width(2))
                    }))
                    .map_err(de)?;
            }
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 14)?;
        }
        root.present().map_err(de)
    }
}

/// A log axis range around the positive values: from the decade below the smallest to 4× the largest (head room
/// for the legend); 0.01–1 without values.
fn log_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() {
        return (0.01, 1.0);
    }
    // Just below the decade: plotters puts its first tick at 10^ceil(log10(start)), and log10(0.1) comes out a
    // hair above −1, which would drop every tick below 1.
    let lo = 10f64.powf(lo.log10().floor()) * 0.999;
    (lo, (hi * 4.0).max(lo * 10.0))
}

/// One horizontal bar per method for t_rel and r_rel, on a log axis, values printed beside the bars.
struct DriftSummary {
    title: String,
    /// (label, t_rel [%], r_rel [deg/100 m])
    methods: Vec<(String, Option<f64>, Option<f64>)>,
}

impl Drawing for DriftSummary {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> DrawResult {
        root.fill(&WHITE).map_err(de)?;
        let root = root.titled(&self.title, (FONT, 22)).map_err(de)?;
        let panels = root.split_evenly((1, 2));
        let n = self.methods.len();
        let label_px = self.methods.iter().map(|m| m.0.chars().count()).max().unwrap_or(4) as u32 * 8 + 16;
        for (k, area) in panels.iter().enumerate() {
            let value = |m: &(String, Option<f64>, Option<f64>)| if k == 0 { m.1 } else { m.2 };
            let (lo, hi) = log_range(self.methods.iter().filter_map(value));
            let names: Vec<String> = self.methods.iter().map(|m| m.0.clone()).collect();
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(if k == 0 { label_px } else { 10 })
                .build_cartesian_2d((lo..hi).log_scale(), -0.5..(n as f64 - 0.5))
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_desc(if k == 0 { "t_rel [%] (log scale)" } else { "r_rel [deg/100 m] (log scale)" })
                .x_label_formatter(&log_tick)
                .y_labels(n.max(1))
                .y_label_formatter(&|y| {
                    let i = y.round();
                    if k == 0 && (y - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n {
                        // Top to bottom in the order of the methods.
                        names[n - 1 - i as usize].clone()
                    } else {
                        String::new()
                    }
                })
                .disable_y_mesh()
                .axis_desc_style((FONT, 16))
                .label_style((FONT, 14))
                .light_line_style(RGBColor(238, 238, 238))
                .draw()
                .map_err(de)?;
            for (i, m) in self.methods.iter().enumerate() {
                let Some(v) = value(m).filter(|v| v.is_finite() && *v > 0.0) else { continue };
                let y = (n - 1 - i) as f64;
                let c = method_colour(i);
                chart
                    .draw_series(std::iter::once(Rectangle::new([(lo, y - 0.35), (v, y + 0.35)], c.filled())))
                    .map_err(de)?;
                let text = if k == 0 { format!("{v:.2} %") } else { format!("{v:.3}") };
                chart
                    .draw_series(std::iter::once(Text::new(text, (v * 1.05, y + 0.2), (FONT, 14))))
                    .map_err(de)?;
            }
        }
        root.present().map_err(de)
    }
}

struct RpePanels {
    title: String,
    /// (label, [(frame, t_err_cm, r_err_deg)])
    methods: Vec<PairSeries>,
}

impl Drawing for RpePanels {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> DrawResult {
        root.fill(&WHITE).map_err(de)?;
        let root = root.titled(&self.title, (FONT, 24)).map_err(de)?;
        let panels = root.split_evenly((2, 1));
        let n = self.methods.iter().map(|m| m.1.len()).max().unwrap_or(0).max(1) as f64;
        for (k, area) in panels.iter().enumerate() {
            let value = |p: &(f64, f64, f64)| if k == 0 { p.1 } else { p.2 };
            let y_max = self
                .methods
                .iter()
                .flat_map(|m| m.1.iter().map(value))
                .filter(|v| v.is_finite())
                .fold(0.0f64, f64::max);
            let y_max = if y_max > 0.0 { y_max * 1.3 } else { 1.0 };
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d(-0.5..(n - 0.5), 0.0..y_max)
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_desc("Frame pair (i, i+1)")
                .y_desc(if k == 0 { "Translation error [cm]" } else { "Rotation error [deg]" })
                .x_label_formatter(&tick)
                .y_label_formatter(&tick)
                .axis_desc_style((FONT, 16))
                .label_style((FONT, 13))
                .max_light_lines(4)
                .light_line_style(RGBColor(238, 238, 238))
                .draw()
                .map_err(de)?;
            for (i, (label, pts)) in self.methods.iter().enumerate() {
                let c = method_colour(i);
                let series: Vec<(f64, f64)> =
                    pts.iter().map(|p| (p.0, value(p))).filter(|p| p.1.is_finite()).collect();
                chart
                    .draw_series(LineSeries::new(series.iter().copied(), c.stroke_width(2)))
                    .map_err(de)?
                    .label(label.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
                if series.len() <= 200 {
                    chart.draw_series(series.iter().map(|&p| Circle::new(p, 3, c.filled()))).map_err(de)?;
                }
            }
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 14)?;
        }
        root.present().map_err(de)
    }
}

/// Per pair: the true motion against the error, every method's pairs of every sequence.
struct MotionScatter {
    title: String,
    /// (label, [(true translation m, t_err cm, r_err deg)])
    methods: Vec<PairSeries>,
}

impl Drawing for MotionScatter {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> DrawResult {
        root.fill(&WHITE).map_err(de)?;
        let root = root.titled(&self.title, (FONT, 24)).map_err(de)?;
        let panels = root.split_evenly((1, 2));
        let all = || self.methods.iter().flat_map(|m| m.1.iter());
        let x_max = all().map(|p| p.0).filter(|v| v.is_finite()).fold(0.0f64, f64::max).max(0.1) * 1.05;
        for (k, area) in panels.iter().enumerate() {
            let value = |p: &(f64, f64, f64)| if k == 0 { p.1 } else { p.2 };
            // Log axis from the smallest error shown: floors of 0.01 cm and 0.001° keep exact pairs on the chart.
            let floor = if k == 0 { 0.01 } else { 0.001 };
            let y_max = all().map(value).filter(|v| v.is_finite()).fold(floor, f64::max) * 2.0;
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..x_max, (floor..y_max).log_scale())
                .map_err(de)?;
            chart
                .configure_mesh()
                .x_desc("True motion of the pair [m]")
                .y_desc(if k == 0 { "Translation error [cm]" } else { "Rotation error [deg]" })
                .x_label_formatter(&tick)
                .y_label_formatter(&tick)
                .axis_desc_style((FONT, 16))
                .label_style((FONT, 13))
                .max_light_lines(4)
                .light_line_style(RGBColor(238, 238, 238))
                .draw()
                .map_err(de)?;
            // The lost-pair bound (20 cm, 2°).
            let bound =
                if k == 0 { lodo_metrics::LOST_PAIR_T_M * 100.0 } else { lodo_metrics::LOST_PAIR_R_DEG };
            chart
                .draw_series(LineSeries::new([(0.0, bound), (x_max, bound)], BLACK.stroke_width(1)))
                .map_err(de)?
                .label("lost above")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.stroke_width(1)));
            for (i, (label, pts)) in self.methods.iter().enumerate() {
                let c = method_colour(i);
                chart
                    .draw_series(
                        pts.iter()
                            .filter(|p| p.0.is_finite() && value(p).is_finite())
                            .map(|p| Circle::new((p.0, value(p).max(floor)), 3, c.filled())),
                    )
                    .map_err(de)?
                    .label(label.as_str())
                    .legend(move |(x, y)| Circle::new((x + 12, y), 4, c.filled()));
            }
            draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 14)?;
        }
        root.present().map_err(de)
    }
}
