//! Helpers shared by the world's integration tests: scenario variants and a small box map.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use scenario::embedded;
use scenario::spec::{self, Scenario};

/// The embedded grid-test scenario with textual replacements applied.
pub fn grid_variant(replacements: &[(&str, &str)]) -> Scenario {
    variant("grid-test", replacements)
}

/// An embedded scenario with textual replacements applied to its TOML.
pub fn variant(name: &str, replacements: &[(&str, &str)]) -> Scenario {
    let src = embedded::find(name).unwrap();
    let mut text = String::from_utf8(src.files[0].bytes.to_vec()).unwrap();
    for (from, to) in replacements {
        assert!(text.contains(from), "'{from}' not in {name}");
        text = text.replace(from, to);
    }
    spec::parse(src, &text, Path::new(src.toml)).unwrap()
}

/// A unique temporary folder for this test process.
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("world-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A closed box map: `w_px` x `h_px` cells of `res` m, walls `wall_px` thick at the border; one
/// laser robot at `start`, no noise unless given. Returns the scenario and its folder.
pub fn box_scenario(
    tag: &str,
    w_px: usize,
    h_px: usize,
    res: f64,
    wall_px: usize,
    start: [f64; 2],
    noise: f64,
) -> (Scenario, PathBuf) {
    let dir = temp_dir(tag);
    let mut pgm = format!("P5\n{w_px} {h_px}\n255\n").into_bytes();
    for r in 0..h_px {
        for c in 0..w_px {
            let wall = r < wall_px || c < wall_px || r >= h_px - wall_px || c >= w_px - wall_px;
            pgm.push(if wall { 0 } else { 255 });
        }
    }
    std::fs::write(dir.join("box.pgm"), pgm).unwrap();
    std::fs::write(
        dir.join("box.yaml"),
        format!("image: box.pgm\nresolution: {res}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.19\n"),
    )
    .unwrap();
    let (cx, cy) = ((w_px / 2) as f64, (h_px / 2) as f64);
    std::fs::write(dir.join("box.graph"), format!("1\n{w_px}\n{h_px}\n{res}\n0\n0\n\n0\n{cx}\n{cy}\n0\n"))
        .unwrap();
    std::fs::write(
        dir.join("r.urdf"),
        embedded::find("grid-test")
            .unwrap()
            .files
            .iter()
            .find(|f| f.path == "robots/robot_0.urdf")
            .unwrap()
            .bytes,
    )
    .unwrap();
    std::fs::write(
        dir.join("box.toml"),
        format!(
            "name = \"box\"\nduration = \"10s\"\nmap = \"box.yaml\"\ngraph = \"box.graph\"\n\
             [sensors.laser]\nbeams = 360\nfov_deg = 360\nrange = 20.0\nnoise_std = {noise}\n\
             [[robots]]\nname = \"R\"\nurdf = \"r.urdf\"\nmax_velocity = 0.4\nmax_acceleration = 1.0\nstart = [{}, {}]\n",
            start[0], start[1]
        ),
    )
    .unwrap();
    (spec::load(&dir.join("box.toml")).unwrap(), dir)
}
