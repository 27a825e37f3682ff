//! The README and the book under `docs/` hold together: every relative link and `#anchor`
//! resolves, every chapter is in the book's summary, and nothing points outside the repository.

use pulldown_cmark::{Event, HeadingLevel, Options, Parser, Tag, TagEnd};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().expect("the workspace")
}

/// The README and every Markdown file of the book.
fn documents() -> Vec<PathBuf> {
    let root = root();
    let mut files = vec![root.join("README.md")];
    let mut book: Vec<PathBuf> = std::fs::read_dir(root.join("docs/src"))
        .expect("docs/src")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    book.sort();
    files.extend(book);
    files
}

/// A heading's anchor as GitHub and mdBook make it: lower case, letters, digits, `-` and `_`
/// kept, spaces to `-`, everything else dropped; a repeated one gets `-1`, `-2`, ...
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    let mut heading: Option<String> = None;
    for event in Parser::new_ext(text, Options::all()) {
        match event {
            Event::Start(Tag::Heading { level, .. }) if level <= HeadingLevel::H6 => heading = Some(String::new()),
            Event::Text(t) | Event::Code(t) => {
                if let Some(h) = heading.as_mut() {
                    h.push_str(&t);
                }
            }
            Event::End(TagEnd::Heading(_)) => {
                let title = heading.take().unwrap_or_default();
                let slug: String = title
                    .to_lowercase()
                    .chars()
                    .filter_map(|c| match c {
                        ' ' => Some('-'),
                        c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
                        _ => None,
                    })
                    .collect();
                let n = seen.entry(slug.clone()).or_insert(0);
                out.insert(if *n == 0 { slug.clone() } else { format!("{slug}-{n}") });
                *n += 1;
            }
            _ => {}
        }
    }
    out
}

/// Every link target in a Markdown text.
fn links(text: &str) -> Vec<String> {
    Parser::new_ext(text, Options::all())
        .filter_map(|event| match event {
            Event::Start(Tag::Link { dest_url, .. }) | Event::Start(Tag::Image { dest_url, .. }) => {
                Some(dest_url.to_string())
            }
            _ => None,
        })
        .collect()
}

#[test]
fn every_relative_link_and_anchor_resolves() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in documents() {
        let text = std::fs::read_to_string(&file).expect("read");
        for link in links(&text) {
            if link.contains("://") || link.starts_with("mailto:") {
                continue;
            }
            checked += 1;
            let (path, anchor) = link.split_once('#').map_or((link.as_str(), None), |(p, a)| (p, Some(a)));
            let target = if path.is_empty() { file.clone() } else { file.parent().expect("a directory").join(path) };
            if !target.exists() {
                broken.push(format!("{}: {link}: no file {}", file.display(), target.display()));
                continue;
            }
            if let Some(anchor) = anchor {
                let headings = anchors(&std::fs::read_to_string(&target).expect("read the target"));
                if !headings.contains(anchor) {
                    broken.push(format!(
                        "{}: {link}: no heading with that anchor in {}",
                        file.display(),
                        target.display()
                    ));
                }
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
    assert!(checked >= 20, "only {checked} relative links checked: is the parser reading the files?");
}

#[test]
fn a_broken_link_or_anchor_is_found() {
    let text = "# A title\n## Second `one`\n## Second one\nsee [x](#a-title) and [y](other.md#z)\n";
    let found = anchors(text);
    assert_eq!(found, ["a-title", "second-one", "second-one-1"].iter().map(|s| s.to_string()).collect());
    assert_eq!(links(text), ["#a-title", "other.md#z"]);
}

#[test]
fn every_chapter_is_in_the_summary() {
    let root = root();
    let summary = std::fs::read_to_string(root.join("docs/src/SUMMARY.md")).expect("docs/src/SUMMARY.md");
    let listed: BTreeSet<String> = links(&summary).into_iter().collect();
    for file in documents().iter().filter(|f| f.starts_with(root.join("docs/src"))) {
        let name = file.file_name().expect("a name").to_string_lossy().to_string();
        assert!(
            name == "SUMMARY.md" || listed.contains(&name),
            "docs/src/{name} is not in SUMMARY.md, so the book leaves it out"
        );
    }
}

/// The project owns its design: no file it tracks refers to a design note or checks outside the
/// repository (CI's own script aside).
#[test]
fn nothing_refers_to_files_outside_the_repository() {
    let root = root();
    let out = std::process::Command::new("git").args(["ls-files", "-z"]).current_dir(&root).output();
    let Some(out) = out.ok().filter(|o| o.status.success()) else {
        eprintln!("not a git checkout: the tracked files are unknown, nothing checked");
        return;
    };
    let mut offending = Vec::new();
    // Spelt in pieces, so that this file does not name them itself.
    let outside = [["..", "/shared"].concat(), ["DESIGN", ".md"].concat()];
    for name in out.stdout.split(|b| *b == 0).filter(|n| !n.is_empty()) {
        let name = String::from_utf8_lossy(name).to_string();
        if name.starts_with("vendor/") {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(root.join(&name)) else { continue };
        for needle in &outside {
            if text.contains(needle.as_str()) {
                offending.push(format!("{name}: {needle}"));
            }
        }
    }
    assert!(offending.is_empty(), "references outside the repository:\n{}", offending.join("\n"));
}

/// The key names in the first column of a text's key tables (headed `| key | default | meaning |`),
/// every backquoted name of the cell (`` `agents`, `p` ``).
fn documented_keys(text: &str) -> BTreeSet<String> {
    let mut keys = BTreeSet::new();
    let mut in_key_table = false;
    for line in text.lines() {
        if line.starts_with("| key | default | meaning |") {
            in_key_table = true;
            continue;
        }
        if !line.starts_with('|') {
            in_key_table = false;
            continue;
        }
        if in_key_table && !line.starts_with("|---") {
            let first = line.split('|').nth(1).unwrap_or("");
            for part in first.split(['`']).skip(1).step_by(2) {
                keys.insert(part.to_string());
            }
        }
    }
    keys
}

/// Every scenario key the core declares (`keys!` and the faults' list) is in one of the book's
/// key tables (most in `scenarios.md`, the dkf's and the compromised agents' in their chapters),
/// and no table names a key that does not exist: the reference cannot drift.
#[test]
fn the_key_reference_lists_exactly_the_declared_keys() {
    use cotrack_core::config::{AttackConfig, ByzantineConfig, Config};
    use cotrack_core::faults::FaultConfig;
    let tables = ["attack", "faults", "byzantine"];
    let mut declared: BTreeSet<String> =
        Config::KEYS.iter().filter(|k| !tables.contains(k)).map(|k| k.to_string()).collect();
    declared.extend(AttackConfig::KEYS.iter().map(|k| format!("attack.{k}")));
    declared.extend(ByzantineConfig::KEYS.iter().map(|k| format!("byzantine.{k}")));
    declared.extend(FaultConfig::KEYS.iter().map(|k| format!("faults.{k}")));
    let documented: BTreeSet<String> =
        documents().iter().flat_map(|f| documented_keys(&std::fs::read_to_string(f).expect("read"))).collect();
    let missing: Vec<&String> = declared.difference(&documented).collect();
    let unknown: Vec<&String> = documented.difference(&declared).collect();
    assert!(
        missing.is_empty() && unknown.is_empty(),
        "the book's key tables: keys not documented {missing:?}; documented keys that do not exist {unknown:?}"
    );
}
