//! The bus's modules depend on each other one way only: every `crate::<module>` path in a
//! module's code (comments and doc links excluded) is an edge, and the graph of top-level
//! modules must have no cycle. Why a test: a cycle (the ports importing the node that imports
//! them) is what made the old single endpoint module grow; this keeps the split honest.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The code of a Rust source, comments removed (line comments, doc comments, block comments),
/// string and char literals kept as they are (no module path hides in them here).
fn code_of(source: &str) -> String {
    let mut out = String::with_capacity(source.len());
    let mut chars = source.chars().peekable();
    let mut in_string = false;
    while let Some(c) = chars.next() {
        if in_string {
            out.push(c);
            if c == '\\' {
                out.extend(chars.next());
            } else if c == '"' {
                in_string = false;
            }
            continue;
        }
        match (c, chars.peek()) {
            // The char literal '"' opens no string.
            ('\'', Some('"')) => {
                out.push(c);
                out.extend(chars.next());
            }
            ('"', _) => {
                in_string = true;
                out.push(c);
            }
            ('/', Some('/')) => {
                for c in chars.by_ref() {
                    if c == '\n' {
                        out.push('\n');
                        break;
                    }
                }
            }
            ('/', Some('*')) => {
                chars.next();
                let mut last = ' ';
                for c in chars.by_ref() {
                    if last == '*' && c == '/' {
                        break;
                    }
                    last = c;
                }
            }
            _ => out.push(c),
        }
    }
    out
}

/// The top-level modules `code` names through `crate::`: `crate::a::b` and `use crate::{a, b::c}`.
fn crate_modules(code: &str) -> BTreeSet<String> {
    let ident = |s: &str| s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
    let mut found = BTreeSet::new();
    for (at, _) in code.match_indices("crate::") {
        let preceded_by_ident =
            code[..at].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_');
        if preceded_by_ident {
            continue;
        }
        let rest = &code[at + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // Top-level items of the group: split at commas outside nested braces.
            let mut depth = 0;
            let mut start = 0;
            for (i, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => {
                        found.insert(ident(group[start..i].trim()));
                        break;
                    }
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        found.insert(ident(group[start..i].trim()));
                        start = i + 1;
                    }
                    _ => {}
                }
            }
        } else {
            found.insert(ident(rest));
        }
    }
    found.retain(|m| !m.is_empty());
    found
}

/// Every `.rs` file under `dir`, as one text.
fn sources_under(dir: &Path) -> String {
    let mut text = String::new();
    for entry in std::fs::read_dir(dir).expect("read a module folder") {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            text += &sources_under(&path);
        } else if path.extension().and_then(|e| e.to_str()) == Some("rs") {
            text += &std::fs::read_to_string(&path).expect("read module");
            text.push('\n');
        }
    }
    text
}

/// Module -> the modules it names, for every top-level module of the crate at `manifest_dir`
/// (`src/<module>.rs`, or `src/<module>/` with its submodules taken as one; lib.rs and main.rs,
/// the crate roots, are left out: they declare and re-export, they are not modules).
fn module_graph(manifest_dir: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let src = manifest_dir.join("src");
    let mut graph = BTreeMap::new();
    for entry in std::fs::read_dir(&src).expect("read src/") {
        let path = entry.expect("dir entry").path();
        let Some(stem) = path.file_stem().and_then(|s| s.to_str()) else { continue };
        let source = if path.is_dir() {
            sources_under(&path)
        } else if path.extension().and_then(|e| e.to_str()) == Some("rs") && stem != "lib" && stem != "main" {
            std::fs::read_to_string(&path).expect("read module")
        } else {
            continue;
        };
        graph.entry(stem.to_string()).or_insert_with(BTreeSet::new).extend(crate_modules(&code_of(&source)));
    }
    // Only edges between the crate's own modules (re-exports at the root resolve elsewhere).
    let modules: BTreeSet<String> = graph.keys().cloned().collect();
    for (module, deps) in graph.iter_mut() {
        deps.retain(|d| modules.contains(d) && d != module);
    }
    graph
}

/// A cycle of `graph`, if it has one (depth-first search, the path on the stack).
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit<'a>(
        at: &'a str,
        graph: &'a BTreeMap<String, BTreeSet<String>>,
        stack: &mut Vec<&'a str>,
        done: &mut BTreeSet<&'a str>,
    ) -> Option<Vec<String>> {
        if let Some(i) = stack.iter().position(|m| *m == at) {
            let mut cycle: Vec<String> = stack[i..].iter().map(|m| m.to_string()).collect();
            cycle.push(at.to_string());
            return Some(cycle);
        }
        if !done.insert(at) {
            return None;
        }
        stack.push(at);
        for next in graph.get(at).into_iter().flatten() {
            if let Some(cycle) = visit(next, graph, stack, done) {
                return Some(cycle);
            }
        }
        stack.pop();
        None
    }
    let mut done = BTreeSet::new();
    graph.keys().find_map(|m| visit(m, graph, &mut Vec::new(), &mut done))
}

#[test]
fn the_bus_modules_depend_on_each_other_without_a_cycle() {
    let graph = module_graph(Path::new(env!("CARGO_MANIFEST_DIR")));
    for port in ["node", "publisher", "subscriber", "inbox", "wakeup", "waiter", "presence", "hint"] {
        assert!(graph.contains_key(port), "module {port} missing from the graph: {graph:?}");
    }
    assert!(graph["publisher"].contains("node"), "the edges are read: {graph:?}");
    if let Some(cycle) = find_cycle(&graph) {
        panic!("module cycle in bus: {}", cycle.join(" -> "));
    }
    // The ports depend on the node, never the reverse.
    assert!(
        graph["node"]
            .is_disjoint(&["publisher", "subscriber", "inbox", "wakeup", "waiter"].map(String::from).into())
    );
}

/// The other crates the issue names keep their modules acyclic too (a module and its folder of
/// submodules count as one).
#[test]
fn the_harness_agent_world_and_recorder_modules_have_no_cycle() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for krate in ["bench", "agents", "world", "recorder"] {
        let graph = module_graph(&root.join(krate));
        assert!(graph.len() > 2, "{krate}: the modules are read: {graph:?}");
        if let Some(cycle) = find_cycle(&graph) {
            panic!("module cycle in {krate}: {}", cycle.join(" -> "));
        }
    }
}

#[test]
fn the_graph_reader_sees_grouped_imports_and_ignores_comments_and_cycles_are_found() {
    let code = code_of(
        "use crate::{a::X, b, c::{d, e}};\nlet q = '\"'; // use crate::f;\n/// [`crate::g`]\n/* crate::h */ let s = \"x\"; crate::i::j();\nmy_crate::k();",
    );
    assert_eq!(crate_modules(&code), ["a", "b", "c", "i"].map(String::from).into());
    let graph: BTreeMap<String, BTreeSet<String>> =
        [("a", vec!["b"]), ("b", vec!["c"]), ("c", vec!["a"]), ("d", vec![])]
            .into_iter()
            .map(|(m, deps)| (m.to_string(), deps.into_iter().map(String::from).collect()))
            .collect();
    assert_eq!(find_cycle(&graph), Some(["a", "b", "c", "a"].map(String::from).to_vec()));
    let mut acyclic = graph;
    acyclic.get_mut("c").unwrap().clear();
    assert_eq!(find_cycle(&acyclic), None);
}
