//! Where a command's results go. The library hands its result lines and its JSON summary to a
//! [`Report`]; the binary's report prints them (the JSON only with `--json`, as the last line of
//! stdout). Lines are handed over as they come, so a study that runs for an hour shows each table
//! row when it is measured. [`Kept`] keeps them instead, for callers that want the values.

/// A sink for a command's results.
pub trait Report {
    /// One result line for the reader.
    fn line(&mut self, s: String);
    /// The command's JSON summary (the last one given is the command's).
    fn json(&mut self, v: &serde_json::Value);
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
