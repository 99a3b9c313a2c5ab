//! The `vfaug` binary: parses the command line and maps errors to exit codes
//! (2 for configuration errors, 1 for everything else).

use clap::Parser;
use vfaug_coordinator::cli::{BenchCommand, Cli, Command};
use vfaug_coordinator::{EXIT_CONFIG, bench, demos, sim};
use vfaug_protocol::{Config, ConfigError};

fn main() {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Sim(a) => sim::cmd(a),
        Command::Demos(a) => demos::cmd(a),
        Command::Bench { what } => match what {
            BenchCommand::Sim(a) => bench::sim(a),
            BenchCommand::Plan(a) => bench::plan(a),
        },
        Command::DefaultConfig => {
            print!("{}", Config::default().to_toml_string());
            Ok(())
        }
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        let code = if e.downcast_ref::<ConfigError>().is_some() {
            EXIT_CONFIG
        } else {
            1
        };
        std::process::exit(code);
    }
}
