//! Where a command's results go. The library hands its result lines and its JSON summary to a
//! [`Report`]; the binary's report prints them (the JSON only with `--json`, as the last line of
//! stdout). Lines are handed over as they come, so a study that runs for an hour shows each table
//! row when it is measured. [`Kept`] keeps them instead, for callers that want the values.
//!
//! Progress notes (a shard's index, an on-policy round, a daemon's job events) come from deep in
//! a run, on any thread, and go to stderr: the library hands them to [`note`], and the process's
//! note sink (installed once by the binary with [`set_note_sink`]; none by default, so a library
//! user such as the Python package sees nothing) writes them. No other library code prints.

/// A sink for a command's results.
pub trait Report {
    /// One result line for the reader.
    fn line(&mut self, s: String);
    /// The command's JSON summary (the last one given is the command's).
    fn json(&mut self, v: &serde_json::Value);
}

/// A process's note sink.
type NoteSink = Box<dyn Fn(&str) + Send + Sync>;

/// Where [`note`] sends progress notes (none until [`set_note_sink`]).
static NOTE_SINK: std::sync::OnceLock<NoteSink> = std::sync::OnceLock::new();

/// Installs the process's note sink; the first one installed stays (later calls are ignored,
/// and say so by returning `false`).
pub fn set_note_sink(sink: impl Fn(&str) + Send + Sync + 'static) -> bool {
    NOTE_SINK.set(Box::new(sink)).is_ok()
}

/// A progress note for stderr, through the process's note sink. Callers that honour `--quiet`
/// check it before they note.
pub fn note(s: impl std::fmt::Display) {
    if let Some(sink) = NOTE_SINK.get() {
        sink(&s.to_string());
    }
}

/// [`note`] with `format!`'s arguments: `crate::note!("shard {i} of {n}")`.
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {
        $crate::util::report::note(format_args!($($arg)*))
    };
}

/// A report kept in memory.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Kept {
    /// The lines, in order.
    pub lines: Vec<String>,
    /// The last JSON summary.
    pub json: Option<serde_json::Value>,
}

impl Report for Kept {
    fn line(&mut self, s: String) {
        self.lines.push(s);
    }

    fn json(&mut self, v: &serde_json::Value) {
        self.json = Some(v.clone());
    }
}

/// A report that drops everything (a command run for its files only).
#[derive(Debug, Default, Clone, Copy)]
pub struct Discard;

impl Report for Discard {
    fn line(&mut self, _: String) {}

    fn json(&mut self, _: &serde_json::Value) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kept_report_keeps_lines_in_order_and_the_last_summary() {
        let mut k = Kept::default();
        let r: &mut dyn Report = &mut k;
        r.line("a".into());
        r.json(&serde_json::json!({"n": 1}));
        r.line("b".into());
        r.json(&serde_json::json!({"n": 2}));
        assert_eq!(k.lines, ["a", "b"]);
        assert_eq!(k.json, Some(serde_json::json!({"n": 2})));
    }
}
