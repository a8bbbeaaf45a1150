//! One module per subcommand.

pub mod corpus;
pub mod dataset;
pub mod eval;
pub mod floor;
pub mod inspect;
pub mod map;
pub mod odometry;
pub mod preprocess;
pub mod scans;
pub mod sensor;
pub mod simulate;
pub mod train;
pub mod viewer;

/// `--kitti DIR [--sequences 00,04]`, shared by the commands that work on several sequences of a dataset.
#[derive(clap::Args)]
pub struct DatasetArgs {
    /// Dataset root (holds `sequences/` and optionally `poses/`).
    #[arg(long)]
    pub kitti: std::path::PathBuf,
    /// Comma-separated sequence ids; default: every sequence found.
    #[arg(long, value_delimiter = ',')]
    pub sequences: Vec<String>,
    #[command(flatten)]
    pub correction: KittiCorrection,
}

/// `--kitti-vertical-correction-deg DEG`: the elevation correction of real KITTI scans.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct KittiCorrection {
    /// Raise every scan point's elevation by this many degrees as it is read (KITTI sequences only). Real KITTI
    /// scans lie about 0.205° too low (the HDL-64E intrinsic calibration error found by IMLS-SLAM; KISS-ICP
    /// corrects it too); simulated sequences have no such error, so the default is 0 (docs/model.md).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub kitti_vertical_correction_deg: f64,
}

/// `--vertical-slide [--slide-reference PLANE] [--slide-steepness COS]`: the front end's vertical slide, for the
/// commands that make MKP datasets (`lodo preprocess`, `lodo corpus`).
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct SlideArgs {
    /// Slide MKPs on steep surfaces to the height of their frame-i point (`FrontEndConfig::vertical_slide`, against
    /// the MKPs' pitch bias: the front end of the shipped model and of `lodonet-kabsch`; docs/model.md).
    #[arg(long)]
    pub vertical_slide: bool,
    /// What the vertical slide levels against: `ground` (each scan's fitted ground plane) or `sensor` (the
    /// LiDAR's xy plane, what the slide levelled against before `ground` existed).
    #[arg(long, default_value = "ground", requires = "vertical_slide")]
    pub slide_reference: lodo_mkp::SlideReference,
    /// The least steepness of a surface the slide moves points on: |cos| of the angle between a point's column
    /// tangent and the plane's normal, in (0, 1] (`FrontEndConfig::slide_steepness`). Default: the front end's,
    /// 0.8 (about 37° from vertical); 0.15 slides shallower surfaces too (docs/model.md).
    #[arg(long, requires = "vertical_slide")]
    pub slide_steepness: Option<f32>,
}

impl SlideArgs {
    /// `config` with these slide settings (its own steepness bound unless one was given).
    pub fn apply(&self, mut config: lodo_mkp::FrontEndConfig) -> lodo_mkp::FrontEndConfig {
        let steepness = self.slide_steepness.unwrap_or(config.slide_steepness);
        lodo::Slide { on: self.vertical_slide, reference: self.slide_reference, steepness }
            .apply(&mut config);
        config
    }
}

impl KittiCorrection {
    /// Open sequence `id` of the dataset at `root` with the correction applied to every scan it reads.
    pub fn open(&self, root: &std::path::Path, id: &str) -> anyhow::Result<lodo_kitti::Sequence> {
        use anyhow::Context;
        let deg = self.kitti_vertical_correction_deg;
        if !(deg.is_finite() && deg.abs() <= 5.0) {
            anyhow::bail!("--kitti-vertical-correction-deg must be within ±5°, got {deg}");
        }
        let mut seq = lodo_kitti::Sequence::open(root, id)
            .with_context(|| format!("opening sequence {id} of {}", root.display()))?;
        seq.set_vertical_correction_rad(deg.to_radians());
        Ok(seq)
    }
}

impl DatasetArgs {
    /// The sequences asked for, or every sequence of the dataset when none was named.
    pub fn ids(&self) -> anyhow::Result<Vec<String>> {
        use anyhow::Context;
        if self.sequences.is_empty() {
            lodo_kitti::list_sequences(&self.kitti)
                .with_context(|| format!("listing sequences of {}", self.kitti.display()))
        } else {
            Ok(self.sequences.clone())
        }
    }

    /// Open sequence `id` (with the vertical correction asked for).
    pub fn open(&self, id: &str) -> anyhow::Result<lodo_kitti::Sequence> {
        self.correction.open(&self.kitti, id)
    }
}
