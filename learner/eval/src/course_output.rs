//! The long course's outputs: its Markdown tables (per policy: outcomes, first overheat, completion;
//! the residual's RMS action per joint and temperature band, Fig. 8c), CSVs, and PNG plots (the
//! hottest motor over time per robot, Fig. 8b; the RMS heat map, Fig. 8c).

use std::collections::BTreeMap;
use std::fmt::Write;

use plotters::coord::ranged1d::SegmentValue;
use plotters::prelude::*;
use thermoloco_envs::thermal::MOTOR_NAMES;

use crate::long_course::{CourseOutcome, LongCourseReport, ResidualRms};
use crate::plots::{draw_legend, Area, Drawn, FAMILY, POLICY_COLOURS};
use crate::scenario::{PolicyReport, Reports};
use crate::terrain_trials::Spread;

fn courses(reports: &Reports) -> Vec<(&str, &LongCourseReport)> {
    reports
        .iter()
        .filter_map(|(name, report)| match report {
            PolicyReport::LongCourse(report) => Some((name.as_str(), report)),
            _ => None,
        })
        .collect()
}

fn median(mut values: Vec<f32>) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f32::total_cmp);
    Some(values[(values.len() - 1) / 2])
}

fn seconds(value: Option<f32>) -> String {
    value.map_or("--".to_string(), |value| format!("{value:.0}"))
}

/// The long course's tables in Markdown.
pub fn markdown(text: &mut String, reports: &Reports) {
    text.push_str("## Long course (Fig. 8)\n\n| policy | robots | completed | fell | stuck | timed out | overheated | median first overheat (s) | median completion (s) | peak temperature (C): mean (min/max) | falls by section |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (name, report) in courses(reports) {
        let overheats = report.robots.iter().filter_map(|robot| robot.first_overheat_s).collect();
        let completions = report
            .robots
            .iter()
            .filter(|robot| robot.outcome == CourseOutcome::Completed)
            .map(|robot| robot.ended_s)
            .collect();
        let peaks: Vec<f32> = report.robots.iter().map(|robot| robot.peak_c).collect();
        let mut by_section = BTreeMap::<&str, usize>::new();
        for robot in report.robots.iter().filter(|robot| robot.outcome == CourseOutcome::Fell) {
            *by_section.entry(robot.ended_on.as_str()).or_default() += 1;
        }
        let sections: Vec<String> = by_section.iter().map(|(section, count)| format!("{section} {count}")).collect();
        let _ = writeln!(
            text,
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            report.robots.len(),
            report.completed,
            report.fell,
            report.stuck,
            report.timed_out,
            report.overheated,
            seconds(median(overheats)),
            seconds(median(completions)),
            Spread::cell(Spread::of(&peaks)),
            if sections.is_empty() { "--".to_string() } else { sections.join(", ") }
        );
    }
    for (name, report) in courses(reports) {
        let Some(rms) = &report.residual_rms else { continue };
        let _ = write!(
            text,
            "\n## Long course: {name}'s residual RMS action by hottest motor (Fig. 8c)\n\n| band (C) | steps |"
        );
        for motor in MOTOR_NAMES {
            let _ = write!(text, " {motor} |");
        }
        text.push_str(&format!("\n|---|---|{}\n", "---|".repeat(MOTOR_NAMES.len())));
        for ((band, values), steps) in rms.bands.iter().zip(&rms.rms).zip(&rms.steps) {
            let _ = write!(text, "| {band} | {steps} |");
            for joint in 0..MOTOR_NAMES.len() {
                let _ =
                    write!(text, " {} |", values.map_or("--".to_string(), |values| format!("{:.3}", values[joint])));
            }
            text.push('\n');
        }
    }
}

/// The long course's CSVs: one row per robot, one per robot and second, one per band and joint.
pub fn csv_files(reports: &Reports) -> BTreeMap<String, Vec<u8>> {
    let mut robots = String::from(
        "policy,robot,outcome,ended_s,distance_m,ended_on,fall_reason,first_overheat_s,overheated_motor,peak_c\n",
    );
    let mut hottest = String::from("policy,robot,time_s,hottest_c\n");
    let mut rms_rows = String::from("policy,band,steps,motor,rms\n");
    for (name, report) in courses(reports) {
        for (index, robot) in report.robots.iter().enumerate() {
            let outcome = serde_json::to_value(robot.outcome).ok().and_then(|value| value.as_str().map(String::from));
            let _ = writeln!(
                robots,
                "{name},{index},{},{},{},{},{},{},{},{}",
                outcome.unwrap_or_default(),
                robot.ended_s,
                robot.distance_m,
                robot.ended_on,
                robot.fall_reason.as_deref().unwrap_or(""),
                robot.first_overheat_s.map_or(String::new(), |time| time.to_string()),
                robot.overheated_motor.as_deref().unwrap_or(""),
                robot.peak_c
            );
            for (second, value) in robot.hottest_c_every_s.iter().enumerate() {
                let _ = writeln!(hottest, "{name},{index},{},{value}", second + 1);
            }
        }
        let Some(rms) = &report.residual_rms else { continue };
        for ((band, values), steps) in rms.bands.iter().zip(&rms.rms).zip(&rms.steps) {
            let Some(values) = values else { continue };
            for (motor, value) in MOTOR_NAMES.iter().zip(values) {
                let _ = writeln!(rms_rows, "{name},{band},{steps},{motor},{value}");
            }
        }
    }
    BTreeMap::from([
        ("course_robots.csv".to_string(), robots.into_bytes()),
        ("course_hottest.csv".to_string(), hottest.into_bytes()),
        ("course_residual_rms.csv".to_string(), rms_rows.into_bytes()),
    ])
}

/// Fig. 8b: each robot's hottest motor over its walk, one colour per policy, with T_max.
pub fn hottest_over_time(root: &Area<'_>, reports: &Reports) -> Drawn {
    let walks = courses(reports);
    let robots = || walks.iter().flat_map(|(_, report)| report.robots.iter());
    let end = robots().map(|robot| robot.hottest_c_every_s.len()).max().unwrap_or(1).max(1) as f32;
    let (low, high) = robots()
        .flat_map(|robot| robot.hottest_c_every_s.iter())
        .fold((30.0f32, 61.0f32), |(low, high), value| (low.min(*value), high.max(*value)));
    let mut chart = ChartBuilder::on(root)
        .caption("Long course: hottest motor over time (Fig. 8)", (FAMILY, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0f32..end, (low - 1.0)..(high + 1.0))?;
    chart.configure_mesh().x_desc("time, s").y_desc("hottest motor, C").label_style((FAMILY, 14)).draw()?;
    chart.draw_series(std::iter::once(PathElement::new(vec![(0.0, 60.0), (end, 60.0)], BLACK.stroke_width(1))))?;
    for (index, (name, report)) in walks.iter().enumerate() {
        let colour = POLICY_COLOURS[index % POLICY_COLOURS.len()];
        for (robot_index, robot) in report.robots.iter().enumerate() {
            let line = robot.hottest_c_every_s.iter().enumerate().map(|(second, value)| ((second + 1) as f32, *value));
            let series = chart.draw_series(LineSeries::new(line, colour.stroke_width(1)))?;
            if robot_index == 0 {
                series.label(*name).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], colour));
            }
        }
    }
    draw_legend(&mut chart, 14)?;
    Ok(())
}

/// Fig. 8c: the first residual policy's RMS action per joint (columns) and band (rows), white to red.
pub fn residual_heat_map(root: &Area<'_>, reports: &Reports) -> Drawn {
    let Some((name, rms)) =
        courses(reports).into_iter().find_map(|(name, report)| report.residual_rms.as_ref().map(|rms| (name, rms)))
    else {
        return Ok(());
    };
    let ResidualRms { bands, rms, .. } = rms;
    let largest = rms.iter().flatten().flat_map(|values| values.iter()).fold(1e-6f32, |high, value| high.max(*value));
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{name}: residual RMS action by hottest motor (max {largest:.3})"), (FAMILY, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((0..MOTOR_NAMES.len() - 1).into_segmented(), (0..bands.len() - 1).into_segmented())?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(MOTOR_NAMES.len())
        .y_labels(bands.len())
        .x_label_formatter(&|joint| match joint {
            SegmentValue::CenterOf(joint) => MOTOR_NAMES.get(*joint).map_or(String::new(), |name| name.to_string()),
            _ => String::new(),
        })
        .y_label_formatter(&|band| match band {
            SegmentValue::CenterOf(band) => bands.get(*band).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .x_desc("joint")
        .y_desc("hottest motor, C")
        .label_style((FAMILY, 12))
        .draw()?;
    let cells = rms.iter().enumerate().flat_map(|(band, values)| {
        (0..MOTOR_NAMES.len()).map(move |joint| {
            let colour = match values {
                Some(values) => {
                    let level = (values[joint] / largest).clamp(0.0, 1.0);
                    let fade = (255.0 * (1.0 - level)) as u8;
                    RGBColor(255, fade, fade)
                }
                None => RGBColor(220, 220, 220),
            };
            Rectangle::new(
                [
                    (SegmentValue::Exact(joint), SegmentValue::Exact(band)),
                    (SegmentValue::Exact(joint + 1), SegmentValue::Exact(band + 1)),
                ],
                colour.filled(),
            )
        })
    });
    chart.draw_series(cells)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::long_course::{CourseWalk, LongCourse, RmsAccumulator};

    fn robot(outcome: CourseOutcome, ended_s: f32, first_overheat_s: Option<f32>, ended_on: &str) -> CourseWalk {
        CourseWalk {
            outcome,
            ended_s,
            distance_m: 10.0,
            ended_on: ended_on.to_string(),
            fall_reason: None,
            first_overheat_s,
            overheated_motor: first_overheat_s.map(|_| "FL_calf".to_string()),
            peak_c: 50.0 + ended_s / 100.0,
            hottest_c_every_s: vec![30.0, 40.0, 61.0],
        }
    }

    fn report(residual: bool) -> LongCourseReport {
        let mut rms = RmsAccumulator::default();
        rms.add(30.0, &[0.1; 12]);
        rms.add(58.0, &[0.4; 12]);
        LongCourseReport {
            completed: 2,
            fell: 2,
            stuck: 0,
            timed_out: 0,
            overheated: 1,
            robots: vec![
                robot(CourseOutcome::Completed, 700.0, None, "flat"),
                robot(CourseOutcome::Completed, 660.0, None, "flat"),
                robot(CourseOutcome::Fell, 300.0, Some(290.0), "stairs"),
                robot(CourseOutcome::Fell, 100.0, None, "stairs"),
            ],
            residual_rms: residual.then(|| rms.finish()),
            settings: LongCourse::default(),
        }
    }

    #[test]
    fn the_tables_count_outcomes_and_medians_and_print_the_residual_bands() {
        let reports: Reports = vec![
            ("nlp".to_string(), PolicyReport::LongCourse(report(false))),
            ("ours".to_string(), PolicyReport::LongCourse(report(true))),
        ];
        let mut text = String::new();
        markdown(&mut text, &reports);
        // Completions at 660 and 700 s: the lower median is 660; one overheat at 290 s; both falls on stairs.
        assert!(text.contains("| nlp | 4 | 2 | 2 | 0 | 0 | 1 | 290 | 660 |"), "{text}");
        assert!(text.contains("stairs 2"), "{text}");
        assert!(!text.contains("nlp's residual"), "{text}");
        assert!(text.contains("ours's residual RMS"), "{text}");
        assert!(text.contains("| <40 | 1 | 0.100 |"), "{text}");
        assert!(text.contains("| 55-60 | 1 | 0.400 |"), "{text}");
        assert!(text.contains("| 40-45 | 0 | -- |"), "{text}");
        let files = csv_files(&reports);
        let rows = std::str::from_utf8(&files["course_residual_rms.csv"]).unwrap();
        // Two bands with steps, 12 joints each, for the residual policy only.
        assert_eq!(rows.lines().count(), 1 + 2 * 12);
        let hottest = std::str::from_utf8(&files["course_hottest.csv"]).unwrap();
        assert_eq!(hottest.lines().count(), 1 + 2 * 4 * 3);
        let plots = crate::plots::png_files(&crate::scenario::Scenario::LongCourse(LongCourse::default()), &reports);
        assert_eq!(plots.keys().collect::<Vec<_>>(), ["course_hottest.png", "course_residual_rms.png"]);
    }
}
