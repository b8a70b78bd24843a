//! The plain range scan (no occlusion test, the library floor / ceil / fmod): the reference the
//! fast scan in [`super`] must match bit for bit (test builds only).

use super::Disc;
use super::{BeamTable, DynamicScene, ScanScratch, StaticIndex, Viewpoint, fast_atan2};
use crate::walls::Rect;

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
