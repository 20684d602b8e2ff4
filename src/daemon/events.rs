//! Progress events for `watch` subscribers, built from the pure cores' outputs: the survey's
//! [`Output`]s, the sequencer's [`StepProgress`] (device time) and the link's changes. Building
//! and throttling are pure; only [`Publisher::publish`] touches the hub.

use crate::control::events::{Event, EventHub, HoleAngles, LinkState, PositionPhase};
use crate::sequencer::{Action, Phase, PositionStats, StepProgress, StillnessLimits};
use crate::solver::Solution;

use super::attempts::AttemptReport;

/// Progress steps per settling or dwelling period: one `position` event about every 2.5 % of
/// it in device time (40 per period keeps a bar smooth without flooding a slow client: a
/// 4-position survey sends ~350 events).
const STEPS_PER_PERIOD: u64 = 40;

/// The daemon's side of the hub: publishes events when anyone watches, and throttles the
/// `position` events to [`STEPS_PER_PERIOD`] per period.
pub(super) struct Publisher {
    hub: Option<EventHub>,
    throttle: Throttle,
}

impl Publisher {
    pub(super) fn new(hub: Option<EventHub>) -> Self {
        Self { hub, throttle: Throttle::default() }
    }

    /// Sends `event` to the watchers, if any.
    pub(super) fn publish(&self, event: &Event) {
        if let Some(hub) = &self.hub {
            hub.publish(event);
        }
    }

    /// A `position` event for `progress` if the phase changed or it advanced a step.
    pub(super) fn progress(&mut self, survey_id: &str, attempt: u32, progress: &StepProgress) {
        if self.hub.as_ref().is_some_and(EventHub::has_watchers)
            && self.throttle.due(attempt, progress)
        {
            self.publish(&position_event(survey_id, attempt, progress));
        }
    }
}

/// Which progress was last sent: a new attempt, position or phase is always sent; within a
/// period, a step of `total / STEPS_PER_PERIOD` device time.
#[derive(Debug, Default)]
struct Throttle {
    last: Option<(u32, Phase, u64)>,
}

impl Throttle {
    fn due(&mut self, attempt: u32, progress: &StepProgress) -> bool {
        let step = (progress.device_total_us / STEPS_PER_PERIOD).max(1);
        let due = match self.last {
            Some((last_attempt, phase, elapsed))
                if last_attempt == attempt && phase == progress.phase =>
            {
                progress.device_elapsed_us >= elapsed + step
            }
            _ => true,
        };
        if due {
            self.last = Some((attempt, progress.phase, progress.device_elapsed_us));
        }
        due
    }
}

fn position_event(survey_id: &str, attempt: u32, progress: &StepProgress) -> Event {
    let (phase, slot, index) = match progress.phase {
        Phase::Moving { slot, index } => (PositionPhase::Moving, slot, index),
        Phase::Settling { slot, index } => (PositionPhase::Settling, slot, index),
        Phase::Dwelling { slot, index } => (PositionPhase::Dwelling, slot, index),
        // `progress()` is never idle; were it, "moving to the first position" is the truth.
        Phase::Idle => (PositionPhase::Moving, 0, 0),
    };
    let elapsed_s = progress.device_elapsed_us as f64 * 1e-6;
    let total_s = progress.device_total_us as f64 * 1e-6;
    Event::Position {
        survey_id: survey_id.to_owned(),
        attempt,
        position: slot + 1,
        positions: progress.positions,
        index,
        phase,
        elapsed_s,
        total_s,
        remaining_s: (total_s - elapsed_s).max(0.0),
    }
}

/// The event of a sequencer report, if it has one (`DwellRejected`, `PositionDone`).
pub(super) fn of_action(
    survey_id: &str,
    attempt: u32,
    positions: usize,
    limits: &StillnessLimits,
    action: &Action,
) -> Option<Event> {
    match action {
        Action::DwellRejected { slot, index, retry, reason, .. } => Some(Event::DwellRejected {
            survey_id: survey_id.to_owned(),
            attempt,
            position: slot + 1,
            positions,
            index: *index,
            retry: *retry,
            reason: reason.to_string(),
        }),
        Action::PositionDone(done) => {
            Some(position_done(survey_id, attempt, positions, limits, done))
        }
        _ => None,
    }
}

fn position_done(
    survey_id: &str,
    attempt: u32,
    positions: usize,
    limits: &StillnessLimits,
    done: &PositionStats,
) -> Event {
    let dwell = &done.dwell;
    // The scatter against a still sonde's, per sensor; the worst is what the check limits.
    let ratio = |std: f64, sigma: f64| if sigma > 0.0 { std / sigma } else { f64::NAN };
    let stillness_ratio = [
        ratio(dwell.gyro_std_rad_s, limits.gyro_sample_sigma_rad_s),
        ratio(dwell.accel_x_std_m_s2, limits.accel_sample_sigma_m_s2),
        ratio(dwell.accel_y_std_m_s2, limits.accel_sample_sigma_m_s2),
    ]
    .into_iter()
    .fold(f64::NAN, f64::max);
    Event::PositionDone {
        survey_id: survey_id.to_owned(),
        attempt,
        position: done.slot + 1,
        positions,
        index: done.index,
        board_angle_deg: done.board_angle_rad.to_degrees(),
        samples: dwell.samples,
        gyro_mean_rad_s: dwell.gyro_mean_rad_s,
        accel_x_mean_m_s2: dwell.accel_x_mean_m_s2,
        accel_y_mean_m_s2: dwell.accel_y_mean_m_s2,
        stillness_ratio,
        dwell_retries: done.dwell_retries,
    }
}

/// The events of a finished attempt: its solution (if solved; with its hole angles for the
/// mounting `tool_axis`, as the record has them), then its end.
pub(super) fn of_attempt(
    survey_id: &str,
    report: &AttemptReport,
    tool_axis: crate::hole::ToolAxis,
) -> Vec<Event> {
    let mut events = Vec::new();
    if let Some(solution) = &report.solution {
        events.push(solution_event(survey_id, report.attempt, solution, tool_axis));
    }
    events.push(Event::AttemptEnded {
        survey_id: survey_id.to_owned(),
        attempt: report.attempt,
        status: report.status,
        error: report.error.clone(),
        retrying: report.retrying,
    });
    events
}

fn solution_event(
    survey_id: &str,
    attempt: u32,
    s: &Solution,
    tool_axis: crate::hole::ToolAxis,
) -> Event {
    let hole = crate::journal::HoleAngleFields::of(s, tool_axis, "");
    Event::Solution {
        survey_id: survey_id.to_owned(),
        attempt,
        inclination_deg: s.angles.inclination_deg,
        azimuth_deg: s.angles.azimuth_deg,
        toolface_deg: s.angles.toolface_deg,
        sigma_inclination_deg: s.sigma.tilt_deg,
        sigma_azimuth_deg: s.sigma.azimuth_deg,
        sigma_toolface_deg: s.sigma.toolface_deg,
        sigma_heading_deg: s.sigma.heading_deg,
        s: s.s,
        s_threshold: s.s_threshold,
        accepted: s.accepted,
        hole: Some(HoleAngles::of(&hole)),
    }
}

/// The link went down.
pub(super) fn link_down(device_path: &str, reason: &str) -> Event {
    Event::Link {
        state: LinkState::Down,
        device_path: device_path.to_owned(),
        device: None,
        reason: Some(reason.to_owned()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dwelling(slot: usize, elapsed_us: u64) -> StepProgress {
        StepProgress {
            phase: Phase::Dwelling { slot, index: slot as u8 },
            positions: 4,
            device_elapsed_us: elapsed_us,
            device_total_us: 20_000_000,
        }
    }

    #[test]
    fn the_throttle_sends_each_phase_change_and_a_step_in_device_time() {
        let mut throttle = Throttle::default();
        assert!(throttle.due(1, &dwelling(0, 0)));
        // Steps of 20 s / 40 = 0.5 s of device time.
        assert!(!throttle.due(1, &dwelling(0, 499_999)));
        assert!(throttle.due(1, &dwelling(0, 500_000)));
        assert!(!throttle.due(1, &dwelling(0, 600_000)));
        // A new position, a new phase or a new attempt is always sent.
        assert!(throttle.due(1, &dwelling(1, 600_000)));
        let moving = StepProgress {
            phase: Phase::Moving { slot: 1, index: 1 },
            device_total_us: 0,
            device_elapsed_us: 0,
            positions: 4,
        };
        assert!(throttle.due(1, &moving));
        assert!(!throttle.due(1, &moving), "an unchanged moving phase is sent once");
        assert!(throttle.due(2, &moving));
        // A whole period sends at most STEPS_PER_PERIOD + 1 events however often it is asked.
        let mut throttle = Throttle::default();
        let sent = (0..=20_000u64).filter(|ms| throttle.due(1, &dwelling(0, ms * 1000))).count();
        assert_eq!(sent as u64, STEPS_PER_PERIOD + 1);
    }

    #[test]
    fn a_position_event_counts_from_one_and_gives_the_time_left() {
        let Event::Position { position, positions, phase, elapsed_s, total_s, remaining_s, .. } =
            position_event("s", 1, &dwelling(2, 5_000_000))
        else {
            panic!("not a position event")
        };
        assert_eq!((position, positions, phase), (3, 4, PositionPhase::Dwelling));
        assert_eq!((elapsed_s, total_s, remaining_s), (5.0, 20.0, 15.0));
    }
}
