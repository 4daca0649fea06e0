//! Moving network parameters and optimiser moments between tch and checkpoint tensors.

use std::collections::BTreeMap;

use tch::Tensor;
use thermoloco_actor::Tensor as PlainTensor;

use thermoloco_actor::acting::{is_acting_variable, NET_PREFIX};

use crate::error::{bad_tensor, Result};
use crate::networks::{to_plain, ActorCritic};
use crate::ppo::Ppo;

/// Every parameter (`net.<name>`) and Adam moment (`adam.<group>.<m|v>.<name>`).
pub fn collect(networks: &dyn ActorCritic, ppo: &Ppo) -> BTreeMap<String, PlainTensor> {
    let mut tensors = BTreeMap::new();
    for (name, tensor) in networks.variables() {
        tensors.insert(format!("{NET_PREFIX}{name}"), to_plain(&tensor));
    }
    for (group, optimiser) in [("policy", &ppo.policy_optimiser), ("estimator", &ppo.estimator_optimiser)] {
        for (index, name) in optimiser.names.iter().enumerate() {
            tensors.insert(format!("adam.{group}.m.{name}"), to_plain(&optimiser.first[index]));
            tensors.insert(format!("adam.{group}.v.{name}"), to_plain(&optimiser.second[index]));
        }
    }
    tensors
}

fn copy_into(target: &Tensor, source: &PlainTensor, name: &str) -> Result<()> {
    let shape: Vec<usize> = target.size().iter().map(|value| *value as usize).collect();
    if shape != source.shape {
        return Err(bad_tensor(
            name,
            format!("tensor `{name}` has shape {:?}, the network needs {shape:?}", source.shape),
        ));
    }
    let values = Tensor::from_slice(&source.values).view(target.size().as_slice()).to_device(target.device());
    tch::no_grad(|| {
        let mut destination = target.shallow_clone();
        destination.copy_(&values);
    });
    Ok(())
}

fn fetch<'a>(tensors: &'a BTreeMap<String, PlainTensor>, name: &str) -> Result<&'a PlainTensor> {
    tensors.get(name).ok_or_else(|| bad_tensor(name, format!("tensor `{name}` is missing")))
}

/// Restores every network parameter; a missing or misshapen tensor is named.
pub fn restore_networks(networks: &dyn ActorCritic, tensors: &BTreeMap<String, PlainTensor>) -> Result<()> {
    for (name, tensor) in networks.variables() {
        copy_into(&tensor, fetch(tensors, &format!("{NET_PREFIX}{name}"))?, &name)?;
    }
    Ok(())
}

/// Initialises a new run from another run's weights: a full checkpoint restores every network; an
/// exported policy (`thermoloco export`: actor, encoder and std only) restores its acting part and
/// leaves the training-only networks (critic, HIM target encoder and prototypes) at their fresh
/// initialisation. Returns how many variables stayed fresh. A missing acting tensor, or any
/// misshapen one, is named.
pub fn initialise_networks(networks: &dyn ActorCritic, tensors: &BTreeMap<String, PlainTensor>) -> Result<usize> {
    let mut fresh = 0;
    for (name, tensor) in networks.variables() {
        let key = format!("{NET_PREFIX}{name}");
        if !tensors.contains_key(&key) && !is_acting_variable(&name) {
            fresh += 1;
            continue;
        }
        copy_into(&tensor, fetch(tensors, &key)?, &name)?;
    }
    Ok(fresh)
}

/// Restores parameters and moments from checkpoint tensors; a missing or misshapen tensor is named.
pub fn restore(networks: &dyn ActorCritic, ppo: &mut Ppo, tensors: &BTreeMap<String, PlainTensor>) -> Result<()> {
    let fetch = |name: &str| fetch(tensors, name);
    restore_networks(networks, tensors)?;
    for (group, optimiser) in [("policy", &mut ppo.policy_optimiser), ("estimator", &mut ppo.estimator_optimiser)] {
        for index in 0..optimiser.names.len() {
            let name = optimiser.names[index].clone();
            copy_into(&optimiser.first[index], fetch(&format!("adam.{group}.m.{name}"))?, &name)?;
            copy_into(&optimiser.second[index], fetch(&format!("adam.{group}.v.{name}"))?, &name)?;
        }
    }
    Ok(())
}
