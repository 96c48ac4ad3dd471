//! Bit-for-bit agreement of the kernel levels and of batched steps; a
//! rejected step keeps a finite state.
use super::rows::*;
use super::*;
use crate::core::par::{SimdLevel, simd};

type Run = fn(&RowIn, &mut [f32], usize, &mut [f32], &mut [f32], &mut [f32], &Collide) -> NodeStats;

/// Every row of `s` through each SIMD level this CPU has.
fn levels_agree<const SWE: bool, const TRT: bool, const SMAG: bool>(s: &LbmSolver) {
    let k = s.collide_consts();
    let wp = s.lat.wp;
    let portable: Run =
        |i, o, wp, r, u, v, k| row_body::<SWE, TRT, SMAG, true, L>(i, o, wp, r, u, v, k);
    let mut runs: Vec<(&str, Run)> = vec![("portable", portable)];
    #[cfg(target_arch = "x86_64")]
    {
        if simd() != SimdLevel::None {
            // SAFETY: AVX2 is present (checked just above).
            runs.push(("avx2", |i, o, wp, r, u, v, k| unsafe {
                row_avx2::<SWE, TRT, SMAG, true>(i, o, wp, r, u, v, k)
            }));
        }
        if simd() == SimdLevel::Avx512 {
            // SAFETY: AVX-512F/VL are present (checked just above).
            runs.push(("avx512", |i, o, wp, r, u, v, k| unsafe {
                row_avx512::<SWE, TRT, SMAG, true>(i, o, wp, r, u, v, k)
            }));
        }
    }
    assert!(runs.len() > 1 || simd() == SimdLevel::None);
    // Without the fields (`advance`'s inner steps) the populations and
    // statistics stay the same bits.
    let (with, without) = (s.sources([false; 2], true), s.sources([false; 2], false));
    for y in 1..=s.params.height {
        let mut first: Option<(Vec<u32>, [u64; 3])> = None;
        for ((name, run), store) in runs.iter().flat_map(|r| [(r, true), (r, false)]) {
            let inp = if store { with.row(y) } else { without.row(y) };
            let (mut o, mut r, mut u, mut v) = (
                vec![0.0; 9 * wp],
                vec![0.0; wp],
                vec![0.0; wp],
                vec![0.0; wp],
            );
            let st = run(&inp, &mut o, wp, &mut r, &mut u, &mut v, &k);
            let bits: Vec<u32> = o
                .iter()
                .chain(&r)
                .chain(&u)
                .chain(&v)
                .map(|x| x.to_bits())
                .collect();
            let sums = [
                st.mass.to_bits(),
                st.max_num2.to_bits() as u64,
                st.fluid as u64,
            ];
            let n = if store { bits.len() } else { 9 * wp };
            match &first {
                None => first = Some((bits, sums)),
                Some((b0, s0)) => {
                    assert!(
                        b0[..n] == bits[..n],
                        "{name} (fields {store}) differs from portable in row {y}"
                    );
                    assert_eq!(s0, &sums, "{name} statistics differ in row {y}");
                }
            }
        }
    }
}

/// A batch of steps (fields stored by the last one only) ends in exactly
/// the state of as many single steps: populations, fields, statistics.
#[test]
fn advance_matches_single_steps_bit_for_bit() {
    let p = LbmParams {
        width: 70,
        height: 24,
        tau: 0.6,
        collision: Collision::TRT,
        smagorinsky: 0.1,
        initial_velocity: Vec2::new(0.1, 0.0),
        edges: [
            LbmEdge::Velocity {
                speed: 0.1,
                profile: Profile::Parabolic,
                value: None,
            },
            LbmEdge::ZeroGradient,
            LbmEdge::WALL,
            LbmEdge::Wall {
                velocity: Vec2::new(0.2, 0.0),
            },
        ],
        ..Default::default()
    };
    let mut a = LbmSolver::new(p, Vec2::ZERO).unwrap();
    a.paint(a.node_pos(30, 12), 0.1, true);
    let mut b = a.clone();
    for _ in 0..37 {
        a.step().unwrap();
    }
    b.advance(37).unwrap();
    let bits = |s: &LbmSolver| -> Vec<u32> {
        s.lat
            .f
            .iter()
            .chain(&s.lat.rho)
            .chain(&s.lat.ux)
            .chain(&s.lat.uy)
            .map(|v| v.to_bits())
            .collect()
    };
    assert!(bits(&a) == bits(&b), "advance(37) differs from 37 steps");
    assert_eq!(a.stats().mass.to_bits(), b.stats().mass.to_bits());
    assert_eq!(a.stats().steps, b.stats().steps);
    // An inner step really leaves (most) fields alone: same populations,
    // older fields.
    a.step().unwrap();
    b.step_inner(false).unwrap();
    assert!(a.lat.f == b.lat.f);
    assert!(a.lat.ux != b.lat.ux, "an inner step stored the fields");
}

/// The kernel at each SIMD level agrees bit for bit (a painted disc and
/// a moving lid put near-wall chunks beside clean ones; 45 nodes per row
/// leave a moved-back last chunk at every width).
#[test]
fn simd_levels_agree_bit_for_bit() {
    for (swe, trt, smag) in [
        (false, false, false),
        (false, true, true),
        (true, false, true),
    ] {
        let mut p = LbmParams {
            width: 45,
            height: 13,
            tau: 0.55,
            smagorinsky: if smag { 0.18 } else { 0.0 },
            initial_velocity: Vec2::new(0.2, 0.05),
            edges: [
                LbmEdge::Periodic,
                LbmEdge::Periodic,
                LbmEdge::WALL,
                LbmEdge::Wall {
                    velocity: Vec2::new(0.3, 0.0),
                },
            ],
            ..Default::default()
        };
        if trt {
            p.collision = Collision::TRT;
        }
        if swe {
            p.model = LbmModel::ShallowWater(Default::default());
            p.initial_value = 0.1;
        }
        let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
        s.paint(s.node_pos(20, 6), 0.12, true);
        for _ in 0..20 {
            s.step().unwrap();
        }
        s.sync_ghosts();
        match (swe, trt, smag) {
            (false, false, false) => levels_agree::<false, false, false>(&s),
            (false, true, true) => levels_agree::<false, true, true>(&s),
            _ => levels_agree::<true, false, true>(&s),
        }
    }
}

#[test]
fn a_step_left_non_finite_by_an_edge_is_rejected_and_the_state_kept_finite() {
    // Validation refuses such an outlet; set behind its back, the edge fix-up
    // writes non-finite populations that the row kernel never saw.
    let p = LbmParams {
        width: 40,
        height: 20,
        tau: 0.56,
        // The Zou–He pressure edge (not the held zero-gradient outlet).
        outlet_hold: 0.0,
        edges: [
            LbmEdge::Velocity {
                speed: 0.01,
                profile: Profile::Uniform,
                value: None,
            },
            LbmEdge::Pressure { value: 1.0 },
            LbmEdge::WALL,
            LbmEdge::WALL,
        ],
        ..Default::default()
    };
    let mut s = LbmSolver::new(p, Vec2::ZERO).unwrap();
    s.step().unwrap();
    s.params.edges[1] = LbmEdge::Pressure { value: 3.4e38 };
    let err = s.step().unwrap_err();
    assert!(err.nonfinite > 0, "{err}");
    // The edge fix-ups are part of the `collide_stream` row; the kernel rows were sound.
    assert_eq!(err.stage, "collide_stream", "{err}");
    assert_eq!(s.nonfinite(), 0, "the kept state holds non-finite values");
}
