//! `vfaug status`: the jobs of a running `vfaug serve`, their state, progress and results.

use crate::serve::client::request;
use crate::serve::state_dir;
use serde_json::json;

/// Options of `vfaug status`.
#[derive(Debug, Clone)]
pub struct StatusOptions {
    /// One job (default: all).
    pub job: Option<String>,
    /// The daemon's state directory.
    pub state_dir: Option<std::path::PathBuf>,
}

/// The `vfaug status` command.
pub fn run(args: &StatusOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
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
