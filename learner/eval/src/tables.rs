//! An evaluation's tables as the paper prints them (Markdown) and its CSV files, one row per trial,
//! robot or sample.

use std::collections::BTreeMap;
use std::fmt::Write;

use crate::outcome::Outcome;
use crate::scenario::{PolicyReport, Reports, Scenario};
use crate::step_commands::AXES;
use crate::terrain_trials::{Spread, Steering, TerrainTrialsReport};

/// The scenario's tables in Markdown, one column or row per policy.
pub fn markdown(scenario: &Scenario, reports: &Reports) -> String {
    let mut text = String::new();
    match scenario {
        Scenario::Walk(_) => walk_table(&mut text, reports),
        Scenario::LongHorizon(_) => {
            long_horizon_table(&mut text, reports);
            falls_table(&mut text, reports);
        }
        Scenario::StepCommands(_) => step_table(&mut text, reports),
        Scenario::TerrainTrials(settings) => {
            let trials: Vec<(&str, &TerrainTrialsReport)> = reports
                .iter()
                .filter_map(|(name, report)| match report {
                    PolicyReport::TerrainTrials(report) => Some((name.as_str(), report)),
                    _ => None,
                })
                .collect();
            outcome_table(&mut text, &trials);
            table_two(&mut text, &trials, &settings.start_temperatures_c);
        }
        Scenario::LongCourse(_) => crate::course_output::markdown(&mut text, reports),
    }
    text
}

fn walk_table(text: &mut String, reports: &Reports) {
    text.push_str("## Walking check\n\n| policy | mean speed (m/s) | its own estimate (m/s) | speed error (m/s) | lateral speed (m/s) | yaw rate (rad/s) | heading drift (deg) | terminations | upright | passed |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for (name, report) in reports {
        if let PolicyReport::Walk(report) = report {
            let _ = writeln!(
                text,
                "| {name} | {:.3} | {} | {:.3} | {:.3} | {:.3} | {:.1} | {} | {:.3} | {} |",
                report.mean_speed,
                report.mean_estimated_speed.map_or("-".to_string(), |speed| format!("{speed:.3}")),
                report.mean_speed_error,
                report.mean_abs_lateral_speed,
                report.mean_abs_yaw_rate,
                report.mean_heading_drift_deg,
                report.terminations,
                report.upright_fraction,
                if report.passed { "yes" } else { "no" }
            );
        }
    }
}

fn long_horizon_table(text: &mut String, reports: &Reports) {
    text.push_str("## Long-horizon walk (Fig. 5)\n\n| policy | robots | overheated | fell | median first overheat (s) | tracking error (m/s) | peak temperature (C): mean (min/max) |\n|---|---|---|---|---|---|---|\n");
    for (name, report) in reports {
        if let PolicyReport::LongHorizon(report) = report {
            let peaks: Vec<f32> = report.robots.iter().map(|robot| robot.peak_c).collect();
            let median =
                report.median_first_overheat_s.map_or("after the walk".to_string(), |time| format!("{time:.0}"));
            let _ = writeln!(
                text,
                "| {name} | {} | {} | {} | {median} | {:.3} | {} |",
                report.robots.len(),
                report.overheated,
                report.fell,
                report.mean_lin_vel_error,
                Spread::cell(Spread::of(&peaks))
            );
        }
    }
}

/// One figure of a robot's walk (its payload, force, command).
type RobotFigure = fn(&crate::long_horizon::RobotWalk) -> f32;

/// The falls of the long-horizon walk by the robot's payload, base force, last command and time:
/// the share of robots in each half of each range that fell.
fn falls_table(text: &mut String, reports: &Reports) {
    text.push_str(
        "\n## Long-horizon walk: who falls\n\n| policy | by | lower half | upper half |\n|---|---|---|---|\n",
    );
    for (name, report) in reports {
        let PolicyReport::LongHorizon(report) = report else { continue };
        let duration = report.scenario.duration_s;
        let splits: [(&str, f32, RobotFigure); 4] = [
            ("payload, kg (split at 2.5)", 2.5, |robot| robot.payload_kg),
            ("base force, N (split at 30)", 30.0, |robot| robot.force_n),
            ("last planar speed command, m/s (split at 1)", 1.0, |robot| {
                robot.last_command[0].hypot(robot.last_command[1])
            }),
            ("last yaw-rate command magnitude, rad/s (split at 1)", 1.0, |robot| robot.last_command[2].abs()),
        ];
        for (label, split, value) in splits {
            let share = |upper: bool| {
                let group: Vec<_> = report.robots.iter().filter(|robot| (value(robot) >= split) == upper).collect();
                let fell = group.iter().filter(|robot| robot.fell_s.is_some()).count();
                format!("{fell} of {}", group.len())
            };
            let _ = writeln!(text, "| {name} | {label} | {} | {} |", share(false), share(true));
        }
        let early = report.robots.iter().filter(|robot| robot.fell_s.is_some_and(|time| time < duration / 2.0)).count();
        let late = report.robots.iter().filter(|robot| robot.fell_s.is_some_and(|time| time >= duration / 2.0)).count();
        let _ = writeln!(text, "| {name} | time of the fall (split at {:.0} s) | {early} | {late} |", duration / 2.0);
    }
}

fn step_table(text: &mut String, reports: &Reports) {
    text.push_str("## Step commands (Fig. 6)\n\n| policy | start (C) | axis | rise time (s) | overshoot (%) | steady-state error | fell |\n|---|---|---|---|---|---|---|\n");
    for (name, report) in reports {
        if let PolicyReport::StepCommands(report) = report {
            for run in &report.runs {
                for (axis, response) in AXES.iter().zip(&run.axes) {
                    let rise = response.rise_time_s.map_or("--".to_string(), |time| format!("{time:.2}"));
                    let _ = writeln!(
                        text,
                        "| {name} | {:.0} | {axis} | {rise} | {:.0} | {:.3} | {} |",
                        run.start_c, response.overshoot_percent, response.steady_state_error, run.fell
                    );
                }
            }
        }
    }
}

/// Fig. 7: the outcome shares per policy, course and start temperature.
fn outcome_table(text: &mut String, trials: &[(&str, &TerrainTrialsReport)]) {
    text.push_str("## Terrain trials: outcomes (Fig. 7)\n\n");
    if let Some((_, report)) = trials.first() {
        let _ = writeln!(text, "Yaw command: {}.\n", steering_line(report.settings.steering));
    }
    text.push_str("| policy | terrain | start (C) | trials |");
    for outcome in Outcome::ALL {
        let _ = write!(text, " {} |", outcome.name());
    }
    text.push_str("\n|---|---|---|---|---|---|---|---|---|\n");
    for (name, report) in trials {
        for terrain in &report.settings.terrains {
            for &start_c in &report.settings.start_temperatures_c {
                let count = report.group(terrain.name(), start_c).count();
                let _ = write!(text, "| {name} | {} | {start_c:.0} | {count} |", terrain.name());
                for share in report.shares(terrain.name(), start_c) {
                    let _ = write!(text, " {:.1} % |", share * 100.0);
                }
                text.push('\n');
            }
        }
    }
}

/// How the trials' yaw command was set, in words.
fn steering_line(steering: Steering) -> &'static str {
    match steering {
        Steering::Held => "held at zero (the policy alone keeps the course)",
        Steering::Lane => "the lane controller's, steering to the spawn line 2 m ahead",
    }
}

/// Table II: per course, the mean of the per-trial peak motor temperatures at 58 C and the
/// traversal time of the successful trials at 30 and 50 C, each with its offsets to min and max.
fn table_two(text: &mut String, trials: &[(&str, &TerrainTrialsReport)], temperatures: &[f32]) {
    text.push_str("\n## Table II: average maximum temperature (C) and traversal time (s)\n\n| terrain | figure |");
    for (name, _) in trials {
        let _ = write!(text, " {name} |");
    }
    text.push_str("\n|---|---|");
    for _ in trials {
        text.push_str("---|");
    }
    text.push('\n');
    let Some((_, first)) = trials.first() else { return };
    for terrain in &first.settings.terrains {
        for &start_c in temperatures {
            let figure = if start_c >= 58.0 { "max temperature" } else { "traversal time" };
            let _ = write!(text, "| {} | {figure} at {start_c:.0} C |", terrain.name());
            for (_, report) in trials {
                let spread = if start_c >= 58.0 {
                    report.peak_spread(terrain.name(), start_c)
                } else {
                    report.traversal_spread(terrain.name(), start_c)
                };
                let _ = write!(text, " {} |", Spread::cell(spread));
            }
            text.push('\n');
        }
    }
}

fn option(value: Option<f32>) -> String {
    value.map_or(String::new(), |value| format!("{value}"))
}

/// The scenario's CSV files, by name.
pub fn csv_files(scenario: &Scenario, reports: &Reports) -> BTreeMap<String, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut text = String::new();
    match scenario {
        Scenario::Walk(_) => {
            text.push_str("policy,mean_speed,mean_estimated_speed,mean_speed_error,mean_abs_lateral_speed,mean_abs_yaw_rate,mean_heading_drift_deg,terminations,upright_fraction,passed\n");
            for (name, report) in reports {
                if let PolicyReport::Walk(report) = report {
                    let _ = writeln!(
                        text,
                        "{name},{},{},{},{},{},{},{},{},{}",
                        report.mean_speed,
                        report.mean_estimated_speed.map_or(String::new(), |speed| speed.to_string()),
                        report.mean_speed_error,
                        report.mean_abs_lateral_speed,
                        report.mean_abs_yaw_rate,
                        report.mean_heading_drift_deg,
                        report.terminations,
                        report.upright_fraction,
                        report.passed
                    );
                }
            }
            files.insert("walk.csv".to_string(), text.into_bytes());
        }
        Scenario::LongHorizon(_) => {
            text.push_str("policy,robot,peak_c,mean_lin_vel_error,first_overheat_s,overheated_motor,fell_s,fall_reason,payload_kg,force_n,last_vx,last_vy,last_yaw\n");
            for (name, report) in reports {
                if let PolicyReport::LongHorizon(report) = report {
                    for (index, robot) in report.robots.iter().enumerate() {
                        let _ = writeln!(
                            text,
                            "{name},{index},{},{},{},{},{},{},{},{},{},{},{}",
                            robot.peak_c,
                            robot.mean_lin_vel_error,
                            option(robot.first_overheat_s),
                            robot.overheated_motor.as_deref().unwrap_or(""),
                            option(robot.fell_s),
                            robot.fall_reason.as_deref().unwrap_or(""),
                            robot.payload_kg,
                            robot.force_n,
                            robot.last_command[0],
                            robot.last_command[1],
                            robot.last_command[2]
                        );
                    }
                }
            }
            files.insert("robots.csv".to_string(), text.into_bytes());
        }
        Scenario::StepCommands(_) => {
            text.push_str("policy,start_c,time_s,command_vx,command_vy,command_yaw,vx,vy,yaw\n");
            for (name, report) in reports {
                if let PolicyReport::StepCommands(report) = report {
                    for run in &report.runs {
                        for (index, time) in run.time_s.iter().enumerate() {
                            let _ = writeln!(
                                text,
                                "{name},{},{time},{},{},{},{},{},{}",
                                run.start_c,
                                run.command[0][index],
                                run.command[1][index],
                                run.command[2][index],
                                run.response[0][index],
                                run.response[1][index],
                                run.response[2][index]
                            );
                        }
                    }
                }
            }
            files.insert("step_responses.csv".to_string(), text.into_bytes());
        }
        Scenario::TerrainTrials(_) => {
            text.push_str("policy,terrain,start_c,trial,outcome,peak_c,hottest_motor,traversal_s,ended_s,progress_m,max_lateral_m,max_turn_deg\n");
            for (name, report) in reports {
                if let PolicyReport::TerrainTrials(report) = report {
                    for trial in &report.trials {
                        let _ = writeln!(
                            text,
                            "{name},{},{},{},{},{},{},{},{},{},{},{}",
                            trial.terrain,
                            trial.start_c,
                            trial.trial,
                            trial.outcome.name(),
                            trial.peak_c,
                            trial.hottest_motor,
                            option(trial.traversal_s),
                            trial.ended_s,
                            trial.progress_m,
                            trial.max_lateral_m,
                            trial.max_turn_deg
                        );
                    }
                }
            }
            files.insert("trials.csv".to_string(), text.into_bytes());
        }
        Scenario::LongCourse(_) => files.extend(crate::course_output::csv_files(reports)),
    }
    files
}
