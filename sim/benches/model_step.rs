//! Cost of one model step (RK4, four evaluations of the full equations) at the default
//! rate: at float (full envelope, 8-DOF) and in the slack ascent, for both fidelities.
//!
//! Run: `cargo bench -p balloon-sim --bench model_step`. Figures: `docs/performance.md`.

use std::hint::black_box;

use balloon_sim::config::{Config, Fidelity};
use balloon_sim::model::{Actuators, Model, Regime, State};
use criterion::{Criterion, criterion_group, criterion_main};

fn at_float(model: &Model) -> State {
    let cfg = &model.cfg;
    let air = cfg.gas.initial_ballonet_air_kg;
    let h = cfg.masses().float_altitude_m(&cfg.atmosphere, air);
    let mut s = model.initial_state();
    model.place_at(&mut s, h, air);
    model.release(&mut s);
    // Let the pod and the gases settle into their float motion.
    for _ in 0..600 {
        model.step(&mut s, &Actuators::default(), cfg.step_s());
    }
    s
}

fn in_ascent(model: &Model) -> State {
    let mut s = model.initial_state();
    model.release(&mut s);
    // About 5 km up the slack ascent.
    for _ in 0..20_000 {
        model.step(&mut s, &Actuators::default(), model.cfg.step_s());
    }
    assert_eq!(
        model.outputs(&s, &Actuators::default()).regime,
        Regime::Slack
    );
    s
}

fn bench(c: &mut Criterion) {
    for fidelity in [Fidelity::Full8Dof, Fidelity::PointMass] {
        let mut cfg = Config::default();
        cfg.integration.fidelity = fidelity;
        let model = Model::new(&cfg);
        let dt = cfg.step_s();
        let act = Actuators {
            blower_cmd_kgs: 0.1,
        };
        let name = match fidelity {
            Fidelity::Full8Dof => "8dof",
            Fidelity::PointMass => "point_mass",
        };
        for (phase, start) in [("float", at_float(&model)), ("ascent", in_ascent(&model))] {
            c.bench_function(&format!("step/{name}/{phase}"), |b| {
                b.iter(|| {
                    let mut s = start.clone();
                    model.step(black_box(&mut s), black_box(&act), dt);
                    s
                })
            });
        }
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
