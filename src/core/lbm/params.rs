//! LBM parameters, in SI units, and their validation.

use crate::core::error::{ParamError, check_finite_vec, check_min, check_open, check_range};
use crate::core::limits::{check_length, check_memory};

/// Memory per lattice node (bytes): two population sets, the fields and the masks.
pub const BYTES_PER_NODE: f64 = 100.0;
use glam::Vec2;
use serde::{Deserialize, Serialize};

/// What the populations model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum LbmModel {
    /// Weakly compressible Navier–Stokes: density ρ (1 = rest), pressure `c_s² ρ`.
    NavierStokes,
    /// Shallow water after Zhou (2004): the zeroth moment is the depth h (m).
    ShallowWater(ShallowWater),
}

/// Shallow-water physics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShallowWater {
    /// Gravity (m/s²).
    pub gravity: f32,
    /// Bed slope `∂z_b/∂x, ∂z_b/∂y`; the flow is driven down the slope by `−g h ∇z_b`.
    pub bed_slope: Vec2,
    /// Manning roughness n (s/m^⅓); bed shear `−g n² u|u| / h^⅓`. 0 = frictionless.
    pub manning: f32,
    /// Wet/dry threshold (m): shallower nodes relax to rest (u = 0, no
    /// force), which keeps a drying front's populations positive. Mass is
    /// still conserved; 0 turns it off.
    pub dry_depth: f32,
    /// Wet/dry front depth (m): nodes shallower than this are advanced by
    /// first-order HLL finite volumes instead of the lattice and coupled to
    /// their lattice neighbours through the links (see `lbm::front`), which
    /// keeps a front running onto a dry bed positive and at the right speed
    /// (the Ritter dam break). Use a fifth to a half of the flow's depth
    /// (the larger where the flow turns supercritical: the lattice's shallow
    /// water fails near Froude 1, the finite volumes do not); 0 turns it off
    /// (the lattice everywhere; a dry node then fails the step).
    pub front_depth: f32,
}

impl Default for ShallowWater {
    fn default() -> Self {
        Self {
            gravity: 9.81,
            bed_slope: Vec2::ZERO,
            manning: 0.0,
            dry_depth: 0.0,
            front_depth: 0.0,
        }
    }
}

/// Collision operator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Collision {
    /// Single relaxation time.
    Bgk,
    /// Two relaxation times with the "magic" parameter Λ = (τ⁺ − ½)(τ⁻ − ½);
    /// Λ = 3/16 puts half-way bounce-back walls exactly half-way for any τ.
    Trt {
        /// Λ (3/16 by default).
        magic: f32,
    },
}

impl Collision {
    /// TRT with Λ = 3/16.
    pub const TRT: Self = Self::Trt { magic: 3.0 / 16.0 };
}

/// Velocity profile of an inlet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Profile {
    /// The same velocity on every inlet node.
    #[default]
    Uniform,
    /// A parabola across the edge with the given velocity as its maximum.
    Parabolic,
}

/// How one edge of the lattice behaves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum LbmEdge {
    /// No-slip half-way bounce-back wall, moving tangentially at `velocity`
    /// (m/s; a lid-driven cavity's lid).
    Wall {
        /// Wall velocity (m/s).
        #[serde(default)]
        velocity: Vec2,
    },
    /// Wraps to the opposite edge (which must also be periodic).
    Periodic,
    /// Zou–He velocity inlet (left or right edge): the normal velocity (m/s) is
    /// prescribed, the density or depth follows from the populations.
    Velocity {
        /// Inflow speed (m/s), normal to the edge, into the domain.
        speed: f32,
        /// Uniform or parabolic.
        #[serde(default)]
        profile: Profile,
        /// Also fix the density (NS) or depth (SWE, m) on the inlet instead of
        /// letting it follow from the populations: the coursework's
        /// over-specified inlet, which keeps the discharge `h·u` fixed when the
        /// flow accelerates downstream (a free depth there draws down to zero).
        #[serde(default)]
        value: Option<f32>,
    },
    /// Zou–He pressure outlet (left or right edge): density (NS, 1 = rest) or
    /// depth (shallow water, m) is prescribed, the normal velocity follows.
    Pressure {
        /// Density (lattice units) or depth (m).
        value: f32,
    },
    /// Zero-gradient outflow: the edge nodes copy their inner neighbours.
    ZeroGradient,
}

impl LbmEdge {
    /// A resting no-slip wall.
    pub const WALL: Self = Self::Wall {
        velocity: Vec2::ZERO,
    };
}

/// Optional velocity limiter (the coursework's Froude clamp), off by default:
/// it is not Galilean-invariant and hides instability instead of fixing it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Limiter {
    /// Largest Mach (NS, `|u|/c_s`) or Froude (SWE, `|u|/√(gh)`) number kept;
    /// faster nodes are scaled down to it.
    pub max_number: f32,
}

/// Parameters of an LBM lattice.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LbmParams {
    /// Physics of the populations.
    pub model: LbmModel,
    /// Collision operator.
    pub collision: Collision,
    /// Nodes along x.
    pub width: usize,
    /// Nodes along y.
    pub height: usize,
    /// Node spacing Δx (m).
    pub spacing: f32,
    /// Time per lattice step Δt (s).
    pub time_step: f32,
    /// Relaxation time τ (> ½); the kinematic viscosity is `(τ − ½)/3 · Δx²/Δt`.
    pub tau: f32,
    /// Smagorinsky constant C_s (0 = no eddy viscosity).
    pub smagorinsky: f32,
    /// Uniform body acceleration (m/s²), applied with Guo forcing.
    pub body_force: Vec2,
    /// Edges: left, right, bottom, top.
    pub edges: [LbmEdge; 4],
    /// Initial density (NS, lattice units) or depth (SWE, m).
    pub initial_value: f32,
    /// Initial velocity (m/s).
    pub initial_velocity: Vec2,
    /// Mach (NS) or Froude (SWE) number above which a step is reported unstable.
    pub max_number: f32,
    /// Optional velocity limiter.
    pub limiter: Option<Limiter>,
    /// Colliders use interpolated bounce-back (Bouzidi et al. 2001: the wall
    /// sits where the shape cuts each link, not half-way), so a cylinder is
    /// round rather than a staircase; painted and edge walls stay half-way.
    pub interpolated_walls: bool,
    /// Open Navier–Stokes edges (`Pressure`, `ZeroGradient`) let sound out:
    /// each outlet node is copied from its interior neighbour (zero gradient,
    /// which reflects little) and then gives up this fraction per step of its
    /// departure from the held density (`Pressure`'s value, the initial density
    /// for `ZeroGradient`). Without it (0) a `Pressure` edge is a reflecting
    /// Zou–He edge, on which a channel rings in its acoustic mode behind a
    /// velocity inlet, and a `ZeroGradient` edge, with no density anchor, lets
    /// the channel fill up. Larger values hold the density tighter and reflect more.
    pub outlet_hold: f32,
}

impl Default for LbmParams {
    fn default() -> Self {
        Self {
            model: LbmModel::NavierStokes,
            collision: Collision::Bgk,
            width: 128,
            height: 64,
            spacing: 0.01,
            time_step: 1e-3,
            tau: 0.6,
            smagorinsky: 0.0,
            body_force: Vec2::ZERO,
            edges: [LbmEdge::WALL; 4],
            initial_value: 1.0,
            initial_velocity: Vec2::ZERO,
            max_number: 0.7,
            limiter: None,
            interpolated_walls: true,
            outlet_hold: 0.01,
        }
    }
}

impl LbmParams {
    /// A `width` × `height` channel: a uniform velocity inlet of `speed` (m/s)
    /// on the left, a pressure outlet at the rest density on the right,
    /// walls at the top and bottom; the other fields at their defaults.
    pub fn channel(width: usize, height: usize, spacing: f32, time_step: f32, speed: f32) -> Self {
        Self {
            width,
            height,
            spacing,
            time_step,
            edges: [
                LbmEdge::Velocity {
                    speed,
                    profile: Profile::Uniform,
                    value: None,
                },
                LbmEdge::Pressure { value: 1.0 },
                LbmEdge::WALL,
                LbmEdge::WALL,
            ],
            ..Default::default()
        }
    }

    /// Lattice speed `e = Δx/Δt` (m/s).
    pub fn lattice_speed(&self) -> f32 {
        self.spacing / self.time_step
    }

    /// Kinematic viscosity (m²/s) of the base relaxation time.
    pub fn viscosity(&self) -> f32 {
        (self.tau - 0.5) / 3.0 * self.spacing * self.spacing / self.time_step
    }

    /// τ giving kinematic viscosity `nu` (m²/s).
    pub fn tau_for_viscosity(&self, nu: f32) -> f32 {
        0.5 + 3.0 * nu * self.time_step / (self.spacing * self.spacing)
    }

    /// Checks every field; the error names the field and the valid range.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.width < 1 || self.width > 1 << 14 {
            return Err(ParamError::new("width", self.width, "1 to 16384 nodes"));
        }
        if self.height < 1 || self.height > 1 << 14 {
            return Err(ParamError::new("height", self.height, "1 to 16384 nodes"));
        }
        // ~100 bytes per node: two population sets, the fields and the masks.
        let nodes = (self.width as f64 + 2.0) * (self.height as f64 + 2.0);
        check_memory(
            "width×height",
            &format!("{} × {}", self.width, self.height),
            nodes * BYTES_PER_NODE,
        )?;
        check_length("spacing", self.spacing)?;
        check_range("time_step", self.time_step, 1e-9, 10.0)?;
        check_open("tau", self.tau, 0.5, 1e3)?;
        check_range("smagorinsky", self.smagorinsky, 0.0, 1.0)?;
        check_range("outlet_hold", self.outlet_hold, 0.0, 1.0)?;
        check_finite_vec("body_force", self.body_force)?;
        check_finite_vec("initial_velocity", self.initial_velocity)?;
        // The Guo force adds F Δt²/Δx of lattice velocity per step: past a
        // tenth, a few steps reach the lattice's speed limit.
        let lat_force = self.body_force.length() * self.time_step * self.time_step / self.spacing;
        if lat_force.is_nan() || lat_force > 0.1 {
            return Err(ParamError::new(
                "body_force",
                self.body_force,
                format!(
                    "a force below 0.1 Δx/Δt² = {:.4e} m/s² for this spacing and time step",
                    0.1 * self.spacing / (self.time_step * self.time_step)
                ),
            ));
        }
        let swe = matches!(self.model, LbmModel::ShallowWater(_));
        if swe {
            check_range("initial_value", self.initial_value, 1e-4, 1e3)?;
        } else {
            check_range("initial_value", self.initial_value, 0.1, 10.0)?;
        }
        check_range("max_number", self.max_number, 0.0, 10.0)?;
        if let Collision::Trt { magic } = self.collision {
            check_min("collision.magic", magic, 0.0, false)?;
        }
        if let Some(l) = self.limiter {
            check_min("limiter.max_number", l.max_number, 0.0, false)?;
        }
        let e = self.lattice_speed();
        if let LbmModel::ShallowWater(s) = self.model {
            check_min("model.gravity", s.gravity, 0.0, false)?;
            check_finite_vec("model.bed_slope", s.bed_slope)?;
            check_min("model.manning", s.manning, 0.0, true)?;
            check_min("model.dry_depth", s.dry_depth, 0.0, true)?;
            check_min("model.front_depth", s.front_depth, 0.0, true)?;
            // The rest population h − (5/6) g h²/e² must stay positive.
            let hmax = 1.2 * e * e / s.gravity;
            if self.initial_value >= hmax {
                return Err(ParamError::new(
                    "initial_value",
                    self.initial_value,
                    format!("a depth below 6e²/(5g) = {hmax} m for this Δx/Δt"),
                ));
            }
        }
        let lat_u = self.initial_velocity.length() / e;
        if lat_u > 0.4 {
            return Err(ParamError::new(
                "initial_velocity",
                self.initial_velocity,
                format!("a speed below 0.4 Δx/Δt = {:.4e} m/s", 0.4 * e),
            ));
        }
        if let LbmModel::ShallowWater(s) = self.model {
            let froude = self.initial_velocity.length() / (s.gravity * self.initial_value).sqrt();
            if froude.is_nan() || froude > 10.0 {
                return Err(ParamError::new(
                    "initial_velocity",
                    self.initial_velocity,
                    format!(
                        "a Froude number |u|/√(g h) ≤ 10 at the initial depth {} m (got {froude:.3e})",
                        self.initial_value
                    ),
                ));
            }
        }
        // An edge's density (NS, lattice units) or depth (SWE, m) stays near the
        // initial one: the step from one to the other is a shock the lattice carries.
        let edge_value = |field: String, v: f32| -> Result<(), ParamError> {
            let r = v / self.initial_value;
            if v.is_finite() && v > 0.0 && (0.5..=2.0).contains(&r) {
                Ok(())
            } else {
                Err(ParamError::new(
                    field,
                    v,
                    format!(
                        "0.5 to 2 × initial_value ({} {})",
                        self.initial_value,
                        if swe { "m" } else { "lattice density" }
                    ),
                ))
            }
        };
        const NAMES: [&str; 4] = ["edges.left", "edges.right", "edges.bottom", "edges.top"];
        for (k, edge) in self.edges.iter().enumerate() {
            let name = NAMES[k];
            match *edge {
                LbmEdge::Periodic => {
                    let other = self.edges[k ^ 1];
                    if other != LbmEdge::Periodic {
                        return Err(ParamError::new(
                            name,
                            edge,
                            format!("the opposite edge ({}) periodic too", NAMES[k ^ 1]),
                        ));
                    }
                }
                LbmEdge::Velocity { speed, value, .. } => {
                    if let Some(v) = value {
                        edge_value(format!("{name}.value"), v)?;
                    }
                    if k > 1 {
                        return Err(ParamError::new(name, edge, "Velocity only on left/right"));
                    }
                    if !speed.is_finite() || speed.abs() > 0.4 * e {
                        return Err(ParamError::new(
                            format!("{name}.speed"),
                            speed,
                            format!("a finite speed below 0.4 Δx/Δt = {:.4e} m/s", 0.4 * e),
                        ));
                    }
                }
                LbmEdge::Pressure { value } => {
                    if k > 1 {
                        return Err(ParamError::new(name, edge, "Pressure only on left/right"));
                    }
                    edge_value(format!("{name}.value"), value)?;
                }
                LbmEdge::ZeroGradient => {
                    if k > 1 {
                        return Err(ParamError::new(
                            name,
                            edge,
                            "ZeroGradient only on left/right",
                        ));
                    }
                }
                LbmEdge::Wall { velocity } => {
                    check_finite_vec(&format!("{name}.velocity"), velocity)?;
                    if velocity.length() > 0.4 * e {
                        return Err(ParamError::new(
                            format!("{name}.velocity"),
                            velocity,
                            format!("a speed below 0.4 Δx/Δt = {:.4e} m/s", 0.4 * e),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}
