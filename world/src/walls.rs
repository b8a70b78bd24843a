//! Static walls from the occupancy image: blocked cells merged into few axis-aligned rectangles.
//!
//! Greedy rectangle merging: scan rows bottom-up; at each blocked cell not yet covered, grow a
//! run to the right, then grow it upwards while the whole run is blocked and uncovered. Every
//! blocked cell ends up in exactly one rectangle, so the union of the rectangles is exactly the
//! blocked area (what a per-pixel collider set would be, with far fewer colliders).

use scenario::map::OccupancyMap;

/// An axis-aligned rectangle in metres (map frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub min: [f32; 2],
    pub max: [f32; 2],
}

impl Rect {
    pub fn from_centre(centre: [f64; 2], size: [f64; 2]) -> Rect {
        Rect {
            min: [(centre[0] - size[0] / 2.0) as f32, (centre[1] - size[1] / 2.0) as f32],
            max: [(centre[0] + size[0] / 2.0) as f32, (centre[1] + size[1] / 2.0) as f32],
        }
    }
    pub fn centre(&self) -> [f32; 2] {
        [(self.min[0] + self.max[0]) * 0.5, (self.min[1] + self.max[1]) * 0.5]
    }
    pub fn half_extents(&self) -> [f32; 2] {
        [(self.max[0] - self.min[0]) * 0.5, (self.max[1] - self.min[1]) * 0.5]
    }
    pub fn contains(&self, p: [f32; 2]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }
    /// Distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, p: [f32; 2]) -> f32 {
        let dx = (self.min[0] - p[0]).max(0.0).max(p[0] - self.max[0]);
        let dy = (self.min[1] - p[1]).max(0.0).max(p[1] - self.max[1]);
        (dx * dx + dy * dy).sqrt()
    }
}

/// Merge the map's blocked cells into rectangles (cell rows/columns, then metres).
pub fn merge_blocked_cells(map: &OccupancyMap) -> Vec<Rect> {
    let (w, h) = (map.width as usize, map.height as usize);
    let mut covered = vec![false; w * h];
    let blocked = |c: usize, r: usize| map.is_blocked(c as u32, r as u32);
    let res = map.resolution;
    let mut out = Vec::new();
    for r in 0..h {
        let mut c = 0;
        while c < w {
            if !blocked(c, r) || covered[r * w + c] {
                c += 1;
                continue;
            }
            let mut c1 = c + 1;
            while c1 < w && blocked(c1, r) && !covered[r * w + c1] {
                c1 += 1;
            }
            let mut r1 = r + 1;
            while r1 < h && (c..c1).all(|cc| blocked(cc, r1) && !covered[r1 * w + cc]) {
                r1 += 1;
            }
            for rr in r..r1 {
                covered[rr * w + c..rr * w + c1].fill(true);
            }
            out.push(Rect {
                min: [(map.origin[0] + c as f64 * res) as f32, (map.origin[1] + r as f64 * res) as f32],
                max: [(map.origin[0] + c1 as f64 * res) as f32, (map.origin[1] + r1 as f64 * res) as f32],
            });
            c = c1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use scenario::map::Cell;
    use std::path::PathBuf;

    fn map_from(rows_top_first: &[&str]) -> OccupancyMap {
        let h = rows_top_first.len();
        let w = rows_top_first[0].len();
        let mut cells = Vec::new();
        for row in rows_top_first.iter().rev() {
            cells.extend(row.chars().map(|c| if c == '#' { Cell::Occupied } else { Cell::Free }));
        }
        OccupancyMap {
            width: w as u32,
            height: h as u32,
            resolution: 1.0,
            origin: [0.0, 0.0],
            cells,
            yaml_file: PathBuf::new(),
            image_file: PathBuf::new(),
        }
    }

    #[test]
    fn rectangles_cover_exactly_the_blocked_cells() {
        let map = map_from(&["#####", "#...#", "#.#.#", "#...#", "#####"]);
        let rects = merge_blocked_cells(&map);
        assert!(rects.len() <= 5, "{rects:?}");
        for r in 0..5u32 {
            for c in 0..5u32 {
                let p = [c as f32 + 0.5, r as f32 + 0.5];
                let n = rects.iter().filter(|q| q.contains(p)).count();
                assert_eq!(n, usize::from(map.is_blocked(c, r)), "cell {c},{r}");
            }
        }
    }

    #[test]
    fn shipped_cumberland_merges_into_few_rectangles() {
        let s = scenario::embedded::find("cumberland").unwrap().load().unwrap();
        let rects = merge_blocked_cells(&s.map);
        let blocked = s.map.cells.iter().filter(|c| **c != Cell::Free).count();
        assert!(rects.len() * 4 < blocked, "{} rectangles for {blocked} cells", rects.len());
    }
}
