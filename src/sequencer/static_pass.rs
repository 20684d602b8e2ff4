//! The static recording pass: one index position held for a given time, every sample recorded
//! for sensor characterisation (`northfinder characterize`), nothing solved.
//!
//! It is the ordinary [`super::Sequencer`] pass (Moving → Settling → Dwelling) on a plan of one
//! position whose dwell is the recording: the machine's lock and silence timeouts, motor fault
//! and unexpected-motion checks, sequence and device-time ordering and the final stillness
//! check all apply unchanged, and the dwell keeps only running sums (constant memory however
//! long it lasts). The daemon streams the dwell's samples to disk and does not solve.

use super::plan::{PlanError, SurveyPlan, ValidPlan};

/// Longest static recording accepted, s (7 days: a week-long record still resolves rate random
/// walk better than a 12 h one, while a typo of hours for seconds is caught).
pub(crate) const MAX_STATIC_DURATION_S: f64 = 7.0 * 24.0 * 3600.0;

/// The plan of a static recording at `position` for `duration_s` of device time, from the
/// survey's `plan` (its sample rate, settling, timeouts and stillness limits).
///
/// A shaken recording is not re-captured (hours would be lost again): the stillness check at
/// its end fails the pass (`NotStill`), and the file written so far is kept for inspection.
pub(crate) fn static_plan(
    plan: &SurveyPlan,
    position: u8,
    duration_s: f64,
) -> Result<ValidPlan, PlanError> {
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= MAX_STATIC_DURATION_S) {
        return Err(PlanError::NotPositive { name: "duration_s", value: duration_s });
    }
    ValidPlan::new(SurveyPlan {
        positions: vec![position],
        dwell_s: duration_s,
        max_dwell_retries: 0,
        ..plan.clone()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{Command, Message, MotorState, Sample};
    use crate::sequencer::machine::Failure;
    use crate::sequencer::{Action, Event, Phase, Sequencer};
    use std::time::Duration;

    fn sample(seq: u32, device_time_us: u64, gyro_rad_s: f64) -> Message {
        Message::Sample(Sample {
            seq,
            device_time_us,
            gyro_rad_s,
            accel_x_m_s2: 0.01,
            accel_y_m_s2: -0.02,
            temperature_c: 25.0,
        })
    }

    fn plan() -> SurveyPlan {
        SurveyPlan { settle_s: 1.0, sample_rate_hz: 10, ..SurveyPlan::default() }
    }

    /// Runs a static pass at index 2 over `samples` (device time 10 Hz from 0) and returns the
    /// actions and the phase after each sample.
    fn run(plan: ValidPlan, gyro: impl Fn(u32) -> f64, samples: u32) -> (Vec<Action>, Vec<Phase>) {
        let mut machine = Sequencer::new(plan);
        let at = Duration::ZERO;
        machine.handle(Event::Start { at });
        let lock = MotorState::Locked { position: 2, angle_rad: std::f64::consts::PI };
        machine.handle(Event::Message { message: Message::Motor(lock), at });
        let mut phases = Vec::new();
        for n in 0..samples {
            let at = Duration::from_millis(u64::from(n));
            machine
                .handle(Event::Message { message: sample(n, u64::from(n) * 100_000, gyro(n)), at });
            phases.push(machine.phase());
        }
        (std::iter::from_fn(|| machine.poll_action()).collect(), phases)
    }

    #[test]
    fn one_position_held_for_the_duration_then_ready_unsolved() {
        let plan = static_plan(&plan(), 2, 60.0).unwrap();
        assert_eq!(plan.positions, [2]);
        assert_eq!(plan.dwell_us(), 60_000_000);
        assert_eq!(plan.max_dwell_retries, 0);
        // 1 s settling (10 samples) + 60 s dwell (600) + the closing sample.
        let (actions, phases) = run(plan, |n| 1e-5 + 1e-7 * f64::from(n % 3), 611);
        assert_eq!(
            actions[..2],
            [
                Action::Send(Command::Stream { rate_hz: 10 }),
                Action::Send(Command::Index { position: 2 })
            ]
        );
        let dwelling =
            phases.iter().filter(|p| matches!(p, Phase::Dwelling { index: 2, .. })).count();
        assert_eq!(dwelling, 600);
        assert_eq!(phases.iter().filter(|p| matches!(p, Phase::Settling { .. })).count(), 10);
        let Some(Action::CaptureReady(result)) = actions.last() else { panic!("{actions:?}") };
        assert_eq!(result.positions.len(), 1);
        assert_eq!(result.positions[0].dwell.samples, 600);
        assert_eq!(result.positions[0].index, 2);
    }

    #[test]
    fn a_shaken_recording_fails_without_a_retry() {
        let plan = static_plan(&plan(), 2, 10.0).unwrap();
        let shake = 100.0 * plan.stillness.gyro_sample_sigma_rad_s;
        let (actions, _) = run(plan, |n| if n % 2 == 0 { shake } else { -shake }, 200);
        let failure = actions.iter().find_map(|a| match a {
            Action::Failed { failure, .. } => Some(failure.clone()),
            _ => None,
        });
        assert!(
            matches!(failure, Some(Failure::NotStill { index: 2, dwells: 1, .. })),
            "{failure:?}"
        );
        assert!(!actions.iter().any(|a| matches!(a, Action::DwellRejected { .. })));
    }

    #[test]
    fn bad_durations_are_refused() {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, MAX_STATIC_DURATION_S * 2.0] {
            assert!(static_plan(&plan(), 0, bad).is_err(), "{bad}");
        }
        assert!(static_plan(&plan(), 0, MAX_STATIC_DURATION_S).is_ok());
    }
}
