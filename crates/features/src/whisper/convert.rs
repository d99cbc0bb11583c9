//! CTranslate2 Whisper (`WhisperSpec`) -> safetensors with OpenAI's own tensor names.
//!
//! CTranslate2 fuses the self-attention projections as rows `[q; k; v]` and the
//! cross-attention key/value as `[k; v]`, adds a zero key bias, and names layer norms
//! `gamma`/`beta`. The converted file splits the fusions and uses OpenAI's names
//! (`encoder.blocks.0.attn.query.weight`, ...), so it reads like Whisper's own checkpoint.
//! Values keep their stored precision (Whisper base: float16, half the size of f32); the
//! loader widens them to f32. The model's dimensions go into the safetensors metadata.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, TensorView};

use super::WhisperDims;
use crate::ct2::{Ct2DType, Ct2Model};
use crate::error::{Error, Result};

/// Metadata key holding the JSON of [`WhisperDims`].
pub const DIMS_METADATA_KEY: &str = "hava.whisper.dims";

/// One converted tensor.
#[derive(Debug, Clone)]
pub struct ConvertedTensor {
    pub name: String,
    pub dtype: Ct2DType,
    pub shape: Vec<usize>,
    pub bytes: Vec<u8>,
}

fn safetensors_dtype(dtype: Ct2DType) -> Dtype {
    match dtype {
        Ct2DType::F32 => Dtype::F32,
        Ct2DType::F16 => Dtype::F16,
        Ct2DType::BF16 => Dtype::BF16,
        Ct2DType::I8 => Dtype::I8,
        Ct2DType::I16 => Dtype::I16,
        Ct2DType::I32 => Dtype::I32,
    }
}

struct Converter<'a> {
    model: &'a Ct2Model,
    out: Vec<ConvertedTensor>,
}

impl Converter<'_> {
    fn bad(&self, message: String) -> Error {
        Error::model_file(self.model.path(), message)
    }

    fn float(&self, name: &str) -> Result<(Ct2DType, Vec<usize>, Vec<u8>)> {
        let (t, bytes) = self.model.require(name)?;
        if !matches!(t.dtype, Ct2DType::F32 | Ct2DType::F16 | Ct2DType::BF16) {
            return Err(self.bad(format!(
                "tensor '{name}' is {:?}; quantised models are not supported",
                t.dtype
            )));
        }
        Ok((t.dtype, t.shape.clone(), bytes.to_vec()))
    }

    fn copy(&mut self, from: &str, to: &str, shape: &[usize]) -> Result<()> {
        let (dtype, have, bytes) = self.float(from)?;
        if have != shape {
            return Err(self.bad(format!(
                "tensor '{from}' has shape {have:?}, expected {shape:?}"
            )));
        }
        self.out.push(ConvertedTensor {
            name: to.into(),
            dtype,
            shape: have,
            bytes,
        });
        Ok(())
    }

    /// Splits a row-fused tensor (`[a; b; ...]` along dim 0) into equal parts named `to`
    /// (an empty name drops that part, but only if it is all zeros).
    fn split(&mut self, from: &str, to: &[&str], rows: usize, cols: Option<usize>) -> Result<()> {
        let (dtype, have, bytes) = self.float(from)?;
        let expected: Vec<usize> = std::iter::once(rows * to.len()).chain(cols).collect();
        if have != expected {
            return Err(self.bad(format!(
                "fused tensor '{from}' has shape {have:?}, expected {expected:?}"
            )));
        }
        let part_len = bytes.len() / to.len();
        let part_shape: Vec<usize> = std::iter::once(rows).chain(cols).collect();
        for (i, name) in to.iter().enumerate() {
            let part = &bytes[i * part_len..(i + 1) * part_len];
            if name.is_empty() {
                if part.iter().any(|&b| b != 0) {
                    return Err(self.bad(format!(
                        "part {i} of '{from}' should be the zero key bias but is not zero"
                    )));
                }
                continue;
            }
            self.out.push(ConvertedTensor {
                name: (*name).into(),
                dtype,
                shape: part_shape.clone(),
                bytes: part.to_vec(),
            });
        }
        Ok(())
    }

    fn norm(&mut self, from: &str, to: &str, d: usize) -> Result<()> {
        self.copy(&format!("{from}/gamma"), &format!("{to}.weight"), &[d])?;
        self.copy(&format!("{from}/beta"), &format!("{to}.bias"), &[d])
    }

    fn linear(&mut self, from: &str, to: &str, out_dim: usize, in_dim: usize) -> Result<()> {
        self.copy(
            &format!("{from}/weight"),
            &format!("{to}.weight"),
            &[out_dim, in_dim],
        )?;
        self.copy(&format!("{from}/bias"), &format!("{to}.bias"), &[out_dim])
    }

    fn mlp(&mut self, from: &str, to: &str, d: usize) -> Result<()> {
        self.norm(&format!("{from}/layer_norm"), &format!("{to}.mlp_ln"), d)?;
        self.linear(
            &format!("{from}/linear_0"),
            &format!("{to}.mlp.0"),
            4 * d,
            d,
        )?;
        self.linear(
            &format!("{from}/linear_1"),
            &format!("{to}.mlp.2"),
            d,
            4 * d,
        )
    }

    fn self_attention(&mut self, from: &str, to: &str, ln: &str, d: usize) -> Result<()> {
        self.norm(&format!("{from}/layer_norm"), &format!("{to}.{ln}"), d)?;
        let names =
            |suffix: &str| ["query", "key", "value"].map(|p| format!("{to}.attn.{p}.{suffix}"));
        let weights = names("weight");
        let biases = names("bias");
        self.split(
            &format!("{from}/linear_0/weight"),
            &weights.each_ref().map(String::as_str),
            d,
            Some(d),
        )?;
        // Whisper's key projection has no bias; CTranslate2 stores a zero one.
        self.split(
            &format!("{from}/linear_0/bias"),
            &[&biases[0], "", &biases[2]],
            d,
            None,
        )?;
        self.linear(&format!("{from}/linear_1"), &format!("{to}.attn.out"), d, d)
    }

    fn cross_attention(&mut self, from: &str, to: &str, d: usize) -> Result<()> {
        self.norm(
            &format!("{from}/layer_norm"),
            &format!("{to}.cross_attn_ln"),
            d,
        )?;
        self.linear(
            &format!("{from}/linear_0"),
            &format!("{to}.cross_attn.query"),
            d,
            d,
        )?;
        self.split(
            &format!("{from}/linear_1/weight"),
            &[
                &format!("{to}.cross_attn.key.weight"),
                &format!("{to}.cross_attn.value.weight"),
            ],
            d,
            Some(d),
        )?;
        self.split(
            &format!("{from}/linear_1/bias"),
            &["", &format!("{to}.cross_attn.value.bias")],
            d,
            None,
        )?;
        self.linear(
            &format!("{from}/linear_2"),
            &format!("{to}.cross_attn.out"),
            d,
            d,
        )
    }
}

fn count_layers(model: &Ct2Model, prefix: &str) -> usize {
    (0..)
        .take_while(|i| {
            model
                .get(&format!("{prefix}/layer_{i}/ffn/linear_0/weight"))
                .is_some()
        })
        .count()
}

/// Reads the dimensions of a CTranslate2 Whisper model from its tensor shapes.
pub fn ct2_dims(model: &Ct2Model) -> Result<WhisperDims> {
    let bad = |m: String| Error::model_file(model.path(), m);
    if model.spec != "WhisperSpec" {
        return Err(bad(format!(
            "model spec is '{}', not WhisperSpec",
            model.spec
        )));
    }
    let shape = |name: &str| -> Result<Vec<usize>> { Ok(model.require(name)?.0.shape.clone()) };
    let conv1 = shape("encoder/conv1/weight")?;
    let enc_pos = shape("encoder/position_encodings/encodings")?;
    let emb = shape("decoder/embeddings/weight")?;
    let dec_pos = shape("decoder/position_encodings/encodings")?;
    let (&[d, n_mels, 3], &[n_audio_ctx, d2], &[n_vocab, d3], &[n_text_ctx, d4]) = (
        conv1.as_slice(),
        enc_pos.as_slice(),
        emb.as_slice(),
        dec_pos.as_slice(),
    ) else {
        return Err(bad(format!(
            "unexpected shapes: conv1 {conv1:?}, encoder positions {enc_pos:?}, embeddings {emb:?}, decoder positions {dec_pos:?}"
        )));
    };
    if [d2, d3, d4] != [d, d, d] {
        return Err(bad(format!("inconsistent widths {d}, {d2}, {d3}, {d4}")));
    }
    let heads = |name: &str| -> Result<usize> {
        let h = model.scalar_int(name)?;
        usize::try_from(h)
            .ok()
            .filter(|&h| h > 0 && d % h == 0)
            .ok_or_else(|| bad(format!("{name} = {h} does not divide the width {d}")))
    };
    let dims = WhisperDims {
        n_mels,
        n_audio_ctx,
        n_audio_state: d,
        n_audio_head: heads("encoder/num_heads")?,
        n_audio_layer: count_layers(model, "encoder"),
        n_vocab,
        n_text_ctx,
        n_text_state: d,
        n_text_head: heads("decoder/num_heads")?,
        n_text_layer: count_layers(model, "decoder"),
    };
    dims.validate().map_err(bad)?;
    Ok(dims)
}

/// Converts every tensor the encoder and decoder need, in OpenAI's naming.
pub fn convert_ct2(model: &Ct2Model) -> Result<(WhisperDims, Vec<ConvertedTensor>)> {
    let dims = ct2_dims(model)?;
    let d = dims.n_audio_state;
    let mut c = Converter {
        model,
        out: Vec::new(),
    };
    c.copy(
        "encoder/conv1/weight",
        "encoder.conv1.weight",
        &[d, dims.n_mels, 3],
    )?;
    c.copy("encoder/conv1/bias", "encoder.conv1.bias", &[d])?;
    c.copy("encoder/conv2/weight", "encoder.conv2.weight", &[d, d, 3])?;
    c.copy("encoder/conv2/bias", "encoder.conv2.bias", &[d])?;
    c.copy(
        "encoder/position_encodings/encodings",
        "encoder.positional_embedding",
        &[dims.n_audio_ctx, d],
    )?;
    for i in 0..dims.n_audio_layer {
        let (from, to) = (format!("encoder/layer_{i}"), format!("encoder.blocks.{i}"));
        c.self_attention(&format!("{from}/self_attention"), &to, "attn_ln", d)?;
        c.mlp(&format!("{from}/ffn"), &to, d)?;
    }
    c.norm("encoder/layer_norm", "encoder.ln_post", d)?;
    c.copy(
        "decoder/embeddings/weight",
        "decoder.token_embedding.weight",
        &[dims.n_vocab, d],
    )?;
    c.copy(
        "decoder/position_encodings/encodings",
        "decoder.positional_embedding",
        &[dims.n_text_ctx, d],
    )?;
    for i in 0..dims.n_text_layer {
        let (from, to) = (format!("decoder/layer_{i}"), format!("decoder.blocks.{i}"));
        c.self_attention(&format!("{from}/self_attention"), &to, "attn_ln", d)?;
        c.cross_attention(&format!("{from}/attention"), &to, d)?;
        c.mlp(&format!("{from}/ffn"), &to, d)?;
    }
    c.norm("decoder/layer_norm", "decoder.ln", d)?;
    Ok((dims, c.out))
}

/// Serialises converted tensors (with the dims in the metadata) as safetensors bytes.
pub fn to_safetensors(dims: &WhisperDims, tensors: &[ConvertedTensor]) -> Result<Vec<u8>> {
    let views = tensors
        .iter()
        .map(|t| {
            TensorView::new(safetensors_dtype(t.dtype), t.shape.clone(), &t.bytes)
                .map(|v| (t.name.clone(), v))
                .map_err(|e| Error::Input(format!("tensor '{}': {e}", t.name)))
        })
        .collect::<Result<Vec<_>>>()?;
    let metadata = HashMap::from([(
        DIMS_METADATA_KEY.to_string(),
        serde_json::to_string(dims).expect("dims serialise"),
    )]);
    safetensors::serialize(views, Some(metadata))
        .map_err(|e| Error::Input(format!("safetensors: {e}")))
}

/// Converts a CTranslate2 `model.bin` into a safetensors file at `out` (atomically).
pub fn convert_file(ct2_path: &Path, out: &Path) -> Result<WhisperDims> {
    let model = Ct2Model::open(ct2_path)?;
    let (dims, tensors) = convert_ct2(&model)?;
    let bytes = to_safetensors(&dims, &tensors)?;
    crate::fsutil::write_atomic(out, &bytes)?;
    Ok(dims)
}
