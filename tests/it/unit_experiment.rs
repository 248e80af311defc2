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
