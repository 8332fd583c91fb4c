//! `gaitcast`: the gait-lab dashboard server and its command-line tools.
//!
//! With no subcommand it runs `gaitcast serve`: the dashboard on 127.0.0.1:8080 fed by
//! emulated devices.

use clap::{Parser, Subcommand};

use gaitcast::cmd_bench;
mod cmd_devices;
mod cmd_eval;
mod cmd_experiments;
mod cmd_export;
mod cmd_import;
use gaitcast::cmd_serve;
use gaitcast::cmd_soak;
mod cmd_simulate;
mod cmd_train;

/// Live prediction of walking biomechanics from tibia IMUs and pressure shoes.
#[derive(Parser)]
#[command(name = "gaitcast", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the dashboard (default: 127.0.0.1:8080, emulated devices).
    Serve(cmd_serve::Args),
    /// List serial ports and identify the gaitcast devices that answer.
    Devices(cmd_devices::Args),
    /// Run emulated devices on pty pairs, or write an emulated recording with --record.
    Simulate(cmd_simulate::Args),
    /// Turn third-party CSV recordings into gaitcast recordings.
    Import(cmd_import::Args),
    /// Train a model file from recordings.
    Train(cmd_train::Args),
    /// Write a recorded session as CSV, MCAP, C3D, OpenSim .sto or zip.
    Export(cmd_export::Args),
    /// Evaluate the phase methods on held-out recordings.
    Eval(cmd_eval::Args),
    /// Reproduce the thesis' condition experiments and the model-library experiments on the emulator.
    Experiments(cmd_experiments::Args),
    /// Measure pipeline latency (pty byte to websocket message).
    Bench(cmd_bench::Args),
    /// Record an hour of emulated data, download it in every format, kill -9 while recording:
    /// the memory and data-loss figures of BENCHMARKS.md.
    Soak(cmd_soak::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => cmd_serve::run(cmd_serve::Args::default()),
        Some(Command::Serve(a)) => cmd_serve::run(a),
        Some(Command::Devices(a)) => cmd_devices::run(a),
        Some(Command::Simulate(a)) => cmd_simulate::run(a),
        Some(Command::Import(a)) => cmd_import::run(a),
        Some(Command::Train(a)) => cmd_train::run(a),
        Some(Command::Export(a)) => cmd_export::run(a),
        Some(Command::Eval(a)) => cmd_eval::run(a),
        Some(Command::Bench(a)) => cmd_bench::run(a),
        Some(Command::Soak(a)) => cmd_soak::run(a),
        Some(Command::Experiments(a)) => cmd_experiments::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("gaitcast: error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
