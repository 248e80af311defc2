//! Paths in joint space: length, interpolation, shortcutting, time parametrisation and the
//! reference trajectory.

use rand::Rng as _;

use crate::scene::{CollisionWorld, Pairs, WorldScratch};
use crate::seed::Rng;

/// Euclidean distance of two joint vectors (rad).
pub fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Length of a piecewise-linear joint-space path (rad).
pub fn path_length(path: &[Vec<f64>]) -> f64 {
    path.windows(2).map(|w| dist(&w[0], &w[1])).sum()
}

/// Cumulative arc length at every waypoint (rad), starting at 0.
pub fn cumulative(path: &[Vec<f64>]) -> Vec<f64> {
    let mut c = Vec::with_capacity(path.len());
    let mut s = 0.0;
    c.push(0.0);
    for w in path.windows(2) {
        s += dist(&w[0], &w[1]);
        c.push(s);
    }
    c
}

/// The configuration at arc length `s` (clamped to the path), written into `out`.
pub fn at_arclength(path: &[Vec<f64>], cum: &[f64], s: f64, out: &mut [f64]) -> usize {
    let n = path.len();
    if n == 1 || s <= 0.0 {
        out.copy_from_slice(&path[0]);
        return 0;
    }
    let total = cum[n - 1];
    if s >= total {
        out.copy_from_slice(&path[n - 1]);
        return n - 2;
    }
    let k = match cum.binary_search_by(|v| v.total_cmp(&s)) {
        Ok(k) => k.min(n - 2),
        Err(k) => k - 1,
    };
    let len = cum[k + 1] - cum[k];
    let t = if len > 0.0 { (s - cum[k]) / len } else { 0.0 };
    for (i, o) in out.iter_mut().enumerate() {
        *o = path[k][i] + (path[k + 1][i] - path[k][i]) * t;
    }
    k
}

/// Random shortcutting: `iterations` times, pick two arc-length positions and replace the
/// path between them by the straight joint-space edge when that edge is collision-free.
/// Deterministic for a given `rng` state. Returns the number of shortcuts taken.
pub fn shortcut(
    path: &mut Vec<Vec<f64>>,
    world: &CollisionWorld,
    resolution: f64,
    iterations: usize,
    rng: &mut Rng,
    s: &mut WorldScratch,
) -> usize {
    let dof = path[0].len();
    let mut buf = vec![0.0; dof];
    let mut qa = vec![0.0; dof];
    let mut qb = vec![0.0; dof];
    let mut taken = 0;
    for _ in 0..iterations {
        if path.len() < 3 {
            // Only one edge left: nothing to shorten.
            break;
        }
        let cum = cumulative(path);
        let total = cum[cum.len() - 1];
        if total <= 0.0 {
            break;
        }
        let mut s1 = rng.random_range(0.0..total);
        let mut s2 = rng.random_range(0.0..total);
        if s1 > s2 {
            std::mem::swap(&mut s1, &mut s2);
        }
        let ka = at_arclength(path, &cum, s1, &mut qa);
        let kb = at_arclength(path, &cum, s2, &mut qb);
        if kb <= ka {
            continue; // same segment: already straight
        }
        if !world.motion_free(&qa, &qb, resolution, Pairs::All, s, &mut buf) {
            continue;
        }
        // path[..=ka], qa, qb, path[kb+1..]
        let mut np: Vec<Vec<f64>> = Vec::with_capacity(path.len());
        np.extend(path[..=ka].iter().cloned());
        if dist(&qa, &path[ka]) > 1e-12 {
            np.push(qa.clone());
        }
        if dist(&qb, &path[kb + 1]) > 1e-12 {
            np.push(qb.clone());
        }
        np.extend(path[kb + 1..].iter().cloned());
        *path = np;
        taken += 1;
    }
    taken
}

/// Remove waypoints that lie on the straight line between their neighbours (within `tol` rad)
/// and coincident waypoints.
pub fn simplify(path: &mut Vec<Vec<f64>>, tol: f64) {
    let mut out: Vec<Vec<f64>> = Vec::with_capacity(path.len());
    for q in path.iter() {
        if let Some(last) = out.last()
            && dist(last, q) <= 1e-12
        {
            continue;
        }
        if out.len() >= 2 {
            let a = &out[out.len() - 2];
            let b = &out[out.len() - 1];
            // distance of b from the segment a-q
            let ab: Vec<f64> = a.iter().zip(q).map(|(x, y)| y - x).collect();
            let l2: f64 = ab.iter().map(|v| v * v).sum();
            if l2 > 0.0 {
                let t: f64 = a
                    .iter()
                    .zip(b)
                    .zip(&ab)
                    .map(|((x, y), d)| (y - x) * d)
                    .sum::<f64>()
                    / l2;
                if (0.0..=1.0).contains(&t) {
                    let dev: f64 = a
                        .iter()
                        .zip(b)
                        .zip(&ab)
                        .map(|((x, y), d)| (x + d * t - y).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    if dev <= tol {
                        out.pop();
                    }
                }
            }
        }
        out.push(q.clone());
    }
    *path = out;
}

/// Walk `n` chords of length `delta` along the path from its start: the first point beyond
/// the current one (in path order) at Euclidean distance `delta` from it. Returns the points
/// and the arc length left after the last one (negative when the path ended early).
fn chord_walk(path: &[Vec<f64>], delta: f64, n: usize) -> (Vec<Vec<f64>>, f64) {
    let dof = path[0].len();
    let cum = cumulative(path);
    let total = cum[cum.len() - 1];
    let mut pts = vec![path[0].clone()];
    let mut seg = 0usize; // current segment index
    let mut t = 0.0f64; // position on it
    let mut cur = path[0].clone();
    for _ in 0..n {
        // find the first point on seg.. (after position t) at distance delta from cur
        let mut found = false;
        while seg + 1 < path.len() {
            let a = &path[seg];
            let b = &path[seg + 1];
            let mut d = vec![0.0; dof];
            let mut f = vec![0.0; dof];
            for i in 0..dof {
                d[i] = b[i] - a[i];
                f[i] = a[i] - cur[i];
            }
            // |f + u d|^2 = delta^2, u in [t, 1]
            let aa: f64 = d.iter().map(|v| v * v).sum();
            let bb: f64 = 2.0 * f.iter().zip(&d).map(|(x, y)| x * y).sum::<f64>();
            let cc: f64 = f.iter().map(|v| v * v).sum::<f64>() - delta * delta;
            if aa > 0.0 {
                let disc = bb * bb - 4.0 * aa * cc;
                if disc >= 0.0 {
                    let u = (-bb + disc.sqrt()) / (2.0 * aa);
                    if u >= t && u <= 1.0 {
                        for i in 0..dof {
                            cur[i] = a[i] + d[i] * u;
                        }
                        t = u;
                        found = true;
                        break;
                    }
                }
            }
            seg += 1;
            t = 0.0;
        }
        if !found {
            return (pts, -1.0);
        }
        pts.push(cur.clone());
    }
    let left = if seg + 1 < path.len() {
        let s_here = cum[seg] + t * (cum[seg + 1] - cum[seg]);
        total - s_here
    } else {
        0.0
    };
    (pts, left)
}

/// `n` points along the path with equal Euclidean spacing between consecutive points (chords,
/// not arc lengths: across a corner of the path the chord is what the controller sees), the
/// first at the path's start and the last at its end. The spacing is found by bisection so
/// that the `n - 1`-th chord ends on the path's end (to 1e-12 of the path length).
pub fn equal_chord_points(path: &[Vec<f64>], n: usize) -> Vec<Vec<f64>> {
    let total = path_length(path);
    if n <= 1 || total <= 0.0 {
        return vec![path[0].clone(); n.max(1)];
    }
    // A chord never exceeds the arc, so delta <= total / (n - 1).
    let (mut lo, mut hi) = (0.0, total / (n - 1) as f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let (_, left) = chord_walk(path, mid, n - 1);
        if left < 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
        if hi - lo <= 1e-14 * total {
            break;
        }
    }
    let (mut pts, _) = chord_walk(path, lo, n - 1);
    if pts.len() < n {
        // Only reachable for degenerate paths: pad with the end.
        while pts.len() < n {
            pts.push(path[path.len() - 1].clone());
        }
    }
    // The last point is within the bisection tolerance of the end: put it exactly there.
    pts[n - 1] = path[path.len() - 1].clone();
    pts
}

/// A time parametrisation of a joint-space path: a trapezoidal profile of the arc length s(t)
/// (rad) with path speed at most `v_max` (rad/s, set so that no joint exceeds its velocity
/// limit on any segment) and path acceleration at most `a_max` (rad/s^2).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Trajectory {
    /// Waypoints (rad or m).
    pub waypoints: Vec<Vec<f64>>,
    /// Arc length at each waypoint (rad).
    pub arclength: Vec<f64>,
    /// Largest path speed (rad/s).
    pub v_max: f64,
    /// Path acceleration (rad/s^2).
    pub a_max: f64,
    /// Duration (s).
    pub duration: f64,
}

impl Trajectory {
    /// Time-parametrise `path` within the joint velocity limits `vel` (rad/s per joint) and
    /// the path acceleration `a_max` (rad/s^2).
    pub fn new(path: &[Vec<f64>], vel: &[f64], a_max: f64) -> Trajectory {
        let arclength = cumulative(path);
        let total = arclength[arclength.len() - 1];
        let mut v_max = f64::INFINITY;
        for w in path.windows(2) {
            let l = dist(&w[0], &w[1]);
            if l <= 0.0 {
                continue;
            }
            for i in 0..vel.len() {
                let u = ((w[1][i] - w[0][i]) / l).abs();
                if u > 0.0 {
                    v_max = v_max.min(vel[i] / u);
                }
            }
        }
        if !v_max.is_finite() {
            v_max = 1.0;
        }
        // Trapezoid (or triangle when the path is too short to reach v_max).
        let t_acc = v_max / a_max;
        let s_acc = 0.5 * a_max * t_acc * t_acc;
        let (v_peak, duration) = if 2.0 * s_acc >= total {
            let v = (a_max * total).sqrt();
            (v, 2.0 * v / a_max)
        } else {
            (v_max, 2.0 * t_acc + (total - 2.0 * s_acc) / v_max)
        };
        Trajectory {
            waypoints: path.to_vec(),
            arclength,
            v_max: v_peak,
            a_max,
            duration,
        }
    }

    /// Arc length and path speed at time `t` (s).
    pub fn s_at(&self, t: f64) -> (f64, f64) {
        let total = self.arclength[self.arclength.len() - 1];
        let t = t.clamp(0.0, self.duration);
        let t_acc = self.v_max / self.a_max;
        if t < t_acc {
            (0.5 * self.a_max * t * t, self.a_max * t)
        } else if t > self.duration - t_acc {
            let r = self.duration - t;
            (total - 0.5 * self.a_max * r * r, self.a_max * r)
        } else {
            (
                0.5 * self.a_max * t_acc * t_acc + self.v_max * (t - t_acc),
                self.v_max,
            )
        }
    }

    /// q*(t), qd*(t) at time `t` (s), written into `q` and `qd`.
    pub fn sample(&self, t: f64, q: &mut [f64], qd: &mut [f64]) {
        let (s, v) = self.s_at(t);
        let k = at_arclength(&self.waypoints, &self.arclength, s, q);
        let a = &self.waypoints[k];
        let b = &self.waypoints[(k + 1).min(self.waypoints.len() - 1)];
        let l = dist(a, b);
        for i in 0..q.len() {
            qd[i] = if l > 0.0 { (b[i] - a[i]) / l * v } else { 0.0 };
        }
    }
}

/// `n` points equally spaced by joint-space arc length along the path (rad), the first at the
/// start and the last exactly at the end.
pub fn equal_arclength_points(path: &[Vec<f64>], n: usize) -> Vec<Vec<f64>> {
    let cum = cumulative(path);
    let total = cum[cum.len() - 1];
    let mut out = Vec::with_capacity(n);
    let mut q = vec![0.0; path[0].len()];
    for k in 0..n {
        if k + 1 == n {
            out.push(path[path.len() - 1].clone());
            break;
        }
        let s = if n > 1 {
            total * k as f64 / (n - 1) as f64
        } else {
            0.0
        };
        at_arclength(path, &cum, s, &mut q);
        out.push(q.clone());
    }
    out
}
