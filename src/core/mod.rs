//! The engine-free solver core.
//!
//! Nothing in here imports Bevy: the solvers are plain structs of arrays over
//! [`glam`] vectors, [`parry2d`] shapes for walls and [`rayon`] for parallel
//! loops, so they can be unit-tested, benchmarked and embedded on their own.
//! The Bevy layer ([`crate::sph`], [`crate::colliders`], …) wraps them in
//! resources and systems.
//!
//! | module | what it holds |
//! |---|---|
//! | [`error`] | parameter validation errors naming the field and its valid range |
//! | [`par`] | deterministic parallel helpers (gather, fixed-chunk reductions) |
//! | [`crew`] | the pool's threads through a sequence of short passes, without a fork-join per pass |
//! | [`kernel`] | SPH smoothing kernels |
//! | [`krylov`] | restarted GMRES for matrix-free, non-symmetric systems (IISPH's accurate pressure solve) |
//! | [`grid`] | the uniform neighbour grid (counting sort, cells ≥ h) |
//! | [`lanes`] | neighbour candidates eight at a time (padded struct-of-arrays copies, masks) for vectorised pair loops |
//! | [`particles`] | particle state (positions, velocities, stable ids) |
//! | [`boundary`] | domain box, parry2d colliders with continuous collision, sinks |
//! | [`emitter`] | exact-rate particle emitters |
//! | [`substep`] | the CFL substep partition the particle solvers share |
//! | [`guard`] | the particle solvers' blow-up guard: per-substep check, replay naming the stage, recovery |
//! | [`timing`] | stage enums and per-stage timers that the Bevy layer turns into diagnostics |
//! | [`solver`] | [`solver::FluidSolver`], the interface the Bevy layer drives every solver through |
//! | [`sph`] | the SPH solver: Clavet double-density relaxation, IISPH, position-based and divergence-free |
//! | [`flip`] | the FLIP/PIC/APIC solver on a staggered grid with a free surface |
//! | [`lbm`] | the D2Q9 lattice Boltzmann solver: Navier–Stokes and shallow water |

pub mod boundary;
pub mod crew;
pub mod emitter;
pub mod error;
pub mod flip;
pub mod grid;
pub mod guard;
pub mod kernel;
pub mod krylov;
pub mod lanes;
pub mod lbm;
pub mod limits;
pub mod neighbour_list;
pub mod par;
pub mod particles;
pub mod solver;
pub mod sph;
pub mod substep;
pub mod timing;

pub use glam::Vec2;
