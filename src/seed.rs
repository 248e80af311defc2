//! Seeded random streams: one independent stream per (purpose, iteration, condition, sample).
//!
//! Every random draw in fitbench comes from a [`SeedTree`]. A stream is identified by the
//! root seed and a path of labels, hashed with SplitMix64 into a ChaCha8 key, so the numbers a
//! rollout sees depend only on *which* rollout it is, never on thread scheduling or on how many
//! other draws happened before it. This is what makes sessions replay bit for bit on any
//! number of threads.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The random-number generator used everywhere in fitbench (ChaCha8, portable and fast).
pub type Rng = ChaCha8Rng;

/// What a stream is used for; part of the stream's identity so purposes never share numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u64)]
pub enum Purpose {
    /// Estimation noise of a trial (fixed-part pose estimate, true grasp).
    Estimation = 1,
    /// Motion planning (RRT-Connect sampling, shortcutting).
    Planning = 2,
    /// Exploration noise of a rollout.
    Exploration = 3,
    /// Inverse kinematics multi-start.
    Ik = 4,
    /// Dynamics-prior mixture (EM initialisation).
    Gmm = 5,
    /// Neural network initialisation and minibatch order.
    Network = 6,
    /// Placement sampling for generalization runs.
    Placement = 7,
    /// Anything else a test or bench needs.
    Misc = 8,
    /// Perturbations of a trained controller's repeated executions.
    Execution = 9,
    /// Perturbations of the rehearsals that choose among a training's successful controllers
    /// ([`crate::gps::Trainer::polish`]); never those the controller is judged on.
    Rehearsal = 10,
}

/// Where the reporting seeds begin: root seed `REPORTING_BASE + k` is reporting seed k. Roots
/// below it are development seeds, for tuning, probing and debugging; every figure fitbench's
/// documentation reports comes from reporting seeds, which no setting was chosen on.
pub const REPORTING_BASE: u64 = 1 << 63;

/// The root seed of seed `k` of the development stream (`reporting` false) or of the
/// reporting stream; `None` when `k` is not below [`REPORTING_BASE`].
pub fn stream_root(k: u64, reporting: bool) -> Option<u64> {
    (k < REPORTING_BASE).then_some(if reporting { REPORTING_BASE + k } else { k })
}

/// The root of all randomness of one session or experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct SeedTree {
    /// The root seed, as the operator typed it (`--seed N`).
    pub root: u64,
}

/// SplitMix64 finaliser: a bijective 64-bit mix with good avalanche.
const fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl SeedTree {
    /// A tree rooted at `root`.
    pub const fn new(root: u64) -> Self {
        Self { root }
    }

    /// The 64-bit seed of the stream at `path` under `purpose`.
    pub fn seed_of(&self, purpose: Purpose, path: &[u64]) -> u64 {
        let mut h = mix(self.root ^ mix(purpose as u64));
        for &p in path {
            h = mix(h ^ mix(p.wrapping_add(0x5851_F42D_4C95_7F2D)));
        }
        h
    }

    /// An independent RNG for `purpose` at `path` (e.g. `[iteration, condition, sample]`).
    pub fn rng(&self, purpose: Purpose, path: &[u64]) -> Rng {
        Rng::seed_from_u64(self.seed_of(purpose, path))
    }

    /// A child tree, for handing a whole sub-experiment (one trial, one placement) its own root.
    pub fn child(&self, label: u64) -> SeedTree {
        SeedTree::new(self.seed_of(Purpose::Misc, &[0xC41D, label]))
    }
}
