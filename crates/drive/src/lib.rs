//! # fluidswarm-drive — robot bodies beyond a point
//!
//! The thesis's robots are holonomic points (Ch. 4.3.1 b): the FDL's velocity v_i^{t+1}
//! of (46)–(47) is the body's velocity. A differential-drive (unicycle) robot cannot do
//! that: it moves along its heading θ at speed v and turns at rate ω,
//!
//! ```text
//! ẋ = v cos θ,   ẏ = v sin θ,   θ̇ = ω.                                   (U1)
//! ```
//!
//! The usual way SPH swarms are put on such robots (Pimenta et al., "Swarm coordination
//! based on smoothed particle hydrodynamics technique", IEEE T-RO 2013) is feedback
//! linearisation of a point a distance d ahead of the axle, p = x + d·h(θ) with
//! h = (cos θ, sin θ), h⊥ = (−sin θ, cos θ). Its velocity is linear in (v, ω),
//!
//! ```text
//! ṗ = v·h + d·ω·h⊥,                                                       (U2)
//! ```
//!
//! and the 2×2 map has determinant d > 0, so any wanted ṗ = u is met exactly by
//!
//! ```text
//! v = u·h,   ω = (u·h⊥) / d.                                              (U3)
//! ```
//!
//! - [`Unicycle::command`] — (U3), then both scaled by one factor so that |v| ≤ v_max and
//!   |ω| ≤ ω_max: the direction of ṗ is kept and only its magnitude shrinks (U4).
//! - [`Unicycle::point_velocity`] — (U2), the velocity the FDL is told it has.
//! - [`Unicycle::step`] — the body's motion over one tick: v and ω move toward the
//!   command by at most a_max·Δt and α_max·Δt, are clamped to their limits, and the pose
//!   follows the exact arc of (U1) for constant (v, ω) (U5).
//!
//! Pure: no clock, no bus, no I/O. robot-node's brain calls [`Unicycle::command`] and
//! [`Unicycle::point_velocity`] around the unchanged FDL; world-sim calls
//! [`Unicycle::step`] to move the body. Both read the same [`Unicycle`] from the scenario.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

/// A parameter outside its documented range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unicycle parameter `{name}` must be in {range}, got {value}")]
pub struct DriveError {
    pub name: &'static str,
    pub range: &'static str,
    pub value: f64,
}

/// A differential-drive body and its limits (every field: unit, range, default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Unicycle {
    /// v_max, largest forward or backward speed [m/s]. (0, 100]. Default 1.
    pub max_speed: f64,
    /// ω_max, largest turn rate [rad/s]. (0, 100]. Default 4 (a TurtleBot 3 Burger: 2.84).
    pub max_turn_rate: f64,
    /// a_max, largest change of v per second [m/s²]. (0, 1000]. Default 2 (the FDL's a_max).
    pub max_accel: f64,
    /// α_max, largest change of ω per second [rad/s²]. (0, 1000]. Default 8.
    pub max_turn_accel: f64,
    /// Body radius [m]: no point of the disc enters an obstacle. [0, 10]. Default 0.1.
    pub radius: f64,
    /// d, distance of the steered point ahead of the axle [m] (U2). (0, 10]. Default 0.1.
    /// Smaller d turns harder toward the wanted direction (ω grows as 1/d).
    pub lookahead: f64,
}

impl Default for Unicycle {
    fn default() -> Self {
        Unicycle {
            max_speed: 1.0,
            max_turn_rate: 4.0,
            max_accel: 2.0,
            max_turn_accel: 8.0,
            radius: 0.1,
            lookahead: 0.1,
        }
    }
}

/// A wheel command or a wheel odometry reading: forward speed v [m/s] and turn rate ω
/// [rad/s], in the body frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wheels {
    pub v: f64,
    pub omega: f64,
}

/// A unicycle's full state: pose and wheel speeds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UnicycleState {
    /// Axle centre [m], world frame.
    pub position: [f64; 2],
    /// θ [rad], from +x counter-clockwise, in (−π, π].
    pub heading: f64,
    pub wheels: Wheels,
}

/// θ wrapped into (−π, π].
pub fn wrap_angle(theta: f64) -> f64 {
    let t = theta.rem_euclid(2.0 * PI);
    if t > PI {
        t - 2.0 * PI
    } else {
        t
    }
}

impl Unicycle {
    /// Every field in its documented range.
    pub fn validate(&self) -> Result<(), DriveError> {
        let check = |name, value: f64, lo: f64, lo_open: bool, hi: f64, range| {
            let ok =
                value.is_finite() && value <= hi && if lo_open { value > lo } else { value >= lo };
            if ok {
                Ok(())
            } else {
                Err(DriveError { name, range, value })
            }
        };
        check(
            "max_speed",
            self.max_speed,
            0.0,
            true,
            100.0,
            "(0, 100] m/s",
        )?;
        check(
            "max_turn_rate",
            self.max_turn_rate,
            0.0,
            true,
            100.0,
            "(0, 100] rad/s",
        )?;
        check(
            "max_accel",
            self.max_accel,
            0.0,
            true,
            1000.0,
            "(0, 1000] m/s²",
        )?;
        check(
            "max_turn_accel",
            self.max_turn_accel,
            0.0,
            true,
            1000.0,
            "(0, 1000] rad/s²",
        )?;
        check("radius", self.radius, 0.0, false, 10.0, "[0, 10] m")?;
        check("lookahead", self.lookahead, 0.0, true, 10.0, "(0, 10] m")
    }

    /// The steered point p = x + d·h(θ) of a body at `position` with `heading`.
    pub fn point(&self, position: [f64; 2], heading: f64) -> [f64; 2] {
        [
            position[0] + self.lookahead * heading.cos(),
            position[1] + self.lookahead * heading.sin(),
        ]
    }

    /// (U2): the velocity of the steered point for wheel speeds `w` at `heading`.
    pub fn point_velocity(&self, heading: f64, w: Wheels) -> [f64; 2] {
        let (s, c) = heading.sin_cos();
        let side = self.lookahead * w.omega;
        [w.v * c - side * s, w.v * s + side * c]
    }

    /// (U3) then (U4): the wheel command that moves the steered point with velocity `u`
    /// [m/s] from `heading`, scaled down as a whole to the speed and turn limits. A
    /// non-finite `u` gives a stop.
    pub fn command(&self, heading: f64, u: [f64; 2]) -> Wheels {
        if !(u[0].is_finite() && u[1].is_finite() && heading.is_finite()) {
            return Wheels::default();
        }
        let (s, c) = heading.sin_cos();
        let v = u[0] * c + u[1] * s;
        let omega = (-u[0] * s + u[1] * c) / self.lookahead;
        let scale = 1.0_f64
            .max(v.abs() / self.max_speed)
            .max(omega.abs() / self.max_turn_rate);
        Wheels {
            v: v / scale,
            omega: omega / scale,
        }
    }

    /// (U5): one tick of `dt` seconds from `state` under command `cmd`. v and ω first move
    /// toward the command by at most a_max·Δt and α_max·Δt and are clamped to ±v_max and
    /// ±ω_max (a non-finite command counts as a stop); the pose then follows (U1) exactly
    /// for constant (v, ω): an arc of radius v/ω, or a straight line when ω·Δt is tiny.
    pub fn step(&self, state: UnicycleState, cmd: Wheels, dt: f64) -> UnicycleState {
        let cmd = if cmd.v.is_finite() && cmd.omega.is_finite() {
            cmd
        } else {
            Wheels::default()
        };
        let toward = |now: f64, want: f64, rate: f64, max: f64| {
            let d = (want - now).clamp(-rate * dt, rate * dt);
            (now + d).clamp(-max, max)
        };
        let v = toward(state.wheels.v, cmd.v, self.max_accel, self.max_speed);
        let omega = toward(
            state.wheels.omega,
            cmd.omega,
            self.max_turn_accel,
            self.max_turn_rate,
        );
        let th = state.heading;
        let turn = omega * dt;
        let [x, y] = state.position;
        let (x1, y1) = if turn.abs() < 1e-9 {
            (x + v * dt * th.cos(), y + v * dt * th.sin())
        } else {
            let r = v / omega;
            (
                x + r * ((th + turn).sin() - th.sin()),
                y - r * ((th + turn).cos() - th.cos()),
            )
        };
        UnicycleState {
            position: [x1, y1],
            heading: wrap_angle(th + turn),
            wheels: Wheels { v, omega },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn the_command_moves_the_steered_point_with_the_wanted_velocity() {
        let u = Unicycle::default();
        for heading in [0.0, 0.7, -2.0, 3.1] {
            let want = [0.3, -0.2];
            let w = u.command(heading, want);
            let got = u.point_velocity(heading, w);
            assert!(close(got[0], want[0]) && close(got[1], want[1]), "{got:?}");
        }
    }

    #[test]
    fn a_wanted_velocity_across_the_heading_turns_toward_it() {
        let u = Unicycle::default();
        // Facing +x, asked to go +y: turn left (ω > 0), no forward speed.
        let w = u.command(0.0, [0.0, 0.05]);
        assert!(close(w.v, 0.0));
        assert!(w.omega > 0.0);
        // Asked to go −y: turn right.
        assert!(u.command(0.0, [0.0, -0.05]).omega < 0.0);
        // Asked to go ahead: forward, no turn.
        let w = u.command(0.0, [0.5, 0.0]);
        assert!(close(w.v, 0.5) && close(w.omega, 0.0));
    }

    #[test]
    fn limits_scale_speed_and_turn_together_keeping_the_direction() {
        let u = Unicycle::default();
        let want = [3.0, 4.0]; // 5 m/s, over v_max and, across the heading, ω_max
        let w = u.command(0.3, want);
        assert!(w.v.abs() <= u.max_speed + 1e-12);
        assert!(w.omega.abs() <= u.max_turn_rate + 1e-12);
        // One of the two limits is reached exactly.
        assert!(close(w.v.abs(), u.max_speed) || close(w.omega.abs(), u.max_turn_rate));
        let got = u.point_velocity(0.3, w);
        let cross = got[0] * want[1] - got[1] * want[0];
        let dot = got[0] * want[0] + got[1] * want[1];
        assert!(cross.abs() < 1e-9 && dot > 0.0, "direction kept: {got:?}");
        // Within limits nothing is scaled.
        let small = u.command(0.3, [0.01, 0.01]);
        let back = u.point_velocity(0.3, small);
        assert!(close(back[0], 0.01) && close(back[1], 0.01));
    }

    #[test]
    fn a_non_finite_wish_is_a_stop() {
        let u = Unicycle::default();
        assert_eq!(u.command(0.0, [f64::NAN, 0.0]), Wheels::default());
        assert_eq!(u.command(f64::INFINITY, [0.1, 0.0]), Wheels::default());
        let s = UnicycleState {
            wheels: Wheels { v: 0.5, omega: 1.0 },
            ..UnicycleState::default()
        };
        let next = u.step(
            s,
            Wheels {
                v: f64::NAN,
                omega: 0.0,
            },
            0.1,
        );
        assert!(
            close(next.wheels.v, 0.3),
            "decelerates toward 0 at a_max: {next:?}"
        );
    }

    #[test]
    fn the_step_respects_the_acceleration_limits() {
        let u = Unicycle::default();
        let s = UnicycleState::default();
        let next = u.step(s, Wheels { v: 1.0, omega: 4.0 }, 0.1);
        assert!(close(next.wheels.v, 0.2)); // a_max · Δt
        assert!(close(next.wheels.omega, 0.8)); // α_max · Δt
                                                // Ten ticks later both have reached the command and stay at the limits.
        let mut s = next;
        for _ in 0..10 {
            s = u.step(
                s,
                Wheels {
                    v: 5.0,
                    omega: -50.0,
                },
                0.1,
            );
        }
        assert!(close(s.wheels.v, u.max_speed));
        assert!(close(s.wheels.omega, -u.max_turn_rate));
    }

    #[test]
    fn the_step_follows_the_exact_arc() {
        let u = Unicycle {
            max_accel: 1000.0,
            max_turn_accel: 1000.0,
            ..Unicycle::default()
        };
        // v = 1, ω = π/2 for 1 s: a quarter circle of radius 2/π from the origin facing +x.
        let mut s = UnicycleState {
            wheels: Wheels {
                v: 1.0,
                omega: PI / 2.0,
            },
            ..UnicycleState::default()
        };
        let next = u.step(s, s.wheels, 1.0);
        let r = 2.0 / PI;
        assert!(
            close(next.position[0], r) && close(next.position[1], r),
            "{next:?}"
        );
        assert!(close(next.heading, PI / 2.0));
        // Straight when ω = 0.
        s.wheels = Wheels { v: 0.5, omega: 0.0 };
        let next = u.step(s, s.wheels, 2.0);
        assert!(close(next.position[0], 1.0) && close(next.position[1], 0.0));
    }

    #[test]
    fn validate_names_the_field_and_its_range() {
        assert!(Unicycle::default().validate().is_ok());
        let e = Unicycle {
            lookahead: 0.0,
            ..Unicycle::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.name, "lookahead");
        assert!(e.to_string().contains("(0, 10] m"), "{e}");
        let e = Unicycle {
            max_speed: f64::NAN,
            ..Unicycle::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.name, "max_speed");
        assert!(Unicycle {
            radius: 0.0,
            ..Unicycle::default()
        }
        .validate()
        .is_ok());
    }

    #[test]
    fn wrap_angle_stays_in_the_half_open_interval() {
        assert!(close(wrap_angle(3.0 * PI), PI));
        assert!(close(wrap_angle(-PI), PI));
        assert!(close(wrap_angle(0.5), 0.5));
        assert!(close(wrap_angle(-0.5), -0.5));
    }

    proptest! {
        #[test]
        fn the_point_velocity_never_exceeds_what_the_limits_allow(
            heading in -10.0f64..10.0, ux in -50.0f64..50.0, uy in -50.0f64..50.0,
        ) {
            let u = Unicycle::default();
            let w = u.command(heading, [ux, uy]);
            prop_assert!(w.v.abs() <= u.max_speed * (1.0 + 1e-12));
            prop_assert!(w.omega.abs() <= u.max_turn_rate * (1.0 + 1e-12));
            let s = u.step(UnicycleState { heading, ..Default::default() }, w, 0.05);
            prop_assert!(s.heading > -PI && s.heading <= PI);
            prop_assert!(s.position[0].is_finite() && s.position[1].is_finite());
        }
    }
}
