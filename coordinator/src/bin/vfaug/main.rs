//! The `vfaug` binary: glue. It parses the command line, turns the flags into the library's
//! option types (`flags.rs`), runs the command, and maps errors to exit codes (2 for
//! configuration and usage errors, 130 when interrupted, 1 for everything else).

mod flags;

use clap::Parser;
use flags::{BenchCommand, Cli, Command, PlotCommand};
use vfaug_coordinator::{self as lib, generate, serve, shard, studies, train};
use vfaug_protocol::Config;

fn run(command: Command) -> lib::Result<()> {
    match command {
        Command::Sim(a) => generate::sim::cmd(&a.into()),
        Command::Demos(a) => generate::demos::cmd(&a.into()),
        Command::Augment(a) => generate::augment::augment_cmd(&a.into()),
        Command::Generate(a) => shard::generate_cmd(&a.into()),
        Command::Merge(a) => shard::merge::merge_cmd(&a.into()),
        Command::Verify(a) => shard::verify::verify_cmd(&a.into()),
        Command::Serve(a) => serve::serve_cmd(&a.into()),
        Command::Submit(a) => serve::client::submit_cmd(&a.into()),
        Command::Status(a) => serve::client::status_cmd(&a.into()),
        Command::Cancel(a) => serve::client::cancel_cmd(&a.into()),
        Command::Inspect(a) => lib::dataset::inspect::inspect_cmd(&a.into()),
        Command::Export(a) => lib::dataset::export::export_cmd(&a.into()),
        Command::Train(a) => train::train_cmd(&a.into()),
        Command::Eval(a) => train::eval::eval_cmd(&a.into()),
        Command::Reproduce(a) => studies::reproduce_cmd(&a.into()),
        Command::Stress(a) => lib::faults::stress_cmd(&a.into()),
        Command::StressPolicy(a) => studies::stress_policy::stress_policy_cmd(&a.into()),
        Command::Plot { what } => match what {
            PlotCommand::Trajectories(a) => lib::dataset::figure::trajectories_cmd(&a.into()),
        },
        Command::Bench { what } => match what {
            BenchCommand::Sim(a) => lib::bench::sim(&a.into()),
            BenchCommand::Plan(a) => lib::bench::plan(&a.into()),
            BenchCommand::Field(a) => lib::bench::field(&a.into()),
            BenchCommand::Pool(a) => lib::bench::pool(&a.into()),
            BenchCommand::Render(a) => lib::bench::render::render(&a.into()),
            BenchCommand::Train(a) => lib::bench::train::train(&a.into()),
        },
        Command::DefaultConfig => {
            print!("{}", Config::default().to_toml_string());
            Ok(())
        }
    }
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli.command) {
        eprintln!("error: {}", e.chain());
        std::process::exit(e.exit_code());
    }
}
