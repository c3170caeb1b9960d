//! Fuzz targets: the flight core's sensor check (`Autopilot::on_measurements`, which runs
//! `SensorCheck::check` first) fed random `Measurements`, and the HIL contract decoder
//! (`balloon_hil::decode_datagram` and `SetAssembler::push`) feeding the same core, as the
//! vehicle does (`balloon_autopilot::mav::hil::measurements`).
//!
//! Invariants checked on every sample:
//! - nothing panics;
//! - a rejected sample changes nothing: the estimate (bit for bit), the flight clock, the
//!   sensor check's clock and session are as before it;
//! - an adopted sample's time is the sensor check's clock;
//! - the blower command is finite.

use balloon_autopilot::mav::hil::measurements;
use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::estimator::{Estimate, Measurements};
use balloon_flight::sensor_check::Verdict;
use balloon_flight::vehicle::VehicleParams;
use balloon_fuzz::{ByteReader, ByteWriter, Campaign, mix};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use balloon_hil::{
    SensorSet, SetAssembler, TruthState, decode_datagram, encode_set, sensor_messages,
};

/// Samples fed and samples rejected, per target (0: sensor_check, 1: hil_decode), to show
/// the invariants were exercised.
static FED: [AtomicU64; 2] = [AtomicU64::new(0), AtomicU64::new(0)];
static REJECTED: [AtomicU64; 2] = [AtomicU64::new(0), AtomicU64::new(0)];

fn tally(target: usize, verdict_sig: u64) {
    FED[target].fetch_add(1, Relaxed);
    if verdict_sig >= 10 {
        REJECTED[target].fetch_add(1, Relaxed);
    }
}

fn print_tally(target: usize, name: &str) {
    println!(
        "fuzz target {name}: {} samples fed to the core, {} rejected",
        FED[target].load(Relaxed),
        REJECTED[target].load(Relaxed)
    );
}

/// Sample programs per CI run (each up to [`MAX_STEPS`] samples).
const SENSOR_ITERATIONS: u64 = 40_000;
const MAX_STEPS: usize = 300;
/// HIL datagram streams per CI run.
const HIL_ITERATIONS: u64 = 100_000;

/// One sample of the default configuration 12.3 s into the flight (the HIL golden fixture).
fn base() -> Measurements {
    Measurements {
        time_s: 12.3,
        static_pressure_pa: 101_064.675_681_553_94,
        dp_pa: -1.383_421_720_008_409_1,
        helium_temperature_k: 288.286_850_710_146_84,
        air_temperature_k: 288.159_018_015_266_55,
        ambient_temperature_k: 288.069_841_076_090_03,
        gps_altitude_m: 19.613_302_179_561_597,
        gps_velocity_down_mps: -1.654_616_777_701_553_7,
        blower_flow_kgs: 0.204_267_848_629_262_3,
        gnss_fix_age_s: 0.0,
        gps_horizontal: None,
    }
}

const INTERESTING_F64: [f64; 14] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    -1.0,
    1e300,
    -1e300,
    f64::MIN_POSITIVE,
    5e-324,
    1e9,
    4e9,
    f64::MAX,
    f64::MIN,
];

fn field(m: &mut Measurements, k: u8) -> &mut f64 {
    match k % 9 {
        0 => &mut m.time_s,
        1 => &mut m.static_pressure_pa,
        2 => &mut m.dp_pa,
        3 => &mut m.helium_temperature_k,
        4 => &mut m.air_temperature_k,
        5 => &mut m.ambient_temperature_k,
        6 => &mut m.gps_altitude_m,
        7 => &mut m.gps_velocity_down_mps,
        _ => &mut m.blower_flow_kgs,
    }
}

/// A state of the core that a rejected sample must leave alone.
#[derive(Debug)]
struct Snapshot {
    estimate: Option<Estimate>,
    time_bits: u64,
    check_time: Option<u64>,
    session: u32,
}

fn snapshot(ap: &Autopilot) -> Snapshot {
    Snapshot {
        estimate: ap.estimate().copied(),
        time_bits: ap.time_s().to_bits(),
        check_time: ap.sensor_check().time_s().map(f64::to_bits),
        session: ap.sensor_check().session(),
    }
}

impl PartialEq for Snapshot {
    fn eq(&self, other: &Self) -> bool {
        // Debug text compares NaN fields as equal, which `PartialEq` would not.
        let same_estimate = self.estimate == other.estimate
            || format!("{:?}", self.estimate) == format!("{:?}", other.estimate);
        same_estimate
            && self.time_bits == other.time_bits
            && self.check_time == other.check_time
            && self.session == other.session
    }
}

/// Feeds one sample and checks the invariants; returns a signature of the verdict.
fn feed(ap: &mut Autopilot, m: &Measurements) -> u64 {
    let before = snapshot(ap);
    let cmd = ap.on_measurements(m);
    assert!(
        cmd.blower_cmd_kgs.is_finite(),
        "blower command {} after {m:?}",
        cmd.blower_cmd_kgs
    );
    match ap.last_sample() {
        Some(Verdict::Rejected(r)) => {
            assert_eq!(
                snapshot(ap),
                before,
                "a rejected sample ({:?}) changed the core: {m:?}",
                r.reason
            );
            10 + r.reason as u64
        }
        Some(v) => {
            assert_eq!(
                ap.sensor_check().time_s().map(f64::to_bits),
                Some(m.time_s.to_bits()),
                "an adopted sample ({v:?}) is not the clock"
            );
            match v {
                Verdict::Adopted => 1,
                Verdict::Repeat => 2,
                _ => 3,
            }
        }
        None => panic!("no verdict after a sample"),
    }
}

fn run_samples(input: &[u8]) -> u64 {
    let mut r = ByteReader::new(input);
    let mut ap = Autopilot::new(VehicleParams::default(), Settings::default());
    let mut m = base();
    let mut sig = 0u64;
    for _ in 0..MAX_STEPS {
        if r.is_empty() {
            break;
        }
        let op = r.u8();
        let mut sample = m;
        match op % 16 {
            // A normal step: 0.1 s, a small climb or descent with a consistent pressure.
            0..=7 => {
                let dz = (f64::from(r.u8()) - 128.0) * 0.01;
                m.time_s += 0.1;
                m.gps_altitude_m += dz;
                m.static_pressure_pa *= (-dz / 8_434.0).exp();
                m.gps_velocity_down_mps = -dz / 0.1;
                m.dp_pa += (f64::from(r.u8()) - 128.0) * 0.01;
                sample = m;
            }
            // A resend.
            8 => {}
            // A time step chosen from the edges.
            9 => {
                let dt = [
                    -0.1,
                    0.0,
                    1e-9,
                    0.5,
                    1.0,
                    2.0,
                    10.0,
                    60.0,
                    3_600.0,
                    1e6,
                    -1e6,
                    1e12,
                    f64::NAN,
                    f64::INFINITY,
                ][usize::from(r.u8()) % 14];
                m.time_s += dt;
                sample = m;
            }
            // One field of this sample only to an interesting value.
            10 => {
                let k = r.u8();
                *field(&mut sample, k) = INTERESTING_F64[usize::from(r.u8()) % 14];
            }
            // One field of this sample only to raw bits.
            11 => {
                let k = r.u8();
                *field(&mut sample, k) = r.f64();
            }
            // A one-sample spike of altitude or pressure.
            12 => {
                m.time_s += 0.1;
                sample = m;
                let k = r.u8();
                let d = f64::from(r.u8()) * 50.0;
                if k & 1 == 0 {
                    sample.gps_altitude_m += d;
                } else {
                    sample.static_pressure_pa -= d * 10.0;
                }
            }
            // A restarted sensor clock.
            13 => {
                m.time_s = f64::from(r.u8()) * 0.1;
                sample = m;
            }
            // A lasting step of one field (the sensor really changed).
            14 => {
                m.time_s += 0.1;
                let k = 1 + r.u8() % 8;
                *field(&mut m, k) *= 1.0 + (f64::from(r.u8()) - 128.0) / 256.0;
                sample = m;
            }
            // A fast climb: 20 m per sample.
            _ => {
                m.time_s += 0.1;
                m.gps_altitude_m += 20.0;
                m.static_pressure_pa *= (-20.0f64 / 8_434.0).exp();
                sample = m;
            }
        }
        let v = feed(&mut ap, &sample);
        tally(0, v);
        sig = mix(sig, v);
    }
    sig
}

fn sample_seeds() -> Vec<Vec<u8>> {
    let mut seeds = vec![vec![0u8; 400], vec![0x80u8; 400], (0..=255u8).collect()];
    let mut w = ByteWriter::default();
    for i in 0..200u8 {
        w.u8(i % 8).u8(200).u8(128);
    }
    seeds.push(w.bytes);
    seeds
}

#[test]
fn fuzz_sensor_check() {
    Campaign::new("sensor_check", SENSOR_ITERATIONS)
        .seeds(sample_seeds())
        .max_len(1200)
        .run(run_samples);
    print_tally(0, "sensor_check");
}

/// A set of the HIL contract at time `t` s, at altitude `alt` m.
fn set_at(t: f64, alt: f64) -> (SensorSet, TruthState) {
    let b = base();
    let sensors = SensorSet {
        time_us: balloon_hil::time_usec(t),
        static_pressure_pa: b.static_pressure_pa * (-(alt - b.gps_altitude_m) / 8_434.0).exp(),
        dp_pa: b.dp_pa,
        ambient_temperature_k: b.ambient_temperature_k,
        helium_temperature_k: b.helium_temperature_k,
        air_temperature_k: b.air_temperature_k,
        blower_flow_kgs: b.blower_flow_kgs,
        cable_tension_n: 297.2,
        pod_theta_rad: -0.0019,
        pod_phi_rad: 0.0126,
        latitude_deg: 40.000_055,
        longitude_deg: 116.000_288,
        gps_altitude_m: alt,
        gps_velocity_ned_mps: [0.65, 3.18, -1.65],
        gnss_fix: true,
        imu: None,
        utc_unix_us: None,
        battery: None,
    };
    let truth = TruthState {
        attitude_quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        body_rates_rps: [0.0; 3],
        altitude_m: alt,
        velocity_ned_mps: [0.65, 3.18, -1.65],
        latitude_deg: 40.000_055,
        longitude_deg: 116.000_288,
    };
    (sensors, truth)
}

fn hil_seeds() -> Vec<Vec<u8>> {
    let mut seq = 0u8;
    let mut seeds = Vec::new();
    let mut stream = Vec::new();
    for i in 0..8 {
        let (s, t) = set_at(12.3 + 0.1 * f64::from(i), 19.6 + 0.2 * f64::from(i));
        let datagram = encode_set(&sensor_messages(&s, &t), &mut seq);
        stream.extend_from_slice(&datagram);
        seeds.push(datagram);
    }
    seeds.push(stream);
    seeds
}

fn run_hil(stream: &[u8]) -> u64 {
    let mut ap = Autopilot::new(VehicleParams::default(), Settings::default());
    let mut assembler = SetAssembler::new();
    let msgs = decode_datagram(stream);
    let mut sig = msgs.len() as u64;
    for msg in &msgs {
        if let Some(set) = assembler.push(msg) {
            assert_eq!(
                set.time_s.to_bits(),
                (set.time_usec as f64 / 1e6).to_bits(),
                "set time is not its time_usec"
            );
            let v = feed(&mut ap, &measurements(&set));
            tally(1, v);
            sig = mix(sig, v);
        }
    }
    sig
}

#[test]
fn fuzz_hil_decode() {
    Campaign::new("hil_decode", HIL_ITERATIONS)
        .seeds(hil_seeds())
        .max_len(3000)
        .run(run_hil);
    print_tally(1, "hil_decode");
}
