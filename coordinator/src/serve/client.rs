//! The clients of a running `vfaug serve`: `submit`, `status`, `cancel`, over its Unix socket.

use super::{SOCKET, state_dir};
use crate::Context;
use serde_json::json;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::Duration;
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

/// Options of `vfaug status`.
#[derive(Debug, Clone)]
pub struct StatusOptions {
    /// One job (default: all).
    pub job: Option<String>,
    /// The daemon's state directory.
    pub state_dir: Option<std::path::PathBuf>,
}

/// Options of `vfaug cancel`.
#[derive(Debug, Clone)]
pub struct CancelOptions {
    /// The job to cancel.
    pub job: String,
    /// The daemon's state directory.
    pub state_dir: Option<std::path::PathBuf>,
}

/// Sends one request to the daemon on `dir` and returns its response (an error if `ok` is
/// false).
pub fn request(dir: &Path, req: &serde_json::Value) -> crate::Result<serde_json::Value> {
    let sock = dir.join(SOCKET);
    let stream = UnixStream::connect(&sock).with_context(|| {
        format!(
            "no vfaug serve is listening on {} (start one with `vfaug serve --state-dir {}`)",
            sock.display(),
            dir.display()
        )
    })?;
    stream.set_read_timeout(Some(Duration::from_secs(30)))?;
    let mut w = &stream;
    writeln!(w, "{}", serde_json::to_string(req)?)?;
    w.flush()?;
    let mut line = String::new();
    BufReader::new(&stream)
        .read_line(&mut line)
        .context("reading the daemon's response")?;
    let resp: serde_json::Value = serde_json::from_str(line.trim())
        .with_context(|| format!("the daemon's response is not JSON: {line:?}"))?;
    if resp["ok"] != true {
        crate::bail!(
            "{}",
            resp["error"]
                .as_str()
                .unwrap_or("the daemon refused the request")
        );
    }
    Ok(resp)
}

/// The `vfaug submit` command.
pub fn submit_cmd(
    args: &SubmitOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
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

/// The `vfaug status` command.
pub fn status_cmd(
    args: &StatusOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let dir = state_dir(args.state_dir.as_deref())?;
    let mut req = json!({"op": "status"});
    if let Some(j) = &args.job {
        req["job"] = json!(j);
    }
    let resp = request(&dir, &req)?;
    for j in resp["jobs"].as_array().into_iter().flatten() {
        let mut line = format!(
            "{} {:<9} {} seed {}",
            j["job"].as_str().unwrap_or("?"),
            j["state"].as_str().unwrap_or("?"),
            j["variant"].as_str().unwrap_or("?"),
            j["seed"]
        );
        if let Some(p) = j.get("progress") {
            line += &format!(
                "  {} {}/{} kept, {} items, {} units",
                p["phase"].as_str().unwrap_or(""),
                p["kept"],
                p["want"],
                p["items"],
                p["units"]
            );
        }
        if let Some(s) = j["sha256"].as_str() {
            line += &format!("  sha256 {}", s.get(..12).unwrap_or(s));
        }
        if let Some(e) = j["error"].as_str() {
            line += &format!("  error: {e}");
        }
        rep.line(line.to_string());
    }
    rep.json(&resp);
    Ok(())
}

/// The `vfaug cancel` command.
pub fn cancel_cmd(
    args: &CancelOptions,
    rep: &mut dyn crate::util::report::Report,
) -> crate::Result<()> {
    let dir = state_dir(args.state_dir.as_deref())?;
    let resp = request(&dir, &json!({"op": "cancel", "job": args.job}))?;
    rep.line(format!(
        "job {}: {}",
        args.job,
        resp["state"].as_str().unwrap_or("?")
    ));
    rep.json(&resp);
    Ok(())
}
