//! One module per subcommand.

pub mod dataset;
pub mod odometry;
pub mod eval;
pub mod train;
pub mod simulate;
