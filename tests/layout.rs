//! The layout rules, checked on the source tree so they hold after the next
//! change too: the library's layers (every `crate::` path of library code
//! names a module of a lower layer: [`LAYERS`]), no function in `src/` over
//! 150 lines, every output file name spelled in one source file
//! (`src/files/names.rs`), no test that branches on the build profile.

use std::path::{Path, PathBuf};

const MAX_FN_LINES: usize = 150;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The source with comments blanked and every string or char literal
/// replaced by `""` / `' '` (newlines kept, so line numbers hold), and the
/// string literals' contents.
fn strip(src: &str) -> (String, Vec<String>) {
    let b = src.as_bytes();
    let (mut out, mut strings) = (String::with_capacity(src.len()), Vec::new());
    let newlines = |s: &[u8]| "\n".repeat(s.iter().filter(|&&c| c == b'\n').count());
    let mut i = 0;
    while i < b.len() {
        let rest = &b[i..];
        let ident_before = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if rest.starts_with(b"//") {
            i += rest.iter().position(|&c| c == b'\n').unwrap_or(rest.len());
        } else if rest.starts_with(b"/*") {
            let end = rest
                .windows(2)
                .position(|w| w == b"*/")
                .map_or(rest.len(), |p| p + 2);
            out.push_str(&newlines(&rest[..end]));
            i += end;
        } else if rest[0] == b'r'
            && !ident_before
            && rest.len() > 1
            && (rest[1] == b'"' || rest[1] == b'#')
        {
            let hashes = rest[1..].iter().take_while(|&&c| c == b'#').count();
            if rest.get(1 + hashes) != Some(&b'"') {
                out.push('r');
                i += 1;
                continue;
            }
            let open = 2 + hashes;
            let close: Vec<u8> = std::iter::once(b'"')
                .chain(std::iter::repeat_n(b'#', hashes))
                .collect();
            let end = rest[open..]
                .windows(close.len())
                .position(|w| w == close.as_slice())
                .map_or(rest.len(), |p| open + p + close.len());
            strings.push(String::from_utf8_lossy(&rest[open..end - close.len()]).into_owned());
            out.push_str("\"\"");
            out.push_str(&newlines(&rest[..end]));
            i += end;
        } else if rest[0] == b'"' {
            let mut j = 1;
            while j < rest.len() && rest[j] != b'"' {
                j += if rest[j] == b'\\' { 2 } else { 1 };
            }
            strings.push(String::from_utf8_lossy(&rest[1..j.min(rest.len())]).into_owned());
            out.push_str("\"\"");
            out.push_str(&newlines(&rest[..(j + 1).min(rest.len())]));
            i += j + 1;
        } else if rest[0] == b'\'' {
            // a char literal ('x', '\n', '\u{..}'), else a lifetime
            let len = if rest.get(1) == Some(&b'\\') {
                rest[2..].iter().position(|&c| c == b'\'').map(|p| p + 3)
            } else {
                src[i + 1..].chars().next().and_then(|c| {
                    let n = 1 + c.len_utf8();
                    (rest.get(n) == Some(&b'\'')).then_some(n + 1)
                })
            };
            match len {
                Some(n) => {
                    out.push_str("' '");
                    i += n;
                }
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            let ch = src[i..].chars().next().unwrap_or(' ');
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    (out, strings)
}

/// (name, first line, number of lines) of every function with a body.
fn functions(code: &str) -> Vec<(String, usize, usize)> {
    let b = code.as_bytes();
    let mut found = Vec::new();
    let mut k = 0;
    while let Some(p) = code[k..].find("fn ") {
        let at = k + p;
        k = at + 3;
        if at > 0 && (b[at - 1].is_ascii_alphanumeric() || b[at - 1] == b'_') {
            continue;
        }
        let name: String = code[at + 3..]
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() {
            continue;
        }
        // the body: the first `{` before any `;` (a declaration has none)
        let mut j = at + 3;
        while j < b.len() && b[j] != b'{' && b[j] != b';' {
            j += 1;
        }
        if j >= b.len() || b[j] == b';' {
            continue;
        }
        let mut depth = 0usize;
        let mut end = j;
        for (q, &c) in b.iter().enumerate().skip(j) {
            if c == b'{' {
                depth += 1;
            } else if c == b'}' {
                depth -= 1;
                if depth == 0 {
                    end = q;
                    break;
                }
            }
        }
        let line = |pos: usize| code[..pos].matches('\n').count() + 1;
        found.push((name, line(at), line(end) - line(at) + 1));
    }
    found
}

/// The byte ranges of the `#[cfg(test)]` modules' bodies in stripped code.
fn test_module_ranges(code: &str) -> Vec<(usize, usize)> {
    let mut ranges = Vec::new();
    let mut k = 0;
    while let Some(p) = code[k..].find("#[cfg(test)]") {
        let at = k + p;
        k = at + 1;
        let after = &code[at..];
        let Some(m) = after.find("mod ") else { break };
        let Some(open) = after[m..].find('{') else {
            break;
        };
        if after[..m].contains(';') || after[m..m + open].contains(';') {
            continue;
        }
        let start = at + m + open;
        let mut depth = 0usize;
        for (q, c) in code[start..].char_indices() {
            if c == '{' {
                depth += 1;
            } else if c == '}' {
                depth -= 1;
                if depth == 0 {
                    ranges.push((start, start + q));
                    break;
                }
            }
        }
    }
    ranges
}

/// The string literals of `src` outside its `#[cfg(test)]` modules (tests
/// name their own inputs).
fn library_strings(src: &str) -> Vec<String> {
    let (code, strings) = strip(src);
    // the literals are numbered in order of appearance; find which fall
    // inside a test module by counting the `""` placeholders before it
    let test_ranges = test_module_ranges(&code);
    code.match_indices("\"\"")
        .enumerate()
        .filter(|(_, (pos, _))| !test_ranges.iter().any(|&(a, b)| *pos > a && *pos < b))
        .filter_map(|(n, _)| strings.get(n).cloned())
        .collect()
}

fn src_files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    rust_files(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("src"),
        &mut files,
    );
    assert!(files.len() > 50, "the source tree was not found");
    files
}

#[test]
fn no_function_in_src_is_longer_than_150_lines() {
    let mut long = Vec::new();
    for f in src_files() {
        let text = std::fs::read_to_string(&f).unwrap();
        for (name, line, n) in functions(&strip(&text).0) {
            if n > MAX_FN_LINES {
                long.push(format!("{}:{line} {name}: {n} lines", f.display()));
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions over {MAX_FN_LINES} lines:\n{}",
        long.join("\n")
    );
}

/// Functions a screen can hold (issue 26 point 5): most are well under
/// this many lines, and the count of those over it may only go down.
const SCREEN_FN_LINES: usize = 80;
/// Functions over [`SCREEN_FN_LINES`] in library code (test modules left
/// out) when the ratchet was last moved; lower it as functions are split.
const MAX_FNS_OVER_A_SCREEN: usize = 19;

#[test]
fn functions_over_a_screen_only_get_fewer() {
    let mut long = Vec::new();
    for f in src_files() {
        let text = std::fs::read_to_string(&f).unwrap();
        let code = strip(&text).0;
        let tests = test_module_ranges(&code);
        let starts: Vec<usize> = code.match_indices('\n').map(|(i, _)| i).collect();
        for (name, line, n) in functions(&code) {
            let at = if line >= 2 { starts[line - 2] } else { 0 };
            if n > SCREEN_FN_LINES && !tests.iter().any(|&(a, b)| a <= at && at < b) {
                let rel = f.strip_prefix(env!("CARGO_MANIFEST_DIR")).unwrap_or(&f);
                long.push((n, format!("{}:{line} {name}: {n} lines", rel.display())));
            }
        }
    }
    long.sort_by_key(|l| std::cmp::Reverse(l.0));
    let list: Vec<&str> = long.iter().map(|(_, s)| s.as_str()).collect();
    println!(
        "{} functions over {SCREEN_FN_LINES} lines:\n{}",
        long.len(),
        list.join("\n")
    );
    assert!(
        long.len() <= MAX_FNS_OVER_A_SCREEN,
        "{} functions over {SCREEN_FN_LINES} lines, {MAX_FNS_OVER_A_SCREEN} allowed: split the new one\n{}",
        long.len(),
        list.join("\n")
    );
}

#[test]
fn the_length_check_sees_through_strings_comments_and_nested_blocks() {
    let src = "fn a() {\n let s = \"}{\";\n // }\n /* { */\n if x { y } \n}\nfn b();\nfn c<'a>(x: &'a str) -> char { '}' }\n";
    let f = functions(&strip(src).0);
    assert_eq!(
        f,
        vec![("a".to_string(), 1, 6), ("c".to_string(), 8, 1)],
        "{f:?}"
    );
}

#[test]
fn library_strings_leave_out_test_modules() {
    let src = "fn f() { g(\"report.json\"); }\n#[cfg(test)]\nmod tests {\n fn t() { h(\"tracks.csv\"); }\n}\nfn k() { m(\"angles.csv\"); }\n";
    assert_eq!(library_strings(src), ["report.json", "angles.csv"]);
}

#[test]
fn every_output_file_name_is_spelled_in_one_source_file() {
    let names_rs = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/files/names.rs");
    let (_, defined) = strip(&std::fs::read_to_string(&names_rs).unwrap());
    let names: Vec<&String> = defined
        .iter()
        .filter(|s| s.contains('.') && !s.contains('{'))
        .collect();
    assert!(
        names.iter().any(|n| *n == "tracks.csv") && names.len() >= 14,
        "{names:?}"
    );
    let mut elsewhere = Vec::new();
    for f in src_files().into_iter().filter(|f| *f != names_rs) {
        for s in &library_strings(&std::fs::read_to_string(&f).unwrap()) {
            for n in &names {
                // the name as a file name in a literal (a path or a message)
                let hit = s.match_indices(n.as_str()).any(|(p, _)| {
                    let before = s[..p].chars().next_back();
                    !before.is_some_and(|c| c.is_alphanumeric() || c == '_')
                });
                if hit {
                    elsewhere.push(format!("{}: {s:?}", f.display()));
                }
            }
        }
    }
    assert!(
        elsewhere.is_empty(),
        "output file names spelled outside src/files/names.rs:\n{}",
        elsewhere.join("\n")
    );
}

#[test]
fn no_test_branches_on_the_build_profile() {
    let mut files = Vec::new();
    rust_files(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("tests"),
        &mut files,
    );
    let me = Path::new(file!()).file_name().unwrap();
    let bad: Vec<String> = files
        .iter()
        .filter(|f| f.file_name() != Some(me))
        .filter(|f| {
            let (code, _) = strip(&std::fs::read_to_string(f).unwrap());
            // the cfg name spelled in two halves, so that this file does
            // not itself contain it
            code.contains(concat!("debug", "_assertions"))
        })
        .map(|f| f.display().to_string())
        .collect();
    assert!(
        bad.is_empty(),
        "tests that branch on the build profile (cfg debug-assertions): {bad:?}"
    );
}

/// The library's layers, lowest first. Library code (outside its
/// `#[cfg(test)]` modules) may name, through a `crate::` path, only the
/// modules of a lower layer: data flows one way, and no two modules of one
/// layer know each other. Why this order:
/// - leaves: progress (the progress trait and the cancel token, which the
///   numerical loops read), then the numerical building blocks and the
///   error vocabulary (no stage: a stage's own error is wrapped, not named);
///   then the warnings (which name a frame's problem) and the files leaf
///   (every file name, the atomic write) that any stage may write through;
/// - modal, then model: computation on records and on the arm's parameters,
///   which needs no video stage (the model's backbone uses modal poles);
/// - rig: the rig file, parsed into the model's arm and the stages' keys;
/// - the video stages in pipeline order, the camera model first because the
///   detector and the tracker consult the imaging geometry (a tilted
///   camera's disk shapes, the search radius in metres); the pipeline
///   streams source -> detect; inspect proposes a `[targets]` section from
///   the detector and the tracker's chain order;
/// - measure composes them; report renders; output writes; the twin (synth)
///   renders through the model and the writers; analyze composes all;
///   batch runs analyze over manifests. The binary (`src/main.rs`,
///   `src/cli/`) sits on top and is not part of the library.
const LAYERS: &[&[&str]] = &[
    &["progress"],
    &["numeric", "error"],
    &["warning", "files"],
    &["modal"],
    &["model"],
    &["rig"],
    &["source", "rig_write"],
    &["camera"],
    &["detect"],
    &["track", "pipeline"],
    &["kinematics", "inspect"],
    &["measure"],
    &["report"],
    &["output"],
    &["synth"],
    &["analyze"],
    &["batch"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

/// The top-level module a library file belongs to (`src/modal/fit.rs` ->
/// `modal`, `src/rig.rs` -> `rig`); None for the binary and the crate root.
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    (!matches!(name, "main" | "lib" | "cli")).then(|| name.to_string())
}

/// The top-level modules that library code names through `crate::` paths
/// (`use crate::a::b`, `crate::a::f()`, `use crate::{a, b::c}`), with the
/// line of each, outside `#[cfg(test)]` modules, comments and strings.
/// A top-level file's `super::x` is `crate::x`.
fn crate_imports(src: &str, top_level_file: bool) -> Vec<(String, usize)> {
    let (code, _) = strip(src);
    let tests = test_module_ranges(&code);
    let b = code.as_bytes();
    let ident = |i: usize| -> String {
        code[i..]
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let line = |pos: usize| code[..pos].matches('\n').count() + 1;
    let mut found = Vec::new();
    let mut prefixes = vec!["crate::"];
    if top_level_file {
        prefixes.push("super::");
    }
    for prefix in prefixes {
        for (at, _) in code.match_indices(prefix) {
            if at > 0 && (b[at - 1].is_ascii_alphanumeric() || b[at - 1] == b'_') {
                continue;
            }
            if tests.iter().any(|&(a, z)| at > a && at < z) {
                continue;
            }
            let rest = at + prefix.len();
            if b.get(rest) == Some(&b'{') {
                // a group: every path's first name at the group's top level
                let mut depth = 0usize;
                let mut start = rest + 1;
                for (q, &c) in b.iter().enumerate().skip(rest) {
                    match c {
                        b'{' => depth += 1,
                        b'}' | b',' if depth == 1 => {
                            let name = ident(
                                start + (code[start..].len() - code[start..].trim_start().len()),
                            );
                            if !name.is_empty() {
                                found.push((name, line(at)));
                            }
                            if c == b'}' {
                                break;
                            }
                            start = q + 1;
                        }
                        b'}' => depth -= 1,
                        _ => {}
                    }
                }
            } else {
                found.push((ident(rest), line(at)));
            }
        }
    }
    found
}

#[test]
fn the_import_scan_reads_paths_groups_and_leaves_out_tests() {
    let src = "use crate::modal::fit;\nuse crate::{error::Result, track, rig::{A, B}};\nfn f() { crate::camera::g(); } // crate::report\nconst S: &str = \"crate::output\";\n#[cfg(test)]\nmod tests {\n use crate::analyze;\n}\n";
    let got: Vec<String> = crate_imports(src, false)
        .into_iter()
        .map(|(m, _)| m)
        .collect();
    assert_eq!(got, ["modal", "error", "track", "rig", "camera"]);
    let sup: Vec<String> = crate_imports("use super::model::Arm;\n", true)
        .into_iter()
        .map(|(m, _)| m)
        .collect();
    assert_eq!(sup, ["model"]);
    assert!(crate_imports("use super::model::Arm;\n", false).is_empty());
}

/// Issue 26 point 1: the library's imports follow [`LAYERS`]; the error
/// vocabulary and the warnings name no stage.
#[test]
fn library_imports_follow_the_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    let declared: Vec<String> = lib
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .filter_map(|l| l.strip_suffix(';'))
        .map(str::to_string)
        .collect();
    let unplaced: Vec<&String> = declared.iter().filter(|m| layer_of(m).is_none()).collect();
    assert!(
        unplaced.is_empty(),
        "modules of lib.rs in no layer of tests/layout.rs's LAYERS: {unplaced:?}"
    );
    let mut against = Vec::new();
    for f in src_files() {
        let Some(module) = module_of(&src, &f) else {
            continue;
        };
        let from = layer_of(&module)
            .unwrap_or_else(|| panic!("{}: module {module} is in no layer", f.display()));
        let top_level_file = f.parent() == Some(src.as_path());
        for (to, line) in crate_imports(&std::fs::read_to_string(&f).unwrap(), top_level_file) {
            // the crate root re-exports the error module's two names
            let to = if matches!(to.as_str(), "Error" | "Result") {
                "error".to_string()
            } else {
                to
            };
            if to == module {
                continue;
            }
            match layer_of(&to) {
                Some(l) if l < from => {}
                Some(_) => against.push(format!("{}:{line}: {module} imports {to}", f.display())),
                None => {}
            }
        }
    }
    assert!(
        against.is_empty(),
        "imports against the layer order (a module may import only lower layers):\n{}",
        against.join("\n")
    );
    // the vocabulary of errors and warnings sits under every stage
    for leaf in ["error", "warning"] {
        assert!(
            layer_of(leaf).is_some() && layer_of(leaf) < layer_of("modal"),
            "{leaf} must stay under the stages"
        );
    }
}
