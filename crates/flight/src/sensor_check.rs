//! Sensor trust: every sample from the sensor link is checked before the flight core adopts
//! it, so that no single frame (nor a restarted sensor clock) can derail the flight.
//!
//! [`SensorCheck::check`] classifies one [`Measurements`] as adopted, a repeat, the first
//! sample of a new sensor session, or rejected with a [`RejectReason`]. A rejected sample is
//! never adopted: it does not move the flight clock, the estimator, the controller or any
//! other state of the autopilot; it is counted per reason and its last occurrence kept.
//!
//! Rules, in order (the first that fails names the rejection; one reason per sample):
//! 1. **Time plausible** (`TimeImplausible`): finite, at least 0 and at most
//!    [`MAX_TIME_S`]. Such a sample never starts a new session.
//! 2. **Time continues the session** (`TimeBackwards`, `TimeJump`): the step from the last
//!    adopted sample is in `[0, MAX_STEP_S]`. A step of exactly 0 is a resend (a lockstep
//!    simulator resends an unanswered set with the same time): a [`Verdict::Repeat`], passed
//!    on so that it is answered, and adopted as nothing new. A sample rejected here is a
//!    candidate for a new session (below).
//! 3. **Readings in their physical ranges** ([`SensorLimits`]; NaN and infinities fail):
//!    static pressure, envelope pressure difference, the three temperatures, GNSS altitude,
//!    GNSS vertical speed, blower flow.
//! 4. **Readings consistent with their recent history** (`StaticPressureJump`,
//!    `GnssAltitudeJump`): the change of static pressure and of GNSS altitude since the last
//!    adopted sample must be reachable at [`MAX_VERTICAL_SPEED_MPS`] over the time step,
//!    plus a noise allowance. A sample consistent with the previous sample that passed rules
//!    1-3 (even if that one was rejected here) is accepted too: a one-sample spike is
//!    rejected and the sample after it is adopted, while a sensor that really stepped is
//!    followed from its second sample instead of being locked out.
//!
//! **New session.** [`SESSION_SAMPLES`] consecutive samples that each fail rule 2 against
//! the current session but pass rules 1 and 3, and whose times are consistent among
//! themselves (each step from the previous in `(0, MAX_STEP_S]`; a resend neither extends
//! nor breaks the chain), are a new sensor session: the last of them is adopted as its first
//! sample ([`Verdict::NewSession`]). Any sample that continues the current session in time
//! breaks the chain, so a single frame far ahead or far behind is rejected and the next
//! good frame continues the old session. The history of rule 4 restarts with the new
//! session. What the autopilot keeps and resets is stated in `autopilot.rs`.
//!
//! **Failsafe.** [`FAILSAFE_REJECTIONS`] rejected samples in a row ([`SensorCheck::in_failsafe`])
//! mean the sensors are no better than a lost link: the autopilot stops the blower until a
//! sample is adopted (without this, a sensor stuck out of range would hold the last command
//! for the rest of the flight, as a frozen clock did).
//!
//! **Health.** A sensor is unhealthy ([`SensorCheck::healthy`]) before the first adopted
//! sample, in the failsafe, and for [`HEALTH_HOLD_S`] of flight time after a rejection that
//! blames it or the clock.
//!
//! **Reporting.** [`SensorCheck::take_rejections`] returns at most one [`RejectionReport`]
//! per reason (count since the last call, total, the last one), so the vehicle can send
//! them at whatever rate it likes without flooding STATUSTEXT.
//!
//! Known limitations:
//! - A sample is rejected whole, as the estimator already did for a NaN: one broken sensor
//!   reading out of range stops the estimate, and after [`FAILSAFE_REJECTIONS`] samples the
//!   blower. A GNSS receiver without a fix is not broken: the sample says so
//!   ([`Measurements::gnss_fix_age_s`]), its GNSS fields hold the last fix, and the
//!   estimator flies on the barometer (the GNSS failsafe, `crate::failsafe`). The GNSS jump
//!   rule compares fixes over the time between the fixes, so the first fix after an outage
//!   is not a jump.
//! - A new session whose clock starts just after the old one's last time (within
//!   [`MAX_STEP_S`] ahead) cannot be told from a continuation: it is continued, and the
//!   altitude filter follows the new GNSS readings at its own pace.
//! - The failsafe counts samples, not seconds (the clock is what is in doubt): 20 samples
//!   are 2 s at the simulator's 10 Hz, longer at a slower sensor rate.

use serde::Serialize;

use crate::estimator::Measurements;
use crate::vehicle::VehicleParams;

/// Latest plausible sensor time, s. 1e10 s is 317 years: any boot-time or Unix-epoch clock
/// is below it, and `u64::MAX` microseconds (1.8e13 s, an all-ones `time_usec`) is far above.
pub const MAX_TIME_S: f64 = 1.0e10;
/// Largest time step between two samples of one session, s. 30 times the vehicle's 2 s
/// link-loss timeout (an outage that long has already stopped the blower as a lost link,
/// and the data after a longer one starts a new session within [`SESSION_SAMPLES`]), and
/// far below a flight (hours): a frame 10^6 s ahead, or a clock restarted at 0 after a
/// minute of flight, is never taken as the next sample.
pub const MAX_STEP_S: f64 = 60.0;
/// Consecutive consistent samples that make a new sensor session. 5 samples are 0.5 s at
/// the simulator's 10 Hz ("at once" next to the 1 s control period), and no fault seen on
/// the link forges 5 consecutive frames with a coherent clock of their own.
pub const SESSION_SAMPLES: u32 = 5;
/// Rejected samples in a row that put the autopilot in the sensor failsafe. 20 samples are
/// 2 s at 10 Hz, the vehicle's link-loss timeout: a stream of nothing but rejected data is
/// no better than no data.
pub const FAILSAFE_REJECTIONS: u32 = 20;
/// Flight time a sensor stays unhealthy after a rejection that blames it, s: long enough
/// for a single rejected frame to show in several 1 Hz SYS_STATUS messages.
pub const HEALTH_HOLD_S: f64 = 10.0;
/// Fastest vertical speed any reading may imply, m/s: this balloon moves a few m/s on its
/// envelope and a payload falling through the stratosphere stays below it; the HIL wire
/// carries +-327 m/s (i16 cm/s), so a saturated value fails.
pub const MAX_VERTICAL_SPEED_MPS: f64 = 200.0;
/// Smallest pressure scale height `R T / g` the static-pressure jump rule assumes, m:
/// 6.3 km at the 216 K of the lower stratosphere; 4 km is air at 137 K, colder than any air
/// the balloon flies in.
pub const MIN_SCALE_HEIGHT_M: f64 = 4_000.0;
/// Static-pressure change allowed on top of the vertical-speed bound, Pa: 25 sigma of the
/// 2 Pa noise of a flight barometer.
pub const STATIC_PRESSURE_JUMP_ALLOWANCE_PA: f64 = 50.0;
/// GNSS altitude change allowed on top of the vertical-speed bound, m: 33 sigma of the 3 m
/// GNSS altitude noise; multipath jumps of tens of metres pass and are left to the filter.
pub const GNSS_ALTITUDE_JUMP_ALLOWANCE_M: f64 = 100.0;

/// The physical ranges of the readings (inclusive), with why.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SensorLimits {
    /// Ambient static pressure, Pa. 20 Pa is the standard atmosphere at ~60 km, above the
    /// balloon altitude record (53 km; this one floats near 20 km, 5.5 kPa): less is an
    /// unplugged or broken sensor. 115 kPa is above the highest sea-level pressure ever
    /// recorded (108.4 kPa) plus the Dead Sea's depth.
    pub static_pressure_range_pa: (f64, f64),
    /// Envelope pressure difference, Pa: `[-limit, 20 x limit]` of the design limit. A slack
    /// envelope reads 0 +- noise and cannot hold an under-pressure; a film rated for the
    /// limit bursts at a small multiple of it (1.6 x in the simulator), so far above means a
    /// broken sensor. The range is wide on purpose: a true high reading must reach the
    /// envelope protection.
    pub dp_range_pa: (f64, f64),
    /// Helium, ballonet air and ambient temperatures, K. The coldest air on the way (the
    /// tropical tropopause, polar winter stratosphere) is ~180 K; sun-heated gas on a hot
    /// launch pad stays below ~360 K.
    pub temperature_range_k: (f64, f64),
    /// GNSS altitude, m AMSL: below the lowest land (-430 m) with the geoid offset, above
    /// the balloon altitude record.
    pub gps_altitude_range_m: (f64, f64),
    /// Largest |GNSS vertical speed|, m/s ([`MAX_VERTICAL_SPEED_MPS`]).
    pub max_abs_vertical_speed_mps: f64,
    /// Largest |blower flow|, kg/s: 4 x the blower's rating. The meter cannot read much
    /// more than the blower moves; 4 x leaves room for a calibration error and for a rating
    /// parameter set below the real blower.
    pub max_abs_blower_flow_kgs: f64,
}

impl SensorLimits {
    /// The ranges for a vehicle (the ones that scale with its envelope and blower).
    pub fn for_vehicle(params: &VehicleParams) -> Self {
        Self {
            static_pressure_range_pa: (20.0, 115_000.0),
            dp_range_pa: (-params.dp_limit_pa, 20.0 * params.dp_limit_pa),
            temperature_range_k: (150.0, 400.0),
            gps_altitude_range_m: (-1_000.0, 60_000.0),
            max_abs_vertical_speed_mps: MAX_VERTICAL_SPEED_MPS,
            max_abs_blower_flow_kgs: 4.0 * params.blower_max_flow_kgs,
        }
    }
}

/// The sensor a rejection blames (for the health bits of SYS_STATUS).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Sensor {
    /// The sample's time: blames every sensor.
    Clock,
    StaticPressure,
    DiffPressure,
    Temperature,
    Gnss,
    BlowerFlow,
}

impl Sensor {
    pub const ALL: [Self; 6] = [
        Self::Clock,
        Self::StaticPressure,
        Self::DiffPressure,
        Self::Temperature,
        Self::Gnss,
        Self::BlowerFlow,
    ];

    fn index(self) -> usize {
        self as usize
    }
}

/// Why a sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RejectReason {
    /// Time not finite, negative or beyond [`MAX_TIME_S`] (value: the time, s).
    TimeImplausible,
    /// Time behind the last adopted sample (value: the step, s).
    TimeBackwards,
    /// Time more than [`MAX_STEP_S`] ahead of the last adopted sample (value: the step, s).
    TimeJump,
    /// Static pressure out of range (value: Pa).
    StaticPressureRange,
    /// Envelope pressure difference out of range (value: Pa).
    DpRange,
    /// A temperature out of range (value: K).
    TemperatureRange,
    /// GNSS altitude out of range (value: m).
    GnssAltitudeRange,
    /// GNSS vertical speed out of range (value: m/s, positive down).
    GnssVerticalSpeedRange,
    /// Blower flow out of range (value: kg/s).
    BlowerFlowRange,
    /// Static pressure changed faster than any vertical speed explains (value: change, Pa).
    StaticPressureJump,
    /// GNSS altitude changed faster than any vertical speed explains (value: change, m).
    GnssAltitudeJump,
}

impl RejectReason {
    /// Every reason, in rule order.
    pub const ALL: [Self; 11] = [
        Self::TimeImplausible,
        Self::TimeBackwards,
        Self::TimeJump,
        Self::StaticPressureRange,
        Self::DpRange,
        Self::TemperatureRange,
        Self::GnssAltitudeRange,
        Self::GnssVerticalSpeedRange,
        Self::BlowerFlowRange,
        Self::StaticPressureJump,
        Self::GnssAltitudeJump,
    ];

    fn index(self) -> usize {
        self as usize
    }

    /// Operator text (STATUSTEXT is 50 characters: keep it short).
    pub fn describe(self) -> &'static str {
        match self {
            Self::TimeImplausible => "implausible time",
            Self::TimeBackwards => "time went backwards",
            Self::TimeJump => "time jumped ahead",
            Self::StaticPressureRange => "static pressure out of range",
            Self::DpRange => "envelope dp out of range",
            Self::TemperatureRange => "temperature out of range",
            Self::GnssAltitudeRange => "GNSS altitude out of range",
            Self::GnssVerticalSpeedRange => "GNSS vert. speed out of range",
            Self::BlowerFlowRange => "blower flow out of range",
            Self::StaticPressureJump => "static pressure jump",
            Self::GnssAltitudeJump => "GNSS altitude jump",
        }
    }

    /// The unit of [`Rejection::value`].
    pub fn unit(self) -> &'static str {
        match self {
            Self::TimeImplausible | Self::TimeBackwards | Self::TimeJump => "s",
            Self::StaticPressureRange | Self::DpRange | Self::StaticPressureJump => "Pa",
            Self::TemperatureRange => "K",
            Self::GnssAltitudeRange | Self::GnssAltitudeJump => "m",
            Self::GnssVerticalSpeedRange => "m/s",
            Self::BlowerFlowRange => "kg/s",
        }
    }

    /// The sensor it blames.
    pub fn sensor(self) -> Sensor {
        match self {
            Self::TimeImplausible | Self::TimeBackwards | Self::TimeJump => Sensor::Clock,
            Self::StaticPressureRange | Self::StaticPressureJump => Sensor::StaticPressure,
            Self::DpRange => Sensor::DiffPressure,
            Self::TemperatureRange => Sensor::Temperature,
            Self::GnssAltitudeRange | Self::GnssVerticalSpeedRange | Self::GnssAltitudeJump => {
                Sensor::Gnss
            }
            Self::BlowerFlowRange => Sensor::BlowerFlow,
        }
    }
}

const REASONS: usize = RejectReason::ALL.len();

/// One rejected sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rejection {
    pub reason: RejectReason,
    /// The offending value, in [`RejectReason::unit`] (for a time step: the step).
    pub value: f64,
    /// The sample's own time, s (as received, not adopted).
    pub sample_time_s: f64,
}

/// What [`SensorCheck::check`] made of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// A new sample of the current session (or the very first one).
    Adopted,
    /// The same time as the last adopted sample (a resend): nothing new to adopt.
    Repeat,
    /// The first sample of a new sensor session; `previous_s` was the last adopted time of
    /// the one it replaces.
    NewSession {
        previous_s: f64,
    },
    Rejected(Rejection),
}

impl Verdict {
    /// Whether the sample's time is now the flight clock.
    pub fn adopted(&self) -> bool {
        !matches!(self, Self::Rejected(_))
    }
}

/// The rejections of one reason since the last [`SensorCheck::take_rejections`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RejectionReport {
    pub reason: RejectReason,
    /// Samples rejected for this reason since the last take.
    pub count: u64,
    /// Samples rejected for this reason since the start.
    pub total: u64,
    /// The latest of them.
    pub last: Rejection,
}

impl std::fmt::Display for RejectionReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Sensor: {} rejected x{} ({:.3} {})",
            self.reason.describe(),
            self.count,
            self.last.value,
            self.reason.unit()
        )
    }
}

/// The readings the history rule compares with.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reference {
    time_s: f64,
    static_pressure_pa: f64,
    gps_altitude_m: f64,
    /// When the GNSS fix of `gps_altitude_m` was taken, s (`time_s` minus its age).
    gnss_fix_time_s: f64,
}

impl Reference {
    fn of(m: &Measurements) -> Self {
        Self {
            time_s: m.time_s,
            static_pressure_pa: m.static_pressure_pa,
            gps_altitude_m: m.gps_altitude_m,
            gnss_fix_time_s: m.time_s - m.gnss_fix_age_s,
        }
    }

    /// Rule 4 against this reference: the first reading that moved too far, with the change.
    fn inconsistency(&self, m: &Measurements) -> Option<(RejectReason, f64)> {
        let dt = (m.time_s - self.time_s).abs();
        let climb_m = MAX_VERTICAL_SPEED_MPS * dt;
        let dp = m.static_pressure_pa - self.static_pressure_pa;
        let dp_max = self.static_pressure_pa * (climb_m / MIN_SCALE_HEIGHT_M).exp_m1()
            + STATIC_PRESSURE_JUMP_ALLOWANCE_PA;
        if dp.abs() > dp_max {
            return Some((RejectReason::StaticPressureJump, dp));
        }
        // GNSS altitudes are compared over the time between their fixes: a receiver that
        // held its last fix through an outage may return far from it. No fix: no check.
        let fix_dt = (m.time_s - m.gnss_fix_age_s - self.gnss_fix_time_s).abs();
        let gnss_climb_m = if fix_dt.is_finite() {
            MAX_VERTICAL_SPEED_MPS * fix_dt
        } else {
            f64::INFINITY
        };
        let dh = m.gps_altitude_m - self.gps_altitude_m;
        if dh.abs() > gnss_climb_m + GNSS_ALTITUDE_JUMP_ALLOWANCE_M {
            return Some((RejectReason::GnssAltitudeJump, dh));
        }
        None
    }
}

/// A chain of samples that may become a new session.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Candidate {
    last_time_s: f64,
    samples: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Pending {
    count: u64,
    last: Option<Rejection>,
}

/// The sensor check (see the module doc). Pure: time comes in with the samples.
#[derive(Debug, Clone)]
pub struct SensorCheck {
    limits: SensorLimits,
    /// Time of the last adopted sample of the current session, s: the flight clock.
    last_time_s: Option<f64>,
    /// The last adopted readings.
    adopted: Option<Reference>,
    /// The last readings that passed rules 1-3 (adopted or rejected by rule 4).
    seen: Option<Reference>,
    candidate: Option<Candidate>,
    session: u32,
    consecutive_rejected: u32,
    totals: [u64; REASONS],
    pending: [Pending; REASONS],
    last_rejection: Option<Rejection>,
    /// Flight clock at the last rejection blaming each [`Sensor`], s.
    rejected_at_s: [Option<f64>; Sensor::ALL.len()],
    last_verdict: Option<Verdict>,
}

impl SensorCheck {
    pub fn new(limits: SensorLimits) -> Self {
        Self {
            limits,
            last_time_s: None,
            adopted: None,
            seen: None,
            candidate: None,
            session: 0,
            consecutive_rejected: 0,
            totals: [0; REASONS],
            pending: [Pending::default(); REASONS],
            last_rejection: None,
            rejected_at_s: [None; Sensor::ALL.len()],
            last_verdict: None,
        }
    }

    pub fn limits(&self) -> &SensorLimits {
        &self.limits
    }

    /// Replaces the ranges (the vehicle parameters changed).
    pub fn set_limits(&mut self, limits: SensorLimits) {
        self.limits = limits;
    }

    /// Checks one sample and records the verdict.
    pub fn check(&mut self, m: &Measurements) -> Verdict {
        let verdict = self.classify(m);
        self.record(m, verdict);
        verdict
    }

    fn classify(&mut self, m: &Measurements) -> Verdict {
        let t = m.time_s;
        let reject = |reason, value| {
            Verdict::Rejected(Rejection {
                reason,
                value,
                sample_time_s: t,
            })
        };
        // Rule 1.
        if !(t.is_finite() && (0.0..=MAX_TIME_S).contains(&t)) {
            return reject(RejectReason::TimeImplausible, t);
        }
        let range = self.range_rule(m);
        let Some(last_s) = self.last_time_s else {
            return range.map_or(Verdict::Adopted, |(r, v)| reject(r, v));
        };
        // Rule 2, and the new-session chain.
        let step = t - last_s;
        if !(0.0..=MAX_STEP_S).contains(&step) {
            if range.is_none() && self.extend_candidate(t) {
                return Verdict::NewSession { previous_s: last_s };
            }
            let reason = if step < 0.0 {
                RejectReason::TimeBackwards
            } else {
                RejectReason::TimeJump
            };
            return reject(reason, step);
        }
        // The current session is alive: no chain survives it.
        self.candidate = None;
        // Rule 3.
        if let Some((r, v)) = range {
            return reject(r, v);
        }
        // Rule 4: consistent with the last adopted readings, or with the last seen ones.
        if let Some(a) = self.adopted
            && let Some((r, v)) = a.inconsistency(m)
            && self.seen.is_none_or(|s| s.inconsistency(m).is_some())
        {
            return reject(r, v);
        }
        if step == 0.0 {
            Verdict::Repeat
        } else {
            Verdict::Adopted
        }
    }

    /// Rule 3: the first reading out of its range, with its value.
    fn range_rule(&self, m: &Measurements) -> Option<(RejectReason, f64)> {
        let l = &self.limits;
        let within = |v: f64, (lo, hi): (f64, f64)| v >= lo && v <= hi;
        let checks = [
            (
                RejectReason::StaticPressureRange,
                m.static_pressure_pa,
                l.static_pressure_range_pa,
            ),
            (RejectReason::DpRange, m.dp_pa, l.dp_range_pa),
            (
                RejectReason::TemperatureRange,
                m.helium_temperature_k,
                l.temperature_range_k,
            ),
            (
                RejectReason::TemperatureRange,
                m.air_temperature_k,
                l.temperature_range_k,
            ),
            (
                RejectReason::TemperatureRange,
                m.ambient_temperature_k,
                l.temperature_range_k,
            ),
            (
                RejectReason::GnssAltitudeRange,
                m.gps_altitude_m,
                l.gps_altitude_range_m,
            ),
            (
                RejectReason::GnssVerticalSpeedRange,
                m.gps_velocity_down_mps,
                (-l.max_abs_vertical_speed_mps, l.max_abs_vertical_speed_mps),
            ),
            (
                RejectReason::BlowerFlowRange,
                m.blower_flow_kgs,
                (-l.max_abs_blower_flow_kgs, l.max_abs_blower_flow_kgs),
            ),
        ];
        checks
            .into_iter()
            .find(|&(_, v, range)| !within(v, range))
            .map(|(r, v, _)| (r, v))
    }

    /// Adds a sample at `t` to the new-session chain; true when the chain is complete.
    fn extend_candidate(&mut self, t: f64) -> bool {
        let c = match self.candidate {
            Some(c) if t == c.last_time_s => c, // a resend: neither extends nor breaks
            Some(c) if t > c.last_time_s && t - c.last_time_s <= MAX_STEP_S => Candidate {
                last_time_s: t,
                samples: c.samples + 1,
            },
            _ => Candidate {
                last_time_s: t,
                samples: 1,
            },
        };
        if c.samples >= SESSION_SAMPLES {
            self.candidate = None;
            true
        } else {
            self.candidate = Some(c);
            false
        }
    }

    fn record(&mut self, m: &Measurements, verdict: Verdict) {
        self.last_verdict = Some(verdict);
        match verdict {
            Verdict::Adopted | Verdict::Repeat => {
                self.adopt(m);
            }
            Verdict::NewSession { previous_s } => {
                // The health timers move to the new clock as if its first sample came right
                // after the last one of the old session; the chain's rejections are "now".
                let offset_s = m.time_s - previous_s;
                for at in self.rejected_at_s.iter_mut().flatten() {
                    *at += offset_s;
                }
                self.session += 1;
                self.adopted = None;
                self.seen = None;
                self.adopt(m);
            }
            Verdict::Rejected(r) => {
                let i = r.reason.index();
                self.totals[i] += 1;
                self.pending[i].count += 1;
                self.pending[i].last = Some(r);
                self.last_rejection = Some(r);
                self.consecutive_rejected = self.consecutive_rejected.saturating_add(1);
                if let Some(now) = self.last_time_s {
                    self.rejected_at_s[r.reason.sensor().index()] = Some(now);
                }
                if matches!(
                    r.reason,
                    RejectReason::StaticPressureJump | RejectReason::GnssAltitudeJump
                ) {
                    self.seen = Some(Reference::of(m));
                }
            }
        }
    }

    fn adopt(&mut self, m: &Measurements) {
        self.last_time_s = Some(m.time_s);
        self.adopted = Some(Reference::of(m));
        self.seen = self.adopted;
        self.consecutive_rejected = 0;
    }

    // ---- Status ----
    /// The flight clock: the time of the last adopted sample, s.
    pub fn time_s(&self) -> Option<f64> {
        self.last_time_s
    }

    /// What the last sample was found to be (`None` before any).
    pub fn last_verdict(&self) -> Option<Verdict> {
        self.last_verdict
    }

    /// Sensor sessions started after the first (0 while the first session runs).
    pub fn session(&self) -> u32 {
        self.session
    }

    /// Samples rejected for `reason` since the start.
    pub fn count(&self, reason: RejectReason) -> u64 {
        self.totals[reason.index()]
    }

    /// Samples rejected for any reason since the start.
    pub fn total_rejected(&self) -> u64 {
        self.totals.iter().sum()
    }

    /// The latest rejection.
    pub fn last_rejection(&self) -> Option<Rejection> {
        self.last_rejection
    }

    /// Rejected samples since the last adopted one.
    pub fn consecutive_rejected(&self) -> u32 {
        self.consecutive_rejected
    }

    /// [`FAILSAFE_REJECTIONS`] or more samples rejected in a row.
    pub fn in_failsafe(&self) -> bool {
        self.consecutive_rejected >= FAILSAFE_REJECTIONS
    }

    /// Whether `sensor` is trusted now (see the module doc). For [`Sensor::Clock`]: the
    /// time base only.
    pub fn healthy(&self, sensor: Sensor) -> bool {
        let Some(now) = self.last_time_s else {
            return false;
        };
        let recent =
            |s: Sensor| self.rejected_at_s[s.index()].is_some_and(|at| now - at < HEALTH_HOLD_S);
        !self.in_failsafe() && !recent(Sensor::Clock) && !recent(sensor)
    }

    /// Every sensor trusted now.
    pub fn all_healthy(&self) -> bool {
        Sensor::ALL.iter().all(|&s| self.healthy(s))
    }

    /// The rejections since the last call, at most one report per reason, in rule order.
    pub fn take_rejections(&mut self) -> Vec<RejectionReport> {
        let mut out = Vec::new();
        for reason in RejectReason::ALL {
            let i = reason.index();
            let p = std::mem::take(&mut self.pending[i]);
            if let Some(last) = p.last {
                out.push(RejectionReport {
                    reason,
                    count: p.count,
                    total: self.totals[i],
                    last,
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_S: f64 = 0.1;

    /// A balloon standing at 18 km: plausible readings at `time_s`.
    fn sample(time_s: f64) -> Measurements {
        Measurements {
            time_s,
            static_pressure_pa: 7_505.0,
            dp_pa: 200.0,
            helium_temperature_k: 220.0,
            air_temperature_k: 218.0,
            ambient_temperature_k: 216.65,
            gps_altitude_m: 18_000.0,
            gps_velocity_down_mps: 0.0,
            gnss_fix_age_s: 0.0,
            blower_flow_kgs: 0.0,
            gps_horizontal: None,
        }
    }

    fn check() -> SensorCheck {
        SensorCheck::new(SensorLimits::for_vehicle(&VehicleParams::default()))
    }

    /// A checker that has adopted samples 0, 0.1, .. up to `until_s`.
    fn flying(until_s: f64) -> SensorCheck {
        let mut c = check();
        let n = (until_s / DT_S).round() as u32;
        for k in 0..=n {
            assert!(c.check(&sample(f64::from(k) / 10.0)).adopted());
        }
        assert_eq!(c.time_s(), Some(until_s));
        c
    }

    fn reason(v: Verdict) -> Option<RejectReason> {
        match v {
            Verdict::Rejected(r) => Some(r.reason),
            _ => None,
        }
    }

    #[test]
    fn good_samples_are_adopted_and_a_resend_is_a_repeat() {
        let mut c = check();
        assert_eq!(c.check(&sample(0.0)), Verdict::Adopted);
        assert_eq!(c.check(&sample(0.1)), Verdict::Adopted);
        assert_eq!(c.check(&sample(0.1)), Verdict::Repeat);
        assert_eq!(c.total_rejected(), 0);
        assert!(c.all_healthy());
        assert!(c.take_rejections().is_empty());
    }

    #[test]
    fn rule_1_implausible_times_are_rejected() {
        let mut c = flying(1.0);
        for t in [f64::NAN, f64::INFINITY, -1.0, u64::MAX as f64 / 1e6] {
            assert_eq!(
                reason(c.check(&sample(t))),
                Some(RejectReason::TimeImplausible),
                "{t}"
            );
        }
        assert_eq!(c.count(RejectReason::TimeImplausible), 4);
        assert_eq!(c.time_s(), Some(1.0), "the clock did not move");
        assert!(c.check(&sample(1.1)).adopted());
    }

    #[test]
    fn rule_2_a_far_future_frame_is_rejected_and_the_next_one_continues() {
        let mut c = flying(100.0);
        let v = c.check(&sample(100.0 + 1e6));
        assert_eq!(reason(v), Some(RejectReason::TimeJump));
        assert_eq!(c.time_s(), Some(100.0));
        assert_eq!(c.check(&sample(100.2)), Verdict::Adopted);
        assert_eq!(c.session(), 0);
        assert_eq!(c.count(RejectReason::TimeJump), 1);
    }

    #[test]
    fn rule_2_a_backwards_frame_is_rejected_and_the_next_one_continues() {
        let mut c = flying(100.0);
        assert_eq!(
            reason(c.check(&sample(0.0))),
            Some(RejectReason::TimeBackwards)
        );
        assert_eq!(c.check(&sample(100.2)), Verdict::Adopted);
        assert_eq!(c.session(), 0);
    }

    #[test]
    fn rule_2_the_step_bound_is_max_step() {
        let mut c = flying(1.0);
        assert_eq!(c.check(&sample(1.0 + MAX_STEP_S)), Verdict::Adopted);
        let v = c.check(&sample(1.0 + 2.0 * MAX_STEP_S + 0.1));
        assert_eq!(reason(v), Some(RejectReason::TimeJump));
    }

    /// Spoils one reading of a sample.
    type Spoil = fn(&mut Measurements);

    #[test]
    fn rule_3_each_reading_has_its_range() {
        let cases: [(Spoil, RejectReason); 9] = [
            (
                |m| m.static_pressure_pa = 0.0,
                RejectReason::StaticPressureRange,
            ),
            (
                |m| m.static_pressure_pa = f64::NAN,
                RejectReason::StaticPressureRange,
            ),
            (|m| m.dp_pa = 1.0e6, RejectReason::DpRange),
            (
                |m| m.helium_temperature_k = 0.0,
                RejectReason::TemperatureRange,
            ),
            (
                |m| m.air_temperature_k = 1000.0,
                RejectReason::TemperatureRange,
            ),
            (
                |m| m.ambient_temperature_k = f64::INFINITY,
                RejectReason::TemperatureRange,
            ),
            (
                |m| m.gps_altitude_m = 1.0e6,
                RejectReason::GnssAltitudeRange,
            ),
            (
                |m| m.gps_velocity_down_mps = 327.0,
                RejectReason::GnssVerticalSpeedRange,
            ),
            (
                |m| m.blower_flow_kgs = f64::NAN,
                RejectReason::BlowerFlowRange,
            ),
        ];
        for (i, (spoil, want)) in cases.into_iter().enumerate() {
            let mut c = flying(1.0);
            let mut m = sample(1.1);
            spoil(&mut m);
            assert_eq!(reason(c.check(&m)), Some(want), "case {i}");
            assert_eq!(c.count(want), 1);
            assert!(!c.healthy(want.sensor()));
            assert_eq!(c.check(&sample(1.2)), Verdict::Adopted, "case {i}");
        }
    }

    #[test]
    fn rule_3_the_first_sample_is_range_checked_too() {
        let mut c = check();
        let mut m = sample(0.0);
        m.dp_pa = f64::NAN;
        assert_eq!(reason(c.check(&m)), Some(RejectReason::DpRange));
        assert_eq!(c.time_s(), None);
        assert!(!c.all_healthy(), "nothing adopted yet");
    }

    #[test]
    fn rule_4_a_pressure_spike_is_rejected_and_the_sample_after_it_adopted() {
        let mut c = flying(1.0);
        let mut m = sample(1.1);
        m.static_pressure_pa = 20_000.0;
        assert_eq!(reason(c.check(&m)), Some(RejectReason::StaticPressureJump));
        assert_eq!(c.check(&sample(1.2)), Verdict::Adopted);
    }

    #[test]
    fn rule_4_a_gnss_altitude_spike_is_rejected_and_the_sample_after_it_adopted() {
        let mut c = flying(1.0);
        let mut m = sample(1.1);
        m.gps_altitude_m = 25_000.0;
        assert_eq!(reason(c.check(&m)), Some(RejectReason::GnssAltitudeJump));
        assert_eq!(c.check(&sample(1.2)), Verdict::Adopted);
    }

    #[test]
    fn rule_4_a_sensor_that_really_stepped_is_followed_from_its_second_sample() {
        let mut c = flying(1.0);
        let stepped = |t| {
            let mut m = sample(t);
            m.gps_altitude_m += 500.0;
            m
        };
        assert_eq!(
            reason(c.check(&stepped(1.1))),
            Some(RejectReason::GnssAltitudeJump)
        );
        assert_eq!(c.check(&stepped(1.2)), Verdict::Adopted);
        assert_eq!(c.check(&stepped(1.3)), Verdict::Adopted);
    }

    #[test]
    fn rule_4_allows_what_a_fast_balloon_can_do_over_a_long_step() {
        let mut c = flying(1.0);
        // 30 s at 20 m/s: 600 m higher, the pressure down by the scale height.
        let mut m = sample(31.0);
        m.gps_altitude_m += 600.0;
        m.static_pressure_pa *= (-600.0f64 / 6_300.0).exp();
        assert_eq!(c.check(&m), Verdict::Adopted);
    }

    #[test]
    fn a_clock_restarted_at_0_is_a_new_session_after_session_samples() {
        let mut c = flying(1000.0);
        for k in 0..SESSION_SAMPLES - 1 {
            let v = c.check(&sample(f64::from(k) * DT_S));
            assert_eq!(reason(v), Some(RejectReason::TimeBackwards), "sample {k}");
        }
        let t = f64::from(SESSION_SAMPLES - 1) * DT_S;
        assert_eq!(
            c.check(&sample(t)),
            Verdict::NewSession { previous_s: 1000.0 }
        );
        assert_eq!(c.session(), 1);
        assert_eq!(c.time_s(), Some(t));
        assert_eq!(c.check(&sample(t + DT_S)), Verdict::Adopted);
        assert!(!c.healthy(Sensor::Gnss), "the clock was rejected just now");
        // Healthy again HEALTH_HOLD_S after it, on the new clock.
        let mut t2 = t + DT_S;
        while t2 < t + HEALTH_HOLD_S + 0.05 {
            t2 += DT_S;
            assert!(c.check(&sample(t2)).adopted());
        }
        assert!(c.all_healthy());
    }

    #[test]
    fn a_good_frame_between_restarted_ones_breaks_the_chain() {
        let mut c = flying(1000.0);
        for k in 0..SESSION_SAMPLES - 1 {
            c.check(&sample(f64::from(k) * DT_S));
        }
        assert_eq!(c.check(&sample(1000.1)), Verdict::Adopted);
        // The chain starts over: SESSION_SAMPLES more are needed.
        for k in 0..SESSION_SAMPLES - 1 {
            let v = c.check(&sample(1.0 + f64::from(k) * DT_S));
            assert!(!v.adopted(), "{k}");
        }
        assert!(matches!(
            c.check(&sample(1.0 + f64::from(SESSION_SAMPLES - 1) * DT_S)),
            Verdict::NewSession { .. }
        ));
    }

    #[test]
    fn resends_neither_extend_nor_break_the_chain_and_incoherent_frames_never_make_one() {
        let mut c = flying(1000.0);
        // The same restarted time resent many times is one sample of the chain.
        for _ in 0..3 * SESSION_SAMPLES {
            assert!(!c.check(&sample(0.0)).adopted());
        }
        // Frames behind, but going backwards among themselves: no session.
        for k in 0..3 * SESSION_SAMPLES {
            assert!(!c.check(&sample(500.0 - f64::from(k))).adopted());
        }
        assert_eq!(c.session(), 0);
        assert_eq!(c.time_s(), Some(1000.0));
    }

    #[test]
    fn a_new_session_ahead_is_recognised_too() {
        let mut c = flying(10.0);
        let base = 1.7e9; // a Unix-epoch clock
        for k in 0..SESSION_SAMPLES {
            c.check(&sample(base + f64::from(k) * DT_S));
        }
        assert_eq!(c.session(), 1);
        assert_eq!(
            c.time_s(),
            Some(base + f64::from(SESSION_SAMPLES - 1) * DT_S)
        );
    }

    #[test]
    fn out_of_range_frames_do_not_make_a_session() {
        let mut c = flying(1000.0);
        for k in 0..2 * SESSION_SAMPLES {
            let mut m = sample(f64::from(k) * DT_S);
            m.dp_pa = f64::NAN;
            assert!(!c.check(&m).adopted());
        }
        assert_eq!(c.session(), 0);
    }

    #[test]
    fn the_failsafe_comes_after_failsafe_rejections_in_a_row_and_ends_with_a_good_sample() {
        let mut c = flying(1.0);
        let mut m = sample(1.1);
        m.blower_flow_kgs = 100.0;
        for k in 0..FAILSAFE_REJECTIONS {
            assert!(!c.in_failsafe(), "{k}");
            c.check(&m);
        }
        assert!(c.in_failsafe());
        assert!(!c.healthy(Sensor::Gnss), "the failsafe blames everything");
        c.check(&sample(1.2));
        assert!(!c.in_failsafe());
        assert_eq!(c.consecutive_rejected(), 0);
    }

    #[test]
    fn reports_are_one_per_reason_with_counts_since_the_last_take() {
        let mut c = flying(1.0);
        for _ in 0..3 {
            c.check(&sample(1e7));
        }
        let mut m = sample(1.1);
        m.dp_pa = -1e4;
        c.check(&m);
        let r = c.take_rejections();
        assert_eq!(r.len(), 2);
        assert_eq!(
            (r[0].reason, r[0].count, r[0].total),
            (RejectReason::TimeJump, 3, 3)
        );
        assert_eq!((r[1].reason, r[1].count), (RejectReason::DpRange, 1));
        assert_eq!(r[1].last.value, -1e4);
        assert_eq!(
            c.last_rejection().map(|r| r.reason),
            Some(RejectReason::DpRange)
        );
        assert!(
            r[0].to_string()
                .starts_with("Sensor: time jumped ahead rejected x3"),
            "{}",
            r[0]
        );
        assert!(c.take_rejections().is_empty());
        c.check(&sample(1e7));
        let r = c.take_rejections();
        assert_eq!((r[0].count, r[0].total), (1, 4));
    }
}
