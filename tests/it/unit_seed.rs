//! The seed tree.

use fitbench::seed::*;
use rand::Rng as _;

#[test]
fn streams_are_reproducible_and_distinct() {
    let t = SeedTree::new(7);
    let a: Vec<u64> = (0..4).map(|_| 0).collect();
    let _ = a;
    let mut r1 = t.rng(Purpose::Exploration, &[1, 2, 3]);
    let mut r2 = t.rng(Purpose::Exploration, &[1, 2, 3]);
    let mut r3 = t.rng(Purpose::Exploration, &[1, 2, 4]);
    let mut r4 = t.rng(Purpose::Planning, &[1, 2, 3]);
    let x1: u64 = r1.random();
    assert_eq!(x1, r2.random::<u64>());
    assert_ne!(x1, r3.random::<u64>());
    assert_ne!(x1, r4.random::<u64>());
    assert_ne!(t.child(1), t.child(2));
    assert_ne!(
        SeedTree::new(1).seed_of(Purpose::Ik, &[]),
        SeedTree::new(2).seed_of(Purpose::Ik, &[])
    );
}
