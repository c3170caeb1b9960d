//! SI values to the wire's types and back: rounding to nearest, clamping to the integer
//! type (a NaN reads as 0, as Rust's saturating float-to-int cast gives), the unknown
//! course, the time fields, and the Euler angles of the truth quaternion.
//!
//! Every function here is what the contract's "degE7", "cm/s", "mm" mean; the encoder and
//! the decoder use nothing else, so a change of rounding or range happens in one place.

/// Sim time in microseconds, as `HIL_SENSOR.time_usec` carries it (rounded; negative
/// times read as 0).
pub fn time_usec(time_s: f64) -> u64 {
    (time_s * 1e6).round().max(0.0) as u64
}

/// `time_boot_ms` of a sim time in us: whole milliseconds, wrapping after 2^32 ms
/// (49.7 days), as `time_boot_ms` does.
pub fn time_boot_ms(time_us: u64) -> u32 {
    (time_us / 1000) as u32
}

/// A velocity, m/s, as cm/s in an `i16` (+-327.67 m/s at most).
pub fn cm_i16(v_mps: f64) -> i16 {
    (v_mps * 100.0)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// An angle, deg, as degE7 in an `i32` (+-214.7 deg at most).
pub fn deg_e7(deg: f64) -> i32 {
    (deg * 1e7)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// A length, m, as mm in an `i32` (+-2147 km at most).
pub fn mm_i32(m: f64) -> i32 {
    (m * 1000.0)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// `HIL_GPS.vel`: the ground speed of a NED velocity, cm/s, in [0, 65534] (65535 is
/// "unknown" in MAVLink, never sent).
pub fn ground_speed_cms(vn_mps: f64, ve_mps: f64) -> u16 {
    (vn_mps.hypot(ve_mps) * 100.0).round().clamp(0.0, 65_534.0) as u16
}

/// A battery reading as `BATTERY_STATUS` / `SYS_STATUS` carry it: voltage mV in
/// [0, 65534] (65535 is unknown), current cA (-1 is unknown: a measured -1 cA is sent as
/// -2; NaN reads as unknown), remaining % in [0, 100].
pub fn battery_fields(b: &crate::BatteryReading) -> (u16, i16, i8) {
    let mv = (b.voltage_v * 1000.0).round().clamp(0.0, 65_534.0) as u16;
    let ca = if b.current_a.is_finite() {
        match (b.current_a * 100.0)
            .round()
            .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
        {
            -1 => -2,
            c => c,
        }
    } else {
        -1
    };
    let pct = (b.remaining * 100.0).round().clamp(0.0, 100.0) as i8;
    (mv, ca, pct)
}

/// Ground speed below which the course is not sent: a course from a near-zero velocity is
/// noise.
pub const COURSE_MIN_SPEED_MPS: f64 = 0.1;

/// `HIL_GPS.cog`: course over ground of a NED velocity, cdeg in [0, 36000) clockwise from
/// north, or `u16::MAX` (unknown) below [`COURSE_MIN_SPEED_MPS`] ground speed (and for a
/// NaN velocity).
pub fn cog_cdeg(vn_mps: f64, ve_mps: f64) -> u16 {
    if vn_mps.hypot(ve_mps) >= COURSE_MIN_SPEED_MPS {
        let deg = ve_mps.atan2(vn_mps).to_degrees().rem_euclid(360.0);
        // 359.996 deg rounds to 36000 cdeg: that is north again.
        ((deg * 100.0).round() as u16) % 36_000
    } else {
        u16::MAX
    }
}

/// Roll, pitch, yaw (rad; Z-Y-X Tait-Bryan, body FRD to NED) of a (w, x, y, z) unit
/// quaternion, computed in f64 and returned as f32 like the wire's angles. Pitch saturates
/// at +-pi/2 when rounding pushes the sine past 1.
pub fn euler_rpy_rad(q_wxyz: [f32; 4]) -> [f32; 3] {
    let [w, x, y, z] = q_wxyz.map(f64::from);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll as f32, pitch as f32, yaw as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_clamp_at_the_extremes_of_their_wire_type() {
        assert_eq!(cm_i16(1e9), i16::MAX);
        assert_eq!(cm_i16(-1e9), i16::MIN);
        assert_eq!(cm_i16(f64::INFINITY), i16::MAX);
        assert_eq!(cm_i16(f64::NEG_INFINITY), i16::MIN);
        assert_eq!(cm_i16(327.67), i16::MAX);
        assert_eq!(cm_i16(327.675), i16::MAX);
        assert_eq!(cm_i16(-327.68), i16::MIN);
        assert_eq!(cm_i16(0.004_9), 0);
        assert_eq!(cm_i16(0.005), 1, "rounds half away from zero");
        assert_eq!(cm_i16(-0.005), -1);

        assert_eq!(deg_e7(1e300), i32::MAX);
        assert_eq!(deg_e7(-1e300), i32::MIN);
        assert_eq!(deg_e7(180.0), 1_800_000_000);
        assert_eq!(deg_e7(-180.0), -1_800_000_000);
        assert_eq!(deg_e7(40.000_000_06), 400_000_001);
        assert_eq!(deg_e7(-116.000_000_04), -1_160_000_000);

        assert_eq!(mm_i32(1e12), i32::MAX);
        assert_eq!(mm_i32(-1e12), i32::MIN);
        assert_eq!(mm_i32(20_000.000_4), 20_000_000);
        assert_eq!(mm_i32(-0.000_6), -1);

        assert_eq!(ground_speed_cms(1e6, 1e6), 65_534);
        assert_eq!(ground_speed_cms(3.0, 4.0), 500);
        assert_eq!(ground_speed_cms(0.0, 0.0), 0);
    }

    #[test]
    fn nan_reads_as_zero_in_integer_fields() {
        assert_eq!(cm_i16(f64::NAN), 0);
        assert_eq!(deg_e7(f64::NAN), 0);
        assert_eq!(mm_i32(f64::NAN), 0);
        assert_eq!(ground_speed_cms(f64::NAN, 1.0), 0);
        assert_eq!(cog_cdeg(f64::NAN, 1.0), u16::MAX);
        assert_eq!(time_usec(f64::NAN), 0);
    }

    #[test]
    fn course_is_clockwise_from_north_in_cdeg_and_unknown_when_nearly_still() {
        assert_eq!(cog_cdeg(1.0, 0.0), 0);
        assert_eq!(cog_cdeg(0.0, 1.0), 9_000);
        assert_eq!(cog_cdeg(-1.0, 0.0), 18_000);
        assert_eq!(cog_cdeg(0.0, -1.0), 27_000);
        // Just west of north: 359.9999 deg rounds to 36000 cdeg, sent as 0.
        assert_eq!(cog_cdeg(1.0, -1e-6), 0);
        assert_eq!(cog_cdeg(1.0, -0.01), 35_943);
        assert_eq!(cog_cdeg(0.099, 0.0), u16::MAX);
        assert_eq!(cog_cdeg(0.0, 0.0), u16::MAX);
        assert_eq!(cog_cdeg(0.1, 0.0), 0);
        assert!((0..36_000).contains(&cog_cdeg(1e9, -1e9)));
    }

    #[test]
    fn times_round_and_time_boot_ms_wraps() {
        assert_eq!(time_usec(12.299_999_999_999_972), 12_300_000);
        assert_eq!(time_usec(-1.0), 0);
        assert_eq!(time_usec(1e30), u64::MAX);
        assert_eq!(time_boot_ms(12_300_999), 12_300);
        let wrap_us = (u64::from(u32::MAX) + 1) * 1000;
        assert_eq!(time_boot_ms(wrap_us - 1000), u32::MAX);
        assert_eq!(time_boot_ms(wrap_us), 0);
        assert_eq!(time_boot_ms(wrap_us + 5_000), 5);
    }

    #[test]
    fn euler_angles_of_known_rotations() {
        assert_eq!(euler_rpy_rad([1.0, 0.0, 0.0, 0.0]), [0.0, 0.0, 0.0]);
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let close = |a: [f32; 3], b: [f32; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        let quarter = std::f32::consts::FRAC_PI_2;
        assert!(close(euler_rpy_rad([h, h, 0.0, 0.0]), [quarter, 0.0, 0.0]));
        assert!(close(euler_rpy_rad([h, 0.0, 0.0, h]), [0.0, 0.0, quarter]));
        // Past the pole by rounding: pitch saturates instead of NaN.
        let [_, pitch, _] = euler_rpy_rad([h + 1e-3, 0.0, h + 1e-3, 0.0]);
        assert_eq!(pitch, quarter);
    }
}
