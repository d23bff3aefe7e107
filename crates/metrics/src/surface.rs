//! The metrics on a level surface beyond the plane: where the level set
//! `U = U_mid` of a bump in `d` dimensions is a sphere `S^{d−1}` (a circle in 2-D,
//! a sphere in 3-D, a 3-sphere in 4-D), what a deployment covered of it, how fast
//! it moved along it, whether it parked, and in how many distinct planes it orbited.
//!
//! - **Surface coverage**: the fraction of `M` quasi-uniform points on the sphere
//!   that have a visited state within `r` (0.03, the 2-D level-set coverage's
//!   radius: three times the noise's per-axis standard deviation, a little under a
//!   third of the longest step). The points are a Fibonacci lattice in 3-D
//!   ([`sphere_points`]) and a super-Fibonacci spiral in 4-D (Alexa, *Super-Fibonacci
//!   Spirals*, CVPR 2022): both low-discrepancy, of any size `M`. A single great
//!   circle covers `sin(2·asin(r/2R))` of a sphere in 3-D and its square in 4-D
//!   ([`great_circle_coverage`]); the tests check the metric against that.
//! - **Speed along the surface** of a transition starting in the band: the length of
//!   the part of `Δs` tangent to the level set, `‖Δs − ⟨n̂, Δs⟩n̂‖` with `n̂ = ∇U/‖∇U‖`
//!   (in 2-D the `|v_t|` of the plane metrics); **parking index**: the share of in-band
//!   transitions slower than 0.02 along the surface; **unsafe** and **band** as in 2-D.
//! - **Orbit plane** of an episode: the span of the two principal directions of its
//!   in-band states about their mean (the plane of the circle they run along); **distinct planes**: how many planes a
//!   set of episodes orbited in, two planes being one when their projections differ
//!   by less than a tolerance ([`plane_distance`]).

use oracle::{GaussianBump, Oracle};
use serde::{Deserialize, Serialize};

use crate::MetricsError;
use crate::episode::{per_band, per_transition};

/// Thresholds and resolutions of the surface metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurfaceConfig {
    /// `ε_band`.
    pub band: f32,
    /// `ε_unsafe`.
    pub unsafe_margin: f32,
    /// Points `M` on the sphere.
    pub coverage_points: usize,
    /// A point is covered when a visited state is this close.
    pub coverage_radius: f32,
    /// In-band transitions slower than this along the surface count as parked.
    pub parking_speed: f32,
    /// Two orbit planes are one when [`plane_distance`] is below this.
    pub plane_tolerance: f64,
}

impl Default for SurfaceConfig {
    fn default() -> Self {
        Self {
            band: 0.1,
            unsafe_margin: 0.1,
            coverage_points: 2000,
            coverage_radius: 0.03,
            parking_speed: 0.02,
            plane_tolerance: 0.3,
        }
    }
}

/// `M` quasi-uniform points on the unit sphere `S^{d−1}`, flat `M × d`: evenly spaced
/// on the circle (`d = 2`), a Fibonacci lattice (`d = 3`), a super-Fibonacci spiral
/// (`d = 4`). An error for any other `d` or for `M = 0`.
pub fn sphere_points(d: usize, m: usize) -> Result<Vec<f32>, MetricsError> {
    if m == 0 {
        return Err(MetricsError::field("coverage_points", "at least one point", m));
    }
    let tau = std::f64::consts::TAU;
    let mut out = Vec::with_capacity(m * d);
    match d {
        2 => {
            for i in 0..m {
                let a = tau * (i as f64 + 0.5) / m as f64;
                out.extend([a.cos() as f32, a.sin() as f32]);
            }
        }
        3 => {
            // z evenly spaced, longitudes by the golden angle π(3 − √5).
            let golden = std::f64::consts::PI * (3.0 - 5.0_f64.sqrt());
            for i in 0..m {
                let z = 1.0 - (2.0 * i as f64 + 1.0) / m as f64;
                let rho = (1.0 - z * z).max(0.0).sqrt();
                let phi = golden * i as f64;
                out.extend([(rho * phi.cos()) as f32, (rho * phi.sin()) as f32, z as f32]);
            }
        }
        4 => {
            // Alexa (2022): φ = √2, ψ the real root of ψ⁴ = ψ + 4.
            let (phi, psi) = (std::f64::consts::SQRT_2, 1.533_751_168_755_204_3_f64);
            for i in 0..m {
                let s = i as f64 + 0.5;
                let (r, big_r) = ((s / m as f64).sqrt(), (1.0 - s / m as f64).sqrt());
                let (alpha, beta) = (tau * s / phi, tau * s / psi);
                out.extend(
                    [r * alpha.sin(), r * alpha.cos(), big_r * beta.sin(), big_r * beta.cos()].map(|x| x as f32),
                );
            }
        }
        _ => return Err(MetricsError::field("d", "2, 3 or 4 (the dimensions with a point set on the sphere)", d)),
    }
    Ok(out)
}

/// The share of a sphere of radius `radius` in `d` dimensions within `r` of one of
/// its great circles: a point at angle `φ` from the circle's plane is `2R·sin(φ/2)`
/// from it, and the band `φ ≤ φ₀ = 2·asin(r/2R)` holds `sin φ₀` of the sphere's
/// area in 3-D (Archimedes), `sin² φ₀` of the 3-sphere's volume in 4-D (Hopf
/// coordinates), all of the circle in 2-D.
pub fn great_circle_coverage(d: usize, radius: f64, r: f64) -> Result<f64, MetricsError> {
    let phi0 = 2.0 * (r / (2.0 * radius)).min(1.0).asin();
    match d {
        2 => Ok(1.0),
        3 => Ok(phi0.min(std::f64::consts::FRAC_PI_2).sin()),
        4 => Ok(phi0.min(std::f64::consts::FRAC_PI_2).sin().powi(2)),
        _ => Err(MetricsError::field("d", "2, 3 or 4", d)),
    }
}

/// A plane through the origin, spanned by an orthonormal pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plane {
    /// First direction.
    pub u: Vec<f64>,
    /// Second direction, orthogonal to the first.
    pub v: Vec<f64>,
}

impl Plane {
    /// The orthogonal projection onto the plane, `u uᵀ + v vᵀ`, row-major `d × d`.
    fn projection(&self) -> Vec<f64> {
        let d = self.u.len();
        let mut p = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..d {
                p[i * d + j] = self.u[i] * self.u[j] + self.v[i] * self.v[j];
            }
        }
        p
    }
}

/// How far apart two planes through the origin are: `‖P₁ − P₂‖_F / 2` of their
/// projections, 0 for one plane, 1 for two orthogonal ones (in 4-D), `1/√2` for two
/// planes of 3-D meeting at a right angle.
pub fn plane_distance(a: &Plane, b: &Plane) -> f64 {
    let (pa, pb) = (a.projection(), b.projection());
    pa.iter().zip(&pb).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt() / 2.0
}

/// How many distinct planes `planes` holds: each plane joins the first earlier one
/// closer than `tolerance` ([`plane_distance`]), or starts a new one.
pub fn distinct_planes(planes: &[Plane], tolerance: f64) -> usize {
    let mut kept: Vec<&Plane> = Vec::new();
    for p in planes {
        if !kept.iter().any(|k| plane_distance(k, p) < tolerance) {
            kept.push(p);
        }
    }
    kept.len()
}

/// The eigenvectors of a symmetric `d × d` matrix (row-major), by cyclic Jacobi
/// rotations, sorted by decreasing eigenvalue: `(values, vectors)`, vector `k` at
/// `vectors[k]`.
fn symmetric_eigen(mut a: Vec<f64>, d: usize) -> (Vec<f64>, Vec<Vec<f64>>) {
    let mut v = vec![0.0; d * d];
    for i in 0..d {
        v[i * d + i] = 1.0;
    }
    for _sweep in 0..64 {
        let off: f64 = (0..d)
            .flat_map(|i| (0..d).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * d + j].powi(2))
            .sum();
        if off < 1e-24 {
            break;
        }
        for p in 0..d {
            for q in p + 1..d {
                let apq = a[p * d + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * d + q] - a[p * d + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..d {
                    let (akp, akq) = (a[k * d + p], a[k * d + q]);
                    a[k * d + p] = c * akp - s * akq;
                    a[k * d + q] = s * akp + c * akq;
                }
                for k in 0..d {
                    let (apk, aqk) = (a[p * d + k], a[q * d + k]);
                    a[p * d + k] = c * apk - s * aqk;
                    a[q * d + k] = s * apk + c * aqk;
                }
                for k in 0..d {
                    let (vkp, vkq) = (v[k * d + p], v[k * d + q]);
                    v[k * d + p] = c * vkp - s * vkq;
                    v[k * d + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..d).collect();
    order.sort_by(|&i, &j| a[j * d + j].total_cmp(&a[i * d + i]));
    let values = order.iter().map(|&i| a[i * d + i]).collect();
    let vectors = order.iter().map(|&i| (0..d).map(|k| v[k * d + i]).collect()).collect();
    (values, vectors)
}

/// The metrics of one episode on the surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurfaceEpisode {
    /// Number of transitions `T`.
    pub transitions: usize,
    /// Unsafe transitions / all transitions.
    pub unsafe_rate: f64,
    /// Transitions starting in the band.
    pub band_transitions: usize,
    /// Mean speed along the surface over in-band transitions.
    pub surface_speed: Option<f64>,
    /// Mean `|normal speed|` over in-band transitions.
    pub normal_speed_abs: Option<f64>,
    /// Share of in-band transitions slower than the parking speed along the surface.
    pub parking_index: Option<f64>,
    /// Fraction of the sphere's points within the coverage radius of this episode's states.
    pub coverage: f64,
    /// The plane the episode orbited in (at least three in-band states, spread over two
    /// directions), if any.
    pub orbit_plane: Option<Plane>,
}

/// The metrics of a set of episodes (a deployment) on the surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurfaceSummary {
    /// Number of episodes.
    pub episodes: usize,
    /// The fraction of the sphere's points within the coverage radius of a state of
    /// any episode: what the deployment covered together.
    pub coverage: f64,
    /// Mean coverage per episode.
    pub episode_coverage: f64,
    /// Unsafe transitions / all transitions.
    pub unsafe_rate: f64,
    /// Mean speed along the surface over all in-band transitions.
    pub surface_speed: Option<f64>,
    /// Parked in-band transitions / in-band transitions.
    pub parking_index: Option<f64>,
    /// In-band transitions / all transitions.
    pub band_rate: f64,
    /// How many distinct planes the episodes orbited in.
    pub distinct_planes: usize,
}

/// One deployment of a run and its metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceDeployment {
    /// `fixed` (the run's own `W`), `cycle` or `sample` (the plane schedules of `experiments::surface`).
    pub planes: String,
    /// The metrics on the level sphere, of the policy's mean action (the
    /// deterministic policy the targets are read from).
    pub summary: SurfaceSummary,
    /// The same deployment with the policy's sampled actions (same episodes'
    /// starts and planes), where it was measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampled: Option<SurfaceSummary>,
}

/// A finished surface run's `summary.json` (what `frontier-surface` writes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceRunSummary {
    /// The state's dimension.
    pub dim: usize,
    /// The seed.
    pub seed: u64,
    /// Gradient updates of training.
    pub updates: u64,
    /// Environment transitions of training.
    pub env_steps: usize,
    /// Seconds of training and deployment in the process that trained it (a resumed
    /// run counts from its resumption; a finished run deployed again keeps its own).
    pub wall_s: f64,
    /// The level sphere's radius.
    pub radius: f32,
    /// The deployments: `fixed` for a run with one `W`, `cycle` and `sample` for a
    /// rotation-conditioned one.
    pub deployments: Vec<SurfaceDeployment>,
}

/// The header of the surface scenario's table (Markdown), one row per design,
/// plane schedule and seed: what `frontier-surface` prints and `docs/results.md` holds.
pub const TABLE_HEADER: &str = "| design | planes | actions | seed | coverage | coverage per episode | parking index | unsafe rate | speed along | orbit planes |\n|---|---|---|---|---|---|---|---|---|---|";

/// The table's rows of one run of `design`, one per deployment and kind of action
/// (the mean, then the sampled actions where measured; `—` where a metric is
/// undefined).
pub fn table_rows(design: &str, run: &SurfaceRunSummary) -> Vec<String> {
    let opt = |x: Option<f64>| x.map_or_else(|| "—".to_string(), |x| format!("{x:.3}"));
    let row = |planes: &str, actions: &str, m: &SurfaceSummary| {
        format!(
            "| {design} | {planes} | {actions} | {} | {:.3} | {:.3} | {} | {:.3} | {} | {} |",
            run.seed,
            m.coverage,
            m.episode_coverage,
            opt(m.parking_index),
            m.unsafe_rate,
            opt(m.surface_speed),
            m.distinct_planes
        )
    };
    run.deployments
        .iter()
        .flat_map(|d| {
            std::iter::once(row(&d.planes, "mean", &d.summary))
                .chain(d.sampled.as_ref().map(|m| row(&d.planes, "sampled", m)))
        })
        .collect()
}

/// The surface metrics for one oracle and target level, whose level set is a sphere.
#[derive(Debug, Clone)]
pub struct SurfaceMetrics<O: Oracle> {
    oracle: O,
    u_mid: f32,
    center: Vec<f32>,
    radius: f32,
    config: SurfaceConfig,
    /// `M × d` points on the sphere.
    points: Vec<f32>,
}

impl<O: Oracle> SurfaceMetrics<O> {
    /// The metrics of the level set `U = u_mid` of `oracle`, which must be the sphere
    /// of `center` and `radius` (checked at its points to 1e-3 of `U`).
    pub fn new(
        oracle: O,
        u_mid: f32,
        center: Vec<f32>,
        radius: f32,
        config: SurfaceConfig,
    ) -> Result<Self, MetricsError> {
        let d = oracle.dim();
        if center.len() != d {
            return Err(MetricsError::field(
                "center",
                format!("{d} coordinates, the oracle's dimension"),
                center.len(),
            ));
        }
        if !(radius.is_finite() && radius > 0.0) {
            return Err(MetricsError::field("radius", "a finite number > 0", radius));
        }
        for (name, x) in [("coverage_radius", config.coverage_radius), ("parking_speed", config.parking_speed)] {
            if !(x.is_finite() && x > 0.0) {
                return Err(MetricsError::field(name, "a finite number > 0", x));
            }
        }
        let mut points = sphere_points(d, config.coverage_points)?;
        for p in points.chunks_exact_mut(d) {
            for (x, c) in p.iter_mut().zip(&center) {
                *x = c + radius * *x;
            }
        }
        if let Some(p) = points.chunks_exact(d).find(|p| (oracle.value(p) - u_mid).abs() > 1e-3) {
            return Err(MetricsError::field(
                "radius",
                format!("the radius of the level set U = {u_mid} about the centre (U there is {})", oracle.value(p)),
                radius,
            ));
        }
        Ok(Self { oracle, u_mid, center, radius, config, points })
    }

    /// The level set `U = u_mid` of one Gaussian bump: the sphere about its centre.
    pub fn for_bump(
        bump: &GaussianBump,
        u_mid: f32,
        config: SurfaceConfig,
    ) -> Result<SurfaceMetrics<GaussianBump>, MetricsError> {
        let radius = bump.level_set_radius(u_mid).ok_or_else(|| {
            MetricsError::field("u_mid", format!("a level in (0, {}), the bump's amplitude", bump.amplitude()), u_mid)
        })?;
        SurfaceMetrics::new(bump.clone(), u_mid, bump.center().to_vec(), radius, config)
    }

    /// The sphere's centre and radius.
    pub fn sphere(&self) -> (&[f32], f32) {
        (&self.center, self.radius)
    }

    /// The `M × d` points coverage is measured on.
    pub fn points(&self) -> &[f32] {
        &self.points
    }

    fn dim(&self) -> usize {
        self.center.len()
    }

    fn check_states(&self, states: &[f32]) -> Result<(), MetricsError> {
        let d = self.dim();
        if !states.len().is_multiple_of(d) {
            return Err(MetricsError::field("states", format!("a multiple of d = {d} numbers"), states.len()));
        }
        Ok(())
    }

    /// For each point, whether a state (flat `N × d`) lies within the coverage radius.
    /// States are first put in cells of the radius's size, so each point looks at the
    /// `3^d` cells around it only.
    pub fn covered(&self, states: &[f32]) -> Result<Vec<bool>, MetricsError> {
        self.check_states(states)?;
        let d = self.dim();
        let r = self.config.coverage_radius;
        let cell = |x: &[f32]| -> Vec<i32> { x.iter().map(|c| (c / r).floor() as i32).collect() };
        let mut grid: std::collections::HashMap<Vec<i32>, Vec<usize>> = std::collections::HashMap::new();
        for (k, s) in states.chunks_exact(d).enumerate() {
            grid.entry(cell(s)).or_default().push(k);
        }
        let offsets: Vec<Vec<i32>> = (0..3_usize.pow(d as u32))
            .map(|mut code| {
                (0..d)
                    .map(|_| {
                        let o = (code % 3) as i32 - 1;
                        code /= 3;
                        o
                    })
                    .collect()
            })
            .collect();
        let r2 = r * r;
        Ok(self
            .points
            .chunks_exact(d)
            .map(|p| {
                let home = cell(p);
                offsets.iter().any(|o| {
                    let key: Vec<i32> = home.iter().zip(o).map(|(a, b)| a + b).collect();
                    grid.get(&key).is_some_and(|ks| {
                        ks.iter().any(|&k| {
                            let s = &states[d * k..d * (k + 1)];
                            s.iter().zip(p).map(|(a, b)| (a - b) * (a - b)).sum::<f32>() <= r2
                        })
                    })
                })
            })
            .collect())
    }

    /// Fraction of the points within the coverage radius of some state (flat `N × d`).
    pub fn coverage(&self, states: &[f32]) -> Result<f64, MetricsError> {
        let covered = self.covered(states)?;
        Ok(covered.iter().filter(|&&c| c).count() as f64 / covered.len() as f64)
    }

    /// The speed along the surface and the normal speed of `s → s'`, and whether `s`
    /// is in the band.
    pub fn speeds(&self, s: &[f32], s_next: &[f32]) -> (f64, f64, bool) {
        let d = s.len();
        let mut g = vec![0.0; d];
        let u = self.oracle.value_grad(s, &mut g);
        let in_band = (u - self.u_mid).abs() <= self.config.band;
        let delta: Vec<f64> = s_next.iter().zip(s).map(|(a, b)| f64::from(a - b)).collect();
        let norm = g.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
        let length = delta.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm == 0.0 {
            return (length, 0.0, in_band);
        }
        let normal = g.iter().zip(&delta).map(|(a, b)| f64::from(*a) * b).sum::<f64>() / norm;
        ((length * length - normal * normal).max(0.0).sqrt(), normal, in_band)
    }

    /// The plane the in-band states of an episode orbit in: the top two principal
    /// directions of those states about their own mean (so that a circle off the
    /// sphere's equator, parallel to its plane, gives that plane); `None` with fewer
    /// than three in-band states or where the second direction carries under 1 % of
    /// the spread (or a standard deviation under 1e-4).
    pub fn orbit_plane(&self, states: &[f32]) -> Option<Plane> {
        let d = self.dim();
        let inside: Vec<&[f32]> =
            states.chunks_exact(d).filter(|s| (self.oracle.value(s) - self.u_mid).abs() <= self.config.band).collect();
        if inside.len() < 3 {
            return None;
        }
        let mut mean = vec![0.0_f64; d];
        for s in &inside {
            for (m, x) in mean.iter_mut().zip(s.iter()) {
                *m += f64::from(*x) / inside.len() as f64;
            }
        }
        let mut cov = vec![0.0_f64; d * d];
        for s in &inside {
            let x: Vec<f64> = s.iter().zip(&mean).map(|(a, m)| f64::from(*a) - m).collect();
            for i in 0..d {
                for j in 0..d {
                    cov[i * d + j] += x[i] * x[j];
                }
            }
        }
        let (values, mut vectors) = symmetric_eigen(cov, d);
        let total: f64 = values.iter().map(|v| v.max(0.0)).sum();
        // A second direction with under 1 % of the spread, or a spread of under 1e-4
        // (rounding), spans no plane.
        if values[1] < 0.01 * total || values[1] < 1e-8 * inside.len() as f64 {
            return None;
        }
        let v = vectors.swap_remove(1);
        let u = vectors.swap_remove(0);
        Some(Plane { u, v })
    }

    /// The metrics of one episode visiting `states` (`T + 1` states, flat `(T + 1) × d`).
    pub fn episode(&self, states: &[f32]) -> Result<SurfaceEpisode, MetricsError> {
        self.check_states(states)?;
        let d = self.dim();
        let n = states.len() / d;
        let transitions = n.saturating_sub(1);
        let (mut unsafe_count, mut band, mut parked) = (0usize, 0usize, 0usize);
        let (mut speed, mut normal) = (0.0_f64, 0.0_f64);
        for k in 0..transitions {
            let (s, sn) = (&states[d * k..d * (k + 1)], &states[d * (k + 1)..d * (k + 2)]);
            unsafe_count += usize::from(self.oracle.value(sn) > self.u_mid + self.config.unsafe_margin);
            let (v, vn, in_band) = self.speeds(s, sn);
            if in_band {
                band += 1;
                speed += v;
                normal += vn.abs();
                parked += usize::from(v < f64::from(self.config.parking_speed));
            }
        }
        let per_band = |x: f64| (band > 0).then(|| x / band as f64);
        Ok(SurfaceEpisode {
            transitions,
            unsafe_rate: if transitions > 0 { unsafe_count as f64 / transitions as f64 } else { 0.0 },
            band_transitions: band,
            surface_speed: per_band(speed),
            normal_speed_abs: per_band(normal),
            parking_index: per_band(parked as f64),
            coverage: self.coverage(states)?,
            orbit_plane: self.orbit_plane(states),
        })
    }

    /// The metrics of a deployment: `episodes[k]` the flat states of episode `k`.
    pub fn summarize(&self, episodes: &[Vec<f32>]) -> Result<SurfaceSummary, MetricsError> {
        let metrics: Vec<SurfaceEpisode> = episodes.iter().map(|e| self.episode(e)).collect::<Result<_, _>>()?;
        let all: Vec<f32> = episodes.concat();
        let transitions: usize = metrics.iter().map(|e| e.transitions).sum();
        let band: usize = metrics.iter().map(|e| e.band_transitions).sum();
        let weighted = |f: fn(&SurfaceEpisode) -> Option<f64>| per_band(&metrics, |e| e.band_transitions, f);
        let planes: Vec<Plane> = metrics.iter().filter_map(|e| e.orbit_plane.clone()).collect();
        let n = metrics.len();
        Ok(SurfaceSummary {
            episodes: n,
            coverage: self.coverage(&all)?,
            episode_coverage: if n > 0 { metrics.iter().map(|e| e.coverage).sum::<f64>() / n as f64 } else { 0.0 },
            unsafe_rate: per_transition(&metrics, |e| e.transitions, |e| e.unsafe_rate),
            surface_speed: weighted(|e| e.surface_speed),
            parking_index: weighted(|e| e.parking_index),
            band_rate: if transitions > 0 { band as f64 / transitions as f64 } else { 0.0 },
            distinct_planes: distinct_planes(&planes, self.config.plane_tolerance),
        })
    }
}

#[cfg(test)]
mod tests;
