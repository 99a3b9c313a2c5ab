//! The pool worker process, started by the coordinator (`vfaug generate`, `vfaug demos`, ...).
//! Not meant to be run by hand; `vfaug-worker --version` prints the wire and layout versions.

use std::process::ExitCode;
use vfaug_worker::pool_worker::{WorkerArgs, run};

fn parse() -> Result<Option<WorkerArgs>, String> {
    let mut it = std::env::args().skip(1);
    let mut get = std::collections::HashMap::new();
    while let Some(k) = it.next() {
        if k == "--version" {
            return Ok(None);
        }
        let key = k
            .strip_prefix("--")
            .ok_or_else(|| format!("unexpected argument {k:?}"))?
            .to_string();
        let v = it.next().ok_or_else(|| format!("--{key} needs a value"))?;
        get.insert(key, v);
    }
    let s = |k: &str| get.get(k).cloned().ok_or_else(|| format!("missing --{k}"));
    let n = |k: &str| -> Result<u64, String> {
        s(k)?.parse::<u64>().map_err(|e| format!("--{k}: {e}"))
    };
    Ok(Some(WorkerArgs {
        run_id: u64::from_str_radix(&s("run")?, 16).map_err(|e| format!("--run: {e}"))?,
        prefix: s("prefix")?,
        slot: n("slot")? as usize,
        generation: n("generation")? as u32,
        config: s("config")?.into(),
        parent: n("parent")? as u32,
        slots: n("slots")? as usize,
        shard_size: n("shard-size")? as usize,
        result_buffer: n("result-buffer")? as usize,
    }))
}

fn main() -> ExitCode {
    // Workers of a pool die and are replaced by design; iceoryx2's warnings about cleaning up
    // after dead nodes are noise here (IOX2_LOG_LEVEL still overrides).
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    match parse() {
        Ok(None) => {
            println!(
                "vfaug-worker {} (wire v{}, layout v{})",
                env!("CARGO_PKG_VERSION"),
                vfaug_protocol::wire::WIRE_VERSION,
                vfaug_protocol::LAYOUT_VERSION
            );
            ExitCode::SUCCESS
        }
        Ok(Some(args)) => {
            let slot = args.slot;
            match run(args) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("vfaug-worker {slot}: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Err(e) => {
            eprintln!("vfaug-worker: {e} (this binary is started by vfaug, not by hand)");
            ExitCode::from(2)
        }
    }
}
