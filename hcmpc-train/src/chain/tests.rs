use super::limit::solve_lcp;
use super::linalg::{Cholesky, Matrix, Vector};
use super::*;
use crate::rng::{Xoshiro256PlusPlus, seeded, uniform};
use crate::sim::{Arm, ArmParams, ArmState, parity as sim_parity};
use crate::task::ArmGeometry;

fn random_arm(rng: &mut Xoshiro256PlusPlus, n: usize, limited: bool) -> ArmDescription {
    let links = (0..n)
        .map(|_| {
            let length = uniform(rng, 0.05, 0.3);
            Link {
                length,
                radius: 0.01,
                mass: uniform(rng, 0.05, 1.0),
                com: uniform(rng, -0.2, 1.2) * length,
                inertia: uniform(rng, 1e-5, 1e-2),
            }
        })
        .collect();
    let joints = (0..n)
        .map(|_| Joint {
            damping: uniform(rng, 0.0, 0.2),
            armature: uniform(rng, 0.0, 0.01),
            gear: uniform(rng, 0.1, 2.0),
            ctrl_range: [-1.0, 1.0],
            limit: if limited {
                Limit::Soft { range: [-1.0, 1.0], solref: DEFAULT_SOLREF, solimp: DEFAULT_SOLIMP }
            } else {
                Limit::Unlimited
            },
        })
        .collect();
    ArmDescription { name: "random".into(), links, joints, timestep: 0.005, frame_skip: 2 }
}

fn random_q(rng: &mut Xoshiro256PlusPlus, n: usize) -> Vec<f64> {
    (0..n).map(|_| uniform(rng, -3.0, 3.0)).collect()
}

#[test]
fn reacher_preset_has_the_closed_form_arms_numbers() {
    let p = ArmParams::reacher_v5();
    let d = ArmDescription::reacher();
    d.validate().unwrap();
    assert_eq!(
        (d.links[0].length, d.links[0].mass, d.links[0].com, d.links[0].inertia),
        (p.l1, p.m1, p.lc1, p.i1)
    );
    assert_eq!(
        (d.links[1].length, d.links[1].mass, d.links[1].com, d.links[1].inertia),
        (p.l2, p.m2, p.lc2, p.i2)
    );
    for j in 0..2 {
        assert_eq!(d.joints[j].damping, p.damping[j]);
        assert_eq!(d.joints[j].armature, p.armature[j]);
        assert_eq!(d.joints[j].gear, 200.0);
        assert_eq!(d.joints[j].ctrl_range, [-1.0, 1.0]);
    }
    assert_eq!(d.joints[0].limit, Limit::Unlimited);
    assert_eq!(d.joints[1].limit, Limit::Soft { range: [-3.0, 3.0], solref: p.solref, solimp: p.solimp });
    assert_eq!((d.timestep, d.frame_skip), (0.01, 2));
    // MuJoCo's dof_invweight0 of the elbow, as `sim` derives it in closed form.
    let chain = Chain::new(d).unwrap();
    let w0 = chain.limits[1].unwrap().invweight0_for_test();
    assert!((w0 - 0.9998211549602818).abs() < 1e-14, "{w0}");
}

#[test]
fn invweight0_is_mujocos() {
    // `model.dof_invweight0` of the committed MJCF models as MuJoCo 3.17.0 (and 4.0.1) compiles them.
    for (toml, want) in [
        (
            include_str!("../../../examples/arms/arm3.toml"),
            &[184.18767589104033, 493.0744690351695, 923.0416090282677][..],
        ),
        (
            include_str!("../../../examples/arms/arm4.toml"),
            &[68.04585201967691, 241.54693163254183, 821.0909972069217, 1213.8467773660543][..],
        ),
    ] {
        let chain = Chain::new(ArmDescription::from_toml_str(toml).unwrap()).unwrap();
        for (j, w) in want.iter().enumerate() {
            assert!((chain.invweight0[j] - w).abs() < 1e-12 * w, "joint {j}: {} vs {w}", chain.invweight0[j]);
        }
    }
}

#[test]
fn reacher_preset_runs_the_closed_form_trajectories() {
    // The 100 parity cases of the MuJoCo reference, 200 env steps each, every step compared.
    let chain = Chain::new(ArmDescription::reacher()).unwrap();
    let arm = Arm::default();
    let (mut max_dq, mut max_dqd, mut limited_steps) = (0.0f64, 0.0f64, 0);
    for run in 0..100 {
        let (mut s, actions) = sim_parity::case(run, 200);
        let (mut c, chain_actions) = parity::case(&chain, run, 200);
        assert_eq!((c.q.as_slice(), c.qd.as_slice()), (&s.q[..], &s.qd[..]), "the same draws");
        for (a, ca) in actions.iter().zip(&chain_actions) {
            assert_eq!(&a[..], &ca[..]);
            arm.step(&mut s, *a);
            chain.step(&mut c, ca).unwrap();
            limited_steps += (s.q[1].abs() > 3.0) as usize;
            for j in 0..2 {
                max_dq = max_dq.max((s.q[j] - c.q[j]).abs());
                max_dqd = max_dqd.max((s.qd[j] - c.qd[j]).abs());
            }
        }
    }
    println!(
        "chain vs closed form: max |dq| {max_dq:e} rad, max |dqd| {max_dqd:e} rad/s, {limited_steps} steps past the limit"
    );
    assert!(limited_steps > 100);
    assert!(max_dq < 1e-9 && max_dqd < 1e-9, "{max_dq:e} {max_dqd:e}");
}

#[test]
fn reacher_accelerations_equal_the_closed_forms() {
    let chain = Chain::new(ArmDescription::reacher()).unwrap();
    let arm = Arm::default();
    let mut rng = seeded(11);
    for _ in 0..2000 {
        // Past the limit in a third of the draws.
        let s = ArmState::new(
            uniform(&mut rng, -3.0, 3.0),
            uniform(&mut rng, -3.2, 3.2),
            uniform(&mut rng, -20.0, 20.0),
            uniform(&mut rng, -20.0, 20.0),
        );
        let tau = [uniform(&mut rng, -200.0, 200.0), uniform(&mut rng, -200.0, 200.0)];
        let want = arm.acceleration(s.q, s.qd, tau);
        let got = chain.acceleration(&ChainState::new(s.q.to_vec(), s.qd.to_vec()), &tau).unwrap();
        for j in 0..2 {
            assert!((want[j] - got[j]).abs() <= 1e-12 * (1.0 + want[j].abs()), "{want:?} {got:?}");
        }
    }
}

/// `M = sum_i m_i Jv_i^T Jv_i + I_i Jw_i^T Jw_i + diag(armature)`, from each link's
/// centre-of-mass Jacobian written out from the angles.
fn mass_matrix_from_jacobians(d: &ArmDescription, q: &[f64]) -> Vec<Vec<f64>> {
    let n = d.links.len();
    let theta: Vec<f64> = q
        .iter()
        .scan(0.0, |t, x| {
            *t += x;
            Some(*t)
        })
        .collect();
    let mut joint = vec![[0.0, 0.0]; n];
    for i in 1..n {
        joint[i] = [
            joint[i - 1][0] + d.links[i - 1].length * theta[i - 1].cos(),
            joint[i - 1][1] + d.links[i - 1].length * theta[i - 1].sin(),
        ];
    }
    let mut m = vec![vec![0.0; n]; n];
    for i in 0..n {
        let c =
            [joint[i][0] + d.links[i].com * theta[i].cos(), joint[i][1] + d.links[i].com * theta[i].sin()];
        // Column j (j <= i) of Jv_i: z x (c - p_j); of Jw_i: 1.
        let jv: Vec<[f64; 2]> = (0..n)
            .map(|j| if j <= i { [-(c[1] - joint[j][1]), c[0] - joint[j][0]] } else { [0.0, 0.0] })
            .collect();
        for a in 0..n {
            for b in 0..n {
                let jw = ((a <= i) && (b <= i)) as u8 as f64;
                m[a][b] +=
                    d.links[i].mass * (jv[a][0] * jv[b][0] + jv[a][1] * jv[b][1]) + d.links[i].inertia * jw;
            }
        }
    }
    for a in 0..n {
        m[a][a] += d.joints[a].armature;
    }
    m
}

#[test]
fn mass_matrix_is_spd_and_equals_the_jacobian_form() {
    let mut rng = seeded(3);
    for n in [1, 2, 3, 4, 8] {
        for _ in 0..50 {
            let d = random_arm(&mut rng, n, false);
            let chain = Chain::new(d.clone()).unwrap();
            let q = random_q(&mut rng, n);
            let m = chain.mass_matrix(&q).unwrap();
            let want = mass_matrix_from_jacobians(&d, &q);
            let scale = want.iter().flatten().fold(0.0f64, |s, x| s.max(x.abs()));
            let mut fixed: Matrix = [[0.0; MAX_LINKS]; MAX_LINKS];
            for a in 0..n {
                for b in 0..n {
                    assert_eq!(m[a][b], m[b][a], "symmetric");
                    assert!(
                        (m[a][b] - want[a][b]).abs() < 1e-13 * scale,
                        "n={n} M[{a}][{b}] {} vs {}",
                        m[a][b],
                        want[a][b]
                    );
                    fixed[a][b] = m[a][b];
                }
            }
            assert!(Cholesky::factor(&fixed, n).is_some(), "positive definite");
            // and x^T M x > 0 for random x, which the factorisation implies; spot-check it.
            let x: Vec<f64> = (0..n).map(|_| uniform(&mut rng, -1.0, 1.0)).collect();
            let xmx: f64 = (0..n).map(|a| (0..n).map(|b| x[a] * m[a][b] * x[b]).sum::<f64>()).sum();
            assert!(xmx > 0.0);
        }
    }
}

#[test]
fn bias_equals_the_christoffel_form_of_the_mass_matrix() {
    // c_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k, the derivatives by central differences.
    let mut rng = seeded(4);
    for n in [2, 3, 4] {
        for _ in 0..20 {
            let chain = Chain::new(random_arm(&mut rng, n, false)).unwrap();
            let q = random_q(&mut rng, n);
            let qd: Vec<f64> = (0..n).map(|_| uniform(&mut rng, -5.0, 5.0)).collect();
            let h = 1e-5;
            let dm: Vec<Vec<Vec<f64>>> = (0..n)
                .map(|k| {
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[k] += h;
                    qm[k] -= h;
                    let (mp, mm) = (chain.mass_matrix(&qp).unwrap(), chain.mass_matrix(&qm).unwrap());
                    (0..n).map(|a| (0..n).map(|b| (mp[a][b] - mm[a][b]) / (2.0 * h)).collect()).collect()
                })
                .collect();
            let got = chain.bias(&ChainState::new(q.clone(), qd.clone())).unwrap();
            let scale: f64 = got.iter().fold(1e-6f64, |s, x| s.max(x.abs()));
            for i in 0..n {
                let mut want = 0.0;
                for j in 0..n {
                    for k in 0..n {
                        want += (dm[k][i][j] - 0.5 * dm[i][j][k]) * qd[j] * qd[k];
                    }
                }
                assert!((got[i] - want).abs() < 1e-7 * scale, "n={n} c[{i}] {} vs {want}", got[i]);
            }
        }
    }
}

#[test]
fn kinetic_energy_is_conserved_to_rk4_accuracy_without_damping() {
    let mut rng = seeded(5);
    for n in [2, 3, 4] {
        for _ in 0..5 {
            let mut d = random_arm(&mut rng, n, false);
            d.joints.iter_mut().for_each(|j| j.damping = 0.0);
            let q = random_q(&mut rng, n);
            let qd: Vec<f64> = (0..n).map(|_| uniform(&mut rng, -3.0, 3.0)).collect();
            // One simulated second at h and h/2: the energy error is RK4's, shrinking ~2^4.
            let drift = |h: f64| {
                let mut d = d.clone();
                d.timestep = h;
                d.frame_skip = 1;
                let chain = Chain::new(d).unwrap();
                let mut s = ChainState::new(q.clone(), qd.clone());
                let e0 = chain.kinetic_energy(&s).unwrap();
                for _ in 0..(1.0 / h).round() as usize {
                    chain.step(&mut s, &vec![0.0; n]).unwrap();
                }
                (chain.kinetic_energy(&s).unwrap() - e0).abs() / e0
            };
            let (coarse, fine) = (drift(0.002), drift(0.001));
            assert!(coarse < 1e-6, "n={n}: relative drift {coarse:e}");
            assert!(fine < coarse / 8.0 || fine < 1e-12, "n={n}: {coarse:e} -> {fine:e} is not fourth order");
        }
    }
}

#[test]
fn damping_removes_energy_monotonically() {
    let mut rng = seeded(6);
    let mut d = random_arm(&mut rng, 3, false);
    d.joints.iter_mut().for_each(|j| j.damping = 0.1);
    let chain = Chain::new(d).unwrap();
    let mut s = ChainState::new(vec![0.3, -1.0, 2.0], vec![3.0, -2.0, 4.0]);
    let mut e = chain.kinetic_energy(&s).unwrap();
    for _ in 0..200 {
        chain.step(&mut s, &[0.0, 0.0, 0.0]).unwrap();
        let next = chain.kinetic_energy(&s).unwrap();
        assert!(next <= e, "{e} -> {next}");
        e = next;
    }
}

/// The LCP by trying every active set: the oracle for the pivoting.
fn lcp_by_enumeration(h: &Matrix, b: &Vector, k: usize) -> Vector {
    for mask in 0u32..(1 << k) {
        let mut sub = [[0.0; MAX_LINKS]; MAX_LINKS];
        let mut rhs = [0.0; MAX_LINKS];
        let idx: Vec<usize> = (0..k).filter(|i| mask & (1 << i) != 0).collect();
        for (a, &i) in idx.iter().enumerate() {
            for (c, &j) in idx.iter().enumerate() {
                sub[a][c] = h[i][j];
            }
            rhs[a] = b[i];
        }
        let x = Cholesky::factor(&sub, idx.len()).unwrap().solve(&rhs);
        let mut f = [0.0; MAX_LINKS];
        idx.iter().enumerate().for_each(|(a, &i)| f[i] = x[a]);
        let ok = (0..k).all(|i| {
            let w: f64 = (0..k).map(|j| h[i][j] * f[j]).sum::<f64>() - b[i];
            f[i] >= -1e-12 && w >= -1e-12
        });
        if ok {
            return f;
        }
    }
    panic!("no active set solves it");
}

#[test]
fn lcp_pivoting_equals_enumeration() {
    let mut rng = seeded(8);
    for k in 1..=6 {
        for _ in 0..200 {
            // H = G G^T + diag, positive definite and coupled.
            let mut g = [[0.0; MAX_LINKS]; MAX_LINKS];
            g.iter_mut()
                .take(k)
                .for_each(|r| r.iter_mut().take(k).for_each(|x| *x = uniform(&mut rng, -1.0, 1.0)));
            let mut h = [[0.0; MAX_LINKS]; MAX_LINKS];
            for i in 0..k {
                for j in 0..k {
                    h[i][j] = (0..k).map(|l| g[i][l] * g[j][l]).sum::<f64>();
                }
                h[i][i] += 0.05;
            }
            let mut b = [0.0; MAX_LINKS];
            b.iter_mut().take(k).for_each(|x| *x = uniform(&mut rng, -1.0, 1.0));
            let (got, want) = (solve_lcp(&h, &b, k), lcp_by_enumeration(&h, &b, k));
            for i in 0..k {
                assert!(
                    (got[i] - want[i]).abs() < 1e-9 * (1.0 + want[i].abs()),
                    "k={k}: {got:?} vs {want:?}"
                );
            }
        }
    }
}

#[test]
fn several_active_limits_minimise_mujocos_constraint_cost() {
    // MuJoCo's Newton solver minimises 1/2 (a - a0)^T M (a - a0) + sum 1/2 D_r min(0, J_r a -
    // aref_r)^2; at the optimum M (a - a0) = sum_r J_r^T f_r with f_r = max(0, -(J_r a -
    // aref_r) / R_r). Checked on a 4-link arm with all four joints past their limits.
    let mut rng = seeded(9);
    let mut d = random_arm(&mut rng, 4, true);
    d.timestep = 0.01;
    let chain = Chain::new(d).unwrap();
    let mut checked = 0;
    for _ in 0..500 {
        let q: Vec<f64> = (0..4)
            .map(|_| {
                uniform(&mut rng, 1.0, 1.01) * if uniform(&mut rng, 0.0, 1.0) < 0.5 { -1.0 } else { 1.0 }
            })
            .collect();
        let qd: Vec<f64> = (0..4).map(|_| uniform(&mut rng, -5.0, 5.0)).collect();
        let tau: Vec<f64> = (0..4).map(|_| uniform(&mut rng, -1.0, 1.0)).collect();
        let s = ChainState::new(q.clone(), qd.clone());
        let a = chain.acceleration(&s, &tau).unwrap();
        let m = chain.mass_matrix(&q).unwrap();
        let c = chain.bias(&s).unwrap();
        let free: Vec<f64> =
            (0..4).map(|i| tau[i] - chain.description().joints[i].damping * qd[i] - c[i]).collect();
        // M a - (tau - D qd - c) = J^T f: the generalized constraint force.
        let generalized: Vec<f64> =
            (0..4).map(|i| (0..4).map(|j| m[i][j] * a[j]).sum::<f64>() - free[i]).collect();
        let mut pushing = 0;
        for j in 0..4 {
            let lim = chain.limits[j].unwrap();
            let row = lim.row_for_test(j, q[j], qd[j]).unwrap();
            let jar = row.1 * a[j] - row.2;
            let f = (-jar / row.3).max(0.0);
            pushing += (f > 0.0) as usize;
            assert!(
                (generalized[j] - row.1 * f).abs() < 1e-9 * (1.0 + f.abs()),
                "joint {j}: {} vs {}",
                generalized[j],
                row.1 * f
            );
        }
        checked += (pushing >= 2) as usize;
    }
    assert!(checked > 100, "only {checked} draws with two or more rows pushing");
}

#[test]
fn kinematics_match_reacher_and_hand_values() {
    let chain = Chain::new(ArmDescription::reacher()).unwrap();
    let geo = ArmGeometry::default();
    let mut rng = seeded(10);
    for _ in 0..100 {
        let q = [uniform(&mut rng, -3.0, 3.0), uniform(&mut rng, -3.0, 3.0)];
        let (elbow, tip) = geo.forward_kinematics(q);
        let p = chain.joint_positions(&q).unwrap();
        assert_eq!(p[0], [0.0, 0.0]);
        for k in 0..2 {
            assert!((p[1][k] - elbow[k]).abs() < 1e-15 && (p[2][k] - tip[k]).abs() < 1e-15);
        }
        assert_eq!(chain.fingertip(&q).unwrap(), p[2]);
    }
    let arm3 = ArmDescription::from_toml_str(include_str!("../../../examples/arms/arm3.toml")).unwrap();
    let chain = Chain::new(arm3.clone()).unwrap();
    let total: f64 = arm3.links.iter().map(|l| l.length).sum();
    let tip = chain.fingertip(&[0.0, 0.0, 0.0]).unwrap();
    assert!((tip[0] - total).abs() < 1e-15 && tip[1] == 0.0);
    // Straight up, the second link folded back down, the third turned to point along -x.
    let (l0, l1, l2) = (arm3.links[0].length, arm3.links[1].length, arm3.links[2].length);
    let half_pi = std::f64::consts::FRAC_PI_2;
    let tip = chain.fingertip(&[half_pi, std::f64::consts::PI, -half_pi]).unwrap();
    let want = [-l2, l0 - l1];
    assert!((tip[0] - want[0]).abs() < 1e-15 && (tip[1] - want[1]).abs() < 1e-15, "{tip:?} vs {want:?}");
}

fn arm_with(edit: impl FnOnce(&mut ArmDescription)) -> Result<(), DescriptionError> {
    let mut d = ArmDescription::from_toml_str(include_str!("../../../examples/arms/arm4.toml")).unwrap();
    edit(&mut d);
    d.validate()
}

fn err_text(r: Result<(), DescriptionError>) -> String {
    r.expect_err("should be refused").to_string()
}

#[test]
fn validation_names_the_field() {
    assert_eq!(
        err_text(arm_with(|d| d.links[2].length = -0.1)),
        "arm.link[2].length: must be finite and > 0 (got -0.1)"
    );
    assert_eq!(
        err_text(arm_with(|d| d.links[0].mass = 0.0)),
        "arm.link[0].mass: must be finite and > 0 (got 0)"
    );
    assert_eq!(
        err_text(arm_with(|d| d.links[1].com = f64::NAN)),
        "arm.link[1].com: must be finite (got NaN)"
    );
    assert_eq!(
        err_text(arm_with(|d| d.links[3].inertia = f64::INFINITY)),
        "arm.link[3].inertia: must be finite and > 0 (got inf)"
    );
    assert_eq!(
        err_text(arm_with(|d| d.joints[1].damping = -1.0)),
        "arm.joint[1].damping: must be finite and >= 0 (got -1)"
    );
    assert_eq!(
        err_text(arm_with(|d| d.joints[0].gear = 0.0)),
        "arm.joint[0].gear: must be finite and > 0 (got 0)"
    );
    assert_eq!(
        err_text(arm_with(|d| d.joints[2].ctrl_range = [1.0, -1.0])),
        "arm.joint[2].ctrl_range: must be finite with lower < upper (got [1, -1])"
    );
    assert_eq!(
        err_text(arm_with(|d| d.joints[1].limit = Limit::Hard { range: [0.5, 0.5] })),
        "arm.joint[1].limit.range: must be finite with lower < upper (got [0.5, 0.5])"
    );
    assert_eq!(
        err_text(arm_with(|d| d.joints[3].limit =
            Limit::Soft { range: [-1.0, 1.0], solref: [0.0, 1.0], solimp: DEFAULT_SOLIMP })),
        "arm.joint[3].limit.solref[0]: must be finite and > 0 (got 0)"
    );
    assert_eq!(
        err_text(arm_with(|d| d.joints[3].limit =
            Limit::Soft { range: [-1.0, 1.0], solref: DEFAULT_SOLREF, solimp: [0.9, 1.0, 0.001, 0.5, 2.0] })),
        "arm.joint[3].limit.solimp[1]: must be within [0.0001, 0.9999] (got 1)"
    );
    assert_eq!(
        err_text(arm_with(|d| d.joints[3].limit = Limit::Soft {
            range: [-1.0, 1.0],
            solref: DEFAULT_SOLREF,
            solimp: [0.9, 0.95, 0.001, 0.5, 0.5]
        })),
        "arm.joint[3].limit.solimp[4]: must be finite and >= 1 (got 0.5)"
    );
    assert_eq!(err_text(arm_with(|d| d.timestep = 0.0)), "arm.timestep: must be finite and > 0 (got 0)");
    assert_eq!(err_text(arm_with(|d| d.frame_skip = 0)), "arm.frame_skip: must be >= 1 (got 0)");
    assert_eq!(
        err_text(arm_with(|d| {
            d.joints.pop();
        })),
        "arm.joint: must have one joint per link, 4 (got 3)"
    );
    assert_eq!(
        err_text(arm_with(|d| {
            let l = d.links[0].clone();
            let j = d.joints[0].clone();
            d.links.resize(9, l);
            d.joints.resize(9, j);
        })),
        "arm.link: must have 1 to 8 links (got 9)"
    );
    assert_eq!(
        err_text(arm_with(|d| {
            d.links.clear();
            d.joints.clear();
        })),
        "arm.link: must have 1 to 8 links (got 0)"
    );
    // A refused description is no chain.
    let mut d = ArmDescription::reacher();
    d.links[1].length = -0.1;
    assert!(matches!(Chain::new(d), Err(ChainError::Description(DescriptionError::Field { .. }))));
}

#[test]
fn parse_errors_name_the_key() {
    let unknown = "[arm]\n[[arm.link]]\nlength = 0.1\nmass = 1.0\ncom = 0.05\ninertia = 1e-3\nlenght = 2\n[[arm.joint]]\n";
    let e = ArmDescription::from_toml_str(unknown).unwrap_err().to_string();
    assert!(e.contains("lenght"), "{e}");
    let missing = "[arm]\n[[arm.link]]\nlength = 0.1\ncom = 0.05\ninertia = 1e-3\n[[arm.joint]]\n";
    let e = ArmDescription::from_toml_str(missing).unwrap_err().to_string();
    assert!(e.contains("mass"), "{e}");
    let kind = "[arm]\n[[arm.link]]\nlength = 0.1\nmass = 1.0\ncom = 0.05\ninertia = 1e-3\n[[arm.joint]]\nlimit = { kind = \"stiff\", range = [-1.0, 1.0] }\n";
    let e = ArmDescription::from_toml_str(kind).unwrap_err().to_string();
    assert!(e.contains("stiff"), "{e}");
    let e = ArmDescription::load("/nonexistent/arm.toml").unwrap_err();
    assert!(matches!(e, DescriptionError::Io { .. }) && e.to_string().starts_with("/nonexistent/arm.toml"));
    // Defaults: a joint with nothing stated is an unlimited, undamped unit motor.
    let d = ArmDescription::from_toml_str(
        "[arm]\n[[arm.link]]\nlength = 0.1\nmass = 1.0\ncom = 0.05\ninertia = 1e-3\n[[arm.joint]]\n",
    )
    .unwrap();
    assert_eq!(
        d.joints[0],
        Joint { damping: 0.0, armature: 0.0, gear: 1.0, ctrl_range: [-1.0, 1.0], limit: Limit::Unlimited }
    );
    assert_eq!((d.links[0].radius, d.timestep, d.frame_skip, d.name.as_str()), (0.01, 0.01, 2, "arm"));
}

#[test]
fn toml_round_trips() {
    for d in [
        ArmDescription::reacher(),
        ArmDescription::from_toml_str(include_str!("../../../examples/arms/arm3.toml")).unwrap(),
        ArmDescription::from_toml_str(include_str!("../../../examples/arms/arm4.toml")).unwrap(),
    ] {
        assert_eq!(ArmDescription::from_toml_str(&d.to_toml_string().unwrap()).unwrap(), d);
    }
}

#[test]
fn wrong_lengths_are_refused_and_leave_the_state() {
    let chain = Chain::new(ArmDescription::reacher()).unwrap();
    let mut s = ChainState::zero(2);
    assert_eq!(chain.step(&mut s, &[0.0]), Err(ChainError::Length { what: "action", expected: 2, got: 1 }));
    let mut bad = ChainState::zero(3);
    assert_eq!(chain.step(&mut bad, &[0.0, 0.0]), Err(ChainError::Length { what: "q", expected: 2, got: 3 }));
    assert_eq!(bad, ChainState::zero(3));
    assert!(chain.mass_matrix(&[0.0; 4]).is_err() && chain.fingertip(&[]).is_err());
}

const ARM3_URDF: &str = include_str!("../../tests/data/arm3.urdf");

#[test]
fn urdf_of_arm3_imports_as_arm3() {
    let got = urdf::from_urdf_str(ARM3_URDF).unwrap();
    let want = ArmDescription::from_toml_str(include_str!("../../../examples/arms/arm3.toml")).unwrap();
    assert_eq!(got.name, "arm3");
    assert_eq!((got.timestep, got.frame_skip), (0.01, 2));
    assert_eq!(got.len(), 3);
    for i in 0..3 {
        let (g, w) = (&got.links[i], &want.links[i]);
        assert_eq!((g.length, g.mass, g.com, g.inertia), (w.length, w.mass, w.com, w.inertia), "link {i}");
        let (g, w) = (&got.joints[i], &want.joints[i]);
        assert_eq!(g.armature, 0.0, "URDF has no armature");
        assert_eq!(
            (g.damping, g.gear, g.ctrl_range, &g.limit),
            (w.damping, w.gear, w.ctrl_range, &w.limit),
            "joint {i}"
        );
    }
}

#[test]
fn urdf_tip_mass_is_welded_and_inertial_frames_turned() {
    // 0.01 kg at the tip (0.08 m out) onto link2's 0.06 kg at 0.045 m: centre
    // (0.06 0.045 + 0.01 0.08) / 0.07 = 0.05 m, moment 3.5e-5 + 0.06 0.005^2 + 1e-7 + 0.01 0.03^2.
    let text = ARM3_URDF.replace(
        "<link name=\"tip\"/>",
        "<link name=\"tip\"><inertial><mass value=\"0.01\"/><inertia ixx=\"1e-7\" ixy=\"0\" ixz=\"0\" iyy=\"1e-7\" iyz=\"0\" izz=\"1e-7\"/></inertial></link>",
    );
    let d = urdf::from_urdf_str(&text).unwrap();
    let l = &d.links[2];
    assert!((l.mass - 0.07).abs() < 1e-15 && (l.com - 0.05).abs() < 1e-15, "{l:?}");
    assert!((l.inertia - (3.5e-5 + 1.5e-6 + 1e-7 + 9e-6)).abs() < 1e-18, "{l:?}");
    // Rolled by a quarter turn, the inertial frame's y axis is the link's z: the moment about
    // z is its iyy.
    let text = ARM3_URDF
        .replace(
            "<origin xyz=\"0.05 0 0\"/>\n      <mass value=\"0.12\"/>",
            "<origin xyz=\"0.05 0 0\" rpy=\"1.5707963267948966 0 0\"/>\n      <mass value=\"0.12\"/>",
        )
        .replace("iyy=\"1.1e-4\" iyz=\"0\" izz=\"1.1e-4\"", "iyy=\"1.1e-4\" iyz=\"0\" izz=\"2e-5\"");
    let d = urdf::from_urdf_str(&text).unwrap();
    assert!((d.links[0].inertia - 1.1e-4).abs() < 1e-18, "{}", d.links[0].inertia);
}

#[test]
fn urdf_that_is_no_planar_chain_is_refused_naming_the_culprit() {
    let cases: [(&str, &str, &str); 8] = [
        (
            "<joint name=\"elbow\" type=\"revolute\">",
            "<joint name=\"elbow\" type=\"prismatic\">",
            "URDF joint 'elbow': is Prismatic",
        ),
        (
            "<joint name=\"wrist\" type=\"revolute\">\n    <parent link=\"link1\"/>\n    <child link=\"link2\"/>\n    <origin xyz=\"0.1 0 0\"/>\n    <axis xyz=\"0 0 1\"/>",
            "<joint name=\"wrist\" type=\"revolute\">\n    <parent link=\"link1\"/>\n    <child link=\"link2\"/>\n    <origin xyz=\"0.1 0 0\"/>\n    <axis xyz=\"1 0 0\"/>",
            "URDF joint 'wrist': axis must be +z",
        ),
        (
            "<axis xyz=\"0 0 1\"/>\n    <limit effort=\"0.5\"",
            "<axis xyz=\"0 0 -1\"/>\n    <limit effort=\"0.5\"",
            "URDF joint 'shoulder': axis must be +z",
        ),
        (
            "<dynamics damping=\"0.04\"/>",
            "<dynamics damping=\"0.04\" friction=\"0.1\"/>",
            "URDF joint 'elbow': dynamics friction must be 0",
        ),
        (
            "<limit lower=\"-2.4\" upper=\"2.4\" effort=\"0.3\"",
            "<limit effort=\"0.3\"",
            "URDF joint 'elbow': a revolute joint needs finite limits",
        ),
        (
            "<origin xyz=\"0.08 0 0\"/>",
            "<origin xyz=\"0.08 0.02 0\"/>",
            "URDF joint 'tip_frame': origin must lie on the parent link's x axis",
        ),
        (
            "<link name=\"tip\"/>",
            "<link name=\"tip\"/><link name=\"side\"/><joint name=\"branch\" type=\"continuous\"><parent link=\"link1\"/><child link=\"side\"/><axis xyz=\"0 0 1\"/><limit effort=\"1\" velocity=\"1\"/></joint>",
            "URDF link 'link1': a serial chain has one joint out of each link",
        ),
        (
            "<origin xyz=\"0.05 0 0.01\" rpy=\"0 0 0.7\"/>",
            "<origin xyz=\"0.05 0.003 0.01\" rpy=\"0 0 0.7\"/>",
            "URDF link 'link1': centre of mass must lie on the link's x axis",
        ),
    ];
    for (from, to, want) in cases {
        assert!(ARM3_URDF.contains(from), "{from}");
        let e = urdf::from_urdf_str(&ARM3_URDF.replacen(from, to, 1)).unwrap_err().to_string();
        assert!(e.starts_with(want), "{e}\n  wanted: {want}");
    }
    let start = ARM3_URDF.find("  <joint name=\"tip_frame\"").unwrap();
    let end = start + ARM3_URDF[start..].find("</joint>").unwrap() + "</joint>".len();
    let no_tip = format!("{}{}", &ARM3_URDF[..start], &ARM3_URDF[end..]).replace("<link name=\"tip\"/>", "");
    let e = urdf::from_urdf_str(&no_tip).unwrap_err().to_string();
    assert!(e.starts_with("URDF link 'link2': the last link needs one fixed joint to a tip frame"), "{e}");
    let two_roots = ARM3_URDF.replace("<link name=\"tip\"/>", "<link name=\"tip\"/><link name=\"loose\"/>");
    assert!(matches!(urdf::from_urdf_str(&two_roots), Err(urdf::UrdfError::Structure(_))));
    assert!(matches!(urdf::from_urdf_str("<robot"), Err(urdf::UrdfError::Parse(_))));
    assert!(matches!(urdf::load_urdf("/nonexistent.urdf"), Err(urdf::UrdfError::Parse(_))));
}
