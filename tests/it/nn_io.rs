//! Weights to safetensors bytes and back: bit-identical outputs after a round trip; damaged
//! or foreign bytes are errors naming the field, never panics.

use fitbench::control::Policy;
use fitbench::nn::{Net, NetConfig, NetDType, NetKind, Normalization};
use fitbench::seed::SeedTree;
use fitbench::sim::StateLayout;

fn net(kind: NetKind, dtype: NetDType) -> Net {
    let layout = StateLayout::new(7);
    let mut n = Net::new(&NetConfig::of_kind(kind), layout, dtype, &SeedTree::new(3)).unwrap();
    let mut norm = Normalization::identity(layout);
    norm.fitted = true;
    norm.x_mean = (0..layout.dx()).map(|i| 0.01 * i as f64).collect();
    norm.x_std = (0..layout.dx()).map(|i| 0.1 + 0.02 * i as f64).collect();
    norm.d_rms = vec![0.013; 9];
    norm.u_mean = vec![1.5; 7];
    norm.u_std = (0..7).map(|j| 3.0 + j as f64).collect();
    n.set_normalization(norm).unwrap();
    n
}

fn probe(n: &Net) -> Vec<u64> {
    let layout = n.layout();
    let reference: Vec<[f64; 9]> = (0..50)
        .map(|t| std::array::from_fn(|c| 0.3 + 0.004 * t as f64 + 0.01 * c as f64))
        .collect();
    let policy = n.policy(reference.clone()).unwrap();
    let mut out = Vec::new();
    for t in [0, 7, 49, 60] {
        let x: Vec<f64> = (0..layout.dx())
            .map(|i| ((i * 31 + t * 7) % 17) as f64 * 0.05 - 0.4)
            .collect();
        let mut u = [0.0; 7];
        policy.act(t, &x, &[0.1; 7], &mut u);
        out.extend(u.iter().map(|v| v.to_bits()));
        let c = n.predict(&[&x], &[t], &[&reference]).unwrap();
        out.extend(c[0].iter().map(|v| v.to_bits()));
    }
    out
}

#[test]
fn round_trip_gives_bit_identical_outputs() {
    for kind in [NetKind::Attention, NetKind::Mlp] {
        for dtype in [NetDType::F32, NetDType::F64] {
            let a = net(kind, dtype);
            let bytes = a.to_safetensors().unwrap();
            let b = Net::from_safetensors(&bytes).unwrap();
            assert_eq!(b.config(), a.config());
            assert_eq!(b.dtype(), dtype);
            assert_eq!(b.normalization(), a.normalization());
            assert_eq!(probe(&a), probe(&b), "{kind:?} {dtype:?}");
            // Deterministic bytes, and the loaded network writes the same ones.
            assert_eq!(b.to_safetensors().unwrap(), bytes);
            assert_eq!(a.to_safetensors().unwrap(), bytes);
        }
    }
}

fn err(bytes: &[u8]) -> String {
    match Net::from_safetensors(bytes) {
        Ok(_) => panic!("damaged bytes were accepted"),
        Err(e) => {
            eprintln!("{e}");
            e.to_string()
        }
    }
}

/// Rewrite the metadata JSON (same length or not) and rebuild the file.
fn with_meta(bytes: &[u8], f: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    f(&mut header);
    let mut h = serde_json::to_vec(&header).unwrap();
    while !h.len().is_multiple_of(8) {
        h.push(b' ');
    }
    let mut out = (h.len() as u64).to_le_bytes().to_vec();
    out.extend(h);
    out.extend_from_slice(&bytes[8 + n..]);
    out
}

fn meta_field(bytes: &[u8], f: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
    with_meta(bytes, |h| {
        let s = h["__metadata__"]["fitbench.net"]
            .as_str()
            .unwrap()
            .to_string();
        let mut m: serde_json::Value = serde_json::from_str(&s).unwrap();
        f(&mut m);
        h["__metadata__"]["fitbench.net"] = serde_json::Value::String(m.to_string());
    })
}

#[test]
fn damaged_bytes_are_errors_naming_the_field() {
    let good = net(NetKind::Attention, NetDType::F32)
        .to_safetensors()
        .unwrap();

    // Not safetensors at all, empty, truncated anywhere.
    assert!(err(b"").contains("header"));
    assert!(err(b"hello world, not a network").contains("header"));
    for cut in [3, 8, 20, good.len() / 2, good.len() - 1] {
        let e = err(&good[..cut]);
        assert!(e.starts_with("network weights:"), "cut at {cut}: {e}");
    }
    // Every single flipped byte in the header either still loads or is an error (no panic).
    let n = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    for i in (0..8 + n).step_by(7) {
        let mut b = good.clone();
        b[i] ^= 0x5A;
        let _ = Net::from_safetensors(&b);
    }

    // No fitbench metadata.
    let e = err(&with_meta(&good, |h| {
        h.as_object_mut().unwrap().remove("__metadata__");
    }));
    assert!(
        e.contains("__metadata__.fitbench.net") && e.contains("missing"),
        "{e}"
    );
    // A missing or bad field inside it is named.
    let e = err(&meta_field(&good, |m| {
        m.as_object_mut().unwrap().remove("dof");
    }));
    assert!(e.contains("dof"), "{e}");
    let e = err(&meta_field(&good, |m| {
        m["normalization"].as_object_mut().unwrap().remove("u_std");
    }));
    assert!(e.contains("u_std"), "{e}");
    let e = err(&meta_field(&good, |m| m["config"]["k"] = 4.into()));
    assert!(
        e.contains("attention.0.weight") && e.contains("shape"),
        "{e}"
    );
    let e = err(&meta_field(&good, |m| {
        m["config"]["kind"] = "transformer".into()
    }));
    assert!(e.contains("kind") || e.contains("transformer"), "{e}");
    let e = err(&meta_field(&good, |m| m["format"] = 99.into()));
    assert!(e.contains("format") && e.contains("99"), "{e}");
    let e = err(&meta_field(&good, |m| {
        m["normalization"]["x_std"][3] = (-1.0).into()
    }));
    assert!(e.contains("x_std"), "{e}");
    let e = err(&meta_field(&good, |m| m["dof"] = 6.into()));
    assert!(e.contains("shape") || e.contains("normalization"), "{e}");
    // A tensor missing: rename it in the header.
    let e = err(&with_meta(&good, |h| {
        let v = h.as_object_mut().unwrap().remove("action.1.bias").unwrap();
        h["action.1.bias_old"] = v;
    }));
    assert!(e.contains("action.1.bias"), "{e}");
    // A NaN weight.
    let mut b = good.clone();
    let end = b.len();
    b[end - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
    let e = err(&b);
    assert!(e.contains("not finite"), "{e}");
}

#[test]
fn a_task_files_nn_table_sets_the_architecture_and_the_cloning() {
    let mut spec = fitbench::task::LoadedTask::load_builtin("u_shape")
        .unwrap()
        .spec;
    // The built-in task sets no network table: its settings are the defaults.
    assert!(spec.nn.is_none());
    assert_eq!(
        fitbench::nn::NnSettings::from_task(&spec).unwrap(),
        fitbench::nn::NnSettings::default()
    );
    spec.nn = Some(
        toml::from_str(
            "action_hidden = [256, 64]\nk = 3\n[bc]\nmax_epochs = 7\n[data]\nrollouts = 9\n",
        )
        .unwrap(),
    );
    let s = fitbench::nn::NnSettings::from_task(&spec).unwrap();
    assert_eq!(s.net.action_hidden, [256, 64]);
    assert_eq!(s.net.k, 3);
    assert_eq!(
        s.net.attention_hidden,
        fitbench::nn::NetConfig::default().attention_hidden
    );
    assert_eq!(s.bc.max_epochs, 7);
    assert_eq!(s.data.rollouts, 9);
    assert_eq!(
        s.data.noise_scale,
        fitbench::nn::DataConfig::default().noise_scale
    );
    // A misspelt field, in either table, is an error naming it; so is a value out of range.
    for (text, word) in [
        ("action_hiden = [8]\n", "action_hiden"),
        ("[bc]\nmax_epoch = 7\n", "max_epoch"),
        ("k = 99\n", "nn.k"),
        ("[data]\nnoise = 0.1\n", "noise"),
        ("[data]\nnoise_scale = -0.1\n", "nn.data.noise_scale"),
    ] {
        spec.nn = Some(toml::from_str(text).unwrap());
        let e = fitbench::nn::NnSettings::from_task(&spec)
            .unwrap_err()
            .to_string();
        assert!(e.contains(word), "{text}: {e}");
    }
}
