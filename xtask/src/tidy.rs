//! "Tidy" checks that keep the tree in shape (after rust-analyzer's `tidy.rs`).

use std::fs;
use std::path::{Path, PathBuf};

use crate::root;

/// The files under `dir` (skipping `target/`) whose extension is one of `extensions`.
fn files_with(dir: &Path, extensions: &[&str], out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap().map(Result::unwrap) {
        let path = entry.path();
        if path.is_dir() {
            if path.file_name().is_some_and(|n| n != "target") {
                files_with(&path, extensions, out);
            }
        } else if path.extension().is_some_and(|e| extensions.iter().any(|x| e == *x)) {
            out.push(path);
        }
    }
}

fn sources() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for dir in ["crates", "xtask", "tests"] {
        let dir = root().join(dir);
        if dir.exists() {
            files_with(&dir, &["rs"], &mut files);
        }
    }
    assert!(!files.is_empty());
    files
}

#[test]
fn every_rust_file_starts_with_a_module_doc() {
    for file in sources() {
        let text = fs::read_to_string(&file).unwrap();
        // A library whose crate page is its README (as crates.io shows it).
        let readme = text.starts_with("#![doc = include_str!(\"../README.md\")]")
            && file.ends_with("src/lib.rs")
            && file.parent().and_then(Path::parent).is_some_and(|c| c.join("README.md").is_file());
        assert!(
            text.starts_with("//!") || readme,
            "{} must begin with a `//!` line saying what it is for",
            file.display()
        );
    }
}

#[test]
fn every_published_crate_is_ready_for_crates_io() {
    for dir in fs::read_dir(root().join("crates")).unwrap().map(|e| e.unwrap().path()) {
        let manifest = fs::read_to_string(dir.join("Cargo.toml")).unwrap();
        if manifest.contains("publish = false") {
            continue;
        }
        let name = dir.display();
        assert!(manifest.contains("name = \"frontier-"), "{name}: a published package is named frontier-…");
        for key in [
            "description = ",
            "repository.workspace = true",
            "readme = \"README.md\"",
            "keywords = ",
            "categories = ",
            "[lib]\nname = ",
        ] {
            assert!(manifest.contains(key), "{name}/Cargo.toml lacks `{key}`");
        }
        for file in ["README.md", "LICENSE"] {
            assert!(dir.join(file).is_file(), "{name} has no {file}: a package holds only its own folder");
        }
        let lib = fs::read_to_string(dir.join("src/lib.rs")).unwrap();
        assert!(lib.starts_with("#![doc = include_str!(\"../README.md\")]"), "{name}: the crate page is its README");
        let readme = fs::read_to_string(dir.join("README.md")).unwrap();
        assert!(readme.contains("```rust"), "{name}/README.md has no example (it is the crate's doc test)");
    }
}

#[test]
fn no_unfinished_code() {
    let banned = [concat!("todo", "!("), concat!("unimplemented", "!("), concat!("dbg", "!(")];
    for file in sources() {
        let text = fs::read_to_string(&file).unwrap();
        for b in banned {
            assert!(!text.contains(b), "{} contains {b}", file.display());
        }
    }
}

#[test]
fn every_crate_uses_the_workspace_package_and_lints() {
    for dir in fs::read_dir(root().join("crates")).unwrap().map(|e| e.unwrap().path()).chain([root().join("xtask")]) {
        let manifest = fs::read_to_string(dir.join("Cargo.toml")).unwrap();
        for key in [
            "edition.workspace = true",
            "rust-version.workspace = true",
            "license.workspace = true",
            "[lints]\nworkspace = true",
        ] {
            assert!(manifest.contains(key), "{}/Cargo.toml lacks `{key}`", dir.display());
        }
    }
}

#[test]
fn ci_runs_the_readme_test_command() {
    let ci = fs::read_to_string(root().join(".ci/run")).unwrap();
    let readme = fs::read_to_string(root().join("README.md")).unwrap();
    assert!(ci.contains("cargo xtask test"), ".ci/run must call `cargo xtask test`");
    assert!(readme.contains("cargo xtask test"), "README.md must give the test command");
    assert!(root().join("Cargo.lock").exists(), "Cargo.lock is committed");
}

/// Files a user reads: sources, benchmark peers, docs, configs and the README.
fn documents() -> Vec<PathBuf> {
    let mut files = vec![root().join("README.md"), root().join("Cargo.toml")];
    for dir in ["crates", "xtask", "tests", "docs", "configs"] {
        files_with(&root().join(dir), &["rs", "md", "py", "toml", "json"], &mut files);
    }
    files
}

#[test]
fn docs_stand_alone() {
    // The repository is read without the team's notes: code and docs cite the
    // repository's own docs or the paper, never a document or tracker outside it.
    let outside = [concat!("SP", "EC §"), concat!("SP", "EC section"), concat!("the SP", "EC")];
    for file in documents() {
        let text = fs::read_to_string(&file).unwrap();
        for (n, line) in text.lines().enumerate() {
            for word in outside {
                assert!(
                    !line.contains(word),
                    "{}:{}: cites a document outside the repository: {line}",
                    file.display(),
                    n + 1
                );
            }
            let lower = line.to_lowercase();
            let issue = lower
                .match_indices("issue ")
                .any(|(i, m)| lower[i + m.len()..].trim_start_matches('#').starts_with(|c: char| c.is_ascii_digit()));
            assert!(!issue, "{}:{}: cites an issue number, which a user cannot look up: {line}", file.display(), n + 1);
        }
    }
}

#[test]
fn every_cited_doc_exists() {
    for file in documents() {
        let text = fs::read_to_string(&file).unwrap();
        for (i, _) in text.match_indices("docs/") {
            let rest = &text[i..];
            let end = rest.find(|c: char| !(c.is_ascii_alphanumeric() || "/_-.".contains(c))).unwrap_or(rest.len());
            let cited = rest[..end].trim_end_matches('.');
            if cited.ends_with(".md") {
                assert!(root().join(cited).exists(), "{} cites {cited}, which does not exist", file.display());
            }
        }
    }
}
