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
}
