//! Training gives bit-identical weights and losses whatever the thread count: the same run in
//! subprocesses with RAYON_NUM_THREADS=1 and 2 (candle reads it), and in-process inside rayon
//! pools of 1 and 2 threads.

use std::process::Command;

use fitbench::nn::{BcConfig, BcData, BcRollout, Net, NetConfig, NetDType, NetKind, train_bc};
use fitbench::seed::{Purpose, SeedTree};
use fitbench::sim::StateLayout;
use rand::Rng;

/// A small seeded cloning problem (12 rollouts of 25 steps on 4 references), 4 epochs of the
/// default attention network, and the fingerprint of the result: the weight bytes' FNV-1a
/// hash and every loss's bits.
fn fingerprint(kind: NetKind) -> String {
    let layout = StateLayout::new(7);
    let tree = SeedTree::new(77);
    let mut rng = tree.rng(Purpose::Misc, &[9]);
    let mut data = BcData::new(layout);
    for _ in 0..4 {
        let s: Vec<[f64; 9]> = (0..25)
            .map(|t| std::array::from_fn(|c| 0.4 + 0.003 * t as f64 * (c % 3) as f64))
            .collect();
        let r = data.add_reference(s);
        for _ in 0..3 {
            let x: Vec<Vec<f64>> = (0..25)
                .map(|_| (0..layout.dx()).map(|_| rng.random::<f64>()).collect())
                .collect();
            let u = x
                .iter()
                .map(|x| (0..7).map(|j| 10.0 * x[j] - 3.0 * x[20 + j]).collect())
                .collect();
            data.rollouts.push(BcRollout {
                reference: r,
                x,
                u,
                prc: Vec::new(),
            });
        }
    }
    let mut net = Net::new(&NetConfig::of_kind(kind), layout, NetDType::F32, &tree).unwrap();
    let cfg = BcConfig {
        max_epochs: 4,
        batch_size: 32,
        ..BcConfig::default()
    };
    let rep = train_bc(&mut net, &data, &cfg, &tree, &mut |_| true).unwrap();
    let bytes = net.to_safetensors().unwrap();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in &bytes {
        h = (h ^ *b as u64).wrapping_mul(0x100_0000_01b3);
    }
    let losses: Vec<String> = rep
        .train_loss
        .iter()
        .chain(&rep.val_loss)
        .map(|v| format!("{:016x}", v.to_bits()))
        .collect();
    format!("{h:016x} {}", losses.join(","))
}

/// Run by the test below in a subprocess; prints the fingerprints.
#[test]
#[ignore = "helper: run by training_is_bit_identical_on_1_and_2_threads"]
fn print_fingerprint() {
    for kind in [NetKind::Attention, NetKind::Mlp] {
        println!("\nFINGERPRINT {kind:?} {}", fingerprint(kind));
    }
}

fn in_subprocess(threads: &str) -> String {
    let exe = std::env::current_exe().unwrap();
    let out = Command::new(exe)
        .args([
            "nn_determinism::print_fingerprint",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = s.lines().filter(|l| l.starts_with("FINGERPRINT")).collect();
    assert_eq!(lines.len(), 2, "{s}");
    lines.join("\n")
}

#[test]
fn training_is_bit_identical_on_1_and_2_threads() {
    let one = in_subprocess("1");
    let two = in_subprocess("2");
    assert_eq!(one, two);
    // In-process, under pools of 1 and 2 threads (as `fitbench --threads N` builds).
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let here = pool.install(|| {
            [NetKind::Attention, NetKind::Mlp]
                .map(|k| format!("FINGERPRINT {k:?} {}", fingerprint(k)))
                .join("\n")
        });
        assert_eq!(here, one, "{threads} threads in-process");
    }
}
