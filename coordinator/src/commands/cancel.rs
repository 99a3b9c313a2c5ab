//! `vfaug cancel`: cancels a queued or running job of `vfaug serve`.

use crate::serve::client::request;
use crate::serve::state_dir;
use serde_json::json;

/// Options of `vfaug cancel`.
#[derive(Debug, Clone)]
pub struct CancelOptions {
    /// The job to cancel.
    pub job: String,
    /// The daemon's state directory.
    pub state_dir: Option<std::path::PathBuf>,
}

/// The `vfaug cancel` command.
pub fn run(args: &CancelOptions, rep: &mut dyn crate::util::report::Report) -> crate::Result<()> {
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
