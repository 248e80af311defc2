//! Behavioural cloning recovers known functions: a linear-Gaussian controller's mean actions,
//! and a target that depends on the reference (u proportional to the direction to s_{t+1}),
//! which the attention network learns to generalize to unseen references and the plain MLP
//! cannot. Also: cancelling leaves the network unchanged; fine-tuning continues.

use std::sync::atomic::{AtomicUsize, Ordering};

use fitbench::control::{LinearGaussian, Policy};
use fitbench::nn::{
    BcConfig, BcData, BcLoss, BcRollout, Net, NetConfig, NetDType, NetKind, NnError, train_bc,
};
use fitbench::seed::{Purpose, SeedTree};
use fitbench::sim::StateLayout;
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

fn normal(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Plausible 7-DoF states: q ~ 1 rad, qd ~ 0.5 rad/s, points ~ 0.5 +- 0.1 m, 0.05 m/s.
fn random_state(layout: StateLayout, rng: &mut impl Rng) -> Vec<f64> {
    let mut x = vec![0.0; layout.dx()];
    for i in 0..layout.dof {
        x[i] = normal(rng);
        x[layout.qd() + i] = 0.5 * normal(rng);
    }
    for c in 0..9 {
        x[layout.points() + c] = 0.5 + 0.1 * normal(rng);
        x[layout.point_vels() + c] = 0.05 * normal(rng);
    }
    x
}

#[test]
fn cloning_recovers_a_linear_gaussian_controller_and_fine_tuning_continues() {
    let layout = StateLayout::new(7);
    let (dx, du, horizon) = (layout.dx(), layout.du(), 40);
    let tree = SeedTree::new(31);
    let mut rng = tree.rng(Purpose::Misc, &[1]);
    // u = K x + k with every state feature contributing ~1 N m per unit of its spread.
    let scale: Vec<f64> = (0..dx)
        .map(|i| match i {
            i if i < 7 => 1.0,
            i if i < 14 => 0.5,
            i if i < 23 => 0.1,
            _ => 0.05,
        })
        .collect();
    let k_mat = DMatrix::from_fn(du, dx, |_, j| 2.0 * normal(&mut rng) / scale[j] / 6.0);
    let k_vec = DVector::from_fn(du, |_, _| 5.0 * normal(&mut rng));
    let teacher = LinearGaussian::new(
        vec![k_mat.clone(); horizon],
        vec![k_vec.clone(); horizon],
        vec![DMatrix::identity(du, du); horizon],
    )
    .unwrap();
    let mut data = BcData::new(layout);
    let r = data.add_reference(vec![]);
    for _ in 0..80 {
        let states = (0..horizon)
            .map(|_| random_state(layout, &mut rng))
            .collect();
        data.rollouts
            .push(BcRollout::from_policy(r, states, &teacher, du));
    }
    let mut net = Net::new(
        &NetConfig::of_kind(NetKind::Mlp),
        layout,
        NetDType::F32,
        &tree,
    )
    .unwrap();
    let cfg = BcConfig {
        max_epochs: 40,
        patience: 10,
        ..BcConfig::default()
    };
    let mut epochs_seen = 0;
    let rep = train_bc(&mut net, &data, &cfg, &tree, &mut |e| {
        epochs_seen = e.epoch;
        true
    })
    .unwrap();
    eprintln!(
        "LG: {} epochs, loss {:.4} -> {:.5} (val), train {:.5}, {:.1} s",
        rep.epochs, rep.initial_val_loss, rep.best_val_loss, rep.final_train_loss, rep.wall_s
    );
    assert_eq!(epochs_seen, rep.epochs);
    assert_eq!((rep.train_rollouts, rep.val_rollouts), (64, 16));
    assert_eq!(rep.val_samples, 16 * horizon);
    assert!(rep.fitted_normalization);
    assert!(
        rep.initial_val_loss > 0.5,
        "an untrained net is no better than the mean"
    );
    assert!(
        rep.best_val_loss < 0.02 * rep.initial_val_loss && rep.best_val_loss < 0.02,
        "validation loss {} (initial {})",
        rep.best_val_loss,
        rep.initial_val_loss
    );
    // On fresh states, the policy's torques are the teacher's (residual < 15% of spread).
    let policy = net.policy(vec![]).unwrap();
    let (mut err2, mut spread2) = (0.0, 0.0);
    let mut urow = vec![0.0; du];
    for _ in 0..200 {
        let x = random_state(layout, &mut rng);
        let mut want = vec![0.0; du];
        teacher.act(0, &x, &vec![0.0; du], &mut want);
        policy.act(5, &x, &vec![0.0; du], &mut urow);
        for j in 0..du {
            err2 += (urow[j] - want[j]).powi(2);
            spread2 += (want[j] - k_vec[j]).powi(2);
        }
    }
    let rel = (err2 / spread2).sqrt();
    assert!(rel < 0.15, "relative RMS error on fresh states {rel}");

    // Learning-rate decay on a plateau: a factor of 1e-9 after the first epoch without a new
    // best all but stops the weights, so the validation loss stays put from then on.
    let mut decayed = net.deep_clone().unwrap();
    let cfg_decay = BcConfig {
        max_epochs: 12,
        patience: 100,
        lr_plateau: 1,
        lr_factor: 1e-9,
        ..cfg.clone()
    };
    let rd = train_bc(&mut decayed, &data, &cfg_decay, &tree.child(7), &mut |_| {
        true
    })
    .unwrap();
    let v = &rd.val_loss;
    let mut best = rd.initial_val_loss;
    let first_flat = (0..v.len()).find(|&e| {
        let stalled = v[e] >= best;
        best = best.min(v[e]);
        stalled
    });
    if let Some(e0) = first_flat.filter(|&e| e + 2 < v.len()) {
        for e in e0 + 2..v.len() {
            assert!(
                (v[e] - v[e0 + 1]).abs() <= 1e-4 * v[e0 + 1],
                "epoch {e} moved after the decay at {e0}: {v:?}"
            );
        }
    } else {
        panic!("no plateau to decay on in {v:?}");
    }
    let e = BcConfig {
        lr_factor: 1.0,
        ..cfg.clone()
    }
    .validate()
    .unwrap_err();
    assert!(e.to_string().contains("bc.lr_factor"), "{e}");

    // Fine-tuning continues from the kept weights with the same scaling: on the same split
    // its initial validation loss is the first run's best, to the bit.
    let norm = net.normalization().clone();
    let cfg2 = BcConfig {
        max_epochs: 3,
        ..cfg.clone()
    };
    let rep2 = train_bc(&mut net, &data, &cfg2, &tree, &mut |_| true).unwrap();
    assert!(!rep2.fitted_normalization);
    assert_eq!(net.normalization(), &norm);
    assert_eq!(rep2.initial_val_loss.to_bits(), rep.best_val_loss.to_bits());
    assert!(rep2.best_val_loss <= rep2.initial_val_loss);

    // Cancelling leaves the network exactly as it was.
    let before = net.to_safetensors().unwrap();
    let calls = AtomicUsize::new(0);
    let e = train_bc(&mut net, &data, &cfg, &tree.child(1), &mut |_| {
        calls.fetch_add(1, Ordering::Relaxed) < 1
    })
    .unwrap_err();
    assert!(matches!(e, NnError::Cancelled { epoch: 2 }), "{e}");
    assert_eq!(net.to_safetensors().unwrap(), before);

    // Bad inputs are errors naming what is wrong.
    let mut bad = data.clone();
    bad.rollouts[3].x[7].pop();
    let e = train_bc(&mut net, &bad, &cfg, &tree, &mut |_| true).unwrap_err();
    assert!(e.to_string().contains("rollout 3 step 7"), "{e}");
    let mut bad = data.clone();
    bad.rollouts[2].reference = 9;
    let e = train_bc(&mut net, &bad, &cfg, &tree, &mut |_| true).unwrap_err();
    assert!(e.to_string().contains("reference 9"), "{e}");
    let e = train_bc(
        &mut net,
        &data,
        &BcConfig {
            batch_size: 0,
            ..cfg.clone()
        },
        &tree,
        &mut |_| true,
    )
    .unwrap_err();
    assert!(e.to_string().contains("bc.batch_size"), "{e}");
}

/// A reference whose next step is unpredictable: a random walk of 1 cm steps (per axis) of a
/// rigid triangle of points, started anywhere in a 0.6 m box.
fn random_walk(rng: &mut impl Rng, horizon: usize) -> Vec<[f64; 9]> {
    let offsets = [[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0]];
    let mut c = [0.0; 3];
    for v in c.iter_mut() {
        *v = 0.6 * (rng.random::<f64>() - 0.5);
    }
    (0..horizon)
        .map(|_| {
            let mut p = [0.0; 9];
            for pt in 0..3 {
                for a in 0..3 {
                    p[3 * pt + a] = c[a] + offsets[pt][a];
                }
            }
            for v in c.iter_mut() {
                *v += 0.01 * normal(rng);
            }
            p
        })
        .collect()
}

struct Task {
    gain: DMatrix<f64>,
}

impl Task {
    /// u = G (s_{clip(t+1)} - p): torques proportional to the direction to the next
    /// reference point (G: 7 x 9, ~300 N m per m).
    fn target(&self, reference: &[[f64; 9]], t: usize, x: &[f64], layout: StateLayout) -> Vec<f64> {
        let next = &reference[(t + 1).min(reference.len() - 1)];
        let d = DVector::from_fn(9, |c, _| next[c] - x[layout.points() + c]);
        (&self.gain * d).iter().copied().collect()
    }

    /// A rollout near `reference`: points 3 mm off it, velocities their finite differences,
    /// joints unrelated noise.
    fn rollout(&self, data: &mut BcData, reference: usize, rng: &mut impl Rng) -> BcRollout {
        let l = data.layout;
        let s = &data.references[reference];
        let mut xs: Vec<Vec<f64>> = Vec::new();
        for st in s {
            let mut x = random_state(l, rng);
            for c in 0..9 {
                x[l.points() + c] = st[c] + 0.003 * normal(rng);
                x[l.point_vels() + c] = match xs.last() {
                    Some(prev) => (x[l.points() + c] - prev[l.points() + c]) / 0.05,
                    None => 0.0,
                };
            }
            xs.push(x);
        }
        let u = xs
            .iter()
            .enumerate()
            .map(|(t, x)| self.target(s, t, x, l))
            .collect();
        BcRollout {
            reference,
            x: xs,
            u,
            prc: Vec::new(),
        }
    }
}

/// The paper's point, small: train on 40 references, test on 20 others.
#[test]
fn attention_generalizes_to_unseen_references_where_the_mlp_cannot() {
    let layout = StateLayout::new(7);
    let horizon = 30;
    let tree = SeedTree::new(41);
    let mut rng = tree.rng(Purpose::Misc, &[2]);
    let task = Task {
        gain: DMatrix::from_fn(7, 9, |_, _| 300.0 * normal(&mut rng) / 3.0),
    };
    let mut train = BcData::new(layout);
    for _ in 0..40 {
        let r = train.add_reference(random_walk(&mut rng, horizon));
        for _ in 0..2 {
            let ro = task.rollout(&mut train, r, &mut rng);
            train.rollouts.push(ro);
        }
    }
    let mut test = BcData::new(layout);
    for _ in 0..20 {
        let r = test.add_reference(random_walk(&mut rng, horizon));
        let ro = task.rollout(&mut test, r, &mut rng);
        test.rollouts.push(ro);
    }
    let cfg = BcConfig {
        max_epochs: 50,
        patience: 10,
        ..BcConfig::default()
    };
    let mut results = Vec::new();
    for kind in [NetKind::Attention, NetKind::Mlp] {
        let mut net = Net::new(&NetConfig::of_kind(kind), layout, NetDType::F32, &tree).unwrap();
        let rep = train_bc(&mut net, &train, &cfg, &tree, &mut |_| true).unwrap();
        // Test loss in the network's normalised units, on the unseen references.
        let plain = net.plain().unwrap();
        let norm = net.normalization().clone();
        let (mut loss, mut n, mut w_next) = (0.0, 0, 0.0);
        let mut u = [0.0; 7];
        let mut w = [0.0; 11];
        for ro in &test.rollouts {
            let s = &test.references[ro.reference];
            for (t, (x, want)) in ro.x.iter().zip(&ro.u).enumerate() {
                plain.forward_one(t, x, s, &mut u, Some(&mut w));
                for j in 0..7 {
                    loss += ((u[j] - want[j]) / norm.u_std[j]).powi(2);
                }
                n += 7;
                if t + 1 < s.len() {
                    w_next += w[5 + 1];
                }
            }
        }
        let test_loss = loss / n as f64;
        let w_next = w_next / (test.rollouts.len() * (horizon - 1)) as f64;
        eprintln!(
            "{kind:?}: {} epochs, val {:.4} (initial {:.3}), test on unseen references {:.4}, mean weight on s(t+1) {:.3}, {:.1} s",
            rep.epochs, rep.best_val_loss, rep.initial_val_loss, test_loss, w_next, rep.wall_s
        );
        results.push((rep, test_loss, w_next));
    }
    let (att, mlp) = (&results[0], &results[1]);
    assert!(att.1 < 0.1, "attention test loss {}", att.1);
    assert!(att.2 > 0.8, "attention picks s(t+1): mean weight {}", att.2);
    assert!(
        mlp.1 > 0.5,
        "the MLP cannot know the next reference point: {}",
        mlp.1
    );
    assert!(mlp.1 > 5.0 * att.1);
}

/// The reference's loss weights each error by its teacher's precision: where two teachers
/// disagree at the same state, the network settles on their precision-weighted mean
/// (here (3 (+1) + 1 (-1)) / 4 = 0.5 N m on joint 0), where the mean squared error settles on
/// their plain mean (0). Without precisions in the data the precision loss is refused.
#[test]
fn precision_loss_fits_the_precision_weighted_mean_of_disagreeing_teachers() {
    let layout = StateLayout::new(7);
    let (dx, du, horizon) = (layout.dx(), layout.du(), 50);
    let tree = SeedTree::new(5);
    let x = random_state(layout, &mut tree.rng(Purpose::Misc, &[7]));
    let teacher = |sign: f64, prc0: f64| {
        let mut cov = DMatrix::identity(du, du);
        cov[(0, 0)] = 1.0 / prc0;
        let mut k = DVector::zeros(du);
        k[0] = sign;
        LinearGaussian::new(
            vec![DMatrix::zeros(du, dx); horizon],
            vec![k; horizon],
            vec![cov; horizon],
        )
        .unwrap()
    };
    let (a, b) = (teacher(1.0, 3.0), teacher(-1.0, 1.0));
    let mut data = BcData::new(layout);
    let r = data.add_reference(vec![]);
    for _ in 0..3 {
        for t in [&a, &b] {
            data.rollouts
                .push(BcRollout::from_teacher(r, vec![x.clone(); horizon], t));
        }
    }
    let fit = |loss: BcLoss, data: &BcData| {
        let mut net = Net::new(
            &NetConfig {
                action_hidden: vec![16],
                ..NetConfig::of_kind(NetKind::Mlp)
            },
            layout,
            NetDType::F64,
            &tree.child(1),
        )
        .unwrap();
        let cfg = BcConfig {
            max_epochs: 300,
            patience: 300,
            val_fraction: 0.0,
            loss,
            ..BcConfig::default()
        };
        train_bc(&mut net, data, &cfg, &tree.child(2), &mut |_| true)?;
        Ok::<f64, NnError>(net.predict(&[&x], &[0], &[&[]]).unwrap()[0][0])
    };
    let weighted = fit(BcLoss::Precision, &data).unwrap();
    let plain = fit(BcLoss::Mse, &data).unwrap();
    assert!(
        (weighted - 0.5).abs() < 0.05,
        "precision loss gave {weighted}, expected 0.5"
    );
    assert!(plain.abs() < 0.05, "mse gave {plain}, expected 0");

    for r in &mut data.rollouts[1..2] {
        r.prc.clear();
    }
    match fit(BcLoss::Precision, &data) {
        Err(NnError::Data { what, .. }) => assert!(what.contains("rollout 1"), "{what}"),
        other => panic!("expected a data error naming rollout 1, got {other:?}"),
    }
}
