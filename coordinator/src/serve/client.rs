//! The clients of a running `vfaug serve`: `submit`, `status`, `cancel`, over its Unix socket.

use super::SOCKET;
use crate::Context;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::Duration;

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
