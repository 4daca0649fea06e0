//! The outcome of one terrain trial (Fig. 7 of the paper), from what a trial records step by step.
//!
//! The paper names five outcomes but not their bounds or their order; these are ours (README,
//! "Evaluation scenarios"). A trial ends when the robot crosses the course, falls (its episode ends),
//! is stuck, leaves the course sideways, or reaches the time limit. Its one outcome is the first of these that holds, checked in
//! this order: overheated (a motor passed T_max = 60 C before the trial ended), failed (torso
//! contact: a fall), stuck (less than `stuck_progress_m` of progress in the last `stuck_window_s`, or
//! not crossed within the time limit), drifting (left the lateral corridor or turned more than the
//! heading limit, at any time; a robot that left the course itself is drifting, its trial over
//! before it walks off the course's edge), success (crossed).

use serde::Serialize;

/// The five outcomes, in the order they are checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// A motor passed T_max before the trial ended.
    Overheated,
    /// The robot fell (torso or link contact, or tilt: its episode ended).
    Failed,
    /// Too little progress in the last window, or not across in time.
    Stuck,
    /// Left the lateral corridor or turned past the heading limit.
    Drifting,
    /// Crossed the course.
    Success,
}

impl Outcome {
    /// Every outcome, in the order they are checked (and the columns of the Fig. 7 table).
    pub const ALL: [Outcome; 5] =
        [Outcome::Overheated, Outcome::Failed, Outcome::Stuck, Outcome::Drifting, Outcome::Success];

    /// The outcome's name in reports (`overheated`, `failed`, `stuck`, `drifting`, `success`).
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Overheated => "overheated",
            Outcome::Failed => "failed",
            Outcome::Stuck => "stuck",
            Outcome::Drifting => "drifting",
            Outcome::Success => "success",
        }
    }
}

/// The bounds a trial is judged by.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrialRules {
    /// Forward progress that counts as crossed, m (from the spawn point to the far end of the course).
    pub cross_progress_m: f32,
    /// Forward progress at which the course begins, m (the traversal time is counted from there).
    pub course_start_m: f32,
    /// Time limit of a trial, s (30).
    pub time_limit_s: f32,
    /// The stuck window, s (10).
    pub stuck_window_s: f32,
    /// Least progress within the stuck window, m (0.5).
    pub stuck_progress_m: f32,
    /// Half-width of the lateral corridor, m (0.5).
    pub corridor_half_width_m: f32,
    /// Largest |lateral offset| still on the course, m (3: the courses are 8 m wide and spawn
    /// within 0.3 m of their middle). Past it the trial ends, drifting: the robot can no longer
    /// cross, and would walk off the course's edge and count as a fall.
    pub course_half_width_m: f32,
    /// Largest heading change, degrees (45).
    pub max_turn_deg: f32,
    /// Motor temperature limit T_max, C (60).
    pub max_temperature_c: f32,
}

/// One policy step of a trial, as the tracker reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialSample {
    /// Time since the trial started, s.
    pub time_s: f32,
    /// Forward progress from the spawn point, m.
    pub progress_m: f32,
    /// Lateral offset from the spawn point, m.
    pub lateral_m: f32,
    /// Heading change from the start, degrees (wrapped to [-180, 180]).
    pub turn_deg: f32,
    /// Hottest motor temperature now, C.
    pub hottest_c: f32,
    /// Which motor that is (index into `MOTOR_NAMES`).
    pub hottest_motor: usize,
    /// Whether the robot's episode ended at this step (a fall).
    pub fell: bool,
}

/// What a trial recorded up to its end.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrialTracker {
    /// Progress at the end of each whole second, m (for the stuck window).
    progress_by_second: Vec<f32>,
    /// Hottest motor temperature of the trial, C.
    pub peak_c: f32,
    /// The motor that reached it (index into `MOTOR_NAMES`).
    pub peak_motor: usize,
    /// When the course began, s.
    entered_s: Option<f32>,
    /// When the trial ended and how (None while it runs).
    ended: Option<(f32, Ending)>,
    /// Whether a motor passed T_max.
    overheated: bool,
    /// Whether the robot left the corridor or turned past the limit.
    drifted: bool,
    /// Largest |lateral offset|, m.
    pub max_lateral_m: f32,
    /// Largest |heading change|, degrees.
    pub max_turn_deg: f32,
    /// Progress at the last sample, m.
    pub progress_m: f32,
}

/// Why a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ending {
    Crossed,
    Fell,
    Stuck,
    TimeLimit,
    LeftCourse,
}

impl TrialTracker {
    /// A trial starting with its hottest motor at `start_c`.
    pub fn new(start_c: f32) -> Self {
        Self { peak_c: start_c, progress_by_second: vec![0.0], ..Self::default() }
    }

    /// Whether the trial has ended.
    pub fn is_over(&self) -> bool {
        self.ended.is_some()
    }

    /// Records one step; does nothing once the trial has ended.
    pub fn record(&mut self, sample: TrialSample, rules: &TrialRules) {
        if self.ended.is_some() {
            return;
        }
        if sample.fell {
            // The env resets at a fall: the step's state is a new robot's and must not count.
            self.ended = Some((sample.time_s, Ending::Fell));
            return;
        }
        if sample.hottest_c > self.peak_c {
            self.peak_c = sample.hottest_c;
            self.peak_motor = sample.hottest_motor;
        }
        self.overheated |= sample.hottest_c > rules.max_temperature_c;
        self.max_lateral_m = self.max_lateral_m.max(sample.lateral_m.abs());
        self.max_turn_deg = self.max_turn_deg.max(sample.turn_deg.abs());
        self.drifted |=
            sample.lateral_m.abs() > rules.corridor_half_width_m || sample.turn_deg.abs() > rules.max_turn_deg;
        self.progress_m = sample.progress_m;
        if sample.lateral_m.abs() > rules.course_half_width_m {
            debug_assert!(self.drifted, "the course is wider than the corridor");
            self.ended = Some((sample.time_s, Ending::LeftCourse));
            return;
        }
        if self.entered_s.is_none() && sample.progress_m >= rules.course_start_m {
            self.entered_s = Some(sample.time_s);
        }
        while (self.progress_by_second.len() as f32) <= sample.time_s {
            self.progress_by_second.push(sample.progress_m);
        }
        if sample.progress_m >= rules.cross_progress_m {
            self.ended = Some((sample.time_s, Ending::Crossed));
        } else if self.stuck_in_window(sample, rules) {
            self.ended = Some((sample.time_s, Ending::Stuck));
        } else if sample.time_s >= rules.time_limit_s {
            self.ended = Some((sample.time_s, Ending::TimeLimit));
        }
    }

    /// Less than the least progress over the last stuck window (once a whole window has passed).
    fn stuck_in_window(&self, sample: TrialSample, rules: &TrialRules) -> bool {
        if sample.time_s < rules.stuck_window_s {
            return false;
        }
        let window_start = ((sample.time_s - rules.stuck_window_s).floor().max(0.0)) as usize;
        let Some(&earlier) = self.progress_by_second.get(window_start) else {
            return false;
        };
        sample.progress_m - earlier < rules.stuck_progress_m
    }

    /// The trial's outcome (a trial still running at the time limit counts as stuck).
    pub fn outcome(&self) -> Outcome {
        let ending = self.ended.map(|(_, ending)| ending);
        if self.overheated {
            return Outcome::Overheated;
        }
        match ending {
            Some(Ending::Fell) => Outcome::Failed,
            Some(Ending::Stuck | Ending::TimeLimit) | None => Outcome::Stuck,
            Some(Ending::LeftCourse) => Outcome::Drifting,
            Some(Ending::Crossed) if self.drifted => Outcome::Drifting,
            Some(Ending::Crossed) => Outcome::Success,
        }
    }

    /// Time from entering the course to crossing it, s (only for a crossed trial).
    pub fn traversal_s(&self) -> Option<f32> {
        match (self.ended, self.entered_s) {
            (Some((end, Ending::Crossed)), Some(entered)) => Some(end - entered),
            _ => None,
        }
    }

    /// When the trial ended, s.
    pub fn ended_s(&self) -> Option<f32> {
        self.ended.map(|(time, _)| time)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::terrain_trials::RULES;

    /// Runs a synthetic trajectory at 50 Hz: `speed` m/s forward, `lateral(t)`, `turn(t)`,
    /// `hottest(t)`, falling at `fall_s`.
    fn trial(
        speed: f32,
        lateral: impl Fn(f32) -> f32,
        turn: impl Fn(f32) -> f32,
        hottest: impl Fn(f32) -> f32,
        fall_s: Option<f32>,
    ) -> TrialTracker {
        let mut tracker = TrialTracker::new(hottest(0.0));
        for step in 1..=2000 {
            let time_s = step as f32 * 0.02;
            let sample = TrialSample {
                time_s,
                progress_m: speed * time_s,
                lateral_m: lateral(time_s),
                turn_deg: turn(time_s),
                hottest_c: hottest(time_s),
                hottest_motor: 2,
                fell: fall_s.is_some_and(|fall| time_s >= fall),
            };
            tracker.record(sample, &RULES);
            if tracker.is_over() {
                break;
            }
        }
        tracker
    }

    #[test]
    fn a_straight_cool_crossing_is_a_success_with_its_traversal_time() {
        let tracker = trial(1.0, |_| 0.1, |_| 5.0, |_| 30.0, None);
        assert_eq!(tracker.outcome(), Outcome::Success);
        // Enters at 1.5 m (1.5 s), crosses at 7.5 m (7.5 s): 6 s on the course.
        assert!((tracker.traversal_s().unwrap() - 6.0).abs() < 0.03, "{:?}", tracker.traversal_s());
        assert!((tracker.ended_s().unwrap() - 7.5).abs() < 0.03);
    }

    #[test]
    fn a_motor_past_the_limit_is_overheated_even_when_it_crossed() {
        let tracker = trial(1.0, |_| 0.0, |_| 0.0, |time| 58.0 + time * 0.5, None);
        assert_eq!(tracker.outcome(), Outcome::Overheated);
        assert!(tracker.peak_c > 60.0);
    }

    #[test]
    fn a_fall_is_failed_and_its_reset_state_is_not_counted() {
        let tracker = trial(1.0, |_| 0.0, |_| 0.0, |time| if time >= 3.0 { 90.0 } else { 30.0 }, Some(3.0));
        assert_eq!(tracker.outcome(), Outcome::Failed);
        assert_eq!(tracker.peak_c, 30.0);
        assert_eq!(tracker.traversal_s(), None);
    }

    #[test]
    fn an_overheat_that_is_also_a_fall_is_overheated() {
        let tracker = trial(1.0, |_| 0.0, |_| 0.0, |time| 59.0 + time, Some(4.0));
        assert_eq!(tracker.outcome(), Outcome::Overheated);
    }

    #[test]
    fn too_little_progress_in_ten_seconds_is_stuck_and_ends_the_trial() {
        let tracker = trial(0.04, |_| 0.0, |_| 0.0, |_| 30.0, None);
        assert_eq!(tracker.outcome(), Outcome::Stuck);
        assert!((tracker.ended_s().unwrap() - 10.0).abs() < 0.03, "{:?}", tracker.ended_s());
    }

    #[test]
    fn not_across_in_thirty_seconds_is_stuck() {
        // 0.2 m/s: 2 m every 10 s (never stuck by the window), 6 m by 30 s (not across).
        let tracker = trial(0.2, |_| 0.0, |_| 0.0, |_| 30.0, None);
        assert_eq!(tracker.outcome(), Outcome::Stuck);
        assert!((tracker.ended_s().unwrap() - 30.0).abs() < 0.03);
    }

    #[test]
    fn leaving_the_corridor_or_turning_is_drifting() {
        let sideways = trial(1.0, |time| 0.1 * time, |_| 0.0, |_| 30.0, None);
        assert_eq!(sideways.outcome(), Outcome::Drifting);
        assert!(sideways.max_lateral_m > 0.5);
        let turned = trial(1.0, |_| 0.0, |time| if time > 4.0 { -50.0 } else { 0.0 }, |_| 30.0, None);
        assert_eq!(turned.outcome(), Outcome::Drifting);
    }

    #[test]
    fn leaving_the_course_sideways_ends_the_trial_drifting_before_it_can_fall_off_the_edge() {
        // 0.5 m/s sideways: past the course's 3 m at 6 s, before crossing (7.5 m) and the fall at 7 s.
        let tracker = trial(1.0, |time| -0.5 * time, |_| 0.0, |_| 30.0, Some(7.0));
        assert_eq!(tracker.outcome(), Outcome::Drifting);
        assert!((tracker.ended_s().unwrap() - 6.0).abs() < 0.03, "{:?}", tracker.ended_s());
        assert_eq!(tracker.traversal_s(), None);
        // Hot: overheated still comes first.
        let hot = trial(1.0, |time| 0.5 * time, |_| 0.0, |time| 58.0 + time, None);
        assert_eq!(hot.outcome(), Outcome::Overheated);
    }

    #[test]
    fn drifting_and_stuck_at_once_is_stuck() {
        let tracker = trial(0.02, |_| 0.8, |_| 0.0, |_| 30.0, None);
        assert_eq!(tracker.outcome(), Outcome::Stuck);
    }

    #[test]
    fn drifting_then_falling_is_failed() {
        let tracker = trial(1.0, |_| 0.8, |_| 0.0, |_| 30.0, Some(5.0));
        assert_eq!(tracker.outcome(), Outcome::Failed);
    }

    #[test]
    fn the_order_is_the_documented_one() {
        let names: Vec<_> = Outcome::ALL.iter().map(|outcome| outcome.name()).collect();
        assert_eq!(names, ["overheated", "failed", "stuck", "drifting", "success"]);
    }
}
