//! The `[parallel]` table: leg attachment points (listed, or generated for the semi-regular
//! hexapod), the coordinate form, leg limits and the home pose. The model is
//! [`ParallelMechanism`]; its module documents the geometry and the forms.
//!
//! # Semi-regular hexapod generator
//!
//! `semi_regular` builds the six-leg semi-regular (hexagonal-plate) Gough–Stewart platform with
//! all points at z = 0 in their frames. With `θ_k = 120°·k` (k = 0, 1, 2), base joints sit in
//! pairs at `θ_k ± β_b/2` (radius `base_radius`) and platform joints in pairs at
//! `θ_k + 60° ± β_p/2` (radius `platform_radius`). Each base joint is joined to the nearest
//! platform joint of the neighbouring pair, which gives the zig-zag pattern:
//!
//! ```text
//! leg 2k+1:  base θ_k − β_b/2  →  platform θ_k − 60° + β_p/2
//! leg 2k+2:  base θ_k + β_b/2  →  platform θ_k + 60° − β_p/2
//! ```
//!
//! At yaw 0 every leg leans the same way around the axis (the usual inclined zig-zag); turned
//! ±90° about the vertical axis while centred above the base, the platform is in Fichter's
//! singularity (type II, unactuated twist) at every height and for all radii and spreads.

use glam::DVec3;
use serde::Deserialize;

use crate::error::{Ctx, MechanismError};
use crate::model::parallel::{Form, ParallelMechanism, GEOMETRY_RTOL};
use crate::Mechanism;

/// The `form` field of a `[parallel]` table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FormName {
    /// Leg rates (active) and platform twist (passive); the
    /// [`Structure::Inverse`](crate::Structure::Inverse) fast path.
    #[default]
    Inverse,
    /// The seed chapter's per-leg form: leg rate, leg angular velocity and platform-relative
    /// angular velocity per leg; [`Structure::Constrained`](crate::Structure::Constrained).
    Legs,
}

/// Generator for the six-leg semi-regular Gough–Stewart hexapod (see the module docs for the
/// joint angles and the leg pairing).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemiRegular {
    /// Radius of the circle through the base joints, m (> 0).
    pub base_radius: f64,
    /// Radius of the circle through the platform joints, m (> 0).
    pub platform_radius: f64,
    /// Angle β_b between the two base joints of a pair, degrees (0 ≤ β_b < 120; 0 merges
    /// each pair into one node, the 3-3 "two triangular plates" platform).
    pub base_spread_deg: f64,
    /// Angle β_p between the two platform joints of a pair, degrees (0 ≤ β_p < 120).
    pub platform_spread_deg: f64,
}

fn default_true() -> bool {
    true
}

/// The `[parallel]` table of a mechanism file: a platform joined to the base by extensible
/// legs with spherical (spatial) or revolute (planar) joints at both ends.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParallelSpec {
    /// Planar mechanism: the platform moves in the base x-y plane; configuration columns are
    /// `x, y, yaw` and points have z = 0 (they may be written `[x, y]`). Default false:
    /// configuration columns `x, y, z, roll, pitch, yaw` (m, rad, R = Rz(yaw) Ry(pitch) Rx(roll)).
    #[serde(default)]
    pub planar: bool,
    /// Coordinate layout: `"inverse"` (default; leg rates + platform twist, classic inverse
    /// Jacobian) or `"legs"` (per leg: leg rate, leg angular velocity, platform-relative angular
    /// velocity — the seed chapter's 42-coordinate form for a hexapod).
    #[serde(default)]
    pub form: FormName,
    /// Only for `form = "legs"`, spatial: the legs cannot spin about their own axes
    /// (adds `e_iᵀ w_i = 0` per leg). Default true.
    #[serde(default = "default_true")]
    pub no_spin: bool,
    /// Leg attachment points on the base, `[[x, y, z], ...]` in the base frame, m. Give together
    /// with `platform_points` (same count: ≥ 6 spatial, ≥ 3 planar), or use `semi_regular`.
    pub base_points: Option<Vec<Vec<f64>>>,
    /// Leg attachment points on the platform, `[[x, y, z], ...]` in the platform frame, m; leg i
    /// joins `base_points[i]` to `platform_points[i]`.
    pub platform_points: Option<Vec<Vec<f64>>>,
    /// Generate the six-leg semi-regular hexapod instead of listing points (spatial only).
    pub semi_regular: Option<SemiRegular>,
    /// Home pose `[x, y, z, roll, pitch, yaw]` (planar: `[x, y, yaw]`), m and rad: documentation
    /// and the samplers' default centre. Its legs must not have zero length.
    pub home: Option<Vec<f64>>,
    /// Shortest allowed leg length, m (> 0; give together with `leg_max`).
    pub leg_min: Option<f64>,
    /// Longest allowed leg length, m (> leg_min).
    pub leg_max: Option<f64>,
    /// Maximum leg extension rate |ḋ_i|, m/s (> 0); weights the velocity ellipsoid.
    pub leg_velocity: Option<f64>,
    /// Maximum leg force |f_i|, N (> 0); weights the force ellipsoid.
    pub leg_force: Option<f64>,
}

impl ParallelSpec {
    /// Validate the table and build the model. Field names in errors are `parallel.<field>`.
    pub fn build(&self, name: &str, ctx: &Ctx) -> Result<ParallelMechanism, MechanismError> {
        let (base, platform) = self.points(ctx)?;
        let leg_range = match (self.leg_min, self.leg_max) {
            (None, None) => None,
            (Some(lo), Some(hi)) => {
                ctx.positive("parallel.leg_min", lo)?;
                ctx.positive("parallel.leg_max", hi)?;
                Some(ctx.interval("parallel.leg_min", lo, hi)?)
            }
            (Some(lo), None) => {
                ctx.positive("parallel.leg_min", lo)?;
                return Err(ctx.field(
                    "parallel.leg_max",
                    "missing",
                    "give leg_max together with leg_min",
                ));
            }
            (None, Some(hi)) => {
                ctx.positive("parallel.leg_max", hi)?;
                return Err(ctx.field(
                    "parallel.leg_min",
                    "missing",
                    "give leg_min together with leg_max",
                ));
            }
        };
        let leg_velocity = self
            .leg_velocity
            .map(|v| ctx.rate("parallel.leg_velocity", v))
            .transpose()?;
        let leg_force = self
            .leg_force
            .map(|v| ctx.rate("parallel.leg_force", v))
            .transpose()?;
        let form = match self.form {
            FormName::Inverse => Form::Inverse,
            FormName::Legs => Form::Legs {
                no_spin: self.no_spin,
            },
        };
        let mut mech = ParallelMechanism::new(
            name,
            self.planar,
            form,
            base,
            platform,
            leg_range,
            leg_velocity,
            leg_force,
        );
        if let Some(home) = &self.home {
            let columns = mech.config_columns();
            let want = columns.len();
            if home.len() != want {
                let names: Vec<&str> = columns.iter().map(|c| c.name.as_str()).collect();
                return Err(ctx.field(
                    "parallel.home",
                    home,
                    format!("expected {want} values [{}]", names.join(", ")),
                ));
            }
            for (k, v) in home.iter().enumerate() {
                ctx.finite(format!("parallel.home[{k}]"), *v)?;
            }
            if let Err(e) = mech.check_legs(home) {
                return Err(ctx.field("parallel.home", home, e.to_string()));
            }
            mech.set_home(home.clone());
        }
        Ok(mech)
    }

    /// The base and platform points, validated.
    fn points(&self, ctx: &Ctx) -> Result<(Vec<DVec3>, Vec<DVec3>), MechanismError> {
        let (base, platform) = match (&self.semi_regular, &self.base_points, &self.platform_points)
        {
            (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
                return Err(ctx.field(
                    "parallel.semi_regular",
                    "given with base_points/platform_points",
                    "give either semi_regular or base_points and platform_points, not both",
                ));
            }
            (Some(sr), None, None) => {
                if self.planar {
                    return Err(ctx.field(
                        "parallel.semi_regular",
                        "planar = true",
                        "semi_regular generates the spatial six-leg hexapod; list base_points \
                         and platform_points for a planar mechanism",
                    ));
                }
                ctx.positive("parallel.semi_regular.base_radius", sr.base_radius)?;
                ctx.positive("parallel.semi_regular.platform_radius", sr.platform_radius)?;
                for (field, v) in [
                    ("parallel.semi_regular.base_spread_deg", sr.base_spread_deg),
                    (
                        "parallel.semi_regular.platform_spread_deg",
                        sr.platform_spread_deg,
                    ),
                ] {
                    if !(v.is_finite() && (0.0..120.0).contains(&v)) {
                        return Err(ctx.field(
                            field,
                            v,
                            "must be a finite angle in [0, 120) degrees",
                        ));
                    }
                }
                semi_regular_points(sr)
            }
            (None, Some(b), Some(p)) => {
                let base = self.parse_points(ctx, "parallel.base_points", b)?;
                let platform = self.parse_points(ctx, "parallel.platform_points", p)?;
                if base.len() != platform.len() {
                    return Err(ctx.field(
                        "parallel.platform_points",
                        platform.len(),
                        format!(
                            "must list as many points as base_points ({}), one per leg",
                            base.len()
                        ),
                    ));
                }
                (base, platform)
            }
            (None, Some(_), None) => {
                return Err(ctx.field(
                    "parallel.platform_points",
                    "missing",
                    "give platform_points together with base_points",
                ));
            }
            (None, None, Some(_)) => {
                return Err(ctx.field(
                    "parallel.base_points",
                    "missing",
                    "give base_points together with platform_points",
                ));
            }
            (None, None, None) => {
                return Err(ctx.field(
                    "parallel",
                    "no geometry",
                    "give base_points and platform_points, or semi_regular",
                ));
            }
        };
        let min_legs = if self.planar { 3 } else { 6 };
        if base.len() < min_legs {
            return Err(ctx.field(
                "parallel.base_points",
                base.len(),
                format!(
                    "a {} parallel mechanism needs at least {min_legs} legs",
                    if self.planar { "planar" } else { "spatial" }
                ),
            ));
        }
        let scale = base
            .iter()
            .chain(&platform)
            .map(|p| p.length())
            .fold(0.0, f64::max);
        let tol = GEOMETRY_RTOL * scale;
        for (field, pts) in [
            ("parallel.base_points", &base),
            ("parallel.platform_points", &platform),
        ] {
            match spread(pts, tol) {
                Spread::Coincident => {
                    return Err(ctx.field(
                        field,
                        pts.len(),
                        "all points coincide: the platform can turn about them at every pose",
                    ));
                }
                Spread::Collinear if !self.planar => {
                    return Err(ctx.field(
                        field,
                        pts.len(),
                        "all points are collinear: the platform can turn about that line at \
                         every pose",
                    ));
                }
                _ => {}
            }
        }
        for i in 0..base.len() {
            for j in i + 1..base.len() {
                if (base[i] - base[j]).length() <= tol
                    && (platform[i] - platform[j]).length() <= tol
                {
                    return Err(ctx.field(
                        "parallel.platform_points",
                        [i + 1, j + 1],
                        "two legs join the same base and platform points",
                    ));
                }
            }
        }
        Ok((base, platform))
    }

    fn parse_points(
        &self,
        ctx: &Ctx,
        field: &str,
        raw: &[Vec<f64>],
    ) -> Result<Vec<DVec3>, MechanismError> {
        raw.iter()
            .enumerate()
            .map(|(i, p)| {
                let f = format!("{field}[{i}]");
                let ok_len = if self.planar {
                    p.len() == 2 || p.len() == 3
                } else {
                    p.len() == 3
                };
                if !ok_len {
                    let want = if self.planar {
                        "[x, y] or [x, y, 0]"
                    } else {
                        "[x, y, z]"
                    };
                    return Err(ctx.field(f, p, format!("a point must be {want}")));
                }
                for (k, v) in p.iter().enumerate() {
                    ctx.finite(format!("{f}[{k}]"), *v)?;
                }
                let z = p.get(2).copied().unwrap_or(0.0);
                if self.planar && z != 0.0 {
                    return Err(ctx.field(f, p, "planar mechanisms need z = 0"));
                }
                Ok(DVec3::new(p[0], p[1], z))
            })
            .collect()
    }
}

enum Spread {
    Coincident,
    Collinear,
    General,
}

/// Whether `pts` all coincide, lie on one line, or neither (within `tol`).
fn spread(pts: &[DVec3], tol: f64) -> Spread {
    let p0 = pts[0];
    let far = pts
        .iter()
        .copied()
        .max_by(|a, b| (*a - p0).length().total_cmp(&(*b - p0).length()))
        .unwrap_or(p0);
    let axis = far - p0;
    let len = axis.length();
    if len <= tol {
        return Spread::Coincident;
    }
    let u = axis / len;
    if pts.iter().all(|p| (*p - p0).cross(u).length() <= tol) {
        Spread::Collinear
    } else {
        Spread::General
    }
}

/// Base and platform points (z = 0 in their frames) of the semi-regular hexapod, in leg order
/// (see the module docs).
pub fn semi_regular_points(sr: &SemiRegular) -> (Vec<DVec3>, Vec<DVec3>) {
    let hb = 0.5 * sr.base_spread_deg.to_radians();
    let hp = 0.5 * sr.platform_spread_deg.to_radians();
    let sixty = 60f64.to_radians();
    let at = |r: f64, a: f64| DVec3::new(r * a.cos(), r * a.sin(), 0.0);
    let mut base = Vec::with_capacity(6);
    let mut platform = Vec::with_capacity(6);
    for k in 0..3 {
        let th = (120.0 * k as f64).to_radians();
        base.push(at(sr.base_radius, th - hb));
        platform.push(at(sr.platform_radius, th - sixty + hp));
        base.push(at(sr.base_radius, th + hb));
        platform.push(at(sr.platform_radius, th + sixty - hp));
    }
    (base, platform)
}
