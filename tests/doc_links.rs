//! The repository's Markdown holds together: every relative link resolves, and no README grows
//! past what a reader takes in.
//!
//! Walks every `*.md` under the workspace root (skipping `target/` and every dot-directory:
//! `.git/`, `.libtorch/`, `.onnx-tests/`, `.venv*`, …) and finds its links and images,
//! `[text](path)`, `![alt](path#anchor)` and `[name]: path`, outside fenced code and code
//! spans. A link that is relative (not `http(s):`, `mailto:` or another scheme) must name a file
//! or directory that exists, resolved from the linking file's folder (or from the root, for a
//! leading `/`); where it names a heading of a Markdown file (`#anchor`, or `#anchor` alone for
//! the same file) that heading must exist, by GitHub's rule for heading anchors (lower case;
//! letters, digits, `-` and `_` kept, spaces to `-`, everything else dropped; `-1`, `-2` … on
//! repeats). A failure names `file:line`, the link and what is missing.
//!
//! Why: the studies moved out of the READMEs into `docs/experiments/` with their CSVs and plots
//! beside them (issue #31), and text moves again; a moved file or a renamed heading must fail a
//! test, not a reader. For the same reason each `README.md` is held to `README_MAX_LINES`
//! lines: a README is for users (what it is, how to use it, one table of reference numbers,
//! links to the studies), and the studies go to `docs/experiments/`.
//!
//! Only `std`, so it also builds on its own, without cargo:
//! `CARGO_MANIFEST_DIR=$PWD/tests rustc --edition 2021 --test tests/doc_links.rs -o /tmp/doc_links && /tmp/doc_links`.

use std::collections::HashMap;
use std::fs;
use std::path::{Component, Path, PathBuf};

/// A README longer than this fails (the aim is ≈ 300; the slack is for a table row or two).
const README_MAX_LINES: usize = 320;

fn repo_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    root.canonicalize().unwrap_or(root)
}

/// Every `*.md` below `dir`, sorted, skipping `target/` and dot-directories.
fn markdown_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.filter_map(Result::ok).collect();
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            if !name.starts_with('.') && name != "target" {
                markdown_files(&path, out);
            }
        } else if name.ends_with(".md") {
            out.push(path);
        }
    }
}

/// The fence a line opens or closes: its character and length (``` or ~~~, at least 3).
fn fence_marker(line: &str) -> Option<(char, usize)> {
    let trimmed = line.trim_start_matches(' ');
    if line.len() - trimmed.len() > 3 {
        return None;
    }
    let c = trimmed.chars().next()?;
    if c != '`' && c != '~' {
        return None;
    }
    let n = trimmed.chars().take_while(|&x| x == c).count();
    (n >= 3).then_some((c, n))
}

/// Whether each line is inside fenced code (fence lines included).
fn fenced_lines(lines: &[&str]) -> Vec<bool> {
    let mut open: Option<(char, usize)> = None;
    lines
        .iter()
        .map(|line| match (open, fence_marker(line)) {
            (None, Some(f)) => {
                open = Some(f);
                true
            }
            (Some((c, n)), Some((c2, n2)))
                if c == c2 && n2 >= n && line.trim().chars().all(|x| x == c) =>
            {
                open = None;
                true
            }
            (o, _) => o.is_some(),
        })
        .collect()
}

/// `text` with the contents of its code spans (a run of n backticks up to the next run of
/// exactly n) blanked out, line breaks kept. A run with no closer stays as it is.
fn blank_code_spans(text: &str) -> String {
    let chars: Vec<char> = text.chars().collect();
    let mut out = chars.clone();
    let run_at = |i: usize| chars[i..].iter().take_while(|&&c| c == '`').count();
    let mut i = 0;
    while i < chars.len() {
        if chars[i] != '`' {
            i += 1;
            continue;
        }
        let n = run_at(i);
        let mut j = i + n;
        let mut close = None;
        while j < chars.len() {
            if chars[j] == '`' {
                let m = run_at(j);
                if m == n {
                    close = Some(j);
                    break;
                }
                j += m;
            } else {
                j += 1;
            }
        }
        match close {
            Some(j) => {
                for c in &mut out[i..j + n] {
                    if *c != '\n' {
                        *c = ' ';
                    }
                }
                i = j + n;
            }
            None => i += n,
        }
    }
    out.into_iter().collect()
}

/// The destination that starts at `s` (just after `](`): `<…>`, or up to whitespace or the
/// `)` that closes the link (parentheses inside balanced).
fn destination(s: &str) -> Option<String> {
    if let Some(rest) = s.strip_prefix('<') {
        return rest.find('>').map(|end| rest[..end].to_string());
    }
    let mut depth = 0usize;
    for (k, c) in s.char_indices() {
        match c {
            '(' => depth += 1,
            ')' if depth == 0 => return Some(s[..k].to_string()),
            ')' => depth -= 1,
            c if c.is_whitespace() => return Some(s[..k].to_string()),
            _ => {}
        }
    }
    None
}

/// Every link destination of a Markdown text, with its 1-based line, outside code.
fn links(text: &str) -> Vec<(usize, String)> {
    let lines: Vec<&str> = text.lines().collect();
    let fenced = fenced_lines(&lines);
    let mut found = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if fenced[i] || lines[i].trim().is_empty() {
            i += 1;
            continue;
        }
        // One paragraph (code spans do not cross a blank line or a fence).
        let start = i;
        while i < lines.len() && !fenced[i] && !lines[i].trim().is_empty() {
            i += 1;
        }
        let para = blank_code_spans(&lines[start..i].join("\n"));
        for (k, line) in para.split('\n').enumerate() {
            let lineno = start + k + 1;
            let trimmed = line.trim_start();
            if let Some(rest) = trimmed.strip_prefix('[') {
                // A reference definition: `[name]: destination`.
                if let Some(end) = rest.find("]:") {
                    if !rest[..end].contains('[') {
                        if let Some(d) = rest[end + 2..].split_whitespace().next() {
                            found.push((
                                lineno,
                                d.trim_start_matches('<').trim_end_matches('>').to_string(),
                            ));
                        }
                        continue;
                    }
                }
            }
            let mut pos = 0;
            while let Some(k) = line[pos..].find("](") {
                let at = pos + k + 2;
                if let Some(d) = destination(&line[at..]) {
                    found.push((lineno, d));
                }
                pos = at;
            }
        }
    }
    found
}

/// GitHub's anchor for a heading's text.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|&c| c.is_alphanumeric() || c == '-' || c == '_' || c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The anchors of a Markdown text's ATX headings, outside fenced code, repeats numbered.
fn anchors(text: &str) -> Vec<String> {
    let lines: Vec<&str> = text.lines().collect();
    let fenced = fenced_lines(&lines);
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut out = Vec::new();
    for (line, &code) in lines.iter().zip(&fenced) {
        let trimmed = line.trim_start_matches(' ');
        if code || line.len() - trimmed.len() > 3 {
            continue;
        }
        let hashes = trimmed.chars().take_while(|&c| c == '#').count();
        let rest = &trimmed[hashes..];
        if !(1..=6).contains(&hashes) || !(rest.is_empty() || rest.starts_with(' ')) {
            continue;
        }
        let text = rest.trim().trim_end_matches('#').trim_end();
        let base = slug(text);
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

fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%'
            && i + 2 < bytes.len()
            && bytes[i + 1].is_ascii_hexdigit()
            && bytes[i + 2].is_ascii_hexdigit()
        {
            let hex = |b: u8| (b as char).to_digit(16).unwrap_or(0) as u8;
            out.push(hex(bytes[i + 1]) * 16 + hex(bytes[i + 2]));
            i += 3;
            continue;
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// What is wrong with one link of `file`, if anything (`None` for links not checked here).
fn check(
    root: &Path,
    file: &Path,
    dest: &str,
    texts: &mut HashMap<PathBuf, String>,
) -> Option<String> {
    let lower = dest.to_ascii_lowercase();
    let scheme = lower.split_once(':').map(|(s, _)| s).unwrap_or("");
    let is_scheme = !scheme.is_empty()
        && scheme
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "+.-".contains(c))
        && !scheme.contains('/');
    if dest.is_empty() || is_scheme || dest.starts_with("//") {
        return None; // http(s):, mailto: and other schemes are not ours to check
    }
    let (path, anchor) = match dest.split_once('#') {
        Some((p, a)) => (p, Some(percent_decode(a))),
        None => (dest, None),
    };
    let path = percent_decode(path.split('?').next().unwrap_or(""));
    let target = if path.is_empty() {
        file.to_path_buf()
    } else if let Some(from_root) = path.strip_prefix('/') {
        root.join(from_root)
    } else {
        file.parent().unwrap_or(root).join(&path)
    };
    if !target.exists() {
        return Some(format!("`{dest}`: {} does not exist", rel(root, &target)));
    }
    let anchor = anchor.filter(|a| !a.is_empty())?;
    if target.extension().and_then(|e| e.to_str()) != Some("md") {
        return None; // anchors into code (`#L10`) are not checked
    }
    let text = texts
        .entry(target.clone())
        .or_insert_with(|| fs::read_to_string(&target).unwrap_or_default());
    let wanted = anchor.to_lowercase();
    if anchors(text).contains(&wanted) {
        None
    } else {
        Some(format!(
            "`{dest}`: {} has no heading with the anchor #{wanted}",
            rel(root, &target)
        ))
    }
}

/// `path` from the root, its `..` resolved lexically, for messages.
fn rel(root: &Path, path: &Path) -> String {
    let mut out = PathBuf::new();
    for part in path.strip_prefix(root).unwrap_or(path).components() {
        match part {
            Component::ParentDir
                if matches!(out.components().next_back(), Some(Component::Normal(_))) =>
            {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out.display().to_string()
}

#[test]
fn every_relative_link_in_the_markdown_resolves() {
    let root = repo_root();
    let mut files = Vec::new();
    markdown_files(&root, &mut files);
    assert!(
        files.iter().any(|f| f.ends_with("README.md")),
        "no Markdown found under {}",
        root.display()
    );
    let mut texts: HashMap<PathBuf, String> = HashMap::new();
    let mut problems = Vec::new();
    let mut checked = 0;
    for file in &files {
        let text = fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        for (line, dest) in links(&text) {
            checked += 1;
            if let Some(p) = check(&root, file, &dest, &mut texts) {
                problems.push(format!("{}:{line}: {p}", rel(&root, file)));
            }
        }
    }
    println!("{} Markdown files, {checked} links checked", files.len());
    assert!(
        problems.is_empty(),
        "{} broken link(s):\n{}",
        problems.len(),
        problems.join("\n")
    );
}

#[test]
fn no_readme_is_longer_than_the_limit() {
    let root = repo_root();
    let mut files = Vec::new();
    markdown_files(&root, &mut files);
    let long: Vec<String> = files
        .iter()
        .filter(|f| f.file_name().is_some_and(|n| n == "README.md"))
        .filter_map(|f| {
            let n = fs::read_to_string(f)
                .map(|t| t.lines().count())
                .unwrap_or(0);
            (n > README_MAX_LINES).then(|| format!("{}: {n} lines", rel(&root, f)))
        })
        .collect();
    assert!(
        long.is_empty(),
        "README(s) over {README_MAX_LINES} lines (move studies to docs/experiments/, long references to docs/):\n{}",
        long.join("\n")
    );
}

#[test]
fn anchors_follow_github() {
    assert_eq!(
        slug("Remote actors through Redis (`--broker`)"),
        "remote-actors-through-redis---broker"
    );
    assert_eq!(
        slug("Where the update's time goes (`trainer-lab profile-update`)"),
        "where-the-updates-time-goes-trainer-lab-profile-update"
    );
    assert_eq!(slug("Speed, beside dm_control"), "speed-beside-dm_control");
    assert_eq!(
        slug("trainer — D3rQ on libtorch (tch)"),
        "trainer--d3rq-on-libtorch-tch"
    );
    assert_eq!(
        anchors("# A\n```\n# not a heading\n```\n## A\n### B ##\n"),
        ["a", "a-1", "b"]
    );
}

#[test]
fn links_in_code_are_not_links() {
    let text = "see [a](a.md) and `[b](b.md)`\n```\n[c](c.md)\n```\n![d](d.png \"title\")\n`x\n[e](e.md)` [f](<f g.md>)\n[ref]: h.md\n";
    let found: Vec<(usize, String)> = links(text);
    let want = [(1, "a.md"), (5, "d.png"), (7, "f g.md"), (8, "h.md")];
    assert_eq!(found, want.map(|(l, d)| (l, d.to_string())));
}
