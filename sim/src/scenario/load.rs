//! Reading scenario files: TOML through serde, with errors that name the file, the line, the
//! key path and the fix (valid keys of the table, "did you mean").
use super::error::ScenarioError;
use super::model::Scenario;
use std::path::Path;

/// Read and parse the scenario file `path` (no physical validation: see
/// [`super::validate`](fn@super::validate)).
pub fn load_file(path: &Path) -> Result<Scenario, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        ScenarioError::new(
            "",
            format!("cannot read scenario file: {e}"),
            "check the path; `fruitdem-sim preset write signal3 my.toml` writes a file to start from",
        )
        .in_file(path)
    })?;
    parse_str(&text, Some(path))
}

/// Parse scenario TOML `text`; `file` (if any) is named in errors.
pub fn parse_str(text: &str, file: Option<&Path>) -> Result<Scenario, ScenarioError> {
    toml::from_str::<Scenario>(text).map_err(|e| {
        let mut err = describe(text, e.message(), e.span());
        if let Some(f) = file {
            err = err.in_file(f);
        }
        err
    })
}

/// Turn a toml/serde error into a [`ScenarioError`] with the key path and a fix.
fn describe(text: &str, message: &str, span: Option<std::ops::Range<usize>>) -> ScenarioError {
    let ctx = span
        .as_ref()
        .map(|s| locate(text, s.clone()))
        .unwrap_or_default();
    let mut err = if let Some(name) = backticked_after(message, "unknown field ") {
        let valid = backticked_all(after(message, "expected").unwrap_or(""));
        let table = if ctx.table.is_empty() {
            "the top level".to_string()
        } else {
            format!("[{}]", ctx.table)
        };
        let mut fix = String::new();
        if let Some(best) = did_you_mean(&name, &valid) {
            fix.push_str(&format!("did you mean `{best}`? "));
        }
        if valid.is_empty() {
            fix.push_str(&format!("remove `{name}`: {table} takes no further keys"));
        } else {
            fix.push_str(&format!("valid keys of {table}: {}", valid.join(", ")));
        }
        if fix.starts_with("did you mean") && name_lacks_unit(&name, &valid) {
            fix.push_str(" (every key carries its unit)");
        }
        ScenarioError::new(
            join_key(&ctx.table, &name),
            format!("unknown key `{name}`"),
            fix,
        )
    } else if let Some(name) = backticked_after(message, "unknown variant ") {
        let valid = backticked_all(after(message, "expected").unwrap_or(""));
        let mut fix = String::new();
        if let Some(best) = did_you_mean(&name, &valid) {
            fix.push_str(&format!("did you mean \"{best}\"? "));
        }
        fix.push_str(&format!("valid values: {}", quoted(&valid)));
        ScenarioError::new(ctx.key.clone(), format!("unknown value \"{name}\""), fix)
    } else if let Some(name) = backticked_after(message, "missing field ") {
        ScenarioError::new(
            join_key(&ctx.table, &name),
            format!("required key `{name}` is missing"),
            format!(
                "add `{name}` (see `fruitdem-sim preset write signal3` for a complete, commented file)"
            ),
        )
    } else {
        let fix = if message.contains("invalid type") {
            "give a value of the expected type (numbers without quotes, e.g. `dt_s = 1e-4`)"
                .to_string()
        } else {
            "correct the TOML syntax at this place".to_string()
        };
        ScenarioError::new(ctx.key.clone(), message.trim().to_string(), fix)
    };
    err.location = ctx.location;
    err
}

fn join_key(table: &str, name: &str) -> String {
    if table.is_empty() {
        name.to_string()
    } else {
        format!("{table}.{name}")
    }
}

fn quoted(v: &[String]) -> String {
    v.iter()
        .map(|s| format!("\"{s}\""))
        .collect::<Vec<_>>()
        .join(", ")
}

/// True when `name` plus a unit suffix is one of the valid keys (e.g. `dt` → `dt_s`).
fn name_lacks_unit(name: &str, valid: &[String]) -> bool {
    valid
        .iter()
        .any(|v| v.starts_with(name) && v[name.len()..].starts_with('_'))
}

/// The closest valid key, if it is close enough to be a likely typo.
pub(crate) fn did_you_mean(name: &str, valid: &[String]) -> Option<String> {
    // A key given without its unit suffix.
    if let Some(v) = valid
        .iter()
        .find(|v| v.starts_with(name) && v[name.len()..].starts_with('_'))
    {
        return Some(v.clone());
    }
    let mut best: Option<(usize, &String)> = None;
    for v in valid {
        let d = levenshtein(name, v);
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, v));
        }
    }
    let (d, v) = best?;
    let limit = (name.chars().count().max(v.chars().count()) / 3).max(1);
    (d <= limit).then(|| v.clone())
}

fn levenshtein(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.iter().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let cost = usize::from(ca != cb);
            cur[j + 1] = (prev[j] + cost).min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

fn after<'a>(s: &'a str, pat: &str) -> Option<&'a str> {
    s.find(pat).map(|i| &s[i + pat.len()..])
}

fn backticked_after(s: &str, pat: &str) -> Option<String> {
    let rest = after(s, pat)?;
    let rest = rest.strip_prefix('`')?;
    let end = rest.find('`')?;
    Some(rest[..end].to_string())
}

fn backticked_all(s: &str) -> Vec<String> {
    s.split('`')
        .enumerate()
        .filter(|(i, _)| i % 2 == 1)
        .map(|(_, p)| p.to_string())
        .collect()
}

/// Where in the document an error points.
#[derive(Debug, Default)]
struct Context {
    /// 1-based line and column.
    location: Option<(usize, usize)>,
    /// Header of the table the error is in, e.g. `time.settling` or `apples.explicit[1]`.
    table: String,
    /// Full key path of the key on the error's line.
    key: String,
}

fn locate(text: &str, span: std::ops::Range<usize>) -> Context {
    let start = span.start.min(text.len());
    let before = &text[..start];
    let line_no = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let col = before[line_start..].chars().count() + 1;
    let line_end = text[line_start..]
        .find('\n')
        .map_or(text.len(), |i| line_start + i);
    let line = &text[line_start..line_end];

    // The table: the last header line at or before the error line.
    let mut table = String::new();
    let mut counts: Vec<(String, usize)> = Vec::new();
    let mut on_header = false;
    for (i, l) in text[..line_end].lines().enumerate() {
        let t = l.trim();
        if let Some(h) = t.strip_prefix("[[") {
            let name = h.split("]]").next().unwrap_or("").trim().to_string();
            let n = match counts.iter_mut().find(|(k, _)| *k == name) {
                Some((_, c)) => {
                    *c += 1;
                    *c
                }
                None => {
                    counts.push((name.clone(), 0));
                    0
                }
            };
            table = format!("{name}[{n}]");
            on_header = i + 1 == line_no;
        } else if let Some(h) = t.strip_prefix('[') {
            table = h.split(']').next().unwrap_or("").trim().to_string();
            on_header = i + 1 == line_no;
        } else {
            on_header = false;
        }
    }
    let key = match line.find('=') {
        Some(eq) if !on_header => {
            let k = line[..eq].trim().trim_matches('"').to_string();
            join_key(&table, &k)
        }
        _ => table.clone(),
    };
    Context {
        location: Some((line_no, col)),
        table,
        key,
    }
}
