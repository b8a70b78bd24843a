//! The checks a run passes before anything starts (`scenario::check`) and where robots start
//! (`scenario::starts`), on variants of the embedded grid-test scenario (25 vertices on a 5 x 5
//! grid, 5.7 m apart; vertex `5 * col + row`, vertex 0 top left, 24 bottom right) and on a map
//! in the layout of the patrolling simulator's move_base_arena (origin off the corner, vertices
//! at negative pixel coordinates).

use std::io;
use std::path::{Path, PathBuf};

use scenario::check::{self, CheckError, RunPlan};
use scenario::embedded::{self, EmbeddedScenario};
use scenario::source::{FileSource, normalise};
use scenario::spec::{self, Scenario, ScenarioError};
use scenario::starts;
use scenario::time::SimDuration;

/// The embedded grid-test files, with some files replaced.
struct Overlay {
    base: &'static EmbeddedScenario,
    replaced: Vec<(PathBuf, Vec<u8>)>,
}

impl FileSource for Overlay {
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        let wanted = normalise(path);
        match self.replaced.iter().find(|(p, _)| *p == wanted) {
            Some((_, bytes)) => Ok(bytes.clone()),
            None => self.base.read(path),
        }
    }
}

fn grid_text() -> String {
    String::from_utf8(embedded::find("grid-test").unwrap().files[0].bytes.to_vec()).unwrap()
}

/// grid-test with `edit` applied to its TOML and, if given, another graph file.
fn grid(edit: impl Fn(String) -> String, graph: Option<&str>) -> Result<Scenario, ScenarioError> {
    let base = embedded::find("grid-test").unwrap();
    let replaced =
        graph.map(|g| (PathBuf::from("maps/grid/grid.graph"), g.as_bytes().to_vec())).into_iter().collect();
    let text = edit(grid_text());
    spec::parse(&Overlay { base, replaced }, &text, Path::new(base.toml))
}

fn plan<'a>(teams: &'a [usize], duration: SimDuration, duration_from: &'a str) -> RunPlan<'a> {
    RunPlan { teams, teams_from: "--agents", max_team: 64, duration, duration_from }
}

fn check_grid(s: &Scenario, teams: &[usize]) -> Result<check::Checked, CheckError> {
    check::check(s, &plan(teams, s.duration, "duration"))
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Every pair of start discs is apart (radius 0.178 each).
fn assert_apart(poses: &[starts::StartPose]) {
    for (i, a) in poses.iter().enumerate() {
        for (j, b) in poses.iter().enumerate().skip(i + 1) {
            assert!(dist(a.position, b.position) >= 2.0 * 0.178, "robots {i} and {j} overlap: {poses:?}");
        }
    }
}

#[test]
fn the_shipped_scenarios_pass_and_start_where_they_ask() {
    for e in embedded::SCENARIOS {
        let s = e.load().unwrap();
        let checked = check_grid(&s, &[s.robots.len()]).unwrap_or_else(|err| panic!("{}: {err}", e.name));
        assert!(checked.warnings.is_empty(), "{}: {:?}", e.name, checked.warnings);
        for (k, p) in checked.starts[0].poses.iter().enumerate() {
            assert_eq!(Some(p.position), s.robots[k].start, "{} robot {k}", e.name);
        }
    }
}

#[test]
fn robots_without_a_start_are_spread_over_the_graph() {
    let s = grid(|t| t.replace("start_vertex = 0\n", "").replace("start_vertex = 24\n", ""), None).unwrap();
    assert_eq!(s.robots[0].start, None);
    let a = starts::plan(&s, 2).unwrap();
    // nothing asked for: the first takes the lowest vertex, the next the one farthest from it
    assert_eq!(a.poses.iter().map(|p| p.vertex).collect::<Vec<_>>(), vec![Some(0), Some(24)]);
    assert_eq!(a.poses[1].position, s.graph.vertices[24].position_m);
    assert_eq!(starts::plan(&s, 2).unwrap(), a, "deterministic");
    // one robot asks for the centre (vertex 12): the corners come next, equals by lowest id
    let s = grid(
        |t| t.replace("start_vertex = 0\n", "start_vertex = 12\n").replace("start_vertex = 24\n", ""),
        None,
    )
    .unwrap();
    let team = starts::plan(&s, 5).unwrap();
    let vertices: Vec<u32> = team.poses.iter().map(|p| p.vertex.unwrap()).collect();
    assert_eq!(vertices, vec![12, 0, 4, 20, 24]);
    assert!(team.warnings.is_empty(), "{:?}", team.warnings);
}

#[test]
fn a_team_larger_than_the_graph_cycles_and_is_spread_apart_with_a_warning() {
    let s = embedded::find("grid-test").unwrap().load().unwrap();
    let team = starts::plan(&s, 30).unwrap();
    assert_eq!(team.poses.len(), 30);
    assert_apart(&team.poses);
    let mut vertices: Vec<u32> = team.poses[2..27].iter().map(|p| p.vertex.unwrap()).collect();
    vertices.sort_unstable();
    assert_eq!(vertices, (0..25).collect::<Vec<_>>(), "the first 25 spread robots take every vertex once");
    // Five robots share a spot: three are named, the other two counted in one line.
    assert_eq!(team.warnings.len(), 4, "{:?}", team.warnings);
    assert!(team.warnings[..3].iter().all(|w| w.starts_with("robots ")), "{:?}", team.warnings);
    assert!(
        team.warnings[3].starts_with("2 more robots would start on a spot another robot has"),
        "{:?}",
        team.warnings
    );
    let checked = check_grid(&s, &[2, 30]).unwrap();
    assert_eq!(checked.starts.len(), 2);
    assert!(checked.warnings.iter().all(|w| w.starts_with("team of 30: ")), "{:?}", checked.warnings);
}

#[test]
fn robots_asked_to_start_on_one_vertex_are_moved_apart_with_a_warning() {
    let s = grid(|t| t.replace("start_vertex = 24", "start_vertex = 0"), None).unwrap();
    let team = starts::plan(&s, 2).unwrap();
    assert_eq!(team.poses[0].position, s.graph.vertices[0].position_m);
    assert_apart(&team.poses);
    let moved = dist(team.poses[1].position, s.graph.vertices[0].position_m);
    assert!(moved < 0.5, "moved to a nearby spot, not {moved} m away");
    assert_eq!(team.warnings.len(), 1);
    assert!(
        team.warnings[0].contains("robots 0 and 1 would start on the same spot (vertex 0)"),
        "{:?}",
        team.warnings
    );
}

#[test]
fn a_start_inside_a_wall_closed_at_time_zero_is_refused() {
    let text = grid_text()
        .replace("initially_closed = false", "initially_closed = true")
        .replace("start_vertex = 24", "start = [7.2, 10.05]");
    let s = grid(|_| text.clone(), None).unwrap();
    let e = check_grid(&s, &[2]).unwrap_err().to_string();
    let line = line_of(&text, "start = [7.2, 10.05]");
    assert!(e.starts_with(&format!("scenarios/grid-test.toml:{line}: field 'robots[1].start'")), "{e}");
    assert!(e.contains("inside the moving wall 'corridor-1' where it stands at t = 0 (closed)"), "{e}");
    // open at t = 0, the wall stands elsewhere and the spot is free
    let s = grid(|t| t.replace("start_vertex = 24", "start = [7.2, 10.05]"), None).unwrap();
    assert!(check_grid(&s, &[2]).is_ok());
}

/// A graph of the grid's first column (vertices 0..3 at x = 19 px, 76 px apart), with `arcs`
/// as `(from, to)` pairs; vertex `coincide` (if any) placed on vertex 0.
fn column_graph(arcs: &[(u32, u32)], coincide: Option<u32>) -> String {
    let mut text = String::from("4 344 344 0.075 0 0\n");
    for v in 0..4u32 {
        let y = if coincide == Some(v) { 325 } else { 325 - 76 * v };
        let out: Vec<String> =
            arcs.iter().filter(|(a, _)| *a == v).map(|(_, b)| format!("{b} N 76")).collect();
        text.push_str(&format!("{v} 19 {y} {} {}\n", out.len(), out.join(" ")));
    }
    text
}

#[test]
fn a_graph_that_is_not_strongly_connected_is_refused_naming_a_pair() {
    let both = |pairs: &[(u32, u32)]| pairs.iter().flat_map(|&(a, b)| [(a, b), (b, a)]).collect::<Vec<_>>();
    let starts_on_0 = |t: String| t.replace("start_vertex = 24", "start_vertex = 1");
    // two islands: {0, 1} and {2, 3}
    let s = grid(starts_on_0, Some(&column_graph(&both(&[(0, 1), (2, 3)]), None))).unwrap();
    let e = check_grid(&s, &[2]).unwrap_err().to_string();
    assert!(e.starts_with("maps/grid/grid.graph:4: "), "{e}");
    assert!(e.contains("not strongly connected: vertex 2 cannot be reached from vertex 0"), "{e}");
    assert!(e.contains("named by scenarios/grid-test.toml field 'graph'"), "{e}");
    // a one-way arc 2 -> 3 only: 2 cannot be reached back from 3
    let s = grid(starts_on_0, Some(&column_graph(&[both(&[(0, 1), (1, 2)]), vec![(2, 3)]].concat(), None)))
        .unwrap();
    let e = check_grid(&s, &[2]).unwrap_err().to_string();
    assert!(e.contains("vertex 0 cannot be reached from vertex 3"), "{e}");
    // connected: passes
    let s = grid(starts_on_0, Some(&column_graph(&both(&[(0, 1), (1, 2), (2, 3)]), None))).unwrap();
    assert!(check_grid(&s, &[2]).is_ok());
}

#[test]
fn coincident_vertices_are_accepted_with_a_warning() {
    let both = [(0, 1), (1, 0), (1, 2), (2, 1), (2, 3), (3, 2)];
    let s = grid(|t| t.replace("start_vertex = 24", "start_vertex = 1"), Some(&column_graph(&both, Some(3))))
        .unwrap();
    let checked = check_grid(&s, &[2]).unwrap();
    assert_eq!(checked.warnings.len(), 1, "{:?}", checked.warnings);
    assert!(
        checked.warnings[0].contains("vertices 0 and 3 are at the same position (1.425, 24.375) m"),
        "{:?}",
        checked.warnings
    );
}

#[test]
fn implausible_values_are_refused_with_the_bound_in_the_message() {
    let s = embedded::find("grid-test").unwrap().load().unwrap();
    let week = SimDuration::from_secs(7 * 24 * 3600);
    assert!(check::check(&s, &plan(&[2], week, "--duration")).is_ok());
    let e = check::check(&s, &plan(&[2], SimDuration::from_secs(8 * 24 * 3600), "--duration")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "--duration: 691200 s (8.0 days) is longer than the longest plausible trial, 7 days (604800 s)"
    );
    let text = grid_text().replace("duration = \"5m\"", "duration = \"200h\"");
    let long = grid(|_| text.clone(), None).unwrap();
    let e = check_grid(&long, &[2]).unwrap_err().to_string();
    assert!(
        e.starts_with(&format!("scenarios/grid-test.toml:{}: field 'duration': ", line_of(&text, "200h"))),
        "{e}"
    );
    assert!(e.contains("7 days"), "{e}");

    let e = check::check(&s, &plan(&[2, 65], s.duration, "duration")).unwrap_err().to_string();
    assert_eq!(e, "--agents: a team of 65: teams have 1 to 64 robots (the most the bus carries)");
    assert!(check::check(&s, &plan(&[64], s.duration, "duration")).is_ok());

    for (from, to, field, bound) in [
        ("max_velocity = 0.4", "max_velocity = 10.5", "robots[0].max_velocity", "10 m/s"),
        ("max_velocity = 0.15", "max_velocity = 400", "robots[1].max_velocity", "10 m/s"),
        (
            "max_acceleration = 1.0\nmass = 0.01",
            "max_acceleration = 20.1\nmass = 0.01",
            "robots[1].max_acceleration",
            "20 m/s²",
        ),
    ] {
        let text = grid_text().replace(from, to);
        let s = grid(|_| text.clone(), None).unwrap();
        let e = check_grid(&s, &[2]).unwrap_err().to_string();
        let line = line_of(&text, to.lines().next().unwrap());
        assert!(e.starts_with(&format!("scenarios/grid-test.toml:{line}: field '{field}': ")), "{e}");
        assert!(e.contains(bound), "{e}");
    }
    let fast = grid(|t| t.replace("max_velocity = 0.4", "max_velocity = 10.0"), None).unwrap();
    assert!(check_grid(&fast, &[2]).is_ok(), "the bound itself is plausible");
}

/// The layout of the patrolling simulator's move_base_arena map: 215 x 210 px at 0.05 m with
/// its origin at (-5.375, -5.25) m (the map's centre at 0), and a graph with offset 0 whose
/// vertices sit at negative pixel coordinates; two of them coincide. All free but a border.
fn arena(dir: &Path, graph: &str) -> PathBuf {
    let (w, h) = (215usize, 210usize);
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    for r in 0..h {
        for c in 0..w {
            pgm.push(if r < 2 || c < 2 || r >= h - 2 || c >= w - 2 { 0 } else { 254 });
        }
    }
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("arena.pgm"), pgm).unwrap();
    std::fs::write(
        dir.join("arena.yaml"),
        "image: arena.pgm\nresolution: 0.050000\norigin: [-5.375, -5.25, 0.000000]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    std::fs::write(dir.join("arena.graph"), graph).unwrap();
    let urdf =
        embedded::find("grid-test").unwrap().files.iter().find(|f| f.path == "robots/robot_0.urdf").unwrap();
    std::fs::write(dir.join("r.urdf"), urdf.bytes).unwrap();
    let toml = "name = \"arena\"\nduration = \"1m\"\nmap = \"arena.yaml\"\ngraph = \"arena.graph\"\n\
                [[robots]]\nname = \"R0\"\nurdf = \"r.urdf\"\nmax_velocity = 0.4\nmax_acceleration = 1.0\nstart_vertex = 0\n\
                [[robots]]\nname = \"R1\"\nurdf = \"r.urdf\"\nmax_velocity = 0.4\nmax_acceleration = 1.0\nstart_vertex = 2\n";
    std::fs::write(dir.join("arena.toml"), toml).unwrap();
    dir.join("arena.toml")
}

const ARENA_GRAPH: &str = "4\n215\n210\n0.05\n0.0\n0.0\n\n\
0\n-80\n80\n1\n1\nE\n60\n\n\
1\n-80\n-20\n3\n0\nW\n60\n2\nE\n100\n3\nS\n100\n\n\
2\n-80\n80\n1\n1\nW\n100\n\n\
3\n30\n-80\n1\n1\nN\n100\n";

#[test]
fn a_graph_at_negative_pixels_on_a_map_with_an_offset_origin_is_valid() {
    let dir = std::env::temp_dir().join(format!("scenario-arena-{}", std::process::id()));
    let s = spec::load(&arena(&dir, ARENA_GRAPH)).unwrap();
    assert_eq!(s.graph.vertices[0].position_m, [-4.0, 4.0]);
    assert_eq!(s.graph.vertices[3].position_m, [1.5, -4.0]);
    let checked = check_grid(&s, &[2]).unwrap();
    assert_eq!(checked.warnings.len(), 2, "{:?}", checked.warnings);
    assert!(checked.warnings[0].contains("vertices 0 and 2 are at the same position (-4.000, 4.000) m"));
    assert!(checked.warnings[1].contains("robots 0 and 1 would start on the same spot (vertex 2)"));
    assert_apart(&checked.starts[0].poses);

    // 120 px west of the origin is off the map (x from -5.375 m): the error says so in metres
    let off = ARENA_GRAPH.replacen("3\n30\n-80", "3\n-120\n-80", 1);
    let e = spec::load(&arena(&dir, &off)).unwrap_err().to_string();
    let graph_file = dir.join("arena.graph");
    assert!(
        e.starts_with(&format!(
            "{}:38: vertex 3 at (-120, -80) px = (-6.000, -4.000) m lies outside the map",
            graph_file.display()
        )),
        "{e}"
    );
    assert!(e.contains("(x -5.375 .. 5.375 m, y -5.250 .. 5.250 m)"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
