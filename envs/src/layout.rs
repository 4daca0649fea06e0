//! The observation layouts of every stage, in one documented type.
//!
//! | stage | actor input | encoder input | critic input |
//! |---|---|---|---|
//! | nominal | frame 45 + v_hat 3 + latent 16 = 64 | history 6 x 45 = 270, newest first | frame 45 + lin vel 3 + force 3 + heights 187 = 238 |
//! | residual | cmd 3, ang vel 3, gravity 3, q 12, dq 12, temperatures 12, latent 16, last residual action 12 = 73 | nominal history 6 x 45 | o_res 73 + lin vel 3 + force 3 + heights 187 = 266 |
//! | mtp | frame 57 (45 + temperatures 12) + v_hat 3 + latent 16 = 76 | history 6 x 57 = 342 | 57 + 3 + 3 + 187 = 250 |
//!
//! The env produces every part except `v_hat` and `latent`, which come from the (learner's or
//! actor's) encoder and are spliced in where the layout says.

use serde::{Deserialize, Serialize};

/// Training stage; fixes the observation layout and the reward set.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Stage 1: nominal locomotion policy with the HIM encoder.
    Nominal,
    /// Stage 2: thermal residual policy on the frozen nominal.
    Residual,
    /// Monolithic thermal policy baseline (nominal architecture plus temperatures).
    Mtp,
}

impl Stage {
    /// The stage's name as written in configs.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Nominal => "nominal",
            Stage::Residual => "residual",
            Stage::Mtp => "mtp",
        }
    }
}

/// Number of actuated joints of a quadruped.
pub const NUM_JOINTS: usize = 12;
/// Frames in the encoder history (HIMLoco).
pub const HISTORY_LENGTH: usize = 6;
/// Height-scan points: 17 x 11.
pub const NUM_HEIGHT_POINTS: usize = 187;
/// Size of the base proprioceptive frame: cmd 3, ang vel 3, gravity 3, q - q0 12, dq 12, last action 12.
pub const BASE_FRAME_SIZE: usize = 45;
/// Encoder output: velocity estimate 3 plus latent 16.
pub const ESTIMATE_SIZE: usize = 3;
/// Latent size of the HIM encoder.
pub const LATENT_SIZE: usize = 16;

/// One named, contiguous block of an observation vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Block {
    /// Name of the block, e.g. `ang_vel`.
    pub name: &'static str,
    /// Number of values.
    pub size: usize,
    /// Whether the env fills it (`false`: the encoder does).
    pub from_env: bool,
}

const fn env(name: &'static str, size: usize) -> Block {
    Block { name, size, from_env: true }
}

const fn encoder(name: &'static str, size: usize) -> Block {
    Block { name, size, from_env: false }
}

/// Sizes of every observation of a stage, computed once.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObservationLayout {
    /// The stage this layout belongs to.
    pub stage: Stage,
    /// Blocks of the per-step proprioceptive frame (the encoder history's unit).
    pub frame: Vec<Block>,
    /// Blocks of the actor's input, in order.
    pub actor: Vec<Block>,
    /// Blocks of the critic's input, in order.
    pub critic: Vec<Block>,
    /// Size of one frame.
    pub frame_size: usize,
    /// Size of the encoder input (`HISTORY_LENGTH * frame_size`).
    pub history_size: usize,
    /// Size of the actor input.
    pub actor_size: usize,
    /// Size of the critic input.
    pub critic_size: usize,
    /// Size of the critic's privileged tail (lin vel 3 + force 3 + heights 187, or 0 when the
    /// critic sees the frame only).
    pub privileged_size: usize,
}

fn total(blocks: &[Block]) -> usize {
    blocks.iter().map(|block| block.size).sum()
}

fn base_frame() -> Vec<Block> {
    vec![
        env("commands", 3),
        env("ang_vel", 3),
        env("projected_gravity", 3),
        env("dof_pos", NUM_JOINTS),
        env("dof_vel", NUM_JOINTS),
        env("last_action", NUM_JOINTS),
    ]
}

fn observed_frame(options: LayoutOptions) -> Vec<Block> {
    let mut frame = Vec::new();
    if options.base_lin_vel {
        frame.push(env("base_lin_vel", 3));
    }
    frame.extend(base_frame());
    frame
}

fn privileged() -> Vec<Block> {
    vec![env("base_lin_vel", 3), env("external_force", 3), env("heights", NUM_HEIGHT_POINTS)]
}

/// The options of a layout that the env config sets (legged_gym's flat recipe differs from the paper's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayoutOptions {
    /// The base linear velocity heads the frame (observed, not estimated).
    pub base_lin_vel: bool,
    /// The critic gets the privileged tail (lin vel, force, heights).
    pub privileged_critic: bool,
    /// The actor gets the HIM encoder's estimate and latent.
    pub estimator: bool,
}

impl Default for LayoutOptions {
    fn default() -> Self {
        Self { base_lin_vel: false, privileged_critic: true, estimator: true }
    }
}

impl ObservationLayout {
    /// The paper's layout of `stage`.
    pub fn new(stage: Stage) -> Self {
        Self::with_options(stage, LayoutOptions::default())
    }

    /// The layout of `stage` with `options` (the nominal and MTP stages honour them; the residual
    /// stage's observation is eq. 5 whatever they say, and its critic is always privileged).
    pub fn with_options(stage: Stage, options: LayoutOptions) -> Self {
        let tail = |mut blocks: Vec<Block>| {
            if options.privileged_critic {
                blocks.extend(privileged());
            }
            blocks
        };
        let estimate = |mut blocks: Vec<Block>| {
            if options.estimator {
                blocks.extend([encoder("v_hat", ESTIMATE_SIZE), encoder("latent", LATENT_SIZE)]);
            }
            blocks
        };
        let (frame, actor, critic) = match stage {
            Stage::Nominal => {
                let frame = observed_frame(options);
                (frame.clone(), estimate(frame.clone()), tail(frame))
            }
            Stage::Residual => {
                let frame = base_frame();
                let actor = vec![
                    env("commands", 3),
                    env("ang_vel", 3),
                    env("projected_gravity", 3),
                    env("dof_pos", NUM_JOINTS),
                    env("dof_vel", NUM_JOINTS),
                    env("motor_temperatures", NUM_JOINTS),
                    encoder("latent", LATENT_SIZE),
                    env("last_residual_action", NUM_JOINTS),
                ];
                let mut critic = actor.clone();
                critic.extend(privileged());
                (frame, actor, critic)
            }
            Stage::Mtp => {
                let mut frame = observed_frame(options);
                frame.push(env("motor_temperatures", NUM_JOINTS));
                (frame.clone(), estimate(frame.clone()), tail(frame))
            }
        };
        let frame_size = total(&frame);
        let privileged_size =
            if options.privileged_critic || stage == Stage::Residual { total(&privileged()) } else { 0 };
        Self {
            privileged_size,
            stage,
            frame_size,
            history_size: HISTORY_LENGTH * frame_size,
            actor_size: total(&actor),
            critic_size: total(&critic),
            frame,
            actor,
            critic,
        }
    }

    /// Offset and size of the block `name` in the critic input, if present.
    pub fn critic_block(&self, name: &str) -> Option<(usize, usize)> {
        find(&self.critic, name)
    }

    /// Offset and size of the block `name` in the actor input, if present.
    pub fn actor_block(&self, name: &str) -> Option<(usize, usize)> {
        find(&self.actor, name)
    }

    /// A one-line-per-block description (used by the snapshot test and `--describe` tools).
    pub fn describe(&self) -> String {
        let mut text = format!("stage {}\n", self.stage.name());
        for (title, blocks, size) in [
            ("frame", &self.frame, self.frame_size),
            ("actor", &self.actor, self.actor_size),
            ("critic", &self.critic, self.critic_size),
        ] {
            let parts: Vec<String> = blocks
                .iter()
                .map(|block| {
                    let source = if block.from_env { "" } else { "*" };
                    format!("{}{source} {}", block.name, block.size)
                })
                .collect();
            text.push_str(&format!("{title} {size}: {}\n", parts.join(", ")));
        }
        text.push_str(&format!("history {} = {} x {}\n", self.history_size, HISTORY_LENGTH, self.frame_size));
        text
    }
}

fn find(blocks: &[Block], name: &str) -> Option<(usize, usize)> {
    let mut offset = 0;
    for block in blocks {
        if block.name == name {
            return Some((offset, block.size));
        }
        offset += block.size;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_match_the_issue_table() {
        let nominal = ObservationLayout::new(Stage::Nominal);
        assert_eq!(
            (nominal.frame_size, nominal.actor_size, nominal.history_size, nominal.critic_size),
            (45, 64, 270, 238)
        );
        let residual = ObservationLayout::new(Stage::Residual);
        assert_eq!(
            (residual.frame_size, residual.actor_size, residual.history_size, residual.critic_size),
            (45, 73, 270, 266)
        );
        let mtp = ObservationLayout::new(Stage::Mtp);
        assert_eq!((mtp.frame_size, mtp.actor_size, mtp.history_size, mtp.critic_size), (57, 76, 342, 250));
    }

    #[test]
    fn layout_snapshot() {
        let text: String = [Stage::Nominal, Stage::Residual, Stage::Mtp]
            .into_iter()
            .map(|stage| ObservationLayout::new(stage).describe())
            .collect();
        let expected = include_str!("../tests/snapshots/layouts.txt");
        assert_eq!(text, expected, "layout changed; update envs/tests/snapshots/layouts.txt deliberately");
    }

    #[test]
    fn legged_gym_flat_layout_observes_velocity_and_shares_the_critic_input() {
        let options = LayoutOptions { base_lin_vel: true, privileged_critic: false, estimator: false };
        let layout = ObservationLayout::with_options(Stage::Nominal, options);
        assert_eq!((layout.frame_size, layout.actor_size, layout.critic_size), (48, 48, 48));
        assert_eq!(layout.actor_block("base_lin_vel"), Some((0, 3)));
        assert_eq!(layout.privileged_size, 0);
        assert_eq!(ObservationLayout::new(Stage::Nominal).privileged_size, 193);
        assert_eq!(ObservationLayout::new(Stage::Residual).privileged_size, 193);
    }

    #[test]
    fn blocks_are_found() {
        let nominal = ObservationLayout::new(Stage::Nominal);
        assert_eq!(nominal.critic_block("heights"), Some((51, 187)));
        assert_eq!(nominal.actor_block("latent"), Some((48, 16)));
    }
}
