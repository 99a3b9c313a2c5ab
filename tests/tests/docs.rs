//! The user documentation names only what exists: every `vfaug COMMAND` in a code span or a
//! code block is a command of the binary, every `--flag` after it is one of that command's flags,
//! a bare `--flag` span is a flag of some command, and every configuration field (`task.cube.size`,
//! `[dataset] demos`, a `[section]` + `key = value` in a TOML block) is a field of the
//! configuration. The binary's own `--help` is the truth for commands and flags, the
//! configuration reference (`vfaug_protocol::config_reference`) for fields.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use vfaug_tests::bin;

/// The pages a user reads (the experiment records under `docs/records/` are not among them:
/// they name the flags of the commit they ran on).
fn user_pages(root: &Path) -> Vec<PathBuf> {
    let mut pages = vec![
        root.join("README.md"),
        root.join("ARCHITECTURE.md"),
        root.join("deploy/README.md"),
        root.join("python/README.md"),
    ];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("docs/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    pages.extend(docs);
    pages.retain(|p| p.exists());
    pages
}

/// Every command path of the binary (`["generate"]`, `["bench", "pool"]`) with its flags, read
/// from `--help`, recursively.
fn commands() -> BTreeMap<Vec<String>, BTreeSet<String>> {
    fn help(path: &[String]) -> String {
        let o = Command::new(bin("vfaug"))
            .args(path)
            .arg("--help")
            .output()
            .expect("run vfaug --help");
        assert!(o.status.success(), "vfaug {path:?} --help failed");
        String::from_utf8_lossy(&o.stdout).into_owned()
    }
    fn visit(path: Vec<String>, out: &mut BTreeMap<Vec<String>, BTreeSet<String>>) {
        let text = help(&path);
        let mut flags = BTreeSet::new();
        let mut subs = Vec::new();
        let mut in_commands = false;
        for line in text.lines() {
            if line.starts_with("Commands:") {
                in_commands = true;
                continue;
            }
            if !line.starts_with(' ') {
                in_commands = false;
            }
            let t = line.trim_start();
            if in_commands && line.starts_with("  ") && !line.starts_with("   ") {
                if let Some(name) = t.split_whitespace().next()
                    && name != "help"
                {
                    subs.push(name.to_string());
                }
                continue;
            }
            // `  -q, --quiet`, `      --workers <N>`
            let t = t.strip_prefix("-").map_or(t, |_| {
                t.split_once(", ").map_or(
                    t,
                    |(short, rest)| {
                        if short.len() == 2 { rest } else { t }
                    },
                )
            });
            if let Some(rest) = t.strip_prefix("--") {
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                    .collect();
                if !name.is_empty() {
                    flags.insert(name);
                }
            }
        }
        out.insert(path.clone(), flags);
        for s in subs {
            let mut p = path.clone();
            p.push(s);
            visit(p, out);
        }
    }
    let mut out = BTreeMap::new();
    visit(Vec::new(), &mut out);
    out
}

/// Every field and section path of the configuration (`task`, `task.cube`, `task.cube.size`).
fn config_paths() -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for s in vfaug_protocol::config_reference::sections() {
        if !s.path.is_empty() {
            out.insert(s.path.clone());
        }
        for f in s.fields {
            out.insert(f.path);
        }
    }
    out
}

/// The code of a page, line by line: inline code spans and the lines of fenced blocks (with the
/// block's language), each with its line number.
fn code_of(text: &str) -> Vec<(usize, String, Option<String>)> {
    let mut out = Vec::new();
    let mut fence: Option<String> = None;
    let mut pending = String::new();
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let t = line.trim_start();
        if let Some(lang) = t.strip_prefix("```") {
            fence = match fence {
                Some(_) => None,
                None => Some(lang.trim().to_string()),
            };
            continue;
        }
        if let Some(lang) = &fence {
            // A shell line continued with `\` is one command.
            if let Some(head) = line.strip_suffix('\\') {
                pending.push_str(head);
                pending.push(' ');
                continue;
            }
            pending.push_str(line);
            out.push((n, std::mem::take(&mut pending), Some(lang.clone())));
            continue;
        }
        let mut rest = line;
        while let Some(a) = rest.find('`') {
            let ticks = rest[a..].chars().take_while(|&c| c == '`').count();
            let after = &rest[a + ticks..];
            let close = "`".repeat(ticks);
            let Some(b) = after.find(&close) else { break };
            out.push((n, after[..b].to_string(), None));
            rest = &after[b + ticks..];
        }
    }
    out
}

/// A code span's words, with table escapes and punctuation that is not part of a name removed.
/// Shell separators (`|`, `;`, `&&`) stay as words of their own, environment assignments
/// (`VFAUG_WORKER=/x vfaug …`) and a shell comment (` # …`) are dropped, and `--a/--b` is two
/// words.
fn words(code: &str) -> Vec<String> {
    let code = code.replace("\\|", " ");
    let code = match code.find(" #") {
        Some(i) => &code[..i],
        None => code.as_str(),
    };
    let mut out = Vec::new();
    for token in code.split_whitespace() {
        if ["|", "||", ";", "&&"].contains(&token) {
            out.push("&&".to_string());
            continue;
        }
        if token.split_once('=').is_some_and(|(k, _)| {
            !k.is_empty()
                && k.chars()
                    .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
        }) {
            continue;
        }
        let token = token.replace("/--", " --");
        for w in token.split(|c: char| c.is_whitespace() || "[]|(){},;=\"'<>".contains(c)) {
            let w = w.trim_end_matches(['.', ':', '…']);
            if !w.is_empty() {
                out.push(w.to_string());
            }
        }
    }
    out
}

/// Whether `w[i]` is `vfaug` at the start of a command: the span's first word, or after a
/// separator or a command prefix (`$`, `time`, `nohup`, …), not a word in a sentence or in
/// code of another language (`import vfaug`, "a valid vfaug dataset").
fn starts_command(w: &[String], i: usize) -> bool {
    let name = &w[i];
    if !(name == "vfaug" || name.ends_with("/vfaug")) {
        return false;
    }
    i == 0
        || [
            "&&", "$", "time", "nohup", "exec", "sudo", "then", "do", "!",
        ]
        .contains(&w[i - 1].as_str())
}

/// A flag name as clap spells them (`workers`, `perturb-steps`), not a permission string
/// (`--w-------`) or an ellipsis.
fn is_flag_name(f: &str) -> bool {
    f.split('-').all(|part| {
        !part.is_empty()
            && part
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit())
    }) && f.starts_with(|c: char| c.is_ascii_lowercase())
}

/// A word that reads as a dotted configuration path (`field.strategy`), not a file name.
fn config_path_of(w: &str) -> Option<String> {
    let w = w.split('[').next()?;
    let (head, _) = w.split_once('.')?;
    if !["task", "planner", "field", "dataset", "run"].contains(&head) {
        return None;
    }
    let files = [
        "md",
        "rs",
        "toml",
        "json",
        "png",
        "svg",
        "py",
        "sh",
        "mcap",
        "vfe",
        "hdf5",
        "zarr",
        "jsonl",
        "txt",
        "safetensors",
        "parquet",
        "c",
    ];
    let last = w.rsplit('.').next()?;
    if files.contains(&last)
        || !w
            .chars()
            .all(|c| c.is_ascii_lowercase() || c == '_' || c == '.')
    {
        return None;
    }
    Some(w.to_string())
}

/// What a page names that does not exist, as `page:line: problem`.
fn problems(
    page: &Path,
    text: &str,
    cmds: &BTreeMap<Vec<String>, BTreeSet<String>>,
    fields: &BTreeSet<String>,
) -> Vec<String> {
    let all_flags: BTreeSet<&String> = cmds.values().flatten().collect();
    let name = page.display();
    let mut out = Vec::new();
    let mut section = String::new();
    for (n, code, lang) in code_of(text) {
        let w = words(&code);
        // TOML blocks: the section headers and the keys under them.
        if lang.as_deref() == Some("toml") {
            let t = code.trim();
            if let Some(h) = t.strip_prefix('[').and_then(|t| t.strip_suffix(']')) {
                section = h.trim_matches(['[', ']']).to_string();
                if !fields.contains(&section) {
                    out.push(format!("{name}:{n}: no configuration section [{section}]"));
                }
            } else if let Some((k, _)) = t.split_once('=')
                && !t.starts_with('#')
            {
                let p = format!("{section}.{}", k.trim());
                if !fields.contains(&p) {
                    out.push(format!("{name}:{n}: no configuration field {p}"));
                }
            }
            continue;
        }
        // `[dataset] demos`: a section and a key in prose.
        if lang.is_none()
            && let Some((h, k)) = code
                .trim()
                .strip_prefix('[')
                .and_then(|t| t.split_once(']'))
            && h.chars()
                .all(|c| c.is_ascii_lowercase() || c == '_' || c == '.')
        {
            let key = k.split_whitespace().next().unwrap_or("");
            let p = if key.is_empty() || key.starts_with('-') {
                h.to_string()
            } else {
                format!("{h}.{key}")
            };
            if ["task", "planner", "field", "dataset", "run"]
                .contains(&h.split('.').next().unwrap_or(""))
                && !fields.contains(&p)
            {
                out.push(format!("{name}:{n}: no configuration field {p}"));
            }
        }
        for x in &w {
            if let Some(p) = config_path_of(x)
                && !fields.contains(&p)
            {
                out.push(format!("{name}:{n}: no configuration field {p}"));
            }
        }
        // Commands and their flags.
        let mut i = 0;
        let mut found_command = false;
        while i < w.len() {
            if !starts_command(&w, i) {
                i += 1;
                continue;
            }
            found_command = true;
            let mut path: Vec<String> = Vec::new();
            let mut j = i + 1;
            while j < w.len() && !w[j].starts_with('-') {
                let mut p = path.clone();
                p.push(w[j].clone());
                if cmds.contains_key(&p) {
                    path = p;
                    j += 1;
                } else {
                    break;
                }
            }
            let top_level_only = path.is_empty();
            if top_level_only
                && j < w.len()
                && !w[j].starts_with('-')
                && w[j].chars().all(|c| c.is_ascii_lowercase() || c == '-')
                && cmds
                    .get(&Vec::new())
                    .is_some_and(|_| !["--help", "--version"].contains(&w[j].as_str()))
            {
                out.push(format!("{name}:{n}: `vfaug {}`: no such command", w[j]));
            }
            let flags = &cmds[&path];
            while j < w.len() {
                // `&&`, `|`, `;` and a redirection end the command.
                if ["&&", ">", ">>", "2>&1"].contains(&w[j].as_str()) {
                    break;
                }
                if let Some(f) = w[j].strip_prefix("--")
                    && is_flag_name(f)
                    && !flags.contains(f)
                    && !(path.is_empty() && ["help", "version"].contains(&f))
                {
                    out.push(format!(
                        "{name}:{n}: `vfaug {}`: no flag --{f}",
                        path.join(" ")
                    ));
                }
                j += 1;
            }
            i = j;
        }
        // A span that is a flag alone (`--workers N`): some command has it.
        if lang.is_none()
            && !found_command
            && let Some(f) = w.first().and_then(|x| x.strip_prefix("--"))
            && is_flag_name(f)
            && !all_flags.contains(&f.to_string())
        {
            out.push(format!("{name}:{n}: no command has a flag --{f}"));
        }
    }
    out
}

#[test]
fn user_docs_name_only_commands_flags_and_fields_that_exist() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let cmds = commands();
    assert!(cmds.contains_key(&vec!["generate".to_string()]), "{cmds:?}");
    assert!(cmds[&vec!["eval".to_string()]].contains("triggers"));
    let fields = config_paths();
    assert!(fields.contains("task.cube.size"));
    let mut all = Vec::new();
    for page in user_pages(&root) {
        let text = std::fs::read_to_string(&page).expect("read page");
        let rel = page.strip_prefix(&root).unwrap_or(&page).to_path_buf();
        all.extend(problems(&rel, &text, &cmds, &fields));
    }
    // Names that are wrong on purpose: the bad inputs docs/errors.md catalogues with the errors
    // they get, and the fields docs/field.md records as removed.
    let deliberate = [
        ("docs/errors.md", "no configuration field dataset.demoss"),
        ("docs/errors.md", "`vfaug eval`: no flag --render-threads"),
        ("docs/field.md", "no configuration field planner.t_close"),
        ("docs/field.md", "no configuration field field.window"),
    ];
    let mut unused: Vec<_> = deliberate.to_vec();
    all.retain(|p| {
        let hit = deliberate
            .iter()
            .find(|(page, what)| p.starts_with(page) && p.ends_with(what));
        if let Some(d) = hit {
            unused.retain(|u| u != d);
        }
        hit.is_none()
    });
    assert!(
        all.is_empty(),
        "{} problems:\n{}",
        all.len(),
        all.join("\n")
    );
    assert!(
        unused.is_empty(),
        "listed as deliberate but no longer found (remove them from the list): {unused:?}"
    );
}

/// The check itself finds what it is meant to: a made-up command, flag and field.
#[test]
fn the_docs_check_catches_a_wrong_command_flag_and_field() {
    let cmds = commands();
    let fields = config_paths();
    let page = "x.md\n`vfaug frobnicate`, `vfaug generate --colour red`, `--no-such-flag`, \
                `task.cube.colour`, `[dataset] demo`\n```toml\n[dataset]\nrolouts = 3\n```\n\
                `vfaug generate --workers 2 --seed 3`, `task.cube.size`, `docs/field.md`\n";
    let found = problems(Path::new("x.md"), page, &cmds, &fields);
    for want in [
        "`vfaug frobnicate`: no such command",
        "no flag --colour",
        "no command has a flag --no-such-flag",
        "no configuration field task.cube.colour",
        "no configuration field dataset.demo",
        "no configuration field dataset.rolouts",
    ] {
        assert!(found.iter().any(|p| p.contains(want)), "{want}: {found:#?}");
    }
    assert_eq!(found.len(), 6, "{found:#?}");
}

/// Every user page is reachable from the README: a link (`](docs/field.md)`) or a mention
/// (`docs/field.md`), so no page is found only by browsing the tree.
#[test]
fn every_user_page_is_reachable_from_the_readme() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let readme = std::fs::read_to_string(root.join("README.md")).expect("README.md");
    let mut pages: Vec<PathBuf> = user_pages(&root)
        .into_iter()
        .filter(|p| !p.ends_with("README.md") || p.parent() != Some(root.as_path()))
        .collect();
    pages.push(root.join("docs/records/README.md"));
    let missing: Vec<String> = pages
        .iter()
        .map(|p| p.strip_prefix(&root).unwrap_or(p).display().to_string())
        .filter(|rel| !readme.contains(rel.as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "pages the README does not link: {missing:?}"
    );
}
