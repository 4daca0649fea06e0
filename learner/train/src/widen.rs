//! Moving first-layer weights between observation layouts: a run initialised from a policy of
//! another layout (an MTP run from a nominal policy, whose frames lack the 12 motor temperatures)
//! gets the source's weight for every input column the two layouts share, found by block name,
//! and a zero weight for every input the source never saw. The new networks then compute exactly
//! what the source's did, whatever the new inputs hold, and training starts from its behaviour.

use std::collections::BTreeMap;

use thermoloco_actor::acting::NET_PREFIX;
use thermoloco_actor::Tensor as PlainTensor;
use thermoloco_envs::layout::{Block, HISTORY_LENGTH};
use thermoloco_envs::ObservationLayout;

use crate::error::{bad_tensor, Result};
use crate::ppo::EstimatorColumns;

/// One input column of a first layer: which history frame (0 outside the encoder), which block,
/// and which value of that block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    /// History frame, newest first (0 for the actor, critic and target encoder).
    pub frame: usize,
    /// Name of the block, e.g. `dof_vel`.
    pub block: &'static str,
    /// Index of the value within its block.
    pub index: usize,
}

/// The columns of an input made of `blocks`, in order, all in history frame `frame`.
pub fn columns_of(blocks: &[Block], frame: usize) -> Vec<Column> {
    blocks
        .iter()
        .flat_map(|block| (0..block.size).map(move |index| Column { frame, block: block.name, index }))
        .collect()
}

/// The input columns of each first layer of the nominal architecture, by parameter name: the
/// actor (frame, v_hat, latent), the critic (frame and privileged tail), the encoder (the history,
/// newest frame first) and the HIM target encoder (the critic's window that the estimator feeds it).
pub fn first_layer_columns(layout: &ObservationLayout) -> Vec<(&'static str, Vec<Column>)> {
    let critic = columns_of(&layout.critic, 0);
    let (offset, size) = EstimatorColumns::of(layout).privileged_frame;
    let target = critic[offset as usize..(offset + size) as usize].to_vec();
    let history = (0..HISTORY_LENGTH).flat_map(|frame| columns_of(&layout.frame, frame)).collect();
    vec![
        ("actor.0.weight", columns_of(&layout.actor, 0)),
        ("critic.0.weight", critic),
        ("encoder.0.weight", history),
        ("target.0.weight", target),
    ]
}

/// Moves the columns of a row-major `[rows, from.len()]` matrix to the layout `to`: each column of
/// `to` takes the `from` column of the same label, or zeros. Every `from` column must have a place
/// in `to`; the error names the first that has none.
pub fn move_columns(values: &[f32], from: &[Column], to: &[Column]) -> std::result::Result<Vec<f32>, Column> {
    debug_assert_eq!(values.len() % from.len().max(1), 0, "values are whole rows");
    if let Some(lost) = from.iter().find(|column| !to.contains(column)) {
        return Err(*lost);
    }
    let sources: Vec<Option<usize>> =
        to.iter().map(|column| from.iter().position(|candidate| candidate == column)).collect();
    let rows = if from.is_empty() { 0 } else { values.len() / from.len() };
    let mut moved = vec![0.0; rows * to.len()];
    for row in 0..rows {
        let source_row = &values[row * from.len()..(row + 1) * from.len()];
        let target_row = &mut moved[row * to.len()..(row + 1) * to.len()];
        for (target, source) in target_row.iter_mut().zip(&sources) {
            if let Some(source) = source {
                *target = source_row[*source];
            }
        }
    }
    Ok(moved)
}

/// `tensors` (a checkpoint's or an exported policy's, trained in layout `from`) with every first
/// layer moved to layout `to`; the other tensors are unchanged, and a first layer the source does
/// not hold (an exported policy's critic) stays absent. A misshapen first layer, or an input of
/// `from` that `to` lacks, is named.
pub fn to_layout(
    tensors: &BTreeMap<String, PlainTensor>,
    from: &ObservationLayout,
    to: &ObservationLayout,
) -> Result<BTreeMap<String, PlainTensor>> {
    let mut moved = tensors.clone();
    if from == to {
        return Ok(moved);
    }
    for ((name, from_columns), (_, to_columns)) in first_layer_columns(from).into_iter().zip(first_layer_columns(to)) {
        let key = format!("{NET_PREFIX}{name}");
        let Some(source) = tensors.get(&key) else { continue };
        if source.shape.len() != 2 || source.shape[1] != from_columns.len() {
            let reason = format!(
                "tensor `{key}` has shape {:?}, its {} layout needs [_, {}]",
                source.shape,
                from.stage.name(),
                from_columns.len()
            );
            return Err(bad_tensor(&key, reason));
        }
        let values = move_columns(&source.values, &from_columns, &to_columns).map_err(|lost| {
            let reason = format!(
                "input `{}` (frame {}) of `{key}` has no place in the {} layout",
                lost.block,
                lost.frame,
                to.stage.name()
            );
            bad_tensor(&key, reason)
        })?;
        moved.insert(key, PlainTensor { shape: vec![source.shape[0], to_columns.len()], values });
    }
    Ok(moved)
}

#[cfg(test)]
mod tests {
    use super::*;
    use thermoloco_envs::Stage;

    fn block(name: &'static str, size: usize) -> Block {
        Block { name, size, from_env: true }
    }

    #[test]
    fn a_new_block_gets_zero_columns_and_the_shared_ones_keep_their_weights() {
        // Worked by hand: rows [1 2 | 3] over blocks a(2), b(1); the target inserts t(1) between them.
        let from = columns_of(&[block("a", 2), block("b", 1)], 0);
        let to = columns_of(&[block("a", 2), block("t", 1), block("b", 1)], 0);
        let moved = move_columns(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &from, &to).unwrap();
        assert_eq!(moved, [1.0, 2.0, 0.0, 3.0, 4.0, 5.0, 0.0, 6.0]);
    }

    #[test]
    fn columns_follow_their_block_and_frame_not_their_position() {
        // Two frames of a(1), b(1): the target orders the blocks b, a within each frame.
        let from: Vec<Column> = (0..2).flat_map(|frame| columns_of(&[block("a", 1), block("b", 1)], frame)).collect();
        let to: Vec<Column> = (0..2).flat_map(|frame| columns_of(&[block("b", 1), block("a", 1)], frame)).collect();
        assert_eq!(move_columns(&[10.0, 11.0, 20.0, 21.0], &from, &to).unwrap(), [11.0, 10.0, 21.0, 20.0]);
    }

    #[test]
    fn the_nominal_layout_fits_inside_the_mtp_layout_but_not_the_other_way() {
        let nominal = ObservationLayout::new(Stage::Nominal);
        let mtp = ObservationLayout::new(Stage::Mtp);
        for ((name, small), (_, large)) in first_layer_columns(&nominal).into_iter().zip(first_layer_columns(&mtp)) {
            let temperatures = large.iter().filter(|column| column.block == "motor_temperatures").count();
            let frames = if name == "encoder.0.weight" { HISTORY_LENGTH } else { 1 };
            assert_eq!(large.len(), small.len() + 12 * frames, "{name}");
            assert_eq!(temperatures, 12 * frames, "{name}");
            assert!(small.iter().all(|column| large.contains(column)), "{name}");
        }
        let mut tensors = BTreeMap::new();
        tensors.insert("net.actor.0.weight".to_string(), PlainTensor { shape: vec![2, 76], values: vec![1.0; 152] });
        let error = to_layout(&tensors, &mtp, &nominal).unwrap_err().to_string();
        assert!(error.contains("motor_temperatures") && error.contains("net.actor.0.weight"), "{error}");
        tensors.insert("net.actor.0.weight".to_string(), PlainTensor { shape: vec![2, 75], values: vec![1.0; 150] });
        let error = to_layout(&tensors, &mtp, &nominal).unwrap_err().to_string();
        assert!(error.contains("[2, 75]") && error.contains("[_, 76]"), "{error}");
    }

    #[test]
    fn an_mtp_network_widened_from_a_nominal_computes_what_the_nominal_did() {
        use tch::nn::Module;
        use tch::{Device, Kind, Tensor};

        use crate::networks::{to_plain, NominalNetworks};
        use crate::runner::network_sizes;

        let config = crate::TrainConfig::default();
        let (nominal_layout, mtp_layout) = (ObservationLayout::new(Stage::Nominal), ObservationLayout::new(Stage::Mtp));
        tch::manual_seed(5);
        let nominal = NominalNetworks::new(network_sizes(&config, &nominal_layout), 0.7, Device::Cpu);
        let mtp = NominalNetworks::new(network_sizes(&config, &mtp_layout), 1.0, Device::Cpu);
        let tensors: BTreeMap<String, PlainTensor> = nominal
            .vs
            .variables()
            .iter()
            .map(|(name, tensor)| (format!("{NET_PREFIX}{name}"), to_plain(tensor)))
            .collect();
        let widened = to_layout(&tensors, &nominal_layout, &mtp_layout).unwrap();
        assert_eq!(
            crate::weights::initialise_networks(&mtp, &widened).unwrap(),
            0,
            "every variable comes from the nominal"
        );
        // Random MTP inputs (temperatures included), and the same values without the temperatures.
        let options = (Kind::Float, Device::Cpu);
        let histories = Tensor::randn([9, mtp_layout.history_size as i64], options) * 3.0;
        let critic = Tensor::randn([9, mtp_layout.critic_size as i64], options) * 3.0;
        let columns: BTreeMap<&str, (Vec<Column>, Vec<Column>)> = first_layer_columns(&nominal_layout)
            .into_iter()
            .zip(first_layer_columns(&mtp_layout))
            .map(|((name, small), (_, large))| (name, (small, large)))
            .collect();
        let without_temperatures = |input: &Tensor, layer: &str| {
            let (small, large) = &columns[layer];
            let kept: Vec<i64> =
                small.iter().map(|column| large.iter().position(|c| c == column).unwrap() as i64).collect();
            input.index_select(1, &Tensor::from_slice(&kept))
        };
        let (offset, size) = EstimatorColumns::of(&mtp_layout).privileged_frame;
        let (nominal_offset, nominal_size) = EstimatorColumns::of(&nominal_layout).privileged_frame;
        let nominal_critic = without_temperatures(&critic, "critic.0.weight");
        let pairs = tch::no_grad(|| {
            let nominal_histories = without_temperatures(&histories, "encoder.0.weight");
            [
                ("encoder", mtp.encode(&histories).1, nominal.encode(&nominal_histories).1),
                ("actor", mtp.action_mean(&histories), nominal.action_mean(&nominal_histories)),
                ("critic", mtp.value(&critic), nominal.value(&nominal_critic)),
                (
                    "target",
                    mtp.target.forward(&critic.narrow(1, offset, size)),
                    nominal.target.forward(&nominal_critic.narrow(1, nominal_offset, nominal_size)),
                ),
            ]
        });
        for (name, widened, original) in pairs {
            let difference = (&widened - &original).abs().max().double_value(&[]);
            assert!(difference < 1e-5, "{name}: {difference}");
            assert!(original.abs().max().double_value(&[]) > 1e-3, "{name}: a real output");
        }
        assert_eq!(Vec::<f32>::try_from(&mtp.std).unwrap(), vec![0.7; 12]);
    }
}
