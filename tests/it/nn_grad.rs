//! The network as a function: autograd against central finite differences (weights and input
//! directions, f64), the training's own backward pass against autograd and finite differences
//! (both losses), attention weights on the simplex, a hand-set attention that looks ahead
//! along the velocity, the plain-Rust policy path equal to the candle forward, seeded init.

use candle_core::{DType, Device, Tensor, Var};
use fitbench::control::Policy;
use fitbench::nn::{
    Activation, BcData, BcLoss, BcRollout, Net, NetConfig, NetDType, NetInputs, NetKind,
    Normalization, PlainNet, cloning_gradient,
};
use fitbench::seed::{Purpose, SeedTree};
use fitbench::sim::StateLayout;
use rand::Rng;

fn uniform(rng: &mut impl Rng, s: f64) -> f64 {
    (2.0 * rng.random::<f64>() - 1.0) * s
}

/// A non-trivial normalisation (so the scaling is inside every checked path).
fn random_norm(layout: StateLayout, seed: u64) -> Normalization {
    let mut rng = SeedTree::new(seed).rng(Purpose::Misc, &[1]);
    let mut n = Normalization::identity(layout);
    n.fitted = true;
    n.x_mean = (0..layout.dx()).map(|_| uniform(&mut rng, 0.3)).collect();
    n.x_std = (0..layout.dx())
        .map(|_| 0.05 + rng.random::<f64>())
        .collect();
    n.d_rms = (0..9).map(|_| 0.01 + 0.05 * rng.random::<f64>()).collect();
    n.u_mean = (0..layout.du()).map(|_| uniform(&mut rng, 5.0)).collect();
    n.u_std = (0..layout.du())
        .map(|_| 1.0 + 10.0 * rng.random::<f64>())
        .collect();
    n
}

/// States, steps and a reference for a batch of `b` rows.
#[allow(clippy::type_complexity)]
fn batch(layout: StateLayout, b: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<usize>, Vec<[f64; 9]>) {
    let mut rng = SeedTree::new(seed).rng(Purpose::Misc, &[2]);
    let reference: Vec<[f64; 9]> = (0..20)
        .map(|t| {
            std::array::from_fn(|c| 0.3 + 0.01 * t as f64 * (1 + c % 3) as f64 + 0.02 * c as f64)
        })
        .collect();
    let steps: Vec<usize> = (0..b).map(|j| (j * 7) % 24).collect();
    let xs = (0..b)
        .map(|j| {
            let mut x: Vec<f64> = (0..layout.dx()).map(|_| uniform(&mut rng, 1.0)).collect();
            let t = steps[j].min(19);
            for c in 0..9 {
                x[layout.points() + c] = reference[t][c] + uniform(&mut rng, 0.02);
                x[layout.point_vels() + c] = uniform(&mut rng, 0.1);
            }
            x
        })
        .collect();
    (xs, steps, reference)
}

fn small_config(kind: NetKind, activation: Activation) -> NetConfig {
    NetConfig {
        kind,
        k: 2,
        attention_hidden: vec![6],
        action_hidden: vec![8, 5],
        activation,
    }
}

/// A tensor's values, flattened, as f64.
fn flat(t: &Tensor) -> Vec<f64> {
    t.flatten_all()
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

fn scalar(t: &Tensor) -> f64 {
    t.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap()
}

/// L = sum(u * c) for fixed random c.
fn objective(net: &Net, inp: &NetInputs, c: &Tensor) -> Tensor {
    let f = net.forward(inp).unwrap();
    (f.u * c).unwrap().sum_all().unwrap()
}

fn set_entry(v: &Var, base: &[f64], shape: &[usize], i: usize, value: f64) {
    let mut vals = base.to_vec();
    vals[i] = value;
    v.set(&Tensor::from_vec(vals, shape, &Device::Cpu).unwrap())
        .unwrap();
}

fn check_gradients(kind: NetKind, activation: Activation) {
    let layout = StateLayout::new(2);
    let cfg = small_config(kind, activation);
    let mut net = Net::new(&cfg, layout, NetDType::F64, &SeedTree::new(11)).unwrap();
    net.set_normalization(random_norm(layout, 3)).unwrap();
    let (xs, ts, reference) = batch(layout, 5, 4);
    let xr: Vec<&[f64]> = xs.iter().map(Vec::as_slice).collect();
    let refs = vec![reference.as_slice(); xs.len()];
    let inp = net.inputs(&xr, &ts, &refs).unwrap();
    let mut rng = SeedTree::new(5).rng(Purpose::Misc, &[3]);
    let c_vals: Vec<f64> = (0..xs.len() * layout.du())
        .map(|_| uniform(&mut rng, 1.0))
        .collect();
    let c = Tensor::from_vec(c_vals, (xs.len(), layout.du()), &Device::Cpu).unwrap();

    // Input directions as a variable too (attention only).
    let d_var = inp.d.as_ref().map(|d| Var::from_tensor(d).unwrap());
    let inp_v = NetInputs {
        x: inp.x.clone(),
        d: d_var.as_ref().map(|v| v.as_tensor().clone()),
    };
    let l = objective(&net, &inp_v, &c);
    let grads = l.backward().unwrap();
    let h = 1e-6;
    let mut checked = 0;
    let mut worst: f64 = 0.0;
    let mut compare = |name: &str, i: usize, ad: f64, fd: f64| {
        let err = (ad - fd).abs() / (ad.abs().max(fd.abs()).max(1e-2));
        worst = worst.max(err);
        assert!(
            err < 1e-6,
            "{kind:?}/{activation:?} {name}[{i}]: autograd {ad:.10e} vs finite differences {fd:.10e}"
        );
        checked += 1;
    };
    for (name, var) in net.vars() {
        let g = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("no gradient for {name}"))
            .flatten_all()
            .unwrap()
            .to_vec1::<f64>()
            .unwrap();
        let shape = var.as_tensor().dims().to_vec();
        let base = var
            .as_tensor()
            .flatten_all()
            .unwrap()
            .to_vec1::<f64>()
            .unwrap();
        // Every entry of small tensors, a spread of entries of large ones.
        let stride = (base.len() / 12).max(1);
        for i in (0..base.len()).step_by(stride) {
            set_entry(&var, &base, &shape, i, base[i] + h);
            let lp = scalar(&objective(&net, &inp, &c));
            set_entry(&var, &base, &shape, i, base[i] - h);
            let lm = scalar(&objective(&net, &inp, &c));
            set_entry(&var, &base, &shape, i, base[i]);
            compare(&name, i, g[i], (lp - lm) / (2.0 * h));
        }
    }
    if let Some(dv) = &d_var {
        let g = grads
            .get(dv.as_tensor())
            .expect("gradient of the input directions")
            .flatten_all()
            .unwrap()
            .to_vec1::<f64>()
            .unwrap();
        let shape = dv.as_tensor().dims().to_vec();
        let base = flat(dv.as_tensor());
        // Directions are in metres: a smaller step.
        let h = 1e-7;
        for i in (0..base.len()).step_by(3) {
            let eval = |v: f64| {
                let mut vals = base.clone();
                vals[i] = v;
                let d = Tensor::from_vec(vals, shape.as_slice(), &Device::Cpu).unwrap();
                let inp2 = NetInputs {
                    x: inp.x.clone(),
                    d: Some(d),
                };
                scalar(&objective(&net, &inp2, &c))
            };
            let fd = (eval(base[i] + h) - eval(base[i] - h)) / (2.0 * h);
            compare("directions", i, g[i], fd);
        }
    }
    assert!(checked > 40, "checked {checked} partial derivatives");
    eprintln!("{kind:?}/{activation:?}: {checked} partials, worst relative error {worst:.2e}");
}

#[test]
fn attention_gradients_match_finite_differences() {
    check_gradients(NetKind::Attention, Activation::Tanh);
    // ReLU is piecewise linear: finite differences agree away from the kinks, which a random
    // point of a small net avoids with probability ~1 at h = 1e-6.
    check_gradients(NetKind::Attention, Activation::Relu);
}

#[test]
fn mlp_gradients_match_finite_differences() {
    check_gradients(NetKind::Mlp, Activation::Tanh);
}

/// One rollout of `b` random states along a reference with random target torques and, for the
/// precision loss, random symmetric positive-definite precisions.
fn cloning_data(layout: StateLayout, b: usize, seed: u64) -> BcData {
    let (mut xs, _, reference) = batch(layout, b, seed);
    let mut rng = SeedTree::new(seed).rng(Purpose::Misc, &[4]);
    for (t, x) in xs.iter_mut().enumerate() {
        for c in 0..9 {
            x[layout.points() + c] = reference[t.min(19)][c] + uniform(&mut rng, 0.02);
        }
    }
    let du = layout.du();
    let u = (0..b)
        .map(|_| (0..du).map(|_| uniform(&mut rng, 20.0)).collect())
        .collect();
    let prc = (0..b)
        .map(|_| {
            let a: Vec<f64> = (0..du * du).map(|_| uniform(&mut rng, 1.0)).collect();
            // A A^T + I.
            (0..du * du)
                .map(|ij| {
                    let (i, j) = (ij / du, ij % du);
                    (0..du).map(|k| a[i * du + k] * a[j * du + k]).sum::<f64>()
                        + if i == j { 1.0 } else { 0.0 }
                })
                .collect()
        })
        .collect();
    let mut data = BcData::new(layout);
    let r = data.add_reference(reference);
    data.rollouts.push(BcRollout {
        reference: r,
        x: xs,
        u,
        prc,
    });
    data
}

/// The gradient `cloning_gradient` computes equals candle's autograd of the same mean squared
/// normalised error (to rounding), and central finite differences of its own loss under both
/// metrics (so the precision loss's gradient, which autograd does not check, is right too).
fn check_cloning_gradient(kind: NetKind, activation: Activation) {
    let layout = StateLayout::new(2);
    let cfg = small_config(kind, activation);
    let net = Net::new(&cfg, layout, NetDType::F64, &SeedTree::new(21)).unwrap();
    let mut net = net;
    let norm = random_norm(layout, 6);
    net.set_normalization(norm.clone()).unwrap();
    let data = cloning_data(layout, 9, 7);
    let r = &data.rollouts[0];
    let xr: Vec<&[f64]> = r.x.iter().map(Vec::as_slice).collect();
    let ts: Vec<usize> = (0..r.x.len()).collect();
    let refs = vec![data.references[0].as_slice(); r.x.len()];
    let inp = net.inputs(&xr, &ts, &refs).unwrap();
    let un: Vec<f64> =
        r.u.iter()
            .flat_map(|u| {
                u.iter()
                    .enumerate()
                    .map(|(j, v)| (v - norm.u_mean[j]) / norm.u_std[j])
            })
            .collect();
    let target = Tensor::from_vec(un, (r.x.len(), layout.du()), &Device::Cpu).unwrap();
    let f = net.forward(&inp).unwrap();
    let l = (f.u_norm - &target)
        .unwrap()
        .sqr()
        .unwrap()
        .mean_all()
        .unwrap();
    let grads = l.backward().unwrap();
    let (loss, ours) = cloning_gradient(&net, &data, BcLoss::Mse).unwrap();
    assert!((loss - scalar(&l)).abs() < 1e-12 * scalar(&l).max(1.0));
    let mut checked = 0;
    for ((name, var), (oname, g)) in net.vars().iter().zip(&ours) {
        assert_eq!(name, oname);
        let ad = flat(grads.get(var.as_tensor()).unwrap());
        for (i, (a, b)) in ad.iter().zip(g).enumerate() {
            let err = (a - b).abs() / a.abs().max(b.abs()).max(1e-3);
            assert!(
                err < 1e-10,
                "{kind:?} {name}[{i}]: autograd {a:e}, ours {b:e}"
            );
            checked += 1;
        }
    }
    for metric in [BcLoss::Mse, BcLoss::Precision] {
        let (_, g) = cloning_gradient(&net, &data, metric).unwrap();
        for ((name, var), (_, g)) in net.vars().iter().zip(&g) {
            let shape = var.as_tensor().dims().to_vec();
            let base = flat(var.as_tensor());
            let h = 1e-6;
            for i in (0..base.len()).step_by((base.len() / 6).max(1)) {
                let eval = |v: f64| {
                    set_entry(var, &base, &shape, i, v);
                    cloning_gradient(&net, &data, metric).unwrap().0
                };
                let fd = (eval(base[i] + h) - eval(base[i] - h)) / (2.0 * h);
                set_entry(var, &base, &shape, i, base[i]);
                let err = (g[i] - fd).abs() / g[i].abs().max(fd.abs()).max(1e-2);
                assert!(
                    err < 1e-6,
                    "{metric:?} {name}[{i}]: ours {:e}, differences {fd:e}",
                    g[i]
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 100, "checked {checked} partial derivatives");
    // Without precisions the precision loss is an error naming them, not a panic.
    let mut bare = data.clone();
    bare.rollouts[0].prc.clear();
    let e = cloning_gradient(&net, &bare, BcLoss::Precision).unwrap_err();
    assert!(e.to_string().contains("precisions"), "{e}");
}

#[test]
fn the_trainings_gradient_matches_autograd_and_finite_differences() {
    check_cloning_gradient(NetKind::Attention, Activation::Tanh);
    check_cloning_gradient(NetKind::Attention, Activation::Relu);
    check_cloning_gradient(NetKind::Mlp, Activation::Relu);
}

#[test]
fn attention_weights_lie_on_the_simplex() {
    let layout = StateLayout::new(7);
    for dtype in [NetDType::F64, NetDType::F32] {
        let mut net = Net::new(&NetConfig::default(), layout, dtype, &SeedTree::new(1)).unwrap();
        net.set_normalization(random_norm(layout, 8)).unwrap();
        let (xs, ts, reference) = batch(layout, 64, 9);
        let xr: Vec<&[f64]> = xs.iter().map(Vec::as_slice).collect();
        let refs = vec![reference.as_slice(); xs.len()];
        let f = net.forward(&net.inputs(&xr, &ts, &refs).unwrap()).unwrap();
        let w =
            f.w.unwrap()
                .to_dtype(DType::F64)
                .unwrap()
                .to_vec2::<f64>()
                .unwrap();
        let tol = if dtype == NetDType::F64 { 1e-12 } else { 1e-6 };
        for row in &w {
            assert_eq!(row.len(), 11);
            assert!(row.iter().all(|v| *v > 0.0 && *v < 1.0));
            let s: f64 = row.iter().sum();
            assert!((s - 1.0).abs() < tol, "{dtype:?}: weights sum to {s}");
        }
        // The plain path's weights are the same distribution.
        let plain = net.plain().unwrap();
        let mut u = [0.0; 7];
        let mut wp = [0.0; 11];
        plain.forward_one(ts[3], &xs[3], &reference, &mut u, Some(&mut wp));
        assert!((wp.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        for (a, b) in wp.iter().zip(&w[3]) {
            assert!((a - b).abs() < 1e-6, "plain {a} vs candle {b}");
        }
    }
}

/// Hand-set weights: logits_i = 8 (i) v_x with v_x the first point's x velocity (m/s), so a
/// point moving along +x attends the window point k steps ahead and one moving along -x the
/// one k steps behind; the action MLP is linear, u_j = d_a[j]. On a straight reference along
/// x with 1 cm per step the attended direction is then +-3 cm along x.
#[test]
fn hand_set_attention_looks_ahead_along_the_velocity() {
    let layout = StateLayout::new(7);
    let k = 3;
    let cfg = NetConfig {
        kind: NetKind::Attention,
        k,
        attention_hidden: vec![],
        action_hidden: vec![],
        activation: Activation::Relu,
    };
    let net = Net::new(&cfg, layout, NetDType::F64, &SeedTree::new(2)).unwrap();
    let win = 2 * k + 1;
    for (name, var) in net.vars() {
        let dims = var.as_tensor().dims().to_vec();
        let mut vals = vec![0.0; var.as_tensor().elem_count()];
        match name.as_str() {
            "attention.0.weight" => {
                // (win, 9 win + 9): input 9 win is the first point's x velocity.
                for s in 0..win {
                    vals[s * (9 * win + 9) + 9 * win] = 8.0 * (s as f64 - k as f64);
                }
            }
            "action.0.weight" => {
                // (7, dx + 9): u_j = d_a[j] (input dx + j).
                for j in 0..7 {
                    vals[j * (layout.dx() + 9) + layout.dx() + j] = 1.0;
                }
            }
            _ => {}
        }
        var.set(&Tensor::from_vec(vals, dims.as_slice(), &Device::Cpu).unwrap())
            .unwrap();
    }
    let reference: Vec<[f64; 9]> = (0..30)
        .map(|t| {
            let mut p = [0.0; 9];
            for pt in 0..3 {
                p[3 * pt] = 0.4 + 0.01 * t as f64;
                p[3 * pt + 1] = 0.1 * pt as f64;
                p[3 * pt + 2] = 0.2;
            }
            p
        })
        .collect();
    let t = 12;
    let plain = net.plain().unwrap();
    let policy = net.policy(reference.clone()).unwrap();
    for (v, want_slot, want_dx) in [(1.0, 2 * k, 0.03), (-1.0, 0, -0.03)] {
        let mut x = vec![0.0; layout.dx()];
        x[layout.points()..layout.points() + 9].copy_from_slice(&reference[t]);
        for pt in 0..3 {
            x[layout.point_vels() + 3 * pt] = v;
        }
        let mut u = [0.0; 7];
        let mut w = vec![0.0; win];
        plain.forward_one(t, &x, &reference, &mut u, Some(&mut w));
        let best = (0..win).max_by(|a, b| w[*a].total_cmp(&w[*b])).unwrap();
        assert_eq!(best, want_slot, "velocity {v}: weights {w:?}");
        assert!(w[best] > 0.99, "soft attention concentrates: {w:?}");
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // d_a ~ the direction to s_{t +- k}: (+-3 cm, 0, 0) for every point.
        assert!((u[0] - want_dx).abs() < 1e-3, "u0 = {}", u[0]);
        assert!(u[1].abs() < 1e-12 && u[2].abs() < 1e-12);
        assert!((u[3] - want_dx).abs() < 1e-3);
        // The candle forward agrees, and the policy adds the noise.
        let cu = net.predict(&[&x], &[t], &[&reference]).unwrap();
        assert!((cu[0][0] - u[0]).abs() < 1e-12);
        let mut un = [0.0; 7];
        policy.act(t, &x, &[0.5; 7], &mut un);
        assert!((un[0] - u[0] - 0.5).abs() < 1e-12);
    }
    // Beyond the reference's end the window clips to its last point.
    let mut x = vec![0.0; layout.dx()];
    x[layout.points()..layout.points() + 9].copy_from_slice(&reference[29]);
    x[layout.point_vels()] = 1.0;
    let mut u = [0.0; 7];
    plain.forward_one(40, &x, &reference, &mut u, None);
    assert!(
        u[0].abs() < 1e-12,
        "at the goal the direction is zero: {}",
        u[0]
    );
}

#[test]
fn policy_path_equals_the_candle_forward() {
    let layout = StateLayout::new(7);
    for kind in [NetKind::Attention, NetKind::Mlp] {
        for dtype in [NetDType::F64, NetDType::F32] {
            for activation in [Activation::Relu, Activation::Tanh] {
                let cfg = NetConfig {
                    activation,
                    ..NetConfig::of_kind(kind)
                };
                let mut net = Net::new(&cfg, layout, dtype, &SeedTree::new(21)).unwrap();
                net.set_normalization(random_norm(layout, 22)).unwrap();
                let (xs, ts, reference) = batch(layout, 32, 23);
                let xr: Vec<&[f64]> = xs.iter().map(Vec::as_slice).collect();
                let refs = vec![reference.as_slice(); xs.len()];
                let cu = net.predict(&xr, &ts, &refs).unwrap();
                let plain = PlainNet::from_net(&net).unwrap();
                let mut worst: f64 = 0.0;
                for j in 0..xs.len() {
                    let mut u = [0.0; 7];
                    plain.forward_one(ts[j], &xs[j], &reference, &mut u, None);
                    let scale = cu[j].iter().fold(1.0f64, |m, v| m.max(v.abs()));
                    for i in 0..7 {
                        worst = worst.max((u[i] - cu[j][i]).abs() / scale);
                    }
                }
                let tol = if dtype == NetDType::F64 { 1e-12 } else { 1e-5 };
                assert!(
                    worst < tol,
                    "{kind:?} {dtype:?} {activation:?}: relative difference {worst:.2e}"
                );
            }
        }
    }
}

#[test]
fn initial_weights_are_seeded() {
    let layout = StateLayout::new(7);
    let cfg = NetConfig::default();
    let a = Net::new(&cfg, layout, NetDType::F32, &SeedTree::new(5)).unwrap();
    let b = Net::new(&cfg, layout, NetDType::F32, &SeedTree::new(5)).unwrap();
    let c = Net::new(&cfg, layout, NetDType::F32, &SeedTree::new(6)).unwrap();
    assert_eq!(a.to_safetensors().unwrap(), b.to_safetensors().unwrap());
    assert_ne!(a.to_safetensors().unwrap(), c.to_safetensors().unwrap());
    // Glorot-uniform: |w| <= sqrt(6 / (in + out)), variance a^2 / 3; biases zero.
    for (name, v) in a.vars() {
        let vals = v
            .as_tensor()
            .to_dtype(DType::F64)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f64>()
            .unwrap();
        if name.ends_with("bias") {
            assert!(vals.iter().all(|x| *x == 0.0));
        } else {
            let dims = v.as_tensor().dims().to_vec();
            let lim = (6.0 / (dims[0] + dims[1]) as f64).sqrt();
            assert!(vals.iter().all(|x| x.abs() <= lim));
            let var = vals.iter().map(|x| x * x).sum::<f64>() / vals.len() as f64;
            assert!(
                (var / (lim * lim / 3.0) - 1.0).abs() < 0.2,
                "{name}: variance {var} vs {}",
                lim * lim / 3.0
            );
        }
    }
    assert_eq!(a.parameter_count(), {
        // attention 108-64-64-11, action 41-256-256-7
        108 * 64 + 64 + 64 * 64 + 64 + 64 * 11 + 11 + 41 * 256 + 256 + 256 * 256 + 256 + 256 * 7 + 7
    });
    let bad = NetConfig {
        action_hidden: vec![0],
        ..NetConfig::default()
    };
    let e = Net::new(&bad, layout, NetDType::F32, &SeedTree::new(0)).unwrap_err();
    assert!(e.to_string().contains("nn.action_hidden"), "{e}");
    let toml_err = toml::from_str::<NetConfig>("kind = \"attention\"\nwidth = 3\n").unwrap_err();
    assert!(toml_err.to_string().contains("width"), "{toml_err}");
}
