//! The daemon's control channel: one JSON request line and one JSON response line per
//! connection on `serve.sock` (`submit`, `status`, `cancel`, `ping`). Requests only write job
//! directories and markers; the runner acts on them between units.

use super::Daemon;
use super::queue::{JobSpec, JobState, read_json, write_json};
use crate::Context;
use serde_json::json;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::sync::atomic::Ordering;
use std::time::Duration;
use vfaug_protocol::Config;
use vfaug_protocol::episodes::write_atomic;

impl Daemon {
    fn submit(&self, req: &serde_json::Value) -> crate::Result<serde_json::Value> {
        let toml = req["config_toml"]
            .as_str()
            .context("submit: no config_toml")?;
        let source = req["source"].as_str().unwrap_or("<submitted>").to_string();
        let cfg = Config::from_toml_str(toml, &source)?;
        let variant_s = req["variant"].as_str().unwrap_or("w-aug");
        let variant = crate::generate::plan::Variant::from_arg(variant_s).with_context(|| {
            format!("submit: unknown variant {variant_s:?} (expected w-aug, wo-aug or rnd)")
        })?;
        let seed = match &req["seed"] {
            serde_json::Value::Null => cfg.run.seed,
            v => v
                .as_u64()
                .context("submit: seed must be a non-negative integer")?,
        };
        let text = cfg.to_toml_string();
        let _g = self
            .shared
            .lock()
            .map_err(|_| crate::err!("state lock poisoned"))?;
        let n = self
            .job_ids()
            .last()
            .and_then(|l| l[1..].parse::<u64>().ok())
            .unwrap_or(0);
        let id = format!("j{:06}", n + 1);
        // Built under a hidden name and renamed: a job directory is complete or absent.
        let tmp = self.jobs.join(format!(".{id}.tmp"));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        write_atomic(&tmp.join("config.toml"), text.as_bytes())?;
        let spec = JobSpec {
            id: id.clone(),
            variant: variant.arg().into(),
            seed,
            config_sha256: crate::util::hash::sha256_hex(text.as_bytes()),
            source,
        };
        write_json(&tmp.join("job.json"), &spec)?;
        write_json(&tmp.join("state.json"), &JobState::new("queued"))?;
        std::fs::rename(&tmp, self.job_dir(&id)).with_context(|| format!("creating job {id}"))?;
        Ok(json!({"ok": true, "job": id, "variant": spec.variant, "seed": seed}))
    }

    fn describe(&self, id: &str) -> crate::Result<serde_json::Value> {
        let spec: JobSpec = read_json(&self.job_dir(id).join("job.json"))?;
        let st = self.state(id)?;
        let cancelling = (st.state == "queued" || st.state == "running") && self.cancelled(id);
        let mut j = json!({
            "job": id,
            "state": if cancelling { "cancelling" } else { st.state.as_str() },
            "variant": spec.variant,
            "seed": spec.seed,
            "config_sha256": spec.config_sha256,
            "source": spec.source,
        });
        if let Some(s) = &st.sha256 {
            j["sha256"] = json!(s);
        }
        if let Some(d) = &st.dataset {
            j["dataset"] = json!(d);
        }
        if let Some(e) = &st.error {
            j["error"] = json!(e);
        }
        if st.state == "done" {
            j["units_computed"] = json!(st.units_computed);
            j["units_replayed"] = json!(st.units_replayed);
        }
        if let Ok(sh) = self.shared.lock()
            && sh.progress.job.as_deref() == Some(id)
        {
            let p = &sh.progress;
            j["progress"] = json!({"phase": p.phase, "kept": p.kept, "want": p.want,
                "items": p.items, "units": p.units});
        }
        Ok(j)
    }

    fn status(&self, req: &serde_json::Value) -> crate::Result<serde_json::Value> {
        if let Some(id) = req["job"].as_str() {
            crate::ensure!(self.job_dir(id).join("job.json").exists(), "no job {id:?}");
            return Ok(json!({"ok": true, "jobs": [self.describe(id)?]}));
        }
        let jobs = self
            .job_ids()
            .iter()
            .map(|id| self.describe(id))
            .collect::<crate::Result<Vec<_>>>()?;
        Ok(json!({"ok": true, "jobs": jobs}))
    }

    fn cancel(&self, req: &serde_json::Value) -> crate::Result<serde_json::Value> {
        let id = req["job"].as_str().context("cancel: no job id")?;
        crate::ensure!(self.job_dir(id).join("job.json").exists(), "no job {id:?}");
        let _g = self
            .shared
            .lock()
            .map_err(|_| crate::err!("state lock poisoned"))?;
        let st = self.state(id)?;
        match st.state.as_str() {
            "queued" | "running" => {
                // The runner sees the marker between units (and before starting a job).
                write_atomic(&self.job_dir(id).join("cancel"), b"")?;
                Ok(json!({"ok": true, "job": id, "state": "cancelling"}))
            }
            s => crate::bail!("job {id} is {s}, nothing to cancel"),
        }
    }

    fn handle(&self, line: &str) -> serde_json::Value {
        let r = (|| -> crate::Result<serde_json::Value> {
            let req: serde_json::Value =
                serde_json::from_str(line).context("the request is not a JSON object")?;
            match req["op"].as_str() {
                Some("submit") => self.submit(&req),
                Some("status") => self.status(&req),
                Some("cancel") => self.cancel(&req),
                Some("ping") => Ok(json!({"ok": true, "pid": std::process::id()})),
                other => crate::bail!("unknown op {other:?} (submit, status, cancel, ping)"),
            }
        })();
        r.unwrap_or_else(|e| json!({"ok": false, "error": e.chain()}))
    }

    pub(super) fn listen(&self, listener: UnixListener) {
        while !self.stop.load(Ordering::SeqCst) {
            match listener.accept() {
                Ok((stream, _)) => {
                    if let Err(e) = self.connection(stream) {
                        crate::note!("vfaug serve: a client connection failed: {}", e.chain());
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Err(e) => {
                    crate::note!("vfaug serve: accept failed: {e}");
                    std::thread::sleep(Duration::from_millis(200));
                }
            }
        }
    }

    fn connection(&self, stream: UnixStream) -> crate::Result<()> {
        stream.set_nonblocking(false)?;
        stream.set_read_timeout(Some(Duration::from_secs(10)))?;
        let mut line = String::new();
        // One request line, at most 16 MiB (a configuration is a few KiB).
        BufReader::new(std::io::Read::take(&stream, 16 << 20)).read_line(&mut line)?;
        let resp = self.handle(line.trim());
        let mut w = &stream;
        writeln!(w, "{}", serde_json::to_string(&resp)?)?;
        w.flush()?;
        Ok(())
    }
}
