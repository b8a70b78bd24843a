//! `world --validate FILE` on a table of malformed files: each gives a clear error naming the
//! file and the line or field, exit code 2, and no panic. Valid files exit 0 (with warnings on
//! stderr for what the simulator accepts but deserves a look).

mod common;

use std::path::Path;
use std::process::Command;

fn validate(path: &Path) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_world")).arg("--validate").arg(path).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn shipped_files_are_valid() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenario");
    for f in [
        "scenarios/cumberland.toml",
        "scenarios/grid-test.toml",
        "maps/cumberland/cumberland.graph",
        "maps/cumberland/cumberland.yaml",
        "maps/cumberland/cumberland.pgm",
        "maps/example/example.graph",
        "robots/robot_3.urdf",
    ] {
        let (code, out, err) = validate(&root.join(f));
        assert_eq!(code, 0, "{f}: {out}{err}");
        assert!(out.contains("valid"), "{out}");
    }
}

#[test]
fn malformed_files_name_file_and_line_or_field() {
    let dir = common::temp_dir("validate");
    let scen = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenario");
    let grid_toml = std::fs::read_to_string(scen.join("scenarios/grid-test.toml")).unwrap();
    let graph = std::fs::read_to_string(scen.join("maps/grid/grid.graph")).unwrap();
    let urdf = std::fs::read_to_string(scen.join("robots/robot_0.urdf")).unwrap();
    // scenario variants live beside the shipped one so their relative paths resolve
    let abs = |rel: &str| scen.join("scenarios").join(rel).display().to_string();
    let toml_with = |from: &str, to: &str| {
        grid_toml
            .replace("../maps/grid/grid.yaml", &abs("../maps/grid/grid.yaml"))
            .replace("../maps/grid/grid.graph", &abs("../maps/grid/grid.graph"))
            .replace("../robots/", &abs("../robots/").to_string())
            .replace(from, to)
    };
    let cases: Vec<(&str, Vec<u8>, &[&str])> = vec![
        (
            "bad-duration.toml",
            toml_with("duration = \"5m\"", "duration = \"5 minutes\"").into_bytes(),
            &["bad-duration.toml", "field 'duration'"],
        ),
        (
            "bad-vertex.toml",
            toml_with("start_vertex = 24", "start_vertex = 25").into_bytes(),
            &["bad-vertex.toml", "robots[1].start_vertex", "unknown vertex 25"],
        ),
        (
            "typo.toml",
            toml_with("max_acceleration = 1.0\nmass = 0.10", "max_acceleration = 1.0\nmas = 0.10")
                .into_bytes(),
            &["typo.toml:", "mas"],
        ),
        (
            "no-map.toml",
            toml_with("grid/grid.yaml", "grid/nope.yaml").into_bytes(),
            &["nope.yaml", "cannot read", "field 'map'"],
        ),
        ("syntax.toml", b"name = \"x\"\nduration = [\n".to_vec(), &["syntax.toml:"]),
        (
            "count.graph",
            graph.replacen("\n1\nS\n76\n5\nE\n76\n", "\n1\nS\n76\n", 1).into_bytes(),
            &["count.graph:", "compass direction"],
        ),
        (
            "neighbour.graph",
            graph.replacen("\n2\n1\nS\n76\n", "\n2\n31\nS\n76\n", 1).into_bytes(),
            &["neighbour.graph:", "neighbour 31"],
        ),
        ("short.graph", graph.as_bytes()[..graph.len() / 2].to_vec(), &["short.graph:", "file ends"]),
        (
            // vertex 24 lists no neighbours and no one lists it
            "island.graph",
            cut_off_last_vertex(&graph).into_bytes(),
            &["island.graph:", "not strongly connected: vertex 24 cannot be reached from vertex 0"],
        ),
        (
            "fast.toml",
            toml_with("max_velocity = 0.4", "max_velocity = 40").into_bytes(),
            &["fast.toml:", "field 'robots[0].max_velocity'", "10 m/s"],
        ),
        ("size.pgm", b"P5\n4 4\n255\n\x00\x00\x00".to_vec(), &["size.pgm:", "needs 16"]),
        ("magic.pgm", b"P6\n4 4\n255\n".to_vec(), &["magic.pgm:1", "magic number"]),
        ("ascii.pgm", b"P2\n2 2\n255\n0 255\nx 0\n".to_vec(), &["ascii.pgm:5", "pixel value"]),
        (
            "res.yaml",
            b"image: a.pgm\nresolution: fast\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.2\n"
                .to_vec(),
            &["res.yaml:2", "field 'resolution'"],
        ),
        (
            "noimage.yaml",
            b"resolution: 0.1\noccupied_thresh: 0.65\nfree_thresh: 0.2\n".to_vec(),
            &["noimage.yaml", "field 'image'"],
        ),
        (
            "missing-image.yaml",
            b"image: gone.pgm\nresolution: 0.1\noccupied_thresh: 0.65\nfree_thresh: 0.2\n".to_vec(),
            &["gone.pgm", "cannot read"],
        ),
        (
            "nocyl.urdf",
            urdf.replace("<cylinder length=\"0.10\" radius=\"0.178\"/>", "<sphere radius=\"0.2\"/>")
                .into_bytes(),
            &["nocyl.urdf:", "cylinder"],
        ),
        ("xml.urdf", urdf.replace("</robot>", "").into_bytes(), &["xml.urdf", "malformed URDF"]),
        (
            "massless.urdf",
            urdf.replace("value=\"0.10\"", "value=\"0\"").into_bytes(),
            &["massless.urdf", "total mass"],
        ),
        ("what.txt", b"hello".to_vec(), &["what.txt", "extension"]),
    ];
    for (name, bytes, needles) in cases {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        let (code, out, err) = validate(&p);
        assert_eq!(code, 2, "{name}: exit {code}\n{out}{err}");
        assert!(!err.contains("panicked"), "{name} panicked: {err}");
        for n in needles {
            assert!(err.contains(n), "{name}: '{n}' not in: {err}");
        }
        assert_eq!(err.trim().lines().count(), 1, "{name}: one clear line: {err}");
    }
    let (code, _, err) = validate(&dir.join("does-not-exist.toml"));
    assert_eq!(code, 2);
    assert!(err.contains("does-not-exist.toml") && err.contains("cannot read"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// The grid graph with vertex 24's arcs, and every arc to it, taken out.
fn cut_off_last_vertex(graph: &str) -> String {
    let mut tokens: Vec<String> = graph.split_whitespace().map(String::from).collect();
    // records start after the 6 header tokens: id x y k (to dir cost)*k
    let mut i = 6;
    let mut out: Vec<String> = tokens[..6].to_vec();
    while i < tokens.len() {
        let id = tokens[i].clone();
        let k: usize = tokens[i + 3].parse().unwrap();
        let arcs: Vec<&[String]> =
            tokens[i + 4..i + 4 + 3 * k].chunks(3).filter(|a| a[0] != "24" && id != "24").collect();
        out.extend_from_slice(&tokens[i..i + 3]);
        out.push(arcs.len().to_string());
        for a in arcs {
            out.extend_from_slice(a);
        }
        i += 4 + 3 * k;
    }
    tokens = out;
    tokens.join("\n") + "\n"
}

#[test]
fn coincident_vertices_pass_with_a_warning() {
    let dir = common::temp_dir("validate-coincident");
    let graph = "3 10 10 1.0 0 0\n0 1 1 1 1 E 5\n1 6 1 2 0 W 5 2 E 5\n2 1 1 1 1 W 5\n";
    let p = dir.join("twins.graph");
    std::fs::write(&p, graph).unwrap();
    let (code, out, err) = validate(&p);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("patrol graph is valid: 3 vertices"), "{out}");
    assert!(
        err.starts_with("warning: ") && err.contains("vertices 0 and 2 are at the same position"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
