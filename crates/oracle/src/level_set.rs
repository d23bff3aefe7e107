//! The target level set `𝒰 = {s : U(s) = U_mid}` in 2-D: marching squares over a
//! grid, joined into one polyline per connected component, and equal-arc-length
//! resampling (used by the coverage metric in `docs/design.md`).

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::{Oracle, OracleError};

/// A rectangular grid of `resolution × resolution` cells over the box `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevelSetGrid {
    /// Lower-left corner of the box.
    pub lo: [f32; 2],
    /// Upper-right corner of the box.
    pub hi: [f32; 2],
    /// Cells per axis (at least 2).
    pub resolution: usize,
}

impl LevelSetGrid {
    /// The unit square `[0, 1]²` of the box world with `resolution` cells per axis.
    pub fn unit_square(resolution: usize) -> Self {
        Self { lo: [0.0, 0.0], hi: [1.0, 1.0], resolution }
    }

    fn validate(&self) -> Result<(), OracleError> {
        if self.resolution < 2 {
            return Err(OracleError::field("resolution", "at least 2 cells per axis", self.resolution));
        }
        for axis in 0..2 {
            let (lo, hi) = (self.lo[axis], self.hi[axis]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(OracleError::field(
                    format!("hi[{axis}]"),
                    format!("a finite number above lo[{axis}] = {lo}"),
                    hi,
                ));
            }
        }
        Ok(())
    }

    fn vertex(&self, i: usize, j: usize) -> Vec2 {
        let n = self.resolution as f32;
        let lo = Vec2::from_array(self.lo);
        let hi = Vec2::from_array(self.hi);
        lo + (hi - lo) * Vec2::new(i as f32 / n, j as f32 / n)
    }
}

/// One connected component of a level set: a closed loop or, where it leaves the
/// box, an open curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    /// The vertices in order; a closed loop does not repeat its first point.
    pub points: Vec<Vec2>,
    /// Whether the last point connects back to the first.
    pub closed: bool,
}

impl Polyline {
    fn segments(&self) -> impl Iterator<Item = (Vec2, Vec2)> + '_ {
        let n = self.points.len();
        let count = if self.closed && n > 1 { n } else { n.saturating_sub(1) };
        (0..count).map(move |k| (self.points[k], self.points[(k + 1) % n]))
    }

    /// Total arc length (including the closing segment of a loop).
    pub fn length(&self) -> f32 {
        self.segments().map(|(a, b)| a.distance(b)).sum()
    }

    /// Signed area enclosed by a closed loop (shoelace): positive when the loop runs
    /// counter-clockwise. Zero for an open curve.
    pub fn signed_area(&self) -> f32 {
        if !self.closed {
            return 0.0;
        }
        0.5 * self.segments().map(|(a, b)| a.perp_dot(b)).sum::<f32>()
    }

    /// The curve traversed the other way.
    pub fn reversed(&self) -> Self {
        let mut points = self.points.clone();
        points.reverse();
        Self { points, closed: self.closed }
    }

    /// `n` points equally spaced in arc length. A closed loop gets spacing `L/n`
    /// starting at its first vertex; an open curve gets spacing `L/(n−1)` and keeps
    /// both end points.
    pub fn resample(&self, n: usize) -> Vec<Vec2> {
        if n == 0 || self.points.is_empty() {
            return Vec::new();
        }
        let total = self.length();
        if total == 0.0 || n == 1 {
            return vec![self.points[0]; n];
        }
        let step = if self.closed { total / n as f32 } else { total / (n - 1) as f32 };
        let mut out = Vec::with_capacity(n);
        let mut segments = self.segments();
        let (mut a, mut b) = segments.next().expect("a curve with positive length has a segment");
        let mut start = 0.0_f32; // arc length at `a`
        let mut seg_len = a.distance(b);
        for k in 0..n {
            let target = (k as f32 * step).min(total);
            while start + seg_len < target {
                match segments.next() {
                    Some((na, nb)) => {
                        start += seg_len;
                        (a, b) = (na, nb);
                        seg_len = a.distance(b);
                    }
                    None => break,
                }
            }
            let t = if seg_len > 0.0 { ((target - start) / seg_len).clamp(0.0, 1.0) } else { 0.0 };
            out.push(a.lerp(b, t));
        }
        out
    }
}

/// Marker for "no neighbour" in the edge graph.
const NONE: u32 = u32::MAX;

/// Extracts the level set `U = u_mid` of a 2-D oracle with marching squares.
///
/// Grid vertices with `U ≥ u_mid` are "inside". Every cell edge whose end points
/// differ gets one crossing point (linear interpolation of `U`); each cell joins its
/// crossings in pairs, saddle cells are resolved by the value of `U` at the cell
/// center. The crossings form a graph of degree ≤ 2 whose paths are the connected
/// components: open polylines end on the box boundary, the rest are loops.
pub fn extract_level_set<O: Oracle + ?Sized>(
    oracle: &O,
    u_mid: f32,
    grid: &LevelSetGrid,
) -> Result<Vec<Polyline>, OracleError> {
    if oracle.dim() != 2 {
        return Err(OracleError::Dimension { operation: "level-set extraction", expected: 2, got: oracle.dim() });
    }
    if !u_mid.is_finite() {
        return Err(OracleError::field("u_mid", "a finite number", u_mid));
    }
    grid.validate()?;
    let n = grid.resolution;
    let stride = n + 1;
    // f = U − u_mid at every grid vertex, row-major in j.
    let mut f = vec![0.0_f32; stride * stride];
    for j in 0..=n {
        for i in 0..=n {
            f[j * stride + i] = oracle.value(&grid.vertex(i, j).to_array()) - u_mid;
        }
    }
    let inside = |i: usize, j: usize| f[j * stride + i] >= 0.0;

    // Edge ids: horizontal edge (i,j)-(i+1,j) is j*n + i; vertical edge
    // (i,j)-(i,j+1) is n*(n+1) + j*(n+1) + i.
    let horizontal = |i: usize, j: usize| j * n + i;
    let vertical = |i: usize, j: usize| n * stride + j * stride + i;
    let edge_count = 2 * n * stride;
    let mut point = vec![Vec2::NAN; edge_count];
    let mut neighbours = vec![[NONE; 2]; edge_count];

    let mut crossing = |edge: usize, (i0, j0): (usize, usize), (i1, j1): (usize, usize)| {
        if point[edge].is_nan() {
            let (f0, f1) = (f[j0 * stride + i0], f[j1 * stride + i1]);
            let t = (f0 / (f0 - f1)).clamp(0.0, 1.0);
            point[edge] = grid.vertex(i0, j0).lerp(grid.vertex(i1, j1), t);
        }
        edge
    };
    let mut link = |a: usize, b: usize| {
        for (from, to) in [(a, b), (b, a)] {
            let slot = neighbours[from]
                .iter_mut()
                .find(|s| **s == NONE)
                .expect("marching squares gives every crossing at most two neighbours");
            *slot = to as u32;
        }
    };

    for j in 0..n {
        for i in 0..n {
            let case = inside(i, j) as u8
                | (inside(i + 1, j) as u8) << 1
                | (inside(i + 1, j + 1) as u8) << 2
                | (inside(i, j + 1) as u8) << 3;
            if case == 0 || case == 15 {
                continue;
            }
            let bottom = (case & 1 != 0) != (case & 2 != 0);
            let right = (case & 2 != 0) != (case & 4 != 0);
            let top = (case & 4 != 0) != (case & 8 != 0);
            let left = (case & 8 != 0) != (case & 1 != 0);
            let eb = bottom.then(|| crossing(horizontal(i, j), (i, j), (i + 1, j)));
            let er = right.then(|| crossing(vertical(i + 1, j), (i + 1, j), (i + 1, j + 1)));
            let et = top.then(|| crossing(horizontal(i, j + 1), (i, j + 1), (i + 1, j + 1)));
            let el = left.then(|| crossing(vertical(i, j), (i, j), (i, j + 1)));
            match (eb, er, et, el) {
                (Some(b), Some(r), Some(t), Some(l)) => {
                    // Saddle: the center value says whether the two inside corners connect.
                    let center = grid.vertex(i, j).lerp(grid.vertex(i + 1, j + 1), 0.5);
                    let center_inside = oracle.value(&center.to_array()) >= u_mid;
                    let diagonal_02 = case == 0b0101; // corners 0 and 2 inside
                    if center_inside == diagonal_02 {
                        // Cut off corners 1 and 3.
                        link(b, r);
                        link(t, l);
                    } else {
                        // Cut off corners 0 and 2.
                        link(b, l);
                        link(r, t);
                    }
                }
                _ => {
                    let mut ends = [eb, er, et, el].into_iter().flatten();
                    let (a, b) = (ends.next().expect("two crossings"), ends.next().expect("two crossings"));
                    link(a, b);
                }
            }
        }
    }

    // Walk the graph: open chains from their degree-1 ends first, then the loops.
    let mut visited = vec![false; edge_count];
    let mut curves = Vec::new();
    let degree = |e: usize| neighbours[e].iter().filter(|&&x| x != NONE).count();
    let walk = |start: usize, visited: &mut Vec<bool>| {
        let mut points = Vec::new();
        let (mut prev, mut cur) = (NONE, start as u32);
        loop {
            visited[cur as usize] = true;
            let p = point[cur as usize];
            if points.last().is_none_or(|q: &Vec2| q.distance_squared(p) > 1e-14) {
                points.push(p);
            }
            let next = neighbours[cur as usize].into_iter().find(|&x| x != NONE && x != prev && !visited[x as usize]);
            match next {
                Some(x) => (prev, cur) = (cur, x),
                None => break,
            }
        }
        points
    };
    for e in 0..edge_count {
        if !visited[e] && degree(e) == 1 {
            let points = walk(e, &mut visited);
            curves.push(Polyline { points, closed: false });
        }
    }
    for e in 0..edge_count {
        if !visited[e] && degree(e) == 2 {
            let mut points = walk(e, &mut visited);
            if points.len() > 1 && points[0].distance_squared(*points.last().expect("non-empty")) <= 1e-14 {
                points.pop();
            }
            curves.push(Polyline { points, closed: true });
        }
    }
    Ok(curves)
}
