//! The `vfaug` binary: parses the command line and maps errors to exit codes
//! (2 for configuration errors, 1 for everything else).

use clap::Parser;
use vfaug_coordinator::cli::{BenchCommand, Cli, Command, PlotCommand};
use vfaug_coordinator::generate::{demos, sim, variant as augment};
use vfaug_coordinator::train as policies;
use vfaug_coordinator::util::plot;
use vfaug_coordinator::{EXIT_CONFIG, bench, serve, shard};
use vfaug_protocol::{Config, ConfigError};

fn main() {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Sim(a) => sim::cmd(a),
        Command::Demos(a) => demos::cmd(a),
        Command::Augment(a) => augment::augment_cmd(a),
        Command::Generate(a) => augment::generate_cmd(a),
        Command::Merge(a) => shard::merge_cmd(a),
        Command::Verify(a) => shard::verify_cmd(a),
        Command::Serve(a) => serve::serve_cmd(a),
        Command::Submit(a) => serve::submit_cmd(a),
        Command::Status(a) => serve::status_cmd(a),
        Command::Cancel(a) => serve::cancel_cmd(a),
        Command::Inspect(a) => vfaug_coordinator::dataset::mcap::inspect_cmd(a),
        Command::Export(a) => vfaug_coordinator::dataset::export::export_cmd(a),
        Command::Train(a) => policies::train_cmd(a),
        Command::Eval(a) => policies::eval_cmd(a),
        Command::Reproduce(a) => policies::reproduce_cmd(a),
        Command::Stress(a) => vfaug_coordinator::faults::stress_cmd(a),
        Command::StressPolicy(a) => vfaug_coordinator::studies::stress_policy::stress_policy_cmd(a),
        Command::Plot { what } => match what {
            PlotCommand::Trajectories(a) => plot::trajectories_cmd(a),
        },
        Command::Bench { what } => match what {
            BenchCommand::Sim(a) => bench::sim(a),
            BenchCommand::Plan(a) => bench::plan(a),
            BenchCommand::Field(a) => bench::field(a),
            BenchCommand::Pool(a) => bench::pool(a),
            BenchCommand::Render(a) => bench::render(a),
            BenchCommand::Train(a) => bench::train(a),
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
        } else if e
            .downcast_ref::<vfaug_coordinator::exec::pool::Interrupted>()
            .is_some()
        {
            130
        } else {
            1
        };
        std::process::exit(code);
    }
}
