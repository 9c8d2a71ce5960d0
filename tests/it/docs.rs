//! The README and the pages under `docs/`: every link resolves and the README stays short.
//!
//! Links are `[text](target)` (images too) and reference definitions `[x]: target`, outside
//! fenced code blocks and inline code. A relative target must exist, relative to the linking
//! file; an `#anchor` (in the same file or in `file.md#anchor`) must be a heading of the target,
//! slugged as GitHub does (lowercase, spaces to '-', punctuation but '-' and '_' dropped, a
//! repeated heading's slug suffixed -1, -2, ...). `http(s)` and `mailto` links are not fetched
//! (the tests have no network) but must be well-formed absolute URLs.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The README's length limit, in lines (the README points to `docs/` for the rest).
const README_MAX_LINES: usize = 220;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every `.md` file under docs/, sorted.
fn pages() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "md") {
                out.push(path);
            }
        }
    }
    let mut out = Vec::new();
    walk(&root().join("docs"), &mut out);
    out.sort();
    out.insert(0, root().join("README.md"));
    out
}

/// A fence line's character and length (three or more backticks or tildes after at most three
/// spaces).
fn fence(line: &str) -> Option<(char, usize)> {
    let indent = line.len() - line.trim_start_matches(' ').len();
    if indent > 3 {
        return None;
    }
    let rest = &line[indent..];
    let c = rest.chars().next()?;
    if c != '`' && c != '~' {
        return None;
    }
    let n = rest.chars().take_while(|&x| x == c).count();
    (n >= 3).then_some((c, n))
}

/// The text with every fenced code block's lines blanked (line numbers kept).
fn without_fenced_code(text: &str) -> Vec<String> {
    let mut open: Option<(char, usize)> = None;
    text.lines()
        .map(|line| match open {
            None => {
                if let Some(f) = fence(line) {
                    open = Some(f);
                    String::new()
                } else {
                    line.to_string()
                }
            }
            Some((c, n)) => {
                if let Some((c2, n2)) = fence(line)
                    && c2 == c
                    && n2 >= n
                    && line.trim_start().trim_start_matches(c).trim().is_empty()
                {
                    open = None;
                }
                String::new()
            }
        })
        .collect()
}

/// A paragraph with its code spans (a run of backticks to the next run of the same length,
/// across lines) replaced by spaces; an unclosed run stays literal, as in CommonMark.
fn without_code_spans(paragraph: &str) -> String {
    let chars: Vec<char> = paragraph.chars().collect();
    let mut out = String::with_capacity(paragraph.len());
    let mut i = 0;
    while i < chars.len() {
        if chars[i] != '`' {
            out.push(chars[i]);
            i += 1;
            continue;
        }
        let run = chars[i..].iter().take_while(|&&c| c == '`').count();
        let mut j = i + run;
        let mut close = None;
        while j < chars.len() {
            if chars[j] == '`' {
                let n = chars[j..].iter().take_while(|&&c| c == '`').count();
                if n == run {
                    close = Some(j + n);
                    break;
                }
                j += n;
            } else {
                j += 1;
            }
        }
        match close {
            Some(end) => {
                for &c in &chars[i..end] {
                    out.push(if c == '\n' { '\n' } else { ' ' });
                }
                i = end;
            }
            None => {
                for _ in 0..run {
                    out.push('`');
                }
                i += run;
            }
        }
    }
    out
}

/// The prose of a Markdown file, paragraph by paragraph, without code: each paragraph with the
/// line number it starts at.
fn prose(text: &str) -> Vec<(usize, String)> {
    let lines = without_fenced_code(text);
    let mut out = Vec::new();
    let mut start = 0;
    let mut current: Vec<&str> = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            if !current.is_empty() {
                out.push((start + 1, without_code_spans(&current.join("\n"))));
                current.clear();
            }
        } else {
            if current.is_empty() {
                start = i;
            }
            current.push(line);
        }
    }
    if !current.is_empty() {
        out.push((start + 1, without_code_spans(&current.join("\n"))));
    }
    out
}

/// The link targets of a Markdown file with their line numbers: inline links and images
/// `[text](target "title")`, and reference definitions `[label]: target`.
fn links(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (first_line, paragraph) in prose(text) {
        let chars: Vec<char> = paragraph.chars().collect();
        let line_of = |i: usize| first_line + chars[..i].iter().filter(|&&c| c == '\n').count();
        // Inline: `](` up to its closing parenthesis (balanced inside).
        let mut i = 0;
        while i + 1 < chars.len() {
            if chars[i] == ']' && chars[i + 1] == '(' && (i == 0 || chars[i - 1] != '\\') {
                let mut depth = 0;
                let mut j = i + 2;
                while j < chars.len() {
                    match chars[j] {
                        '(' => depth += 1,
                        ')' if depth == 0 => break,
                        ')' => depth -= 1,
                        _ => {}
                    }
                    j += 1;
                }
                let inside: String = chars[i + 2..j.min(chars.len())].iter().collect();
                out.push((line_of(i), destination(&inside)));
                i = j;
            } else {
                i += 1;
            }
        }
        // Reference definitions: a line `[label]: target` (up to three spaces in).
        for (k, line) in paragraph.lines().enumerate() {
            let t = line.trim_start();
            if line.len() - t.len() > 3 || !t.starts_with('[') || t.starts_with("[^") {
                continue;
            }
            if let Some(close) = t.find("]:") {
                let label = &t[1..close];
                if !label.is_empty() && !label.contains('[') && !label.contains(']') {
                    out.push((first_line + k, destination(&t[close + 2..])));
                }
            }
        }
    }
    out
}

/// A link's destination without its title: `<dest>` or the text up to the first space.
fn destination(inside: &str) -> String {
    let inside = inside.trim();
    if let Some(rest) = inside.strip_prefix('<') {
        return rest.split('>').next().unwrap_or_default().to_string();
    }
    inside
        .split_whitespace()
        .next()
        .unwrap_or_default()
        .to_string()
}

/// GitHub's anchor of a heading's text: lowercase, each space a '-', every other character but
/// letters, digits, '-' and '_' dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The rendered text of a heading's Markdown: links reduced to their text, code spans to their
/// code.
fn heading_text(raw: &str) -> String {
    let mut s = raw.trim().trim_end_matches('#').trim_end().to_string();
    // `[text](target)` -> `text`
    while let Some(open) = s.find('[') {
        let Some(mid) = s[open..].find("](").map(|m| open + m) else {
            break;
        };
        let Some(close) = s[mid..].find(')').map(|c| mid + c) else {
            break;
        };
        s = format!("{}{}{}", &s[..open], &s[open + 1..mid], &s[close + 1..]);
    }
    s.replace('`', "")
}

/// The anchors of a Markdown file's ATX headings (outside fenced code), duplicates numbered.
fn anchors(text: &str) -> Vec<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut out = Vec::new();
    for line in without_fenced_code(text) {
        let t = line.trim_start();
        if line.len() - t.len() > 3 {
            continue;
        }
        let level = t.chars().take_while(|&c| c == '#').count();
        if !(1..=6).contains(&level) {
            continue;
        }
        let rest = &t[level..];
        if !(rest.is_empty() || rest.starts_with(' ') || rest.starts_with('\t')) {
            continue;
        }
        let base = slug(&heading_text(rest));
        let n = seen.entry(base.clone()).or_insert(0);
        out.push(if *n == 0 {
            base.clone()
        } else {
            format!("{base}-{n}")
        });
        *n += 1;
    }
    out
}

/// Whether `url` is a well-formed absolute `http(s)` or `mailto` URL.
fn absolute_url_ok(url: &str) -> Result<(), String> {
    if let Some(address) = url.strip_prefix("mailto:") {
        let (user, host) = address.split_once('@').ok_or("a mailto without '@'")?;
        if user.is_empty() || host.is_empty() || address.contains(char::is_whitespace) {
            return Err("a malformed mailto address".into());
        }
        return Ok(());
    }
    let rest = url
        .strip_prefix("https://")
        .or_else(|| url.strip_prefix("http://"))
        .ok_or("not http(s) or mailto")?;
    let authority = rest.split(['/', '?', '#']).next().unwrap_or_default();
    let host_port = authority.rsplit('@').next().unwrap_or_default();
    let (host, port) = match host_port.rsplit_once(':') {
        Some((h, p)) => (h, Some(p)),
        None => (host_port, None),
    };
    if host.is_empty()
        || host.starts_with(['.', '-'])
        || host.contains("..")
        || !host
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.')
    {
        return Err(format!("no valid host in {url}"));
    }
    if let Some(p) = port
        && (p.is_empty() || p.parse::<u16>().is_err())
    {
        return Err(format!("a bad port in {url}"));
    }
    if url.chars().any(|c| c.is_whitespace() || c.is_control()) {
        return Err(format!("whitespace in {url}"));
    }
    Ok(())
}

/// `%XX` escapes decoded (a link to a file with a space in its name writes `%20`).
fn percent_decoded(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%'
            && i + 2 < bytes.len()
            && let Ok(hex) = std::str::from_utf8(&bytes[i + 1..i + 3])
            && let Ok(b) = u8::from_str_radix(hex, 16)
        {
            out.push(b);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Every broken link of the given pages, as `file:line: target: why`.
fn broken_links(files: &[PathBuf]) -> Vec<String> {
    let mut texts: HashMap<PathBuf, String> = HashMap::new();
    let mut read = |path: &Path| -> Option<String> {
        let key = path.canonicalize().ok()?;
        if !texts.contains_key(&key) {
            texts.insert(key.clone(), std::fs::read_to_string(&key).ok()?);
        }
        texts.get(&key).cloned()
    };
    let mut problems = Vec::new();
    for file in files {
        let text = std::fs::read_to_string(file).unwrap();
        let name = file
            .strip_prefix(root())
            .unwrap_or(file)
            .display()
            .to_string();
        for (line, target) in links(&text) {
            let mut fail = |why: String| problems.push(format!("{name}:{line}: {target}: {why}"));
            if target.is_empty() {
                fail("an empty link target".into());
                continue;
            }
            let scheme = target
                .split_once(':')
                .filter(|(s, _)| {
                    !s.is_empty()
                        && !s.contains(['/', '#', '?'])
                        && s.chars()
                            .all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c))
                })
                .map(|(s, _)| s.to_ascii_lowercase());
            if let Some(scheme) = scheme {
                if !["http", "https", "mailto"].contains(&scheme.as_str()) {
                    fail(format!(
                        "scheme {scheme}: only http, https and mailto are allowed"
                    ));
                } else if let Err(why) = absolute_url_ok(&target) {
                    fail(why);
                }
                continue;
            }
            if target.starts_with('/') {
                fail("an absolute path: link relative to the file".into());
                continue;
            }
            let (path_part, anchor) = match target.split_once('#') {
                Some((p, a)) => (p, Some(a)),
                None => (target.as_str(), None),
            };
            let path_part = path_part.split('?').next().unwrap_or_default();
            let resolved = if path_part.is_empty() {
                file.clone()
            } else {
                file.parent().unwrap().join(percent_decoded(path_part))
            };
            if !resolved.exists() {
                fail(format!("{} does not exist", resolved.display()));
                continue;
            }
            let Some(anchor) = anchor else { continue };
            if resolved.extension().is_none_or(|e| e != "md") {
                fail("an anchor into a file that is not Markdown".into());
                continue;
            }
            let Some(target_text) = read(&resolved) else {
                fail(format!("{} cannot be read", resolved.display()));
                continue;
            };
            let wanted = percent_decoded(anchor).to_lowercase();
            let have = anchors(&target_text);
            if !have.contains(&wanted) {
                fail(format!(
                    "no heading with anchor #{wanted} (it has: {have:?})"
                ));
            }
        }
    }
    problems
}

#[test]
fn every_link_of_the_readme_and_the_docs_resolves() {
    let files = pages();
    assert!(
        files.len() > 2,
        "README.md and docs/*.md expected: {files:?}"
    );
    let mut count = 0;
    for f in &files {
        count += links(&std::fs::read_to_string(f).unwrap()).len();
    }
    assert!(
        count > 50,
        "only {count} links found: is the extractor broken?"
    );
    let problems = broken_links(&files);
    assert!(
        problems.is_empty(),
        "broken links:\n{}",
        problems.join("\n")
    );
}

#[test]
fn the_readme_is_short() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let n = readme.lines().count();
    assert!(
        n <= README_MAX_LINES,
        "README.md has {n} lines, at most {README_MAX_LINES}: move the detail to docs/"
    );
}

#[test]
fn docs_has_an_index_linking_every_page() {
    let index = std::fs::read_to_string(root().join("docs/README.md")).unwrap();
    let targets: Vec<String> = links(&index).into_iter().map(|(_, t)| t).collect();
    for page in pages().iter().skip(1) {
        let name = page
            .strip_prefix(root().join("docs"))
            .unwrap()
            .to_str()
            .unwrap()
            .to_string();
        if name == "README.md" {
            continue;
        }
        assert!(
            targets
                .iter()
                .any(|t| t == &name || t.starts_with(&format!("{name}#"))),
            "docs/README.md does not link {name}"
        );
    }
}

#[test]
fn headings_are_slugged_as_github_does() {
    let text = "# flightrisk\n## Scaling out: replicas on PostgreSQL\n### Your own area (`--buildings`)\n\
                ## Case 1 against the paper\n## Case 1 against the paper\n```\n# not a heading\n```\n\
                ## Case 1 against the paper\n#not a heading\n## snake_case & [a link](x.md) ##\n";
    assert_eq!(
        anchors(text),
        [
            "flightrisk",
            "scaling-out-replicas-on-postgresql",
            "your-own-area---buildings",
            "case-1-against-the-paper",
            "case-1-against-the-paper-1",
            "case-1-against-the-paper-2",
            "snake_case--a-link",
        ]
    );
}

#[test]
fn links_in_code_are_not_links() {
    let text = "See [the API](api.md#jobs) and `[code](no.md)`.\n\n```sh\n[x](fenced.md)\n```\n\n\
                A span across lines: `a\n[b](spanned.md)` then [ref][r] and\n\
                ![image](img.png \"title\").\n\n[r]: https://example.com/a_b?c=d#e\n";
    let targets: Vec<String> = links(text).into_iter().map(|(_, t)| t).collect();
    assert_eq!(
        targets,
        ["api.md#jobs", "img.png", "https://example.com/a_b?c=d#e"]
    );
    assert!(absolute_url_ok("https://doi.org/10.1184/R1/12683453").is_ok());
    assert!(absolute_url_ok("http://127.0.0.1:8080/docs").is_ok());
    assert!(absolute_url_ok("mailto:someone@example.com").is_ok());
    assert!(absolute_url_ok("https://").is_err());
    assert!(absolute_url_ok("https://exa mple.com").is_err());
    assert!(absolute_url_ok("http://host:99999/").is_err());
}
