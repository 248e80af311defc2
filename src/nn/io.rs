//! Weights to bytes and back: safetensors with the architecture and scaling as metadata.

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor, Var};
use safetensors::SafeTensors;
use safetensors::tensor::Dtype as StDtype;
use serde::{Deserialize, Serialize};

use super::net::{Layer, Net, NetDType, Normalization, layer_shapes};
use super::{NetConfig, NnError};
use crate::sim::StateLayout;

/// The safetensors metadata key holding [`Meta`] as JSON (one key, so the bytes are
/// deterministic: safetensors writes its metadata map in hash order).
pub const META_KEY: &str = "fitbench.net";
/// Format version of [`Meta`].
pub const FORMAT: u32 = 1;

/// What the metadata records besides the tensors.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    format: u32,
    dof: usize,
    config: NetConfig,
    normalization: Normalization,
}

fn weights_err(field: impl Into<String>, why: impl Into<String>) -> NnError {
    NnError::Weights {
        field: field.into(),
        why: why.into(),
    }
}

impl Net {
    /// The network as safetensors bytes: tensors `attention.{i}.weight|bias`,
    /// `action.{i}.weight|bias` (weights (out, in), in the network's dtype) and metadata key
    /// `fitbench.net` = JSON {format, dof, config, normalization}. Deterministic: the same
    /// network gives the same bytes.
    pub fn to_safetensors(&self) -> Result<Vec<u8>, NnError> {
        let meta = Meta {
            format: FORMAT,
            dof: self.layout.dof,
            config: self.config.clone(),
            normalization: self.norm.clone(),
        };
        let json = serde_json::to_string(&meta)
            .map_err(|e| weights_err("metadata", format!("cannot serialise: {e}")))?;
        let tensors: Vec<(String, Tensor)> = self
            .vars()
            .into_iter()
            .map(|(n, v)| (n, v.as_tensor().clone()))
            .collect();
        safetensors::tensor::serialize(
            tensors.iter().map(|(n, t)| (n.as_str(), t)),
            Some(HashMap::from([(META_KEY.to_string(), json)])),
        )
        .map_err(|e| weights_err("tensors", e.to_string()))
    }

    /// Read a network back from [`Net::to_safetensors`] bytes. Every problem is an error
    /// naming the header, metadata field or tensor at fault (never a panic).
    pub fn from_safetensors(bytes: &[u8]) -> Result<Net, NnError> {
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| weights_err("header", format!("not safetensors: {e}")))?;
        let json = header
            .metadata()
            .as_ref()
            .and_then(|m| m.get(META_KEY))
            .ok_or_else(|| {
                weights_err(
                    format!("__metadata__.{META_KEY}"),
                    "missing: not a fitbench network (write it with Net::to_safetensors)",
                )
            })?;
        let meta: Meta = serde_json::from_str(json)
            .map_err(|e| weights_err(format!("__metadata__.{META_KEY}"), e.to_string()))?;
        if meta.format != FORMAT {
            return Err(weights_err(
                format!("__metadata__.{META_KEY}.format"),
                format!(
                    "version {} is not {FORMAT}, the one this fitbench reads",
                    meta.format
                ),
            ));
        }
        meta.config
            .validate()
            .map_err(|e| weights_err(format!("__metadata__.{META_KEY}.config"), e.to_string()))?;
        if meta.dof == 0 || meta.dof > 64 {
            return Err(weights_err(
                format!("__metadata__.{META_KEY}.dof"),
                format!("{} joints: expected 1..=64", meta.dof),
            ));
        }
        let layout = StateLayout::new(meta.dof);
        meta.normalization.validate(layout).map_err(|e| {
            weights_err(
                format!("__metadata__.{META_KEY}.normalization"),
                e.to_string(),
            )
        })?;
        let st =
            SafeTensors::deserialize(bytes).map_err(|e| weights_err("tensors", e.to_string()))?;
        let (att_shapes, act_shapes) = layer_shapes(&meta.config, layout);
        let mut dtype: Option<NetDType> = None;
        let mut load = |name: String, shape: &[usize]| -> Result<Var, NnError> {
            let view = st.tensor(&name).map_err(|_| {
                weights_err(
                    name.clone(),
                    format!("missing (the config needs a tensor of shape {shape:?})"),
                )
            })?;
            let dt = match view.dtype() {
                StDtype::F32 => NetDType::F32,
                StDtype::F64 => NetDType::F64,
                other => {
                    return Err(weights_err(
                        name,
                        format!("dtype {other:?}; expected F32 or F64"),
                    ));
                }
            };
            if *dtype.get_or_insert(dt) != dt {
                return Err(weights_err(
                    name,
                    "dtype differs from the other tensors' (all must be F32 or all F64)",
                ));
            }
            if view.shape() != shape {
                return Err(weights_err(
                    name,
                    format!("shape {:?}; the config needs {shape:?}", view.shape()),
                ));
            }
            let t = Tensor::from_raw_buffer(view.data(), dt.candle(), shape, &Device::Cpu)?;
            let finite = t
                .to_dtype(DType::F64)?
                .flatten_all()?
                .to_vec1::<f64>()?
                .iter()
                .all(|v| v.is_finite());
            if !finite {
                return Err(weights_err(name, "contains a value that is not finite"));
            }
            Ok(Var::from_tensor(&t)?)
        };
        let mut layers = |prefix: &str, shapes: &[(usize, usize)]| -> Result<Vec<Layer>, NnError> {
            shapes
                .iter()
                .enumerate()
                .map(|(i, &(n_in, n_out))| {
                    Ok(Layer {
                        w: load(format!("{prefix}.{i}.weight"), &[n_out, n_in])?,
                        b: load(format!("{prefix}.{i}.bias"), &[n_out])?,
                    })
                })
                .collect()
        };
        let attention = layers("attention", &att_shapes)?;
        let action = layers("action", &act_shapes)?;
        let expected = 2 * (att_shapes.len() + act_shapes.len());
        if st.len() != expected {
            let known: Vec<String> = (0..att_shapes.len())
                .flat_map(|i| {
                    [
                        format!("attention.{i}.weight"),
                        format!("attention.{i}.bias"),
                    ]
                })
                .chain(
                    (0..act_shapes.len())
                        .flat_map(|i| [format!("action.{i}.weight"), format!("action.{i}.bias")]),
                )
                .collect();
            let extra = st
                .names()
                .into_iter()
                .find(|n| !known.iter().any(|k| k == n))
                .unwrap_or("?")
                .to_string();
            return Err(weights_err(
                extra,
                "a tensor the config does not have (the metadata and tensors disagree)",
            ));
        }
        Net::from_parts(
            meta.config,
            layout,
            dtype.unwrap_or_default(),
            meta.normalization,
            attention,
            action,
        )
    }
}
