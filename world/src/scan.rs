//! The fast range scan: analytic beam intersection against the walls and discs near the robot.
//!
//! Rapier's ray casts ([`crate::physics::Physics::oracle_scan`]) are the correctness oracle; this
//! is the fast path. Per scan: one query of a uniform bucket grid over the static wall rectangles
//! (the buckets overlapping the sensor's range square), then each candidate rectangle or disc is
//! tested only against the beams inside its angular span as seen from the sensor, padded by
//! `SPAN_PAD` so no beam is ever missed; the intersection itself is exact (slab test for boxes,
//! quadratic for discs). Nothing allocates after the first scan.
//!
//! Spans: a wall rectangle's span comes from a division-only pseudo-angle of its corners, turned
//! into the robot's frame, where each beam table keeps its beams sorted by pseudo-angle; discs,
//! moving boxes and walls nearer than `PSEUDO_SPAN_MIN_DIST` use a cheap polynomial atan2.
//!
//! Occlusion: the beams are also grouped into [`BINS`] direction bins, each holding the longest
//! range among its beams. A wall rectangle whose distance is at least the longest range of
//! every bin its directions fall in cannot shorten any beam, so it is skipped; inside a span, a
//! beam already shorter than the rectangle's distance is not tested.
//!
//! All of this only leaves out tests that could not change the result (each constant below says
//! why): the ranges are bit for bit those of the plain scan, which test builds keep as
//! `reference` and compare against.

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
    groups: BeamGroups,
}

impl BeamTable {
    /// `beams` beams over `fov` radians centred on the heading; a full circle does not repeat
    /// its first beam at the end. At most 65,536 beams (scenarios allow 1,024).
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
        let rel: Vec<[f32; 2]> = (0..beams)
            .map(|i| {
                let a = start + i as f32 * step;
                [a.cos(), a.sin()]
            })
            .collect();
        let groups = BeamGroups::new(&rel);
        BeamTable { start, step, beams, range, rel, groups }
    }

    /// Angle of beam `i` relative to the heading.
    pub fn angle(&self, i: usize) -> f32 {
        self.start + i as f32 * self.step
    }

    /// Direction of beam `i` for a robot facing `heading`.
    pub fn direction(&self, i: usize, heading: f32) -> [f32; 2] {
        let (s, c) = heading.sin_cos();
        self.rotated(i, s, c)
    }

    /// Beam `i` turned by the angle whose sine and cosine are `s`, `c` (the same operations as
    /// [`BeamTable::direction`], with the heading's sine and cosine taken once per scan).
    fn rotated(&self, i: usize, s: f32, c: f32) -> [f32; 2] {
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
    /// Rectangles of the current ring not seen before in this scan.
    fresh: Vec<u32>,
    dirs: Vec<[f32; 2]>,
    inv: Vec<[f32; 2]>,
    bins: Bins,
}

/// Number of direction bins of the occlusion test (at most 64: the stale set is a `u64`).
pub const BINS: usize = 64;
const _: () = assert!(BINS <= 64 && BINS.is_power_of_two());
/// Bins per pseudo-angle unit (the pseudo-angle runs over [0, 4)).
const BIN_SCALE: f32 = BINS as f32 / 4.0;
/// Pseudo-angle padding of a rectangle's bin range. A beam the plain scan tests lies within
/// `SPAN_PAD` plus the atan2 error (1e-5) and rounding of the rectangle's angular extent, and the
/// pseudo-angle changes at most as fast as the angle, so twice `SPAN_PAD` covers it.
const BIN_PAD: f32 = 2.0 * SPAN_PAD;
/// A slab-test hit lies no nearer than the rectangle's distance times (1 - 11 float epsilons):
/// rounding of the differences, the reciprocal, the product and of the beam direction's length
/// (1 +- 5 epsilons). The occlusion tests use a margin about 75 times wider.
const NEAR_MARGIN: f32 = 1e-4;
/// From this distance on (m), a rectangle's beams are chosen by pseudo-angle (cheaper than the
/// atan2 span). The two choices differ only in beams at least `SPAN_PAD` (less the atan2 error)
/// outside the rectangle's true angular span: at this distance such a beam passes the box by
/// 0.1 mm or more, 30 times the rounding error of a slab test at 50 m, so it misses both ways.
/// Nearer, the atan2 span is used.
const PSEUDO_SPAN_MIN_DIST: f32 = 0.05;

/// The beams of a table grouped by direction relative to the heading: bin of each beam, the
/// beams of each bin (CSR), and the beams sorted by pseudo-angle.
#[derive(Clone, Debug)]
struct BeamGroups {
    of_beam: Vec<u8>,
    order: Vec<u16>,
    starts: [u16; BINS + 1],
    by_pseudo: Vec<u16>,
    pseudo: Vec<f32>,
}

impl BeamGroups {
    fn new(rel: &[[f32; 2]]) -> BeamGroups {
        let of_beam: Vec<u8> = rel.iter().map(|d| bin_of(pseudo_angle(d[0], d[1]))).collect();
        let mut starts = [0u16; BINS + 1];
        for &b in &of_beam {
            starts[b as usize + 1] += 1;
        }
        for b in 0..BINS {
            starts[b + 1] += starts[b];
        }
        let mut next = starts;
        let mut order = vec![0u16; rel.len()];
        for (i, &b) in of_beam.iter().enumerate() {
            order[next[b as usize] as usize] = i as u16;
            next[b as usize] += 1;
        }
        let mut by_pseudo: Vec<u16> = (0..rel.len() as u16).collect();
        let pa = |i: &u16| pseudo_angle(rel[*i as usize][0], rel[*i as usize][1]);
        by_pseudo.sort_by(|a, b| pa(a).total_cmp(&pa(b)));
        let pseudo = by_pseudo.iter().map(pa).collect();
        BeamGroups { of_beam, order, starts, by_pseudo, pseudo }
    }

    /// Call `f(i)` for every beam whose pseudo-angle lies in `[lo, hi]` (hi - lo < 4; taken
    /// modulo 4).
    fn for_beams_in(&self, lo: f32, hi: f32, mut f: impl FnMut(usize)) {
        let turns = floor_i32(lo / 4.0) as f32 * 4.0;
        let (lo, hi) = (lo - turns, hi - turns);
        let mut run = |a: f32, b: f32| {
            let i0 = self.pseudo.partition_point(|p| *p < a);
            let i1 = self.pseudo.partition_point(|p| *p <= b);
            for &i in &self.by_pseudo[i0..i1.max(i0)] {
                f(i as usize);
            }
        };
        run(lo, hi);
        if hi >= 4.0 {
            run(f32::MIN, hi - 4.0);
        }
    }
}

/// The longest range of each direction bin during a scan, and which of them are stale.
struct Bins {
    longest: [f32; BINS],
    dirty: u64,
}

impl Default for Bins {
    fn default() -> Bins {
        Bins { longest: [0.0; BINS], dirty: 0 }
    }
}

impl Bins {
    /// Recompute the longest range of every bin from `out`.
    fn refresh_all(&mut self, g: &BeamGroups, out: &[f32]) {
        self.dirty = u64::MAX;
        for b in 0..BINS {
            self.refresh(g, b, out);
        }
    }

    /// The longest range of bin `b`, recomputed from `out` if stale.
    fn refresh(&mut self, g: &BeamGroups, b: usize, out: &[f32]) -> f32 {
        if self.dirty & (1 << b) != 0 {
            self.recompute(g, b, out);
        }
        self.longest[b]
    }

    /// Beams past the end of `out` (a caller's buffer shorter than the table) are not scanned
    /// and count as 0.
    fn recompute(&mut self, g: &BeamGroups, b: usize, out: &[f32]) {
        let beams = &g.order[g.starts[b] as usize..g.starts[b + 1] as usize];
        self.longest[b] =
            beams.iter().fold(0.0f32, |m, &i| m.max(out.get(i as usize).copied().unwrap_or(0.0)));
        self.dirty &= !(1 << b);
    }

    /// The longest range over all beams (the same value as folding `out` with `max`, up to the
    /// sign of a zero).
    fn longest_of_all(&mut self, g: &BeamGroups, out: &[f32]) -> f32 {
        let mut stale = self.dirty & (u64::MAX >> (64 - BINS));
        while stale != 0 {
            self.recompute(g, stale.trailing_zeros() as usize, out);
            stale &= stale - 1;
        }
        // four running maxima, so the maxss chain is not one long dependency
        let mut m = [0.0f32; 4];
        for c in self.longest.chunks_exact(4) {
            for k in 0..4 {
                m[k] = m[k].max(c[k]);
            }
        }
        m[0].max(m[1]).max(m[2].max(m[3]))
    }

    /// The longest range over the bins `lo..=hi` (bin numbers taken modulo [`BINS`]).
    fn longest_in(&mut self, g: &BeamGroups, lo: i32, hi: i32, out: &[f32]) -> f32 {
        let (lo, hi) = if hi - lo + 1 >= BINS as i32 { (0, BINS as i32 - 1) } else { (lo, hi) };
        (lo..=hi).fold(0.0f32, |m, b| m.max(self.refresh(g, (b & (BINS as i32 - 1)) as usize, out)))
    }

    fn mark(&mut self, g: &BeamGroups, beam: usize) {
        self.dirty |= 1 << g.of_beam[beam];
    }
}

/// A monotone stand-in for the direction angle of (x, y), in [0, 4) counter-clockwise from +x
/// (one division, no trigonometry); opposite directions differ by exactly 2. NaN for (0, 0).
fn pseudo_angle(x: f32, y: f32) -> f32 {
    let r = y / (x.abs() + y.abs());
    let right = if y >= 0.0 { r } else { 4.0 + r };
    if x >= 0.0 { right } else { 2.0 - r }
}

fn bin_of(pseudo: f32) -> u8 {
    (floor_i32(pseudo * BIN_SCALE).clamp(0, BINS as i32 - 1)) as u8
}

/// `x.floor()` as an integer for |x| < 2^31 (the library floorf is a call on baseline x86-64).
fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    t - i32::from((t as f32) > x)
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
    let out = &mut out[..n];
    out.fill(range);
    let ScanScratch { stamp, epoch, fresh, dirs, inv: invs, bins } = scratch;
    let (s, c) = heading.sin_cos();
    dirs.resize(n, [0.0; 2]);
    invs.resize(n, [0.0; 2]);
    for (i, d) in dirs.iter_mut().enumerate() {
        *d = beams.rotated(i, s, c);
    }
    let mut finite = origin[0].is_finite() && origin[1].is_finite();
    for (v, d) in invs.iter_mut().zip(dirs.iter()) {
        *v = [inv(d[0]), inv(d[1])];
        finite &= v[0].is_finite() & v[1].is_finite();
    }
    if stamp.len() < index.rects.len() {
        stamp.resize(index.rects.len(), 0);
    }
    *epoch = epoch.wrapping_add(1);
    if *epoch == 0 {
        stamp.fill(0);
        *epoch = 1;
    }
    let epoch = *epoch;
    let ctx = Ctx { origin, heading, sin_cos: (s, c), finite, beams, n };
    let groups = &beams.groups;
    // dynamic obstacles first (few), so the static rings below can stop early
    for r in dynamic.rects {
        let dist = r.distance(origin);
        if dist < range {
            rect_beams(&ctx, r, dist, None, invs, bins, out);
        }
    }
    for (k, d) in dynamic.discs.iter().enumerate() {
        if Some(k) != skip_disc {
            disc_beams(&ctx, d, dirs, out);
        }
    }
    bins.refresh_all(groups, out);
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
            if ring_distance >= bins.longest_of_all(groups, out) {
                break;
            }
        }
        let (rx0, rx1) = (cx.saturating_sub(k).max(x0), (cx + k).min(x1));
        let (ry0, ry1) = (cy.saturating_sub(k).max(y0), (cy + k).min(y1));
        // the ring's rectangles not met yet, in the order the buckets list them
        fresh.clear();
        for by in ry0..=ry1 {
            let mut visit = |bx: usize| {
                let b = by * index.nx + bx;
                for &id in &index.items[index.starts[b] as usize..index.starts[b + 1] as usize] {
                    let slot = &mut stamp[id as usize];
                    if *slot != epoch {
                        *slot = epoch;
                        fresh.push(id);
                    }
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
        for &id in fresh.iter() {
            static_rect(&ctx, &index.rects[id as usize], invs, bins, out);
        }
    }
}

/// A static wall rectangle: out of range, hidden (see [`occluded`]) or [`rect_beams`].
fn static_rect(ctx: &Ctx<'_>, r: &Rect, inv: &[[f32; 2]], bins: &mut Bins, out: &mut [f32]) {
    let dist = r.distance(ctx.origin);
    if dist >= ctx.beams.range {
        return;
    }
    let span = if dist > 0.0 { pseudo_span(ctx, r) } else { None };
    if let Some(span) = span
        && occluded(ctx, span, dist * (1.0 - NEAR_MARGIN), bins, out)
    {
        return;
    }
    rect_beams(ctx, r, dist, span.filter(|_| dist >= PSEUDO_SPAN_MIN_DIST), inv, bins, out);
}

/// The pseudo-angles `(lo, hi)` (in the robot's frame, lo possibly below 0 and hi above 4) that
/// `r`'s corners span as seen from the sensor, which `r` must not contain; None when that is
/// ambiguous (nearly half a turn) or not a number.
fn pseudo_span(ctx: &Ctx<'_>, r: &Rect) -> Option<(f32, f32)> {
    let (p, (s, c)) = (ctx.origin, ctx.sin_cos);
    let (x0, x1, y0, y1) = (r.min[0] - p[0], r.max[0] - p[0], r.min[1] - p[1], r.max[1] - p[1]);
    // the four corners side by side (one division for all four where SIMD is used)
    let (xs, ys) = ([x0, x1, x0, x1], [y0, y0, y1, y1]);
    let mut pa = [0.0f32; 4];
    for k in 0..4 {
        pa[k] = pseudo_angle(c * xs[k] + s * ys[k], c * ys[k] - s * xs[k]);
    }
    let (mut lo, mut hi) = (0.0f32, 0.0f32);
    for a in &pa[1..] {
        // corners are less than half a turn apart (the box lies on one side of a line
        // through p), so the difference wraps into (-2, 2)
        let d = a - pa[0];
        let d = if d > 2.0 {
            d - 4.0
        } else if d < -2.0 {
            d + 4.0
        } else {
            d
        };
        lo = if d < lo { d } else { lo };
        hi = if d > hi { d } else { hi };
    }
    // near half a turn the wrap above is ambiguous (the sensor is right at a long face)
    let width = hi - lo;
    if width.is_nan() || width >= 1.9 || pa.iter().any(|a| a.is_nan()) {
        return None;
    }
    Some((pa[0] + lo, pa[0] + hi))
}

/// Is every beam that could meet a rectangle spanning the pseudo-angles `span` already no
/// longer than `near` (a lower bound of any hit's distance)? Then testing the rectangle could
/// not shorten a beam.
fn occluded(ctx: &Ctx<'_>, span: (f32, f32), near: f32, bins: &mut Bins, out: &[f32]) -> bool {
    let (lo, hi) = (span.0 - BIN_PAD, span.1 + BIN_PAD);
    bins.longest_in(&ctx.beams.groups, floor_i32(lo * BIN_SCALE), floor_i32(hi * BIN_SCALE), out) <= near
}

struct Ctx<'a> {
    origin: [f32; 2],
    heading: f32,
    /// The heading's sine and cosine.
    sin_cos: (f32, f32),
    /// The sensor's position and every beam's reciprocal direction are finite.
    finite: bool,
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
    let t_lo = rem_tau(lo - ctx.heading - b.start);
    let span = hi - lo;
    for shift in [0.0, -TAU] {
        let a = t_lo + shift;
        let z = a + span;
        if z < 0.0 {
            continue;
        }
        let i0 = ceil_index(a / b.step);
        // z >= 0 (or NaN) here, so floor(z / step) is never negative and the cast truncates it
        let i1 = ((z / b.step) as usize).min(ctx.n.saturating_sub(1));
        for i in i0..=i1 {
            if i < ctx.n {
                f(i);
            }
        }
    }
}

/// Shorten the beams that meet `r`, at distance `dist` (< range) from the sensor. The beams
/// tested are those within `SPAN_PAD` of `r`'s angular span, by the pseudo-angles `pseudo` of
/// [`pseudo_span`] if given, else by [`fast_atan2`].
fn rect_beams(
    ctx: &Ctx<'_>,
    r: &Rect,
    dist: f32,
    pseudo: Option<(f32, f32)>,
    inv: &[[f32; 2]],
    bins: &mut Bins,
    out: &mut [f32],
) {
    let p = ctx.origin;
    if dist == 0.0 {
        // the sensor is inside this box: every beam reads 0
        out[..ctx.n].fill(0.0);
        bins.dirty = u64::MAX;
        return;
    }
    // no hit is nearer than this: a beam already as short is left untested
    let near = dist * (1.0 - NEAR_MARGIN);
    let q = [r.min[0] - p[0], r.max[0] - p[0], r.min[1] - p[1], r.max[1] - p[1]];
    let g = &ctx.beams.groups;
    if let Some((lo, hi)) = pseudo {
        let (lo, hi) = (lo - SPAN_PAD, hi + SPAN_PAD);
        if ctx.finite {
            g.for_beams_in(lo, hi, |i| rect_beam::<true>(i, q, inv[i], near, g, bins, out));
        } else {
            g.for_beams_in(lo, hi, |i| rect_beam::<false>(i, q, inv[i], near, g, bins, out));
        }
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
    let (lo, hi) = (psi + lo - SPAN_PAD, psi + hi + SPAN_PAD);
    if ctx.finite {
        for_beams_in_span(ctx, lo, hi, |i| rect_beam::<true>(i, q, inv[i], near, g, bins, out));
    } else {
        for_beams_in_span(ctx, lo, hi, |i| rect_beam::<false>(i, q, inv[i], near, g, bins, out));
    }
}

/// Beam `i` against a box (see [`slab`]), unless it is already no longer than `near`.
#[inline(always)]
fn rect_beam<const FINITE: bool>(
    i: usize,
    q: [f32; 4],
    inv: [f32; 2],
    near: f32,
    g: &BeamGroups,
    bins: &mut Bins,
    out: &mut [f32],
) {
    if out[i] > near
        && let Some(t) = slab::<FINITE>(q, inv)
        && t < out[i]
    {
        out[i] = t;
        bins.mark(g, i);
    }
}

/// Slab test of one beam (reciprocal direction `inv`) against a box whose faces are `q` =
/// [min x, max x, min y, max y] relative to the sensor: the entry distance, if the beam meets it.
///
/// `FINITE`: every input is finite and the sensor is outside the box. Then no comparison below
/// sees a NaN, nor a +0 against a -0 (two zeros would put the sensor on a corner, and a hit's
/// entry is positive), so plain `<` / `>` selects give exactly what `min` / `max` give, in one
/// instruction instead of five. Otherwise the NaN-ignoring `min` / `max` are used.
#[inline(always)]
fn slab<const FINITE: bool>(q: [f32; 4], inv: [f32; 2]) -> Option<f32> {
    let min = |a: f32, b: f32| if FINITE { if a < b { a } else { b } } else { a.min(b) };
    let max = |a: f32, b: f32| if FINITE { if a > b { a } else { b } } else { a.max(b) };
    let [ix, iy] = inv;
    let (tx1, tx2, ty1, ty2) = (q[0] * ix, q[1] * ix, q[2] * iy, q[3] * iy);
    let t_in = max(min(tx1, tx2), min(ty1, ty2));
    let t_out = min(max(tx1, tx2), max(ty1, ty2));
    (t_out >= t_in && t_out >= 0.0 && !t_in.is_nan()).then(|| max(t_in, 0.0))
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

/// `x.rem_euclid(TAU)`, bit for bit, without the library fmodf call for |x| < 2 tau: there fmod
/// is `x` or `x - TAU`, and `x - TAU` is exact for x in [tau, 2 tau] (Sterbenz).
fn rem_tau(x: f32) -> f32 {
    use std::f32::consts::TAU;
    if (0.0..TAU).contains(&x) {
        x
    } else if x < 0.0 && x > -TAU {
        x + TAU
    } else if (TAU..2.0 * TAU).contains(&x) {
        x - TAU
    } else {
        x.rem_euclid(TAU)
    }
}

/// `x.ceil().max(0.0) as usize`, bit for bit, without the library ceilf call.
fn ceil_index(x: f32) -> usize {
    if x.is_nan() || x <= 0.0 {
        return 0; // also NaN, as `NaN.max(0.0)` is 0
    }
    if x >= 8_388_608.0 {
        return x as usize; // 2^23 and above every f32 is an integer
    }
    let t = x as usize;
    if (t as f32) < x { t + 1 } else { t }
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
mod reference;

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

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

    /// Values around every boundary of the fast paths, and a spread of ordinary ones.
    fn awkward_floats() -> Vec<f32> {
        use std::f32::consts::TAU;
        let mut v = vec![0.0, -0.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MIN_POSITIVE, 1e-40];
        for edge in [TAU, 2.0 * TAU, 3.0 * TAU, 8_388_608.0, 1.0, 2.0, 359.0, 360.0] {
            for e in [edge, -edge] {
                let up = f32::from_bits(e.to_bits() + 1);
                let down = f32::from_bits(e.to_bits() - 1);
                v.extend([e, up, down]);
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        v.extend((0..200_000).map(|_| rng.random_range(-30.0f32..30.0)));
        v.extend((0..1000).map(|_| rng.random_range(-400.0f32..400.0)));
        v
    }

    #[test]
    fn rem_tau_and_ceil_index_equal_the_library_bit_for_bit() {
        for x in awkward_floats() {
            let want = x.rem_euclid(std::f32::consts::TAU);
            assert_eq!(
                rem_tau(x).to_bits(),
                want.to_bits(),
                "rem_tau({x:e}) = {:e}, want {want:e}",
                rem_tau(x)
            );
            assert_eq!(ceil_index(x), x.ceil().max(0.0) as usize, "ceil_index({x:e})");
            if x.is_nan() || x >= 0.0 {
                // the truncating cast that replaced floor() where the value is not negative
                assert_eq!(x as usize, x.floor() as usize, "floor({x:e})");
            }
        }
    }

    #[test]
    fn pseudo_angle_is_monotone_over_the_turn() {
        let mut last = -1.0;
        for i in 0..100_000 {
            let a = i as f64 / 100_000.0 * std::f64::consts::TAU;
            let pa = pseudo_angle(a.cos() as f32, a.sin() as f32);
            assert!((0.0..=4.0).contains(&pa) && pa >= last, "angle {a}: {pa} after {last}");
            last = pa;
        }
    }

    /// The select-based slab test equals the `min` / `max` one for finite inputs with the sensor
    /// outside the box, sensor on a face's line (a zero offset) included.
    #[test]
    fn finite_slab_test_equals_the_nan_safe_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        let pick = |rng: &mut ChaCha8Rng| match rng.random_range(0..6) {
            0 => 0.0,
            1 => rng.random_range(-1e-6f32..1e-6),
            _ => rng.random_range(-12.0f32..12.0),
        };
        let mut hits = 0;
        for _ in 0..400_000 {
            let (a, b, c, d) = (pick(&mut rng), pick(&mut rng), pick(&mut rng), pick(&mut rng));
            let q = [a.min(b), a.max(b), c.min(d), c.max(d)];
            let inside_or_on = q[0] <= 0.0 && q[1] >= 0.0 && q[2] <= 0.0 && q[3] >= 0.0;
            if inside_or_on || q[0] == q[1] || q[2] == q[3] {
                continue; // the scan fills 0 for these before any slab test
            }
            let angle = rng.random_range(-4.0f32..4.0);
            let inv = [inv(angle.cos()), inv(angle.sin())];
            let (fast, safe) = (slab::<true>(q, inv), slab::<false>(q, inv));
            assert_eq!(fast.map(f32::to_bits), safe.map(f32::to_bits), "q {q:?}, inv {inv:?}");
            hits += usize::from(safe.is_some());
        }
        assert!(hits > 10_000, "{hits} hits");
    }

    /// Many viewpoints on Cumberland (in free space, right at wall faces and corners, inside
    /// walls, among discs and moving boxes, any heading), three beam tables and three bucket
    /// sizes: the fast scan's ranges are the plain scan's, bit for bit.
    #[test]
    fn fast_scan_equals_the_plain_scan_bit_for_bit() {
        let s = scenario::embedded::find("cumberland").unwrap().load().unwrap();
        let walls = crate::walls::merge_blocked_cells(&s.map);
        let tau = std::f32::consts::TAU;
        let tables = [
            BeamTable::new(360, tau, 10.0),
            BeamTable::new(64, 1.0, 3.5),
            BeamTable::new(1, 0.0, 6.0),
            BeamTable::new(4, tau, 10.0),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(25);
        let (w, h) =
            (s.map.width as f32 * s.map.resolution as f32, s.map.height as f32 * s.map.resolution as f32);
        let o = [s.map.origin[0] as f32, s.map.origin[1] as f32];
        let (mut fast, mut plain) = (ScanScratch::default(), ScanScratch::default());
        let (mut a, mut b) = (vec![0.0f32; 360], vec![0.0f32; 360]);
        let (mut compared, mut differing) = (0usize, Vec::new());
        for cell in [1.0, 0.5, 2.5] {
            let index = StaticIndex::new(walls.clone(), cell);
            for k in 0..4000 {
                let origin = match k % 4 {
                    // a wall face or corner, exactly or a hair off it
                    0 | 1 => {
                        let r = walls[rng.random_range(0..walls.len())];
                        let x = [r.min[0], r.max[0], rng.random_range(r.min[0]..=r.max[0])]
                            [rng.random_range(0..3)];
                        let y = [r.min[1], r.max[1], rng.random_range(r.min[1]..=r.max[1])]
                            [rng.random_range(0..3)];
                        let off = [0.0, 1e-6, -1e-6, 1e-3, 0.2][rng.random_range(0..5)];
                        [x + off * rng.random_range(-1.0f32..1.0), y + off * rng.random_range(-1.0f32..1.0)]
                    }
                    _ => [o[0] + rng.random_range(0.0..w), o[1] + rng.random_range(0.0..h)],
                };
                // heading 0 puts beams on the axes (infinite reciprocals: the NaN-safe slab test)
                let heading = match k % 8 {
                    0 => 0.0,
                    4 => rng.random_range(-20.0f32..20.0),
                    _ => rng.random_range(-3.2f32..3.2),
                };
                let discs: Vec<Disc> = (0..rng.random_range(0..12))
                    .map(|_| Disc {
                        centre: [
                            origin[0] + rng.random_range(-4.0f32..4.0),
                            origin[1] + rng.random_range(-4.0f32..4.0),
                        ],
                        radius: rng.random_range(0.05f32..0.4),
                    })
                    .collect();
                let boxes: Vec<Rect> = (0..rng.random_range(0..3))
                    .map(|_| {
                        let c = [
                            origin[0] as f64 + rng.random_range(-6.0..6.0),
                            origin[1] as f64 + rng.random_range(-6.0..6.0),
                        ];
                        Rect::from_centre(c, [rng.random_range(0.1..3.0), rng.random_range(0.1..3.0)])
                    })
                    .collect();
                let scene = DynamicScene { rects: &boxes, discs: &discs };
                let own = (!discs.is_empty()).then(|| rng.random_range(0..discs.len()));
                let from = Viewpoint { origin, heading, own_disc: own };
                for t in &tables {
                    scan(&index, &scene, from, t, &mut fast, &mut a);
                    reference::scan(&index, &scene, from, t, &mut plain, &mut b);
                    compared += 1;
                    let n = t.beams;
                    if a[..n].iter().zip(&b[..n]).any(|(x, y)| x.to_bits() != y.to_bits()) {
                        differing.push((cell, origin, heading, n));
                    }
                }
            }
        }
        assert!(
            differing.is_empty(),
            "{} of {compared} scans differ, e.g. {:?}",
            differing.len(),
            &differing[..differing.len().min(5)]
        );
    }
}
