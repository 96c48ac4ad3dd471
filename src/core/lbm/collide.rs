//! The `collide_stream` stage's driver: the collision constants of the
//! parameters, the read-only sources every output row pulls from, and the
//! per-node helpers the edge and wall fix-ups share.

use super::rows::{NodeStats, Sources, row_kernel};
use super::*;

impl LbmSolver {
    pub(super) fn collide_consts(&self) -> Collide {
        let p = &self.params;
        let (dx, dt) = (p.spacing, p.time_step);
        let to_lat = dt * dt / dx;
        let (g_eq, slope, manning) = match p.model {
            LbmModel::ShallowWater(s) => (
                s.gravity * dt * dt / (dx * dx),
                [
                    s.gravity * to_lat * s.bed_slope.x,
                    s.gravity * to_lat * s.bed_slope.y,
                ],
                s.gravity * s.manning * s.manning * dx,
            ),
            LbmModel::NavierStokes => (0.0, [0.0; 2], 0.0),
        };
        let (magic, _) = match p.collision {
            Collision::Trt { magic } => (magic, true),
            Collision::Bgk => (0.0, false),
        };
        Collide {
            tau: p.tau,
            magic,
            smag: 18.0 * std::f32::consts::SQRT_2 * p.smagorinsky * p.smagorinsky,
            accel: [p.body_force.x * to_lat, p.body_force.y * to_lat],
            g_eq,
            slope,
            manning,
            limit: p.limiter.map(|l| l.max_number),
            rho_ref: p.initial_value,
            dry: match p.model {
                LbmModel::ShallowWater(s) => s.dry_depth,
                LbmModel::NavierStokes => 0.0,
            },
        }
    }

    /// The fused pull-stream + collide kernel over all interior rows: each
    /// output row gathers from three input rows, so rows run in parallel.
    pub(super) fn collide_stream<
        const SWE: bool,
        const TRT: bool,
        const SMAG: bool,
        const MOVING: bool,
    >(
        &mut self,
        k: &Collide,
        fixed: [bool; 2],
        fields: bool,
    ) -> Vec<NodeStats> {
        let (wp, h) = (self.lat.wp, self.params.height);
        // The outputs (B and the macroscopic fields) leave `self` while the
        // rows read it.
        let mut g = std::mem::take(&mut self.lat.g);
        let mut outs = [&mut self.lat.rho, &mut self.lat.ux, &mut self.lat.uy].map(std::mem::take);
        let src = self.sources(fixed, fields);
        let [rho, ux, uy] = &mut outs;
        let rows = g[9 * wp..9 * wp * (h + 1)]
            .par_chunks_mut(9 * wp)
            .zip(
                rho[wp..wp * (h + 1)]
                    .par_chunks_mut(wp)
                    .zip(ux[wp..wp * (h + 1)].par_chunks_mut(wp))
                    .zip(uy[wp..wp * (h + 1)].par_chunks_mut(wp)),
            )
            .enumerate()
            .map(|(r, (out, ((rho_o, ux_o), uy_o)))| {
                let inp = src.row(r + 1);
                row_kernel::<SWE, TRT, SMAG, MOVING>(&inp, out, wp, rho_o, ux_o, uy_o, k)
            })
            .collect();
        self.lat.g = g;
        [self.lat.rho, self.lat.ux, self.lat.uy] = outs;
        rows
    }

    /// What the row kernel reads (populations A, masks, wall velocities).
    pub(super) fn sources(&self, fixed: [bool; 2], fields: bool) -> Sources<'_> {
        Sources {
            f: &self.lat.f,
            solid: &self.solids.solid,
            link_node: &self.solids.link_node,
            wall: (&self.solids.wall_ux, &self.solids.wall_uy),
            wp: self.lat.wp,
            w: self.params.width,
            ref_rho: self.params.initial_value,
            fixed,
            fields,
        }
    }

    /// Lattice momentum per step → N (NS: per metre of depth, with
    /// ρ = 1000 kg/m³ at lattice density 1; SWE: water of 1000 kg/m³).
    pub(super) fn force_scale(&self) -> f32 {
        let p = &self.params;
        1000.0 * p.spacing * p.spacing * p.spacing / (p.time_step * p.time_step)
    }

    /// Density/depth of node `(y, x)` (padded) in the pre-step lattice.
    pub(super) fn own_density(&self, y: usize, x: usize) -> f32 {
        let mut r = self.params.initial_value;
        for q in 0..9 {
            r += self.lat.f[at(self.lat.wp, y, q, x)];
        }
        r
    }

    /// Momentum a moving solid node `s` adds to link `q` bounced back into a
    /// node of density `r`: `6 w_q ρ c_q·u_w`.
    pub(super) fn wall_term(&self, q: usize, s: usize, r: f32) -> f32 {
        let (cx, cy) = cxy(q);
        6.0 * W[q] * r * (cx * self.solids.wall_ux[s] + cy * self.solids.wall_uy[s])
    }

    /// Post-streaming (shifted) populations of node `(y, x)`: the scalar form
    /// of the kernel's pull, with half-way bounce-back (and the wall's
    /// momentum) where the source node is solid.
    pub(super) fn pull(&self, y: usize, x: usize) -> [f32; 9] {
        let wp = self.lat.wp;
        let r = self.own_density(y, x);
        std::array::from_fn(|q| {
            let (cx, cy) = C[q];
            let (sy, sx) = ((y as i32 - cy) as usize, (x as i32 - cx) as usize);
            let s = sy * wp + sx;
            if self.solids.solid[s] != 0 {
                self.lat.f[at(wp, y, OPP[q], x)] + self.wall_term(q, s, r)
            } else {
                self.lat.f[at(wp, sy, q, sx)]
            }
        })
    }

    /// The rest equilibrium that the stored populations are shifted by.
    pub(super) fn rest(&self) -> [f32; 9] {
        let g_eq = self.collide_consts().g_eq;
        if self.is_swe() {
            equilibrium::<true>(self.params.initial_value, 0.0, 0.0, g_eq)
        } else {
            equilibrium::<false>(self.params.initial_value, 0.0, 0.0, g_eq)
        }
    }
}
