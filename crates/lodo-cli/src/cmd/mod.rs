//! One module per subcommand.

pub mod corpus;
pub mod dataset;
pub mod eval;
pub mod floor;
pub mod inspect;
pub mod odometry;
pub mod preprocess;
pub mod scans;
pub mod simulate;
pub mod train;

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
    /// corrects it too); simulated sequences have no such error, so the default is 0 (docs/frontend.md).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub kitti_vertical_correction_deg: f64,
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
