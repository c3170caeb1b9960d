//! Property tests of the mission executor: on any valid plan and any input (NaN and
//! infinite altitudes, NaN or backwards time, `MISSION_SET_CURRENT` at random) it never
//! panics, never hangs, and keeps its outputs consistent; a NaN altitude never completes
//! an item that waits for an altitude.

// In `mod mission`, so the filter of `cargo test mission` selects these tests.
mod mission {
    use balloon_flight::mission::item::{cmd, frame};
    use balloon_flight::mission::{
        Executor, ExecutorConfig, MissionItem, MissionLimits, Plan, Step, validate,
    };
    use proptest::prelude::*;
    use proptest::sample::Index;

    /// One mission item of a supported command, with valid parameters for the default limits
    /// (ground 0 m, home 10 m, ceiling 20.5 km). Jump targets are drawn as an [`Index`] and
    /// resolved once the mission length is known.
    #[derive(Debug, Clone)]
    enum Kind {
        Takeoff(f32),
        Waypoint(f32, f32),
        ChangeAltitude(f32, u8),
        LoiterTime(f32, f32),
        LoiterUnlimited(f32),
        Delay(f32),
        ConditionDelay(f32),
        Jump(Index, f32),
        Land(f32),
    }

    fn altitude() -> impl Strategy<Value = f32> {
        0.0f32..20_000.0
    }

    fn optional_altitude() -> impl Strategy<Value = f32> {
        prop_oneof![3 => altitude(), 1 => Just(f32::NAN)]
    }

    fn seconds() -> impl Strategy<Value = f32> {
        prop_oneof![Just(0.0f32), 0.0f32..2000.0]
    }

    fn kind() -> impl Strategy<Value = Kind> {
        prop_oneof![
            altitude().prop_map(Kind::Takeoff),
            (altitude(), prop_oneof![seconds(), Just(f32::NAN)])
                .prop_map(|(a, h)| Kind::Waypoint(a, h)),
            (
                altitude(),
                prop_oneof![Just(frame::GLOBAL), Just(frame::GLOBAL_RELATIVE_ALT)]
            )
                .prop_map(|(a, f)| Kind::ChangeAltitude(a, f)),
            (optional_altitude(), seconds()).prop_map(|(a, t)| Kind::LoiterTime(a, t)),
            optional_altitude().prop_map(Kind::LoiterUnlimited),
            seconds().prop_map(Kind::Delay),
            seconds().prop_map(Kind::ConditionDelay),
            (any::<Index>(), -1i32..4).prop_map(|(i, r)| Kind::Jump(i, r as f32)),
            (0.0f32..500.0).prop_map(Kind::Land),
        ]
    }

    fn to_item(seq: usize, kind: &Kind, count: usize) -> MissionItem {
        let base = MissionItem {
            seq: seq as u16,
            frame: frame::GLOBAL,
            autocontinue: true,
            ..Default::default()
        };
        let (command, param1, param2, z) = match *kind {
            Kind::Takeoff(z) => (cmd::NAV_TAKEOFF, 0.0, 0.0, z),
            Kind::Waypoint(z, hold) => (cmd::NAV_WAYPOINT, hold, 0.0, z),
            Kind::ChangeAltitude(a, f) => (cmd::DO_CHANGE_ALTITUDE, a, f32::from(f), 0.0),
            Kind::LoiterTime(z, t) => (cmd::NAV_LOITER_TIME, t, 0.0, z),
            Kind::LoiterUnlimited(z) => (cmd::NAV_LOITER_UNLIM, 0.0, 0.0, z),
            Kind::Delay(t) => (cmd::NAV_DELAY, t, -1.0, 0.0),
            Kind::ConditionDelay(t) => (cmd::CONDITION_DELAY, t, 0.0, 0.0),
            Kind::Jump(ref target, repeat) => {
                (cmd::DO_JUMP, target.index(count) as f32, repeat, 0.0)
            }
            Kind::Land(z) => (cmd::NAV_LAND, 0.0, 0.0, z),
        };
        MissionItem {
            command,
            param1,
            param2,
            z,
            ..base
        }
    }

    fn plan() -> impl Strategy<Value = Plan> {
        prop::collection::vec(kind(), 0..12).prop_map(|kinds| {
            let items: Vec<MissionItem> = kinds
                .iter()
                .enumerate()
                .map(|(seq, kind)| to_item(seq, kind, kinds.len()))
                .collect();
            validate(&items, &MissionLimits::default()).expect("generated items are valid")
        })
    }

    fn measurement() -> impl Strategy<Value = f64> {
        prop_oneof![
            8 => -100.0f64..21_000.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
        ]
    }

    #[derive(Debug, Clone)]
    enum Op {
        /// Advance time by dt (NaN: a NaN time), then step with altitude and vertical speed.
        Step(f64, f64, f64),
        SetCurrent(u16),
    }

    fn op() -> impl Strategy<Value = Op> {
        let dt = prop_oneof![
            6 => 0.0f64..500.0,
            1 => -50.0f64..0.0,
            1 => Just(f64::NAN),
        ];
        let speed = prop_oneof![4 => -10.0f64..10.0, 2 => -0.4f64..0.4, 1 => Just(f64::NAN)];
        prop_oneof![
            20 => (dt, measurement(), speed).prop_map(|(dt, a, v)| Op::Step(dt, a, v)),
            1 => (0u16..14).prop_map(Op::SetCurrent),
        ]
    }

    /// Items that complete on time alone, without an altitude.
    fn waits_for_time_only(step: &Step) -> bool {
        matches!(
            step,
            Step::Delay { .. }
                | Step::ConditionDelay { .. }
                | Step::LoiterTime {
                    altitude_m: None,
                    ..
                }
        )
    }

    proptest! {
        #[test]
        fn executor_never_panics_and_stays_consistent(plan in plan(), ops in prop::collection::vec(op(), 0..200)) {
            let steps = plan.steps().to_vec();
            let mut executor = Executor::new(plan, ExecutorConfig::default()).unwrap();
            let mut time_s = 0.0;
            for op in ops {
                match op {
                    Op::SetCurrent(seq) => {
                        prop_assert_eq!(executor.set_current(seq).is_ok(), usize::from(seq) < steps.len());
                    }
                    Op::Step(dt, altitude_m, vertical_speed_mps) => {
                        let step_time_s = if dt.is_nan() { f64::NAN } else { time_s + dt };
                        if dt.is_finite() {
                            time_s += dt;
                        }
                        let out = executor.step(step_time_s, altitude_m, vertical_speed_mps);
                        if let Some(target) = out.target_altitude_m {
                            prop_assert!((0.0..=20_500.0).contains(&target), "target {}", target);
                        }
                        prop_assert_eq!(out.finished, out.current_seq.is_none());
                        if let Some(seq) = out.current_seq {
                            prop_assert!(usize::from(seq) < steps.len());
                        }
                        for &seq in &out.reached {
                            let step = &steps[usize::from(seq)];
                            let do_item = matches!(step, Step::ChangeAltitude { .. } | Step::Jump { .. });
                            prop_assert!(!do_item, "DO item reported reached: {:?}", step);
                            let never = matches!(step, Step::LoiterUnlimited { .. });
                            prop_assert!(!never, "unlimited loiter completed");
                            if !altitude_m.is_finite() || !vertical_speed_mps.is_finite() {
                                // Takeoff and Land have no wait after reaching: they complete
                                // only in a step whose altitude reaches them.
                                let zero_wait = matches!(step, Step::Takeoff { .. } | Step::Land { .. });
                                prop_assert!(!zero_wait, "{:?} completed on a non-finite input", step);
                            }
                        }
                    }
                }
            }
        }

        /// Fed nothing but NaN altitudes, the executor never gets past an item that has to reach
        /// an altitude: only pure waits complete.
        #[test]
        fn nan_altitude_never_completes_an_altitude_item(plan in plan(), dts in prop::collection::vec(0.0f64..1000.0, 1..100)) {
            let steps = plan.steps().to_vec();
            let mut executor = Executor::new(plan, ExecutorConfig::default()).unwrap();
            let mut time_s = 0.0;
            for dt in dts {
                time_s += dt;
                let out = executor.step(time_s, f64::NAN, 0.0);
                for &seq in &out.reached {
                    let step = &steps[usize::from(seq)];
                    prop_assert!(waits_for_time_only(step), "{:?} completed on NaN altitudes", step);
                }
            }
        }
    }
}
