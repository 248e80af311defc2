//! The workbench's tests: commands, parameters, jobs.

use std::sync::atomic::AtomicBool;

use fitbench::workbench::*;

/// The fixture task of `sessions/fixture`, copied into a temporary directory.
fn fixture() -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("sessions/fixture");
    for f in ["task.toml", "block.stl", "peg.stl", "robot.urdf"] {
        std::fs::copy(src.join(f), dir.path().join(f)).unwrap();
    }
    let p = dir.path().join("task.toml").display().to_string();
    (dir, p)
}

fn set(name: &str, value: ParamValue) -> Action {
    Action::SetParam {
        name: name.into(),
        value,
    }
}

fn assert_action(text: &str) -> Action {
    Action::Assert {
        expr: command::parse_assert(1, text).unwrap(),
    }
}

#[test]
fn load_task_reports_the_file_and_takes_its_parameters() {
    let (_d, path) = fixture();
    let mut wb = Workbench::new(3);
    let Outcome::TaskLoaded(t) = wb.apply(Action::LoadTask { task: path.clone() }).unwrap() else {
        panic!("wrong outcome kind")
    };
    assert_eq!(t.name, "fixture");
    assert_eq!(t.origin, path);
    assert_eq!(t.starts, vec!["easy", "hard"]);
    assert_eq!(t.horizon, 50, "t_traj 40 + t_final 10");
    assert_eq!(t.params.kp, 40.0);
    assert_eq!(wb.params().kd, 8.0);
    assert_eq!(wb.params().seed, 3, "loading a task keeps the seed");
    // The content hash covers the named files: change a mesh byte and it changes.
    let h1 = t.content_hash.clone();
    let mesh = std::path::Path::new(&path).with_file_name("peg.stl");
    let mut bytes = std::fs::read(&mesh).unwrap();
    bytes.push(b'\n');
    std::fs::write(&mesh, bytes).unwrap();
    let Outcome::TaskLoaded(t2) = wb.apply(Action::LoadTask { task: path }).unwrap() else {
        panic!()
    };
    assert_ne!(h1, t2.content_hash);
    assert_eq!(h1.len(), 16);
}

#[test]
fn missing_task_and_missing_start_are_bad_input_and_change_nothing() {
    let mut wb = Workbench::new(0);
    let e = wb
        .apply(Action::LoadTask {
            task: "/no/such/task.toml".into(),
        })
        .unwrap_err();
    assert!(e.is_bad_input());
    assert!(e.to_string().contains("/no/such/task.toml"), "{e}");
    let e = wb
        .apply(Action::SetStart {
            start: "easy".into(),
        })
        .unwrap_err();
    assert!(matches!(e, WorkbenchError::NoTask { .. }), "{e}");
    let (_d, path) = fixture();
    wb.apply(Action::LoadTask { task: path }).unwrap();
    let e = wb
        .apply(Action::SetStart {
            start: "medium".into(),
        })
        .unwrap_err()
        .to_string();
    assert!(e.contains("medium") && e.contains("easy, hard"), "{e}");
    assert_eq!(wb.state().start, None);
    let Outcome::StartSet(s) = wb
        .apply(Action::SetStart {
            start: "hard".into(),
        })
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(s.xyz, [0.55, 0.1, 0.12]);
    assert_eq!(s.rpy, [0.0, 0.0, 0.5]);
    assert_eq!(wb.history().len(), 5, "errors are in the history too");
    assert!(wb.history()[0].result.is_err());
}

#[test]
fn set_reports_old_and_new_and_rejects_out_of_range() {
    let mut wb = Workbench::new(0);
    let Outcome::ParamSet(p) = wb.apply(set("kp", ParamValue::Real(60.0))).unwrap() else {
        panic!()
    };
    assert_eq!(
        (p.old, p.new),
        (ParamValue::Real(50.0), ParamValue::Real(60.0))
    );
    assert_eq!(p.unit, "1/s^2");
    let e = wb.apply(set("t_traj", ParamValue::Integer(0))).unwrap_err();
    assert!(e.is_bad_input());
    let msg = e.to_string();
    assert!(
        msg.contains("t_traj") && msg.contains('0') && msg.contains("1..=2000"),
        "{msg}"
    );
    assert_eq!(wb.params().t_traj, 80);
}

#[test]
fn assertions_check_the_latest_subject_outcome() {
    let mut wb = Workbench::new(0);
    let e = wb.apply(assert_action("new == 1")).unwrap_err();
    assert!(matches!(e, WorkbenchError::NoOutcome { .. }), "{e}");
    wb.apply(set("samples", ParamValue::Integer(12))).unwrap();
    let pass = |o: Outcome| match o {
        Outcome::Assertion(a) => a.passed,
        _ => panic!("not an assertion"),
    };
    assert!(pass(wb.apply(assert_action("new == 12")).unwrap()));
    // The assertion itself did not become the subject: old is still there.
    assert!(pass(wb.apply(assert_action("old == 5")).unwrap()));
    assert!(pass(wb.apply(assert_action("new <= 12")).unwrap()));
    assert!(pass(wb.apply(assert_action("new >= 12")).unwrap()));
    assert!(pass(wb.apply(assert_action("new != 11")).unwrap()));
    assert!(pass(wb.apply(assert_action("new > 11.5")).unwrap()));
    assert!(!pass(wb.apply(assert_action("new < 12")).unwrap()));
    let o = wb.apply(assert_action("new > 12")).unwrap();
    assert!(o.is_failed_assertion());
    let e = wb
        .apply(assert_action("final_distance_mm < 2"))
        .unwrap_err();
    let msg = e.to_string();
    assert!(e.is_bad_input());
    assert!(
        msg.contains("final_distance_mm") && msg.contains("param_set") && msg.contains("new, old"),
        "{msg}"
    );
    let e = wb.apply(assert_action("new")).unwrap_err();
    assert!(matches!(e, WorkbenchError::TypeMismatch { .. }), "{e}");
    let e = wb.apply(assert_action("new == true")).unwrap_err();
    assert!(matches!(e, WorkbenchError::TypeMismatch { .. }), "{e}");
}

#[test]
fn boolean_fields_and_nested_paths() {
    let (_d, path) = fixture();
    let mut wb = Workbench::new(0);
    wb.apply(Action::LoadTask { task: path }).unwrap();
    let pass = |o: Outcome| matches!(o, Outcome::Assertion(a) if a.passed);
    assert!(pass(wb.apply(assert_action("params.kp == 40")).unwrap()));
    assert!(pass(wb.apply(assert_action("horizon == 50")).unwrap()));
    assert!(pass(wb.apply(assert_action("success_mm < 2.5")).unwrap()));
    // A synthetic outcome with a boolean, through the same checker the workbench uses.
    let o = Outcome::Assertion(AssertionOutcome {
        expr: "x".into(),
        of: "param_set".into(),
        actual: serde_json::Value::Bool(false),
        passed: true,
    });
    let e = command::parse_assert(1, "passed").unwrap();
    assert!(check_assert(Some(&o), &e).unwrap().passed);
    let e = command::parse_assert(1, "passed == false").unwrap();
    assert!(!check_assert(Some(&o), &e).unwrap().passed);
    let e = command::parse_assert(1, "passed != false").unwrap();
    assert!(check_assert(Some(&o), &e).unwrap().passed);
    let e = command::parse_assert(1, "passed < 1").unwrap();
    assert!(check_assert(Some(&o), &e).is_err());
}

#[test]
fn a_job_gives_the_same_bits_as_the_blocking_path() {
    let (_d, path) = fixture();
    let actions = vec![
        Action::LoadTask { task: path },
        Action::SetStart {
            start: "easy".into(),
        },
        set("kl_step", ParamValue::Real(0.1 + 0.2)),
        Action::SaveArtifact { name: None },
        Action::Help,
    ];
    let mut blocking = Workbench::new(9);
    let mut jobs = Workbench::new(9);
    for a in actions {
        let mut steps_blocking = Vec::new();
        let o1 = blocking
            .apply_with_progress(a.clone(), &mut |p| steps_blocking.push(p.clone()))
            .unwrap();
        let handle = jobs.spawn(a);
        let mut steps_job = Vec::new();
        let finished = handle.wait(&mut |p| steps_job.push(p.clone()));
        let o2 = jobs.finish(finished).unwrap();
        assert_eq!(
            serde_json::to_value(&o1).unwrap(),
            serde_json::to_value(&o2).unwrap()
        );
        assert_eq!(steps_blocking, steps_job);
    }
    assert_eq!(blocking.params(), jobs.params());
    assert_eq!(blocking.state().start.as_deref(), Some("easy"));
    assert_eq!(jobs.state().start.as_deref(), Some("easy"));
    assert_eq!(blocking.take_artifacts(), jobs.take_artifacts());
}

#[test]
fn polling_a_job_sees_progress_then_the_end() {
    let (_d, path) = fixture();
    let mut wb = Workbench::new(0);
    let mut h = wb.spawn(Action::LoadTask { task: path });
    let mut progress = 0;
    let finished = loop {
        match h.try_next() {
            Some(JobEvent::Progress(p)) => {
                assert!(p.done <= p.total);
                progress += 1;
            }
            Some(JobEvent::Finished(f)) => break *f,
            None => std::thread::yield_now(),
        }
    };
    assert!(h.try_next().is_none());
    assert_eq!(progress, 4, "load, hash, models, done");
    // The state changes only when the finished job is committed.
    assert!(wb.state().task.is_none());
    wb.finish(finished).unwrap();
    assert_eq!(
        wb.state().task.as_ref().map(|t| t.task.spec.name.as_str()),
        Some("fixture")
    );
}

#[test]
fn a_cancelled_job_changes_nothing() {
    let (_d, path) = fixture();
    let mut wb = Workbench::new(0);
    let h = wb.spawn(Action::LoadTask { task: path });
    h.cancel();
    // The token is checked after reading the file; the job may have passed that point, in
    // which case it also checks after hashing. Either way a cancelled load finishes Cancelled
    // unless it had already finished when the flag was set.
    let f = h.wait(&mut |_| {});
    match wb.finish(f) {
        Err(e) => {
            assert!(matches!(e, WorkbenchError::Cancelled { .. }), "{e}");
            assert!(!e.is_bad_input());
            assert!(wb.state().task.is_none());
        }
        Ok(_) => assert!(wb.state().task.is_some()),
    }
    // Deterministically: a token set before the stage runs.
    let cancel = AtomicBool::new(true);
    let mut sink = |_: &Progress| {};
    let mut ctx = JobCtx::new(&mut sink, &cancel, "task x".into());
    let (_d2, p2) = fixture();
    let r = execute(
        Workbench::new(0).state().clone(),
        &Action::LoadTask { task: p2 },
        &mut ctx,
    );
    assert!(matches!(r, Err(WorkbenchError::Cancelled { .. })));
}

#[test]
fn a_stale_job_is_refused() {
    let mut wb = Workbench::new(0);
    let h = wb.spawn(set("kp", ParamValue::Real(70.0)));
    wb.apply(set("kd", ParamValue::Real(5.0))).unwrap();
    let e = wb.finish(h.wait(&mut |_| {})).unwrap_err();
    assert!(matches!(e, WorkbenchError::StaleJob { .. }), "{e}");
    assert_eq!(wb.params().kp, 50.0);
    assert_eq!(wb.params().kd, 5.0);
}

#[test]
fn save_writes_params_and_task_deterministically() {
    let (_d, path) = fixture();
    let mut wb = Workbench::new(0);
    let e = wb.apply(Action::SaveArtifact { name: None }).unwrap_err();
    assert!(matches!(e, WorkbenchError::NoTask { .. }));
    wb.apply(Action::LoadTask { task: path.clone() }).unwrap();
    wb.apply(set("kp", ParamValue::Real(61.25))).unwrap();
    let Outcome::Saved(s) = wb.apply(Action::SaveArtifact { name: None }).unwrap() else {
        panic!()
    };
    assert_eq!(s.artifact, "save-001.json");
    let arts = wb.take_artifacts();
    assert_eq!(arts.len(), 1);
    assert!(wb.take_artifacts().is_empty());
    assert_eq!(arts[0].bytes.len() as u64, s.bytes);
    assert_eq!(
        s.hash,
        format!(
            "{:016x}",
            fitbench::task::fnv1a64(&arts[0].bytes, fitbench::task::FNV_OFFSET)
        )
    );
    let v: serde_json::Value = serde_json::from_slice(&arts[0].bytes).unwrap();
    assert_eq!(v["params"]["kp"], serde_json::json!(61.25));
    assert_eq!(v["task"], "fixture");
    let params: Params = serde_json::from_value(v["params"].clone()).unwrap();
    assert_eq!(&params, wb.params());
    let Outcome::Saved(s2) = wb
        .apply(Action::SaveArtifact {
            name: Some("mine".into()),
        })
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(s2.artifact, "mine.json");
    assert_eq!(s2.hash, s.hash, "same state, same bytes");
    let e = wb
        .apply(Action::SaveArtifact {
            name: Some("../evil".into()),
        })
        .unwrap_err();
    assert!(matches!(e, WorkbenchError::BadArtifactName { .. }));
}

#[test]
fn actions_and_outcomes_round_trip_through_json() {
    let (_d, path) = fixture();
    let mut wb = Workbench::new(0);
    for a in [
        Action::LoadTask { task: path },
        set("alpha", ParamValue::Real(1.0 / 3.0)),
        assert_action("new < 0.34"),
        set("seed", ParamValue::Integer(u64::MAX)),
        set("method", ParamValue::Choice("ilqg".into())),
        Action::Help,
    ] {
        let text = serde_json::to_string(&a).unwrap();
        assert_eq!(serde_json::from_str::<Action>(&text).unwrap(), a);
        let o = wb.apply(a).unwrap();
        let text = serde_json::to_string(&o).unwrap();
        let back: Outcome = serde_json::from_str(&text).unwrap();
        assert_eq!(back, o);
        assert_eq!(
            serde_json::to_value(&back).unwrap(),
            serde_json::from_str::<serde_json::Value>(&text).unwrap()
        );
    }
    assert_eq!(wb.params().alpha.to_bits(), (1.0f64 / 3.0).to_bits());
    assert_eq!(wb.params().seed, u64::MAX);
}

#[test]
fn help_lists_every_command_and_parameter_with_its_current_value() {
    let mut wb = Workbench::new(0);
    wb.apply(set("kp", ParamValue::Real(61.5))).unwrap();
    let Outcome::Help(h) = wb.apply(Action::Help).unwrap() else {
        panic!()
    };
    assert_eq!(h.commands.len(), command::COMMANDS.len());
    assert_eq!(h.params.len(), PARAMS.len());
    let kp = h.params.iter().find(|p| p.name == "kp").unwrap();
    assert_eq!(
        (kp.value.clone(), kp.default.clone()),
        (ParamValue::Real(61.5), ParamValue::Real(50.0))
    );
    let text = h.render();
    for c in command::COMMANDS {
        assert!(text.contains(c.usage), "{}", c.usage);
    }
    assert!(
        text.contains("61.5") && text.contains("[0, 10000]"),
        "{text}"
    );
    // help is not something to assert on: the latest subject stays the `set`.
    assert!(matches!(wb.state().latest, Some(Outcome::ParamSet(_))));
}

#[test]
fn cost_weight_parameters_reach_the_cost_and_default_to_the_reference() {
    // The defaults give exactly the reference's cost (gps::CostConfig::default).
    let p = Params::default();
    assert_eq!(
        gps_config(&p, &peg_spec()).unwrap().cost,
        fitbench::gps::GpsConfig::default().cost
    );
    let mut p = Params::default();
    for (name, v) in [
        ("w_track_log", 0.5),
        ("w_track_l2", 2e-3),
        ("w_final_log", 3.0),
        ("final_mult", 20.0),
        ("w_torque", 2.0),
        ("w_final_vel", 0.25),
    ] {
        p.set(name, &ParamValue::Real(v)).unwrap();
    }
    let c = gps_config(&p, &peg_spec()).unwrap().cost;
    let d = fitbench::gps::GpsConfig::default().cost;
    assert_eq!(c.point_terms[0].l1, 0.5);
    assert_eq!(c.point_terms[0].l2, 2e-3);
    assert_eq!(c.point_terms[1].l1, 3.0);
    assert_eq!(c.point_terms[1].final_multiplier, 20.0);
    assert_eq!(c.final_velocity_weight, 0.25);
    for (a, b) in c.torque_weights.iter().zip(&d.torque_weights) {
        assert_eq!(*a, 2.0 * b);
    }
    // Out of range is refused with the allowed range, and nothing changes.
    let err = p.set("w_torque", &ParamValue::Real(-1.0)).unwrap_err();
    assert!(err.to_string().contains("w_torque"), "{err}");
    assert_eq!(p.w_torque, 2.0);
}

#[test]
fn the_servo_parameter_comes_from_the_task_file_and_reaches_training() {
    let (_d, path) = fixture();
    let mut wb = Workbench::new(0);
    wb.apply(Action::LoadTask { task: path.clone() }).unwrap();
    assert_eq!(wb.params().servo_omega, fitbench::gps::DEFAULT_SERVO_OMEGA);
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, format!("{text}\n[gps.init]\nservo_omega = 12\n")).unwrap();
    wb.apply(Action::LoadTask { task: path.clone() }).unwrap();
    assert_eq!(wb.params().servo_omega, 12.0);
    let mut p = wb.params().clone();
    p.set("servo_omega", &ParamValue::Real(30.0)).unwrap();
    assert_eq!(gps_config(&p, &peg_spec()).unwrap().init.servo_omega, 30.0);
    // Beyond the stable range, in the file or typed, it is refused, naming the field.
    let err = p.set("servo_omega", &ParamValue::Real(500.0)).unwrap_err();
    assert!(err.to_string().contains("servo_omega"), "{err}");
    std::fs::write(&path, format!("{text}\n[gps.init]\nservo_omega = 500\n")).unwrap();
    let err = wb.apply(Action::LoadTask { task: path }).unwrap_err();
    assert!(err.to_string().contains("servo_omega"), "{err}");
}

/// The command parser (src/workbench/command.rs).
mod command_parse {
    use fitbench::workbench::command::*;
    use fitbench::workbench::*;

    use fitbench::workbench::ParamValue;

    #[test]
    fn parses_every_command() {
        assert_eq!(
            parse_line(1, "  task peg  # the default").unwrap(),
            Some(Action::LoadTask { task: "peg".into() })
        );
        assert_eq!(
            parse_line(1, "task my tasks/x.toml").unwrap(),
            Some(Action::LoadTask {
                task: "my tasks/x.toml".into()
            })
        );
        assert_eq!(
            parse_line(1, "start hard").unwrap(),
            Some(Action::SetStart {
                start: "hard".into()
            })
        );
        assert_eq!(
            parse_line(1, "SET Kp 60").unwrap(),
            Some(Action::SetParam {
                name: "kp".into(),
                value: ParamValue::Real(60.0)
            })
        );
        assert_eq!(
            parse_line(1, "set samples 7").unwrap(),
            Some(Action::SetParam {
                name: "samples".into(),
                value: ParamValue::Integer(7)
            })
        );
        assert_eq!(
            parse_line(1, "save").unwrap(),
            Some(Action::SaveArtifact { name: None })
        );
        assert_eq!(parse_line(1, "help").unwrap(), Some(Action::Help));
        assert_eq!(parse_line(3, "   # only a comment").unwrap(), None);
        assert_eq!(parse_line(3, "").unwrap(), None);
    }

    #[test]
    fn parses_assertions() {
        let a = parse_assert(1, "final_distance_mm < 2").unwrap();
        assert_eq!(a.field, "final_distance_mm");
        assert_eq!(a.cmp, Some((CmpOp::Lt, Literal::Number(2.0))));
        let a = parse_assert(1, "rollouts<=30").unwrap();
        assert_eq!(a.cmp, Some((CmpOp::Le, Literal::Number(30.0))));
        assert_eq!(
            parse_assert(1, "x >= -1.5").unwrap().cmp,
            Some((CmpOp::Ge, Literal::Number(-1.5)))
        );
        assert_eq!(
            parse_assert(1, "x > 1e-3").unwrap().cmp,
            Some((CmpOp::Gt, Literal::Number(1e-3)))
        );
        assert_eq!(
            parse_assert(1, "x != 4").unwrap().cmp,
            Some((CmpOp::Ne, Literal::Number(4.0)))
        );
        assert_eq!(
            parse_assert(1, "ok == false").unwrap().cmp,
            Some((CmpOp::Eq, Literal::Bool(false)))
        );
        assert_eq!(parse_assert(1, "success").unwrap().cmp, None);
        assert_eq!(
            parse_assert(1, "params.kp == 50").unwrap().field,
            "params.kp"
        );
        // The Display form parses back to the same expression.
        for text in ["a.b == 3", "success", "x < -0.25", "f != true"] {
            let e = parse_assert(1, text).unwrap();
            assert_eq!(parse_assert(1, &e.to_string()).unwrap(), e);
        }
    }

    #[test]
    fn errors_name_line_token_and_expectation() {
        let e = parse_line(4, "sett kp 5").unwrap_err().to_string();
        assert!(
            e.starts_with("line 4: `sett`") && e.contains("task, start, set"),
            "{e}"
        );
        let e = parse_line(2, "set kp fast").unwrap_err().to_string();
        assert!(
            e.contains("line 2") && e.contains("`fast`") && e.contains("[0, 10000]"),
            "{e}"
        );
        let e = parse_line(2, "set kp -5").unwrap_err().to_string();
        assert!(e.contains("`-5`") && e.contains("kp"), "{e}");
        let e = parse_line(2, "set gain 5").unwrap_err().to_string();
        assert!(e.contains("`gain`") && e.contains("kl_step"), "{e}");
        let e = parse_line(9, "assert x < ").unwrap_err().to_string();
        assert!(
            e.contains("line 9") && e.contains("a value after `<`"),
            "{e}"
        );
        let e = parse_line(9, "assert x => 3").unwrap_err().to_string();
        assert!(e.contains("`=>`"), "{e}");
        let e = parse_line(9, "assert x y < 3").unwrap_err().to_string();
        assert!(e.contains("`y`"), "{e}");
        let e = parse_line(9, "assert x < nan").unwrap_err().to_string();
        assert!(e.contains("`nan`"), "{e}");
        let e = parse_line(1, "start").unwrap_err().to_string();
        assert!(e.contains("start NAME"), "{e}");
        let e = parse_line(1, "save ../x").unwrap_err().to_string();
        assert!(e.contains("`../x`"), "{e}");
        let e = parse_line(1, "help me").unwrap_err().to_string();
        assert!(e.contains("`me`"), "{e}");
        let e = parse_script("task peg\n\nstart easy\nbogus\n")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("line 4: `bogus`"), "{e}");
    }

    #[test]
    fn odd_input_is_an_error_never_a_panic() {
        for text in [
            "assert",
            "assert ==",
            "assert <",
            "assert é<3",
            "assert x <= é",
            "assert ===",
            "assert !x",
            "assert x !",
            "assert x == == 3",
            "set",
            "set kp",
            "set é 3",
            "set kp 1 2",
            "set seed 1.5",
            "set seed -1",
            "set method",
            "task",
            "start a b",
            "save a b",
            "save é",
            "héllo",
            "\u{0}",
            "set kl_step inf",
            "set kp NaN",
            "assert x < 1e999",
        ] {
            assert!(parse_line(7, text).is_err(), "{text:?} should be rejected");
            let _ = complete(text);
        }
        for ok in ["#", "   ", "\t# x", "task peg#c"] {
            assert!(parse_line(1, ok).is_ok(), "{ok:?}");
        }
    }

    #[test]
    fn display_round_trips_through_the_parser() {
        let script = "task peg\nstart hard\nset kp 60.5\nset samples 3\nset method mp-pd\nassert new == 3\nsave\nsave mine\nhelp\n";
        for l in parse_script(script).unwrap() {
            assert_eq!(
                parse_line(1, &l.action.to_string()).unwrap(),
                Some(l.action.clone())
            );
        }
    }

    #[test]
    fn completes_commands_params_and_choices() {
        assert_eq!(complete("s"), vec!["save", "set ", "start "]);
        assert_eq!(
            complete("set k"),
            vec!["set kd ", "set kl_step ", "set kp "]
        );
        assert_eq!(
            complete("set method mp"),
            vec![
                "set method mp-cost",
                "set method mp-ilqg",
                "set method mp-pd"
            ]
        );
        assert_eq!(complete("task p"), vec!["task peg"]);
        assert!(complete("zzz").is_empty());
        assert_eq!(complete("").len(), COMMANDS.len());
    }
}

/// The parameter table (src/workbench/params.rs).
mod params {
    use fitbench::workbench::*;

    #[test]
    fn table_defaults_match_struct_defaults_and_ranges() {
        let p = Params::default();
        for info in PARAMS {
            assert_eq!(
                p.get(info.name).unwrap(),
                info.default_value(),
                "{}",
                info.name
            );
            info.check(&info.default_value()).unwrap();
        }
        // Every field of Params is in the table.
        let v = serde_json::to_value(&p).unwrap();
        assert_eq!(v.as_object().unwrap().len(), PARAMS.len());
        for info in PARAMS {
            assert!(
                v.get(info.name).is_some(),
                "{} missing from Params",
                info.name
            );
        }
    }

    #[test]
    fn a_recorded_params_without_a_field_reads_its_default() {
        // A session recorded before `dagger` existed ran no rounds; the others read the table's.
        let mut v = serde_json::to_value(Params::default()).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("dagger");
        o.remove("max_iterations");
        o.insert("kp".into(), serde_json::json!(60.0));
        let p: Params = serde_json::from_value(v).unwrap();
        assert_eq!(p.dagger, 0);
        assert_eq!(p.max_iterations, 20);
        assert_eq!(p.kp, 60.0);
        let unknown = serde_json::json!({"kp": 1.0, "k_p": 2.0});
        assert!(serde_json::from_value::<Params>(unknown).is_err());
    }

    #[test]
    fn set_validates_and_returns_old() {
        let mut p = Params::default();
        let old = p.set("Kp", &ParamValue::Real(60.0)).unwrap();
        assert_eq!(old, ParamValue::Real(50.0));
        assert_eq!(p.kp, 60.0);
        let e = p
            .set("kp", &ParamValue::Real(-1.0))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("kp") && e.contains("-1") && e.contains("[0, 10000]"),
            "{e}"
        );
        assert_eq!(p.kp, 60.0, "a rejected value changes nothing");
        assert!(p.set("kp", &ParamValue::Real(f64::NAN)).is_err());
        assert!(p.set("samples", &ParamValue::Real(2.5)).is_err());
        assert!(p.set("samples", &ParamValue::Integer(0)).is_err());
        p.set("method", &ParamValue::Choice("mp-pd".into()))
            .unwrap();
        assert_eq!(p.method, Method::MpPd);
        let e = p
            .set("method", &ParamValue::Choice("sgd".into()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("mp-ilqg|ilqg|mp-pd"), "{e}");
        assert_eq!(
            p.get("pretrain_goals").unwrap(),
            ParamValue::Choice("moved".into()),
            "insertions into a moved fixed part by default"
        );
        p.set("pretrain_goals", &ParamValue::Choice("free".into()))
            .unwrap();
        assert_eq!(p.pretrain_goals, fitbench::workbench::PretrainGoals::Free);
        assert_eq!(
            p.method,
            Method::MpPd,
            "a second choice leaves the method be"
        );
        let e = p
            .set("pretrain_goals", &ParamValue::Choice("above".into()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("free|task|moved"), "{e}");
        assert_eq!(
            p.get("dagger").unwrap(),
            ParamValue::Integer(2),
            "two DAgger rounds by default"
        );
        let e = p
            .set("dagger", &ParamValue::Integer(21))
            .unwrap_err()
            .to_string();
        assert!(e.contains("dagger") && e.contains("20"), "{e}");
        let e = p
            .set("gain", &ParamValue::Real(1.0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("gain") && e.contains("kl_step"), "{e}");
        let seed = u64::MAX;
        p.set("seed", &ParamValue::Integer(seed)).unwrap();
        assert_eq!(p.seed, seed);
    }

    #[test]
    fn parse_value_checks_text() {
        let kp = param_info("kp").unwrap();
        assert_eq!(kp.parse_value("75.5").unwrap(), ParamValue::Real(75.5));
        assert!(kp.parse_value("fast").is_err());
        assert!(kp.parse_value("1e5").is_err());
        let s = param_info("samples").unwrap();
        assert_eq!(s.parse_value("7").unwrap(), ParamValue::Integer(7));
        assert!(s.parse_value("7.0").is_err());
        assert!(s.parse_value("101").is_err());
    }
}

/// The built-in peg task's spec (it has no `[gps]` table).
fn peg_spec() -> fitbench::task::TaskSpec {
    fitbench::task::LoadedTask::load_builtin("peg")
        .unwrap()
        .spec
}

/// The built-in peg planned with a short horizon (T = 30 + 10) and 2 samples per iteration, so
/// training is quick; kp 0 keeps it from succeeding in the iterations these tests run.
fn quick_peg_planned(wb: &mut Workbench) {
    wb.apply(Action::LoadTask { task: "peg".into() }).unwrap();
    for (name, v) in [("samples", 2), ("t_traj", 30), ("t_final", 10)] {
        wb.apply(set(name, ParamValue::Integer(v))).unwrap();
    }
    // No gain and no servo: the warm start does not track the plan, so training runs on.
    wb.apply(set("kp", ParamValue::Real(0.0))).unwrap();
    wb.apply(set("servo_omega", ParamValue::Real(0.0))).unwrap();
    wb.apply(Action::Plan).unwrap();
}

/// The outcomes of `history` as JSON, for a bit-for-bit comparison.
fn outcomes(wb: &Workbench) -> Vec<serde_json::Value> {
    wb.history()
        .iter()
        .map(|h| match &h.result {
            Ok(o) => serde_json::to_value(o).unwrap(),
            Err(e) => serde_json::Value::String(e.clone()),
        })
        .collect()
}

#[test]
fn a_cancelled_training_keeps_the_iterations_it_finished_and_replays_them() {
    let mut wb = Workbench::new(3);
    quick_peg_planned(&mut wb);
    // Cancel once the second iteration is reported done: the job stops at its next stop point.
    let h = wb.spawn(Action::ilqg(40));
    let token = h.cancel_token();
    let f = h.wait(&mut |p| {
        if p.phase == "ilqg" && p.done >= 2 && p.train.is_some() {
            token.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    });
    let Action::Ilqg {
        n: 40,
        cancelled_at: Some(at),
    } = *f.action()
    else {
        panic!("recorded as cancelled: {:?}", f.action());
    };
    let Outcome::Trained(t) = wb.finish(f).unwrap() else {
        panic!("a training outcome");
    };
    assert!(t.cancelled);
    assert!(
        (2..40).contains(&t.iterations.len()),
        "{}",
        t.iterations.len()
    );
    assert_eq!(
        t.iterations.len() as u64,
        at,
        "stop point k is before iteration k"
    );
    let kept = wb
        .state()
        .trainer
        .clone()
        .expect("the finished iterations are kept");
    assert_eq!(kept.iterations.len(), t.iterations.len());
    // `ilqg N` continues the kept training.
    wb.apply(Action::ilqg(1)).unwrap();
    assert_eq!(
        wb.state().trainer.as_ref().unwrap().iterations.len(),
        kept.iterations.len() + 1
    );
    // Applied again (as replay does), the recorded actions give the same outcomes bit for bit.
    let mut again = Workbench::new(3);
    for h in wb.history() {
        let _ = again.apply(h.action.clone());
    }
    assert_eq!(outcomes(&wb), outcomes(&again));
}

#[test]
fn train_cancelled_at_a_stop_point_keeps_its_iterations_and_skips_the_executions_again() {
    let mut wb = Workbench::new(3);
    quick_peg_planned(&mut wb);
    let a = Action::Train {
        method: None,
        iterations: None,
        cancelled_at: Some(2),
    };
    assert_eq!(a.to_string(), "train (cancelled)");
    let o = wb.apply(a).unwrap();
    assert!(
        o.summary().contains("cancelled after 2 iterations"),
        "{}",
        o.summary()
    );
    let Outcome::Trained(t) = o else {
        panic!("a training outcome");
    };
    assert!(t.cancelled && !t.success);
    assert_eq!(t.iterations.len(), 2);
    assert_eq!(
        (t.kept.repeats, t.kept.repeat_successes),
        (0, 0),
        "not executed again"
    );
    assert!(t.kept.polish.is_none());
    // Cancelled before its first iteration, a job keeps nothing.
    let e = wb
        .apply(Action::Ilqg {
            n: 5,
            cancelled_at: Some(0),
        })
        .unwrap_err();
    assert!(matches!(e, WorkbenchError::Cancelled { .. }), "{e}");
    assert_eq!(wb.state().trainer.as_ref().unwrap().iterations.len(), 2);
}

#[test]
fn a_plan_whose_inputs_changed_is_stale_and_the_actions_that_need_it_say_so() {
    let mut wb = Workbench::new(3);
    quick_peg_planned(&mut wb);
    assert_eq!(wb.state().plan_stale(), None);
    // A parameter the plan does not read keeps it current.
    wb.apply(set("kd", ParamValue::Real(8.0))).unwrap();
    assert!(wb.state().plan.is_some());
    assert_eq!(wb.state().plan_stale(), None);
    // One it reads makes it stale, and says what changed.
    wb.apply(set("t_final", ParamValue::Integer(12))).unwrap();
    wb.apply(Action::SetStart {
        start: "hard".into(),
    })
    .unwrap();
    assert!(wb.state().plan.is_some(), "kept, marked stale");
    let why = wb.state().plan_stale().expect("stale");
    assert_eq!(why, "start easy -> hard, t_final 10 -> 12");
    for a in [Action::ilqg(1), Action::Eval] {
        let e = wb.apply(a).unwrap_err();
        assert!(e.is_bad_input());
        let m = e.to_string();
        assert!(
            m.contains("the plan is stale (start easy -> hard, t_final 10 -> 12"),
            "{m}"
        );
        assert!(m.contains("run `plan`"), "{m}");
    }
    // Set back, it is current again.
    wb.apply(set("t_final", ParamValue::Integer(10))).unwrap();
    wb.apply(Action::SetStart {
        start: "easy".into(),
    })
    .unwrap();
    assert_eq!(wb.state().plan_stale(), None);
    // `train` plans again when the plan is stale.
    wb.apply(set("seed", ParamValue::Integer(4))).unwrap();
    assert_eq!(wb.state().plan_stale().as_deref(), Some("seed 3 -> 4"));
    let plans = wb.state().plans;
    wb.apply(Action::train(None, Some(1))).unwrap();
    assert_eq!(wb.state().plans, plans + 1);
    assert_eq!(wb.state().plan_stale(), None);
}

/// A generalization run small enough for a test: three training placements of the quick
/// peg, two iLQG iterations each, no pre-training.
fn quick_generalize(wb: &mut Workbench) {
    quick_peg_planned(wb);
    for (name, v) in [("pretrain", 0), ("max_iterations", 2), ("dagger", 0)] {
        wb.apply(set(name, ParamValue::Integer(v))).unwrap();
    }
}

#[test]
fn a_cancelled_generalization_keeps_its_first_teachers_and_replays_them() {
    let mut wb = Workbench::new(3);
    quick_generalize(&mut wb);
    // Cancel once the first teacher is reported done (the job's own thread reports it, so
    // the cancel lands while the others train).
    let cancel = AtomicBool::new(false);
    let mut maps = Vec::new();
    let mut sink = |p: &Progress| {
        if let Some(m) = &p.map {
            maps.push(
                m.placements
                    .iter()
                    .filter(|q| q.teacher_success.is_some())
                    .count(),
            );
        }
        if p.phase == "ilqg" && p.done >= 1 {
            cancel.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    };
    let action = Action::generalize(3, 1, "attention".into());
    let mut ctx = JobCtx::new(&mut sink, &cancel, action.to_string());
    let done = execute(wb.state().clone(), &action, &mut ctx).unwrap();
    assert!(
        maps.contains(&0) && maps.contains(&1),
        "the map as teachers finish: {maps:?}"
    );
    let recorded = done.recorded(&action);
    let Action::Generalize(GeneralizeJob {
        kept_teachers: Some(kept),
        ..
    }) = &recorded
    else {
        panic!("recorded as cancelled: {recorded:?}");
    };
    assert_eq!(
        recorded.to_string(),
        "generalize train=3 test=1 policy=attention (cancelled)"
    );
    let Outcome::Generalized(r) = done.outcome() else {
        panic!("a generalization outcome");
    };
    let k = kept.len() as u64;
    assert!(
        (1..3).contains(&k),
        "cancelled while teachers trained: {kept:?}"
    );
    let c = r.cancelled.as_ref().expect("a partial report");
    assert_eq!((&c.teachers, r.teacher.total), (kept, k));
    assert!(r.results.is_empty(), "no network trained");
    let trained: Vec<u64> = (0..4)
        .filter(|&i| c.map.placements[i as usize].teacher_success.is_some())
        .collect();
    assert_eq!(&trained, kept, "the map shows the kept teachers");
    assert!(
        done.outcome()
            .summary()
            .contains(&format!("cancelled after {k} training teacher")),
        "{}",
        done.outcome().summary()
    );
    // The recorded action, applied as replay does, gives the same report bit for bit.
    let mut again = Workbench::new(3);
    for h in wb.history() {
        again.apply(h.action.clone()).unwrap();
    }
    let Outcome::Generalized(mut replayed) = again.apply(recorded).unwrap() else {
        panic!("a generalization outcome");
    };
    let mut live = r.clone();
    live.timings = Default::default();
    replayed.timings = Default::default();
    assert_eq!(live, replayed);
}
