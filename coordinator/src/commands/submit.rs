//! `vfaug submit`: queues a job with a running `vfaug serve`.

use crate::serve::client::request;
use crate::serve::state_dir;
use serde_json::json;
use vfaug_protocol::Config;

/// Options of `vfaug submit`.
#[derive(Debug, Clone)]
pub struct SubmitOptions {
    /// The job: a configuration file, as `vfaug generate --config` takes.
    pub job: std::path::PathBuf,
    /// Which dataset.
    pub variant: crate::generate::plan::Variant,
    /// Run seed (default: the configuration's `run.seed`).
    pub seed: Option<u64>,
    /// The daemon's state directory.
    pub state_dir: Option<std::path::PathBuf>,
}

/// The `vfaug submit` command.
pub fn run(args: &SubmitOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
    // Checked here first, so a bad file fails with the configuration error's exit code.
    let cfg = Config::load(&args.job)?;
    let dir = state_dir(args.state_dir.as_deref())?;
    let resp = request(
        &dir,
        &json!({
            "op": "submit",
            "config_toml": cfg.to_toml_string(),
            "variant": args.variant.arg(),
            "seed": args.seed,
            "source": args.job.display().to_string(),
        }),
    )?;
    rep.line(format!(
        "submitted {} as job {} ({}, seed {})",
        args.job.display(),
        resp["job"].as_str().unwrap_or("?"),
        resp["variant"].as_str().unwrap_or("?"),
        resp["seed"]
    ));
    rep.json(&resp);
    Ok(())
}
