//! Where an episode ends, the env hands out the history it ended with (for the terminal critic
//! input's latent in stage 2) beside the new episode's: the terminal frame pushed in front of the
//! previous step's history, while the new history holds the new episode's first frame six times.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thermoloco_envs::terrain::TerrainConfig;
use thermoloco_envs::{EnvConfig, VecEnv};

#[test]
fn an_ended_episode_keeps_its_terminal_history() {
    let mut config = EnvConfig { num_envs: 8, seed: 4, terrain: TerrainConfig::flat(), ..EnvConfig::default() };
    // A tight tilt limit ends episodes within a few steps of random actions.
    config.termination.max_tilt_rad = 0.1;
    let mut envs = VecEnv::new(config, 1).unwrap();
    let layout = envs.layout().clone();
    let (frame, history) = (layout.frame_size, layout.history_size);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut ended = 0;
    for _ in 0..200 {
        let before = envs.buffers().histories.clone();
        let actions: Vec<f32> = (0..8 * 12).map(|_| rng.random_range(-1.0..1.0)).collect();
        let buffers = envs.step(&actions, None).unwrap();
        for env in (0..8).filter(|env| buffers.dones[*env] == 1) {
            ended += 1;
            let terminal = &buffers.terminal_histories[env * history..(env + 1) * history];
            let previous = &before[env * history..(env + 1) * history];
            assert_eq!(&terminal[frame..], &previous[..history - frame], "env {env}: older frames shift by one");
            assert_ne!(&terminal[..frame], &previous[..frame], "env {env}: the terminal frame is new");
            let fresh = &buffers.histories[env * history..(env + 1) * history];
            for slot in 1..history / frame {
                assert_eq!(&fresh[slot * frame..(slot + 1) * frame], &fresh[..frame], "env {env}: reset history");
            }
        }
    }
    assert!(ended > 0, "no episode ended: the terminal history is untested");
}
