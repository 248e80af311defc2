//! Experiment helpers.

use fitbench::experiment::*;

#[test]
fn method_names_round_trip_and_lists_name_the_bad_one() {
    for n in Method::NAMES {
        assert_eq!(Method::parse(n).map(Method::name), Some(*n));
    }
    assert_eq!(
        Method::parse_list("mp-ilqg, mp-pd").unwrap(),
        vec![Method::MpIlqg, Method::MpPd]
    );
    let e = Method::parse_list("mp-ilqg,bogus").unwrap_err();
    assert!(e.contains("'bogus'") && e.contains("pd-warm"), "{e}");
}

#[test]
fn median_of_odd_and_even_counts() {
    assert_eq!(median(&[]), None);
    assert_eq!(median(&[30, 10, 20]), Some(20.0));
    assert_eq!(median(&[40, 10, 20, 30]), Some(25.0));
}

#[test]
fn shards_partition_the_units_and_parse_only_i_of_n() {
    use fitbench::experiment::Shard;
    for n in 1..=5u64 {
        let shards: Vec<Shard> = (1..=n).map(|i| Shard { index: i, count: n }).collect();
        for unit in 0..40u64 {
            let owners = shards.iter().filter(|s| s.takes(unit)).count();
            assert_eq!(owners, 1, "unit {unit} of {n} shards");
        }
    }
    assert_eq!(Shard::parse("2/8"), Ok(Shard { index: 2, count: 8 }));
    assert_eq!(Shard::parse("2/8").unwrap().to_string(), "2/8");
    for bad in ["0/3", "4/3", "3", "a/b", "1/0", ""] {
        assert!(Shard::parse(bad).is_err(), "{bad}");
    }
    let parse = |l: &str| fitbench::workbench::command::parse_line(1, l);
    let a = parse("experiment fixed-starts trials=2 shard=1/2")
        .unwrap()
        .unwrap();
    assert!(
        a.to_string().ends_with("trials=2 iterations=20 shard=1/2"),
        "{a}"
    );
    assert!(parse("experiment fixed-starts shard=3/2").is_err());
    for line in [
        "generalize train=2 test=1 policy=attention shard=2/3",
        "generalize train=2 test=1 policy=attention teachers=out/shards",
    ] {
        let a = parse(line).unwrap().unwrap();
        assert_eq!(a.to_string(), line, "the command language round-trips");
    }
    assert!(
        parse("generalize shard=1/2 teachers=out").is_err(),
        "one or the other"
    );
    assert!(parse("generalize shard=0/2").is_err());
}
