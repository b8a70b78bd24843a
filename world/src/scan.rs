//! The fast range scan: analytic beam intersection against the walls and discs near the robot.
//!
//! Rapier's ray casts ([`crate::physics::Physics::oracle_scan`]) are the correctness oracle; this
//! is the fast path. Per scan: one query of a uniform bucket grid over the static wall rectangles
//! (the buckets overlapping the sensor's range square), then each candidate rectangle or disc is
//! tested only against the beams inside its angular span as seen from the sensor. Spans come from
//! a cheap polynomial atan2, padded so no beam is ever missed; the intersection itself is exact
//! (slab test for boxes, quadratic for discs). Nothing allocates after the first scan.

use crate::walls::Rect;

/// A disc obstacle (another robot, a walking person).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disc {
    pub centre: [f32; 2],
    pub radius: f32,
}

/// Beam directions of one sensor, relative to the robot's heading.
#[derive(Clone, Debug)]
pub struct BeamTable {
    /// Angle of beam 0 relative to the heading (rad).
    pub start: f32,
    /// Angle between consecutive beams (rad).
    pub step: f32,
    pub beams: usize,
    pub range: f32,
    rel: Vec<[f32; 2]>,
}

impl BeamTable {
    /// `beams` beams over `fov` radians centred on the heading; a full circle does not repeat
    /// its first beam at the end.
    pub fn new(beams: usize, fov: f32, range: f32) -> BeamTable {
        let full = fov >= std::f32::consts::TAU - 1e-6;
        let step = if beams <= 1 {
            0.0
        } else if full {
            fov / beams as f32
        } else {
            fov / (beams - 1) as f32
        };
        let start = if beams <= 1 {
            0.0
        } else if full {
            -std::f32::consts::PI
        } else {
            -fov / 2.0
        };
        let rel = (0..beams)
            .map(|i| {
                let a = start + i as f32 * step;
                [a.cos(), a.sin()]
            })
            .collect();
        BeamTable { start, step, beams, range, rel }
    }

    /// Angle of beam `i` relative to the heading.
    pub fn angle(&self, i: usize) -> f32 {
        self.start + i as f32 * self.step
    }

    /// Direction of beam `i` for a robot facing `heading`.
    pub fn direction(&self, i: usize, heading: f32) -> [f32; 2] {
        let (s, c) = heading.sin_cos();
        let [x, y] = self.rel[i];
        [c * x - s * y, s * x + c * y]
    }
}

/// The static walls, bucketed on a uniform grid for the per-scan neighbourhood query.
pub struct StaticIndex {
    rects: Vec<Rect>,
    origin: [f32; 2],
    cell: f32,
    nx: usize,
    ny: usize,
    /// CSR: rect ids of bucket b are `items[starts[b]..starts[b + 1]]`.
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl StaticIndex {
    pub fn new(rects: Vec<Rect>, cell: f32) -> StaticIndex {
        let mut lo = [f32::MAX; 2];
        let mut hi = [f32::MIN; 2];
        for r in &rects {
            for k in 0..2 {
                lo[k] = lo[k].min(r.min[k]);
                hi[k] = hi[k].max(r.max[k]);
            }
        }
        if rects.is_empty() {
            lo = [0.0; 2];
            hi = [cell; 2];
        }
        let nx = (((hi[0] - lo[0]) / cell).ceil() as usize).max(1);
        let ny = (((hi[1] - lo[1]) / cell).ceil() as usize).max(1);
        let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); nx * ny];
        let idx = StaticIndex {
            rects: Vec::new(),
            origin: lo,
            cell,
            nx,
            ny,
            starts: Vec::new(),
            items: Vec::new(),
        };
        for (i, r) in rects.iter().enumerate() {
            let (x0, y0) = idx.bucket_of(r.min);
            let (x1, y1) = idx.bucket_of(r.max);
            for by in y0..=y1 {
                for bx in x0..=x1 {
                    buckets[by * nx + bx].push(i as u32);
                }
            }
        }
        let mut starts = Vec::with_capacity(nx * ny + 1);
        let mut items = Vec::new();
        for b in &buckets {
            starts.push(items.len() as u32);
            items.extend_from_slice(b);
        }
        starts.push(items.len() as u32);
        StaticIndex { rects, starts, items, ..idx }
    }

    pub fn rects(&self) -> &[Rect] {
        &self.rects
    }

    fn bucket_of(&self, p: [f32; 2]) -> (usize, usize) {
        let bx = ((p[0] - self.origin[0]) / self.cell).floor().clamp(0.0, (self.nx - 1) as f32) as usize;
        let by = ((p[1] - self.origin[1]) / self.cell).floor().clamp(0.0, (self.ny - 1) as f32) as usize;
        (bx, by)
    }
}

/// Reusable per-scanner buffers (so scans allocate nothing).
#[derive(Default)]
pub struct ScanScratch {
    stamp: Vec<u32>,
    epoch: u32,
    dirs: Vec<[f32; 2]>,
    inv: Vec<[f32; 2]>,
}

/// Where a scan is taken from: the sensor's position and heading, and the disc of the robot
/// that carries it (which its own sensor does not see).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Viewpoint {
    pub origin: [f32; 2],
    pub heading: f32,
    pub own_disc: Option<usize>,
}

/// Dynamic obstacles at the time of the scan.
pub struct DynamicScene<'a> {
    pub rects: &'a [Rect],
    pub discs: &'a [Disc],
}

/// Fill `out[i]` with the distance along beam `i` to the nearest obstacle seen from `from`, or
/// `beams.range` if nothing is hit.
pub fn scan(
    index: &StaticIndex,
    dynamic: &DynamicScene<'_>,
    from: Viewpoint,
    beams: &BeamTable,
    scratch: &mut ScanScratch,
    out: &mut [f32],
) {
    let Viewpoint { origin, heading, own_disc: skip_disc } = from;
    let n = beams.beams.min(out.len());
    let range = beams.range;
    out[..n].fill(range);
    scratch.dirs.clear();
    scratch.inv.clear();
    for i in 0..n {
        let d = beams.direction(i, heading);
        scratch.dirs.push(d);
        scratch.inv.push([inv(d[0]), inv(d[1])]);
    }
    if scratch.stamp.len() < index.rects.len() {
        scratch.stamp.resize(index.rects.len(), 0);
    }
    scratch.epoch = scratch.epoch.wrapping_add(1);
    if scratch.epoch == 0 {
        scratch.stamp.fill(0);
        scratch.epoch = 1;
    }
    let epoch = scratch.epoch;
    let ctx = Ctx { origin, heading, beams, n };
    // dynamic obstacles first (few), so the static rings below can stop early
    for r in dynamic.rects {
        rect_beams(&ctx, r, &scratch.inv, out);
    }
    for (k, d) in dynamic.discs.iter().enumerate() {
        if Some(k) != skip_disc {
            disc_beams(&ctx, d, &scratch.dirs, out);
        }
    }
    // static walls: buckets in rings of growing Chebyshev distance around the sensor's bucket;
    // stop once the ring is farther than the longest beam so far (everything beyond is hidden)
    let (x0, y0) = index.bucket_of([origin[0] - range, origin[1] - range]);
    let (x1, y1) = index.bucket_of([origin[0] + range, origin[1] + range]);
    let (cx, cy) = index.bucket_of(origin);
    let kmax = (cx - x0).max(x1 - cx).max(cy - y0).max(y1 - cy);
    for k in 0..=kmax {
        if k > 0 {
            let lo_x = index.origin[0] + (cx as f32 - (k - 1) as f32) * index.cell;
            let hi_x = index.origin[0] + (cx + k) as f32 * index.cell;
            let lo_y = index.origin[1] + (cy as f32 - (k - 1) as f32) * index.cell;
            let hi_y = index.origin[1] + (cy + k) as f32 * index.cell;
            let ring_distance =
                (origin[0] - lo_x).min(hi_x - origin[0]).min(origin[1] - lo_y).min(hi_y - origin[1]);
            let longest = out[..n].iter().copied().fold(0.0f32, f32::max);
            if ring_distance >= longest {
                break;
            }
        }
        let (rx0, rx1) = (cx.saturating_sub(k).max(x0), (cx + k).min(x1));
        let (ry0, ry1) = (cy.saturating_sub(k).max(y0), (cy + k).min(y1));
        for by in ry0..=ry1 {
            let mut visit = |bx: usize| {
                let b = by * index.nx + bx;
                for &id in &index.items[index.starts[b] as usize..index.starts[b + 1] as usize] {
                    let slot = &mut scratch.stamp[id as usize];
                    if *slot == epoch {
                        continue;
                    }
                    *slot = epoch;
                    rect_beams(&ctx, &index.rects[id as usize], &scratch.inv, out);
                }
            };
            // an edge row of the ring is all of it; the other rows only its two end columns
            if by + k == cy || by == cy + k {
                (rx0..=rx1).for_each(&mut visit);
            } else {
                if let Some(left) = cx.checked_sub(k).filter(|x| *x >= rx0) {
                    visit(left);
                }
                if cx + k <= rx1 {
                    visit(cx + k);
                }
            }
        }
    }
}

struct Ctx<'a> {
    origin: [f32; 2],
    heading: f32,
    beams: &'a BeamTable,
    n: usize,
}

fn inv(v: f32) -> f32 {
    if v.abs() < 1e-12 { f32::INFINITY.copysign(v) } else { 1.0 / v }
}

/// Padding added to every angular span: covers the atan2 approximation error and rounding.
const SPAN_PAD: f32 = 2e-3;

/// Call `f(i)` for every beam whose angle lies within `[lo, hi]` (absolute angles, hi - lo < 2 pi).
fn for_beams_in_span(ctx: &Ctx<'_>, lo: f32, hi: f32, mut f: impl FnMut(usize)) {
    use std::f32::consts::TAU;
    let b = ctx.beams;
    if b.step <= 0.0 {
        // a single beam
        let rel = wrap_pi(b.start + ctx.heading - (lo + hi) * 0.5);
        if rel.abs() <= (hi - lo) * 0.5 {
            f(0);
        }
        return;
    }
    let t_lo = (lo - ctx.heading - b.start).rem_euclid(TAU);
    let span = hi - lo;
    for shift in [0.0, -TAU] {
        let a = t_lo + shift;
        let z = a + span;
        if z < 0.0 {
            continue;
        }
        let i0 = (a / b.step).ceil().max(0.0) as usize;
        let i1f = (z / b.step).floor();
        if i1f < 0.0 {
            continue;
        }
        let i1 = (i1f as usize).min(ctx.n.saturating_sub(1));
        for i in i0..=i1 {
            if i < ctx.n {
                f(i);
            }
        }
    }
}

fn rect_beams(ctx: &Ctx<'_>, r: &Rect, inv: &[[f32; 2]], out: &mut [f32]) {
    let p = ctx.origin;
    let dist = r.distance(p);
    if dist >= ctx.beams.range {
        return;
    }
    if dist == 0.0 {
        // the sensor is inside this box: every beam reads 0
        out[..ctx.n].fill(0.0);
        return;
    }
    let c = r.centre();
    let psi = fast_atan2(c[1] - p[1], c[0] - p[0]);
    let (s, co) = psi.sin_cos();
    let mut lo = f32::MAX;
    let mut hi = f32::MIN;
    for q in [[r.min[0], r.min[1]], [r.max[0], r.min[1]], [r.min[0], r.max[1]], [r.max[0], r.max[1]]] {
        let v = [q[0] - p[0], q[1] - p[1]];
        // angle of v relative to the centre direction
        let a = fast_atan2(co * v[1] - s * v[0], co * v[0] + s * v[1]);
        lo = lo.min(a);
        hi = hi.max(a);
    }
    for_beams_in_span(ctx, psi + lo - SPAN_PAD, psi + hi + SPAN_PAD, |i| {
        let [ix, iy] = inv[i];
        let tx1 = (r.min[0] - p[0]) * ix;
        let tx2 = (r.max[0] - p[0]) * ix;
        let ty1 = (r.min[1] - p[1]) * iy;
        let ty2 = (r.max[1] - p[1]) * iy;
        let t_in = tx1.min(tx2).max(ty1.min(ty2));
        let t_out = tx1.max(tx2).min(ty1.max(ty2));
        if t_out >= t_in && t_out >= 0.0 && !t_in.is_nan() {
            let t = t_in.max(0.0);
            if t < out[i] {
                out[i] = t;
            }
        }
    });
}

fn disc_beams(ctx: &Ctx<'_>, d: &Disc, dirs: &[[f32; 2]], out: &mut [f32]) {
    let p = ctx.origin;
    let oc = [d.centre[0] - p[0], d.centre[1] - p[1]];
    let dist2 = oc[0] * oc[0] + oc[1] * oc[1];
    let dist = dist2.sqrt();
    if dist - d.radius >= ctx.beams.range {
        return;
    }
    if dist <= d.radius {
        out[..ctx.n].fill(0.0);
        return;
    }
    let psi = fast_atan2(oc[1], oc[0]);
    let half = (d.radius / dist).asin();
    let c2 = dist2 - d.radius * d.radius;
    for_beams_in_span(ctx, psi - half - SPAN_PAD, psi + half + SPAN_PAD, |i| {
        let [dx, dy] = dirs[i];
        let b = oc[0] * dx + oc[1] * dy;
        let disc = b * b - c2;
        if disc >= 0.0 && b > 0.0 {
            let t = c2 / (b + disc.sqrt()); // = b - sqrt(disc), numerically stable
            if t < out[i] {
                out[i] = t;
            }
        }
    });
}

fn wrap_pi(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    (a + PI).rem_euclid(TAU) - PI
}

/// atan2 with a max error of about 1e-5 rad (a minimax polynomial on [0, 1]).
pub fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let ax = x.abs();
    let ay = y.abs();
    let mx = ax.max(ay);
    if mx == 0.0 {
        return 0.0;
    }
    let a = ax.min(ay) / mx;
    let s = a * a;
    let mut r = ((-0.046_496_473 * s + 0.159_314_22) * s - 0.327_622_77) * s * a + a;
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan2_is_close() {
        for i in 0..1000 {
            let a = i as f32 * 0.0123 - 6.0;
            let (y, x) = (a.sin() * 3.0, a.cos() * 3.0);
            assert!((fast_atan2(y, x) - y.atan2(x)).abs() < 2e-4, "{a}");
        }
    }

    #[test]
    fn box_around_the_sensor_reads_known_distances() {
        // a 4 x 2 m room (walls 0.1 m thick) with the sensor at (1, 0.5): east wall at 3, west 1,
        // north 0.5, south 0.5 (inner faces)
        let walls = vec![
            Rect { min: [-1.0, -0.1], max: [3.1, 0.0] },
            Rect { min: [-1.0, 1.0], max: [3.1, 1.1] },
            Rect { min: [-1.1, -0.1], max: [-1.0, 1.1] },
            Rect { min: [3.0, -0.1], max: [3.1, 1.1] },
        ];
        let index = StaticIndex::new(walls, 1.0);
        let beams = BeamTable::new(4, std::f32::consts::TAU, 10.0);
        let mut out = [0.0; 4];
        let mut scratch = ScanScratch::default();
        let none = DynamicScene { rects: &[], discs: &[] };
        let from = Viewpoint { origin: [1.0, 0.5], heading: 0.0, own_disc: None };
        scan(&index, &none, from, &beams, &mut scratch, &mut out);
        // beams at -pi (west), -pi/2 (south), 0 (east), pi/2 (north)
        for (got, want) in out.iter().zip([2.0, 0.5, 2.0, 0.5]) {
            assert!((got - want).abs() < 1e-5, "{out:?}");
        }
    }
}
