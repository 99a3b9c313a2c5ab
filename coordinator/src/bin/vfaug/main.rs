//! The `vfaug` binary: glue. It parses the command line, resolves the flags into the library's
//! options once (`flags/resolve.rs`), runs the command, prints what it reports (results on
//! stdout, progress notes on stderr), and maps errors to exit codes (2 for configuration and
//! usage errors, 130 when interrupted, 1 for everything else).

mod flags;

use clap::Parser;
use flags::{BenchCommand, Cli, Command, PlotCommand, Resolve};
use vfaug_coordinator as lib;
use vfaug_coordinator::util::report::Report;
use vfaug_protocol::Config;

fn run(command: Command, rep: &mut dyn Report) -> lib::Result<()> {
    use lib::commands::{self as cmd, bench};
    match command {
        Command::Sim(a) => cmd::sim::run(&a.resolve()?, rep),
        Command::Demos(a) => cmd::demos::run(&a.resolve()?, rep),
        Command::Augment(a) => cmd::augment::run(&a.resolve()?, rep),
        Command::Generate(a) => cmd::generate::run(&a.resolve()?, rep),
        Command::Merge(a) => cmd::merge::run(&a.resolve()?, rep),
        Command::Verify(a) => cmd::verify::run(&a.resolve()?, rep),
        Command::Clean(a) => cmd::clean::run(&a.resolve()?, rep),
        Command::Serve(a) => cmd::serve::run(&a.resolve()?),
        Command::Submit(a) => cmd::submit::run(&a.resolve()?, rep),
        Command::Status(a) => cmd::status::run(&a.resolve()?, rep),
        Command::Cancel(a) => cmd::cancel::run(&a.resolve()?, rep),
        Command::Inspect(a) => cmd::inspect::run(&a.resolve()?, rep),
        Command::Export(a) => cmd::export::run(&a.resolve()?, rep),
        Command::Train(a) => cmd::train::run(&a.resolve()?, rep),
        Command::Eval(a) => cmd::eval::run(&a.resolve()?, rep),
        Command::Reproduce(a) => cmd::reproduce::run(&a.resolve()?, rep),
        Command::Stress(a) => cmd::stress::run(&a.resolve()?, rep),
        Command::StressPolicy(a) => cmd::stress_policy::run(&a.resolve()?, rep),
        Command::Plot { what } => match what {
            PlotCommand::Trajectories(a) => cmd::plot::run(&a.resolve()?, rep),
        },
        Command::Bench { what } => match what {
            BenchCommand::Sim(a) => bench::sim::run(&a.resolve()?, rep),
            BenchCommand::Plan(a) => bench::plan::run(&a.resolve()?, rep),
            BenchCommand::Field(a) => bench::field::run(&a.resolve()?, rep),
            BenchCommand::Pool(a) => bench::pool::run(&a.resolve()?, rep),
            BenchCommand::Generate(a) => bench::generate::run(&a.resolve()?, rep),
            BenchCommand::Render(a) => bench::render::run(&a.resolve()?, rep),
            BenchCommand::Train(a) => bench::train::run(&a.resolve()?, rep),
        },
        Command::DefaultConfig(a) => {
            use vfaug_protocol::config_reference as reference;
            match (a.commented, a.markdown) {
                (true, _) => print!("{}", reference::commented_toml()),
                (_, true) => print!("{}", reference::markdown()),
                _ => print!("{}", Config::default().to_toml_string()),
            }
            Ok(())
        }
        Command::Man => {
            use clap::CommandFactory;
            use std::io::Write;
            let mut page = Vec::new();
            clap_mangen::Man::new(Cli::command())
                .render(&mut page)
                .map_err(|e| lib::Error::msg(format!("rendering the manual page: {e}")))?;
            match std::io::stdout().write_all(&page) {
                Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                    Err(lib::Error::msg(format!("writing the manual page: {e}")))
                }
                _ => Ok(()),
            }
        }
        Command::Completions { shell } => {
            use clap::CommandFactory;
            use std::io::Write;
            // Into a buffer first: clap_complete panics on a closed pipe (`| head`).
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "vfaug", &mut script);
            match std::io::stdout().write_all(&script) {
                Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(lib::Error::msg(
                    format!("writing the completion script: {e}"),
                )),
                _ => Ok(()),
            }
        }
    }
}

/// The command's results on stdout: lines as they come, the JSON summary as the last line when
/// `--json` asked for it.
struct Stdout {
    json: bool,
    summary: Option<serde_json::Value>,
}

impl Report for Stdout {
    fn line(&mut self, s: String) {
        print_line(&s);
    }

    fn json(&mut self, v: &serde_json::Value) {
        self.summary = Some(v.clone());
    }
}

/// Prints a line to stdout. A reader that went away (`vfaug … | head`) is not an error of the
/// run: the output is dropped and the run goes on to its end, so nothing it writes is left half
/// done (println! would panic there).
fn print_line(s: &str) {
    use std::io::Write;
    static GONE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    if GONE.load(std::sync::atomic::Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{s}").and_then(|()| out.flush()) {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("error: writing to stdout: {e}");
        }
        GONE.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

fn main() {
    // In front of iceoryx2's handler, for every command: outside the parts of a run that poll
    // for a signal (the pool, dataset writing, in-process items), SIGINT/SIGTERM end the
    // process as they would without a handler, instead of being swallowed.
    lib::util::signal::install();
    // The library's progress notes (a shard's index, on-policy rounds, the service's job
    // events) go to stderr.
    lib::util::report::set_note_sink(|s| eprintln!("{s}"));
    let cli = Cli::parse();
    let mut out = Stdout {
        json: cli.command.json(),
        summary: None,
    };
    if let Err(e) = run(cli.command, &mut out) {
        eprintln!("error: {}", e.chain());
        std::process::exit(e.exit_code());
    }
    if let (true, Some(v)) = (out.json, &out.summary) {
        match serde_json::to_string(v) {
            Ok(line) => print_line(&line),
            Err(e) => {
                eprintln!("error: encoding the JSON summary: {e}");
                std::process::exit(1);
            }
        }
    }
}
