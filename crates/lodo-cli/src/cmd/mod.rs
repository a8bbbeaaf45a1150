//! One module per subcommand.

pub mod dataset;
pub mod eval;
pub mod inspect;
pub mod odometry;
pub mod preprocess;
pub mod simulate;
pub mod train;
