//! The terrain curriculum per tile kind: which terrains hold the mean level down. legged_gym logs
//! only the mean level over all envs; a mean of 4 can be slopes at 8 and stairs at 1.

use std::collections::BTreeMap;

use serde::Serialize;
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_envs::{EndReason, EpisodeReport};

/// The whole episodes of one tile kind that ended in an iteration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KindStats {
    /// Episodes that ended on tiles of this kind.
    pub episodes: usize,
    /// Their mean terrain level (the level they ran on).
    pub mean_level: f32,
    /// Share of them that ended by a fall (any reason but the time-out), in [0, 1].
    pub fall_share: f32,
    /// Their mean distance from the spawn point at the end, m (the terrain rule's measure).
    pub mean_distance_m: f32,
    /// The falls by end reason (`base_contact`, `tilt`, ...).
    pub falls_by_reason: BTreeMap<String, usize>,
}

/// The running sums of one kind.
#[derive(Default)]
struct Sums {
    episodes: usize,
    levels: f32,
    distance_m: f32,
    falls_by_reason: BTreeMap<String, usize>,
}

/// Per tile kind name (`stairs_up`, ...), the whole episodes among `reports` (an env's first
/// episode after a random start is left out, as the curricula leave it out); kinds with no such
/// episode are absent.
pub fn terrain_kind_stats(reports: &[EpisodeReport], terrain: &TerrainConfig) -> BTreeMap<String, KindStats> {
    let mut sums: BTreeMap<&'static str, Sums> = BTreeMap::new();
    for report in reports.iter().filter(|report| !report.started_mid_episode()) {
        let entry = sums.entry(terrain.column_kind(report.terrain_column).name()).or_default();
        entry.episodes += 1;
        entry.levels += report.terrain_level as f32;
        entry.distance_m += report.distance_m;
        if report.reason != EndReason::TimeOut {
            *entry.falls_by_reason.entry(report.reason.name().to_string()).or_default() += 1;
        }
    }
    sums.into_iter()
        .map(|(name, sums)| {
            let count = sums.episodes as f32;
            let falls: usize = sums.falls_by_reason.values().sum();
            let stats = KindStats {
                episodes: sums.episodes,
                mean_level: sums.levels / count,
                fall_share: falls as f32 / count,
                mean_distance_m: sums.distance_m / count,
                falls_by_reason: sums.falls_by_reason,
            };
            (name.to_string(), stats)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use thermoloco_envs::terrain::TileKind;

    fn report(column: usize, level: usize, reason: EndReason, distance_m: f32, steps_run: u32) -> EpisodeReport {
        EpisodeReport {
            env_id: 0,
            length_steps: 1000,
            steps_run,
            distance_m,
            mean_command_speed: 1.0,
            tracking_lin_vel_sum: 0.0,
            tracking_ang_vel_sum: 0.0,
            return_sum: 0.0,
            reward_terms: [0.0; thermoloco_envs::rewards::NUM_REWARD_TERMS],
            reason,
            terrain_level: level,
            terrain_column: column,
            first_overheat: None,
            peak_motor_temperature_c: 30.0,
        }
    }

    #[test]
    fn episodes_are_grouped_by_their_columns_kind_and_part_episodes_left_out() {
        let terrain = TerrainConfig { num_columns: 20, ..TerrainConfig::default() };
        let stairs_up = (0..20).find(|column| terrain.column_kind(*column) == TileKind::StairsUp).unwrap();
        let slope = (0..20).find(|column| terrain.column_kind(*column) == TileKind::SmoothSlope).unwrap();
        let reports = [
            report(stairs_up, 2, EndReason::TimeOut, 5.0, 1000),
            report(stairs_up, 4, EndReason::BaseContact, 1.0, 1000),
            report(stairs_up, 4, EndReason::Tilt, 0.5, 1000),
            report(slope, 7, EndReason::TimeOut, 6.0, 1000),
            // A part-episode after a random start: not judged.
            report(slope, 0, EndReason::BaseContact, 0.0, 300),
        ];
        let stats = terrain_kind_stats(&reports, &terrain);
        assert_eq!(stats.keys().collect::<Vec<_>>(), ["smooth_slope", "stairs_up"]);
        let stairs = &stats["stairs_up"];
        assert_eq!(stairs.episodes, 3);
        assert!((stairs.mean_level - 10.0 / 3.0).abs() < 1e-6);
        assert!((stairs.fall_share - 2.0 / 3.0).abs() < 1e-6);
        assert!((stairs.mean_distance_m - 6.5 / 3.0).abs() < 1e-6);
        let reasons: Vec<(&str, usize)> =
            stairs.falls_by_reason.iter().map(|(name, count)| (name.as_str(), *count)).collect();
        assert_eq!(reasons, [("base_contact", 1), ("tilt", 1)]);
        let slope = KindStats {
            episodes: 1,
            mean_level: 7.0,
            fall_share: 0.0,
            mean_distance_m: 6.0,
            falls_by_reason: BTreeMap::new(),
        };
        assert_eq!(stats["smooth_slope"], slope);
        assert!(terrain_kind_stats(&[], &terrain).is_empty());
    }
}
