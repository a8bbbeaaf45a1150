//! `lodo`: LiDAR odometry after LodoNet (Zheng et al.), from the command line.
//!
//! Each subcommand lives in its own module under `cmd/` and is a thin layer over the library crates: argument
//! parsing, progress bars, summaries, and turning typed library errors into messages (anyhow lives here only).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;

/// LiDAR odometry after LodoNet: range images, SIFT keypoint matching, PointNet regression.
#[derive(Parser)]
#[command(name = "lodo", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate many varied worlds and keep only their MKP datasets: a training corpus in one streaming pass.
    Corpus(cmd::corpus::Args),
    /// Check a KITTI-layout dataset folder and summarise its sequences.
    Dataset(cmd::dataset::Args),
    /// KITTI odometry metrics (devkit t_rel / r_rel, RPE, ATE): table, metrics.json and plots.
    Eval(cmd::eval::Args),
    /// Write PNGs of the front end's stages and the matches of a frame pair.
    Inspect(cmd::inspect::Args),
    /// Run the front end over whole sequences and write MKP datasets (safetensors).
    Preprocess(cmd::preprocess::Args),
    /// The MKPs' ceiling: oracle selection (ground-truth residual, or another trajectory's) + Kabsch, its drift and bias.
    MkpFloor(cmd::floor::Args),
    /// Estimate a trajectory: MKP RANSAC, linearized, ICP variants, GICP, hybrid, or LodoNet (--model RUN_DIR).
    Odometry(cmd::odometry::Args),
    /// Simulate KITTI-layout LiDAR sequences with exact poses and SemanticKITTI labels.
    Simulate(cmd::simulate::Args),
    /// Train LodoNet's selection, rotation and translation networks on MKP datasets.
    Train(cmd::train::Args),
}

fn main() -> ExitCode {
    // `lodo mkp-floor … | head`: end quietly when the reader goes away, as Unix tools do, instead of panicking in
    // `println!` (Rust ignores SIGPIPE by default).
    sigpipe::reset();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Corpus(args) => cmd::corpus::run(args),
        Command::Dataset(args) => cmd::dataset::run(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Inspect(args) => cmd::inspect::run(args),
        Command::Preprocess(args) => cmd::preprocess::run(args),
        Command::MkpFloor(args) => cmd::floor::run(args),
        Command::Odometry(args) => cmd::odometry::run(args),
        Command::Simulate(args) => cmd::simulate::run(args),
        Command::Train(args) => cmd::train::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("lodo: error: {}", error_chain(&err));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes joined by ": ", like anyhow's `{:#}`, but without a cause whose text the message
/// before it already ends with: the library errors print their source themselves (`path: os error`), so that
/// they read whole on their own, and would otherwise show it twice here.
fn error_chain(err: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if out.ends_with(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}
