//! Paths on the occupancy map between two points, for driving along a patrol-graph arc.
//!
//! A patrol-graph edge is not a straight line: its cost is the length of a path through the
//! floor plan, which can turn corners. Like the reference simulator's robots (which drive with
//! ROS move_base on the map), an agent plans each leg on the static occupancy grid: A* over
//! 8-connected cells of a grid inflated by the robot's radius, with a penalty near walls so
//! paths keep to the middle of corridors, then shortened by line-of-sight pruning. Moving walls
//! and other robots are not in the static map: the navigator's sensor handles them.
//!
//! Integer costs and a fixed tie-break make paths identical on every run. The search buffers are
//! allocated once per agent and reused; they are read only where this search's stamp is set, so
//! they start as untouched zero pages and are resident only where searches went (7 bytes a cell).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use glam::DVec2;
use scenario::map::OccupancyMap;

const STRAIGHT: u32 = 10;
const DIAGONAL: u32 = 14;
/// Cells within this many cells beyond the inflation radius cost extra, decreasing outward.
const PENALTY_BAND: u32 = 6;
const PENALTY_PER_CELL: u32 = 6;

/// The planner of one robot on one map.
pub struct GridPlanner {
    width: u32,
    height: u32,
    resolution: f64,
    origin: DVec2,
    /// Chessboard distance (cells) to the nearest blocked cell, saturated.
    clearance: Vec<u16>,
    /// Cells whose clearance is below this are not driveable for this robot.
    min_clearance: u16,
    /// Cost from the start, valid where `stamp` is this search's.
    g: Vec<u32>,
    /// Which of [`NEIGHBOURS`] leads from the cell's parent to it ([`START`]: the start cell).
    parent: Vec<u8>,
    stamp: Vec<u16>,
    search: u16,
    open: BinaryHeap<Reverse<(u32, u32)>>,
}

/// The parent code of the start cell (the neighbour codes are 0-7).
const START: u8 = 8;

impl GridPlanner {
    /// A planner for a disc robot of `radius` metres (plus `margin`) on `map`.
    pub fn new(map: &OccupancyMap, radius: f64, margin: f64) -> Self {
        let (w, h) = (map.width, map.height);
        let n = (w * h) as usize;
        // multi-source BFS from every blocked cell (8-connected: chessboard distance)
        let mut clearance = vec![u16::MAX; n];
        let mut queue = std::collections::VecDeque::new();
        for r in 0..h {
            for c in 0..w {
                if map.is_blocked(c, r) {
                    clearance[(r * w + c) as usize] = 0;
                    queue.push_back((c, r));
                }
            }
        }
        while let Some((c, r)) = queue.pop_front() {
            let d = clearance[(r * w + c) as usize];
            if d >= 250 {
                continue;
            }
            for (dc, dr) in NEIGHBOURS {
                let (nc, nr) = (c as i64 + dc, r as i64 + dr);
                if nc < 0 || nr < 0 || nc >= w as i64 || nr >= h as i64 {
                    continue;
                }
                let i = (nr as u32 * w + nc as u32) as usize;
                if clearance[i] > d + 1 {
                    clearance[i] = d + 1;
                    queue.push_back((nc as u32, nr as u32));
                }
            }
        }
        let min_clearance = (((radius + margin) / map.resolution).ceil() as u16).max(1);
        GridPlanner {
            width: w,
            height: h,
            resolution: map.resolution,
            origin: DVec2::new(map.origin[0], map.origin[1]),
            clearance,
            min_clearance,
            g: vec![0; n],
            parent: vec![0; n],
            stamp: vec![0; n],
            search: 0,
            open: BinaryHeap::new(),
        }
    }

    fn cell_of(&self, p: DVec2) -> Option<(u32, u32)> {
        let c = ((p.x - self.origin.x) / self.resolution).floor();
        let r = ((p.y - self.origin.y) / self.resolution).floor();
        (c >= 0.0 && r >= 0.0 && c < self.width as f64 && r < self.height as f64)
            .then_some((c as u32, r as u32))
    }

    fn centre(&self, i: u32) -> DVec2 {
        let (c, r) = (i % self.width, i / self.width);
        self.origin + DVec2::new((c as f64 + 0.5) * self.resolution, (r as f64 + 0.5) * self.resolution)
    }

    fn passable_with(&self, i: usize, need: u16) -> bool {
        self.clearance[i] >= need
    }

    /// The nearest cell to `p` with at least `need` clearance (within a few cells), so a start
    /// or goal slightly inside the inflated zone still connects.
    fn snap(&self, p: DVec2, need: u16) -> Option<u32> {
        let (c0, r0) = self.cell_of(p)?;
        for radius in 0..=12i64 {
            let mut best: Option<(i64, u32)> = None;
            for dr in -radius..=radius {
                for dc in -radius..=radius {
                    if dr.abs().max(dc.abs()) != radius {
                        continue;
                    }
                    let (c, r) = (c0 as i64 + dc, r0 as i64 + dr);
                    if c < 0 || r < 0 || c >= self.width as i64 || r >= self.height as i64 {
                        continue;
                    }
                    let i = (r as u32 * self.width + c as u32) as usize;
                    if self.passable_with(i, need) {
                        let d2 = dc * dc + dr * dr;
                        if best.is_none_or(|(bd, bi)| (d2, i as u32) < (bd, bi)) {
                            best = Some((d2, i as u32));
                        }
                    }
                }
            }
            if let Some((_, i)) = best {
                return Some(i);
            }
        }
        None
    }

    /// A path from `from` to `to` as waypoints (excluding `from`, ending exactly at `to`), or
    /// `None` when the map has no way through for this robot. Tries the full inflation first,
    /// then a tighter one (narrow doors), before giving up.
    pub fn plan(&mut self, from: DVec2, to: DVec2, out: &mut Vec<DVec2>) -> bool {
        out.clear();
        let full = self.min_clearance;
        for need in [full, full.saturating_sub(1).max(1), 1] {
            if self.plan_with(from, to, need, out) {
                return true;
            }
        }
        false
    }

    fn plan_with(&mut self, from: DVec2, to: DVec2, need: u16, out: &mut Vec<DVec2>) -> bool {
        let (Some(start), Some(goal)) = (self.snap(from, need), self.snap(to, need)) else { return false };
        self.search = self.search.wrapping_add(1);
        if self.search == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.search = 1;
        }
        let w = self.width;
        let (gc, gr) = (goal % w, goal / w);
        let h = |i: u32| -> u32 {
            let (c, r) = (i % w, i / w);
            let (dx, dy) = (c.abs_diff(gc), r.abs_diff(gr));
            STRAIGHT * dx.max(dy) + (DIAGONAL - STRAIGHT) * dx.min(dy)
        };
        self.open.clear();
        self.visit(start, 0, START);
        self.open.push(Reverse((h(start), start)));
        let mut found = false;
        while let Some(Reverse((f, i))) = self.open.pop() {
            let gi = self.g[i as usize];
            if f > gi.saturating_add(h(i)) {
                continue; // stale entry
            }
            if i == goal {
                found = true;
                break;
            }
            let (c, r) = (i % w, i / w);
            for (code, (dc, dr)) in (0u8..).zip(NEIGHBOURS) {
                let (nc, nr) = (c as i64 + dc, r as i64 + dr);
                if nc < 0 || nr < 0 || nc >= w as i64 || nr >= self.height as i64 {
                    continue;
                }
                let j = nr as u32 * w + nc as u32;
                if !self.passable_with(j as usize, need) {
                    continue;
                }
                let step = if dc != 0 && dr != 0 { DIAGONAL } else { STRAIGHT };
                let extra = self.clearance[j as usize].saturating_sub(need) as u32;
                let penalty = PENALTY_BAND.saturating_sub(extra) * PENALTY_PER_CELL;
                let ng = gi + step + penalty;
                let seen = self.stamp[j as usize] == self.search;
                if !seen || ng < self.g[j as usize] {
                    self.visit(j, ng, code);
                    self.open.push(Reverse((ng + h(j), j)));
                }
            }
        }
        if !found {
            return false;
        }
        // walk back, then prune by line of sight
        let mut cells = Vec::new();
        let mut i = goal;
        loop {
            cells.push(i);
            let code = self.parent[i as usize];
            if code == START {
                break;
            }
            let (dc, dr) = NEIGHBOURS[code as usize];
            let (c, r) = (i64::from(i % w) - dc, i64::from(i / w) - dr);
            i = r as u32 * w + c as u32;
        }
        cells.reverse();
        let mut anchor = 0;
        let mut k = 1;
        while k < cells.len() {
            if k + 1 < cells.len() && self.line_of_sight(cells[anchor], cells[k + 1], need) {
                k += 1;
                continue;
            }
            if k + 1 < cells.len() {
                out.push(self.centre(cells[k]));
                anchor = k;
            }
            k += 1;
        }
        out.push(to);
        true
    }

    fn visit(&mut self, i: u32, g: u32, parent: u8) {
        self.stamp[i as usize] = self.search;
        self.g[i as usize] = g;
        self.parent[i as usize] = parent;
    }

    /// True when every cell on the segment between the two cells' centres is passable.
    fn line_of_sight(&self, a: u32, b: u32, need: u16) -> bool {
        let (pa, pb) = (self.centre(a), self.centre(b));
        let steps = ((pb - pa).length() / (self.resolution * 0.5)).ceil().max(1.0) as usize;
        (0..=steps).all(|s| {
            let p = pa + (pb - pa) * (s as f64 / steps as f64);
            self.cell_of(p).is_some_and(|(c, r)| self.passable_with((r * self.width + c) as usize, need))
        })
    }
}

const NEIGHBOURS: [(i64, i64); 8] = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)];

#[cfg(test)]
mod tests {
    use super::*;
    use scenario::map::Cell;

    /// A 40 x 20 map at 0.1 m with a wall down the middle (x = 2 m) open only near the top.
    fn map_with_wall() -> OccupancyMap {
        let (w, h) = (40u32, 20u32);
        let mut cells = vec![Cell::Free; (w * h) as usize];
        for r in 0..h {
            for c in 0..w {
                let border = c == 0 || r == 0 || c == w - 1 || r == h - 1;
                let wall = c == 20 && r < 14;
                if border || wall {
                    cells[(r * w + c) as usize] = Cell::Occupied;
                }
            }
        }
        OccupancyMap {
            width: w,
            height: h,
            resolution: 0.1,
            origin: [0.0, 0.0],
            cells,
            yaml_file: "t.yaml".into(),
            image_file: "t.pgm".into(),
        }
    }

    #[test]
    fn a_path_goes_around_the_wall_and_stays_clear_of_it() {
        let map = map_with_wall();
        let mut p = GridPlanner::new(&map, 0.15, 0.02);
        let mut out = Vec::new();
        let (from, to) = (DVec2::new(0.8, 0.5), DVec2::new(3.2, 0.5));
        assert!(p.plan(from, to, &mut out));
        assert_eq!(*out.last().unwrap(), to);
        // it must pass through the gap above the wall (y > 1.4 m) near x = 2 m
        assert!(out.iter().any(|w| w.y > 1.4), "{out:?}");
        // every straight leg stays off the wall
        let mut prev = from;
        for &w in &out {
            for s in 0..=50 {
                let q = prev + (w - prev) * (s as f64 / 50.0);
                assert!(!map.blocked_at(q.x, q.y), "leg {prev:?} -> {w:?} crosses a wall at {q:?}");
            }
            prev = w;
        }
        // deterministic
        let mut again = Vec::new();
        assert!(p.plan(from, to, &mut again));
        assert_eq!(out, again);
    }

    #[test]
    fn a_search_after_the_stamps_wrap_ignores_the_cells_of_earlier_searches() {
        let map = map_with_wall();
        let (from, to) = (DVec2::new(0.8, 0.5), DVec2::new(3.2, 0.5));
        let (mut expected, mut out) = (Vec::new(), Vec::new());
        assert!(GridPlanner::new(&map, 0.15, 0.02).plan(to, from, &mut expected));
        let mut p = GridPlanner::new(&map, 0.15, 0.02);
        assert!(p.plan(from, to, &mut out));
        // The next search's stamp wraps to 0 and restarts at 1, the stamp the cells of the first
        // search carry: without the reset it would take their costs and parents for its own.
        p.search = u16::MAX;
        assert!(p.plan(to, from, &mut out));
        assert_eq!(out, expected);
    }

    #[test]
    fn no_way_through_is_reported() {
        let mut map = map_with_wall();
        for r in 0..map.height {
            map.cells[(r * map.width + 20) as usize] = Cell::Occupied;
        }
        let mut p = GridPlanner::new(&map, 0.15, 0.02);
        let mut out = Vec::new();
        assert!(!p.plan(DVec2::new(0.8, 0.5), DVec2::new(3.2, 0.5), &mut out));
    }
}
