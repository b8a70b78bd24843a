//! The paper's real and mixed experiments (`paper-real`, `paper-mixed`) on the authored
//! `mit-room` map: they load from the embedded bytes, carry the Table 2 team, and the map keeps
//! its promises (ten targets clear of walls, a connected graph with loops, portable walls that
//! really cut a doorway without ever cutting a target off).

use std::collections::VecDeque;

use scenario::embedded;
use scenario::map::OccupancyMap;
use scenario::spec::{MovingWallSpec, Scenario, SensorKind};

const KOBUKI_RADIUS: f64 = 0.178;

fn load(name: &str) -> Scenario {
    embedded::find(name).unwrap_or_else(|| panic!("no embedded scenario {name}")).load().unwrap()
}

/// Connected components of the patrol graph (union-find over its undirected edges).
fn graph_is_connected(s: &Scenario) -> bool {
    let n = s.graph.vertex_count();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for e in s.graph.undirected_edges() {
        let (a, b) = (root(&mut parent, e.a as usize), root(&mut parent, e.b as usize));
        parent[a] = b;
    }
    let r0 = root(&mut parent, 0);
    (0..n).all(|i| root(&mut parent, i) == r0)
}

/// Cells a Kobuki's centre can occupy: free of the static map and of the given closed walls,
/// by the robot radius.
fn driveable(map: &OccupancyMap, closed: &[&MovingWallSpec]) -> Vec<bool> {
    let res = map.resolution;
    let mut ok = Vec::with_capacity((map.width * map.height) as usize);
    for r in 0..map.height {
        for c in 0..map.width {
            let x = map.origin[0] + (c as f64 + 0.5) * res;
            let y = map.origin[1] + (r as f64 + 0.5) * res;
            let in_wall = closed.iter().any(|w| {
                (x - w.closed[0]).abs() < w.size[0] / 2.0 + KOBUKI_RADIUS
                    && (y - w.closed[1]).abs() < w.size[1] / 2.0 + KOBUKI_RADIUS
            });
            ok.push(!in_wall && map.disc_is_free(x, y, KOBUKI_RADIUS));
        }
    }
    ok
}

/// 4-connected BFS step counts from a point to every cell (`u32::MAX` = unreachable).
fn steps_from(map: &OccupancyMap, ok: &[bool], from: [f64; 2]) -> Vec<u32> {
    let (c, r) = map.cell_at(from[0], from[1]).unwrap();
    let w = map.width as usize;
    let start = r as usize * w + c as usize;
    let mut dist = vec![u32::MAX; ok.len()];
    assert!(ok[start], "start ({}, {}) is not driveable", from[0], from[1]);
    dist[start] = 0;
    let mut queue = VecDeque::from([start]);
    while let Some(i) = queue.pop_front() {
        let (col, row) = (i % w, i / w);
        let mut push = |j: usize| {
            if ok[j] && dist[j] == u32::MAX {
                dist[j] = dist[i] + 1;
                queue.push_back(j);
            }
        };
        if col > 0 {
            push(i - 1);
        }
        if col + 1 < w {
            push(i + 1);
        }
        if row > 0 {
            push(i - w);
        }
        if i + w < ok.len() {
            push(i + w);
        }
    }
    dist
}

fn cell_index(map: &OccupancyMap, p: [f64; 2]) -> usize {
    let (c, r) = map.cell_at(p[0], p[1]).unwrap();
    r as usize * map.width as usize + c as usize
}

#[test]
fn both_scenarios_load_with_ten_targets_on_a_connected_graph_with_loops() {
    for name in ["paper-real", "paper-mixed"] {
        let s = load(name);
        assert_eq!(s.graph.vertex_count(), 10, "{name}");
        assert!(graph_is_connected(&s), "{name}: patrol graph is not connected");
        // a connected graph with more edges than a tree has a cycle
        assert!(s.graph.undirected_edges().len() >= s.graph.vertex_count(), "{name}: no loop");
        let [w, h] = s.map.size_m();
        assert!((14.0..=16.0).contains(&w) && (11.0..=13.0).contains(&h), "{name}: {w} x {h} m");
        assert!((s.map.resolution - 0.05).abs() < 1e-12);
        for v in &s.graph.vertices {
            let [x, y] = v.position_m;
            assert!(
                s.map.disc_is_free(x, y, KOBUKI_RADIUS + 0.3),
                "{name}: vertex {} too close to a wall",
                v.id
            );
        }
        assert_eq!(s.duration.0, 30 * 60 * 1_000_000, "{name}");
        assert_eq!(s.people.count, 1, "{name}: one walking person");
    }
}

#[test]
fn teams_follow_table_2() {
    let real = load("paper-real");
    let caps: Vec<_> =
        real.robots.iter().map(|r| (r.capabilities.max_velocity, r.capabilities.max_acceleration)).collect();
    assert_eq!(caps, vec![(0.15, 1.5), (0.20, 1.75), (0.25, 2.0)]);
    for r in &real.robots {
        assert_eq!(r.sensor, SensorKind::Depth, "{}", r.name);
        assert_eq!(r.capabilities.mass, 2.4, "{}", r.name);
        assert!((r.description.mass_kg - 2.4).abs() < 1e-9, "{}: URDF mass", r.name);
        assert!((r.description.radius_m - KOBUKI_RADIUS).abs() < 1e-9, "{}: URDF radius", r.name);
    }
    let mixed = load("paper-mixed");
    assert_eq!(mixed.robots.len(), 4);
    assert_eq!(
        &mixed.robots[..3],
        &real.robots[..],
        "the mixed team's real robots are the real experiment's"
    );
    let virt = &mixed.robots[3];
    assert_eq!(
        (virt.capabilities.max_velocity, virt.capabilities.mass, virt.sensor),
        (0.4, 0.10, SensorKind::Laser)
    );
}

#[test]
fn closed_portable_walls_cut_their_doorway_but_no_target_off() {
    let s = load("paper-real");
    assert!(!s.walls.is_empty());
    let toggles: Vec<u64> = s.walls.iter().flat_map(|w| w.toggle_at.iter().map(|t| t.0)).collect();
    assert!(toggles.contains(&(10 * 60 * 1_000_000)) && toggles.contains(&(20 * 60 * 1_000_000)));
    let v = |id: usize| s.graph.vertices[id].position_m;
    let open = driveable(&s.map, &[]);
    let all: Vec<&MovingWallSpec> = s.walls.iter().collect();
    let closed = driveable(&s.map, &all);
    for wall in &s.walls {
        // an open wall lies inside a static wall or off the floor: it blocks nothing
        let [ox, oy] = wall.open;
        assert!(s.map.blocked_at(ox, oy), "{}: open position is on the floor", wall.name);
    }
    // every target stays reachable from every other with all portable walls closed at once
    for a in 0..10 {
        let d = steps_from(&s.map, &closed, v(a));
        for b in 0..10 {
            assert!(
                d[cell_index(&s.map, v(b))] != u32::MAX,
                "target {b} cut off from {a} with the walls closed"
            );
        }
    }
    // the paper's case: closing the road between targets 0 and 1 makes them (and 8) far apart
    let north = s.walls.iter().find(|w| w.name == "north-door").unwrap();
    let only_north = driveable(&s.map, &[north]);
    let before = steps_from(&s.map, &open, v(0));
    let after = steps_from(&s.map, &only_north, v(0));
    for target in [1, 8] {
        let (b, a) = (before[cell_index(&s.map, v(target))], after[cell_index(&s.map, v(target))]);
        assert!(a > 2 * b, "target {target}: {b} steps with the door open, {a} with it closed");
    }
}
