//! The temporal convolutional network (TCN) energy model: its weights in a framework-neutral
//! form, a plain reference forward pass, the ONNX exporter and reader (on our own subset of the
//! ONNX messages), the native kernel that runs it, and, with `--features tract`, the tract-onnx
//! runtime (the only code in the crate that runs tract) that checks both.
//!
//! Architecture (the paper's s-TCN / b-TCN, evaluated causally over whole sequences): residual
//! blocks of two causal dilated convolutions (kernel 2, dilations 1, 2, 4, 8, 16, ReLU), a 1x1
//! convolution on the shortcut where the channel count changes, block output `relu(h + x)`; the
//! embedding is the sum of the blocks' skip outputs `h`; then a dense layer on the embedding
//! concatenated with the static features (written as the sum of two matrix products, which is the
//! same thing), ReLU, and a linear output. Inputs and output are normalised inside the model.

mod native;
mod onnx_export;
mod onnx_import;
mod onnx_model;
mod onnx_proto;
#[cfg(feature = "tract")]
mod onnx_tract;
mod weights;

pub use native::{BLOCK_STEPS, Isa, MAX_TILE_STEPS, NativeStream, NativeTcn};
pub use onnx_export::export_onnx;
pub use onnx_import::weights_from_onnx;
pub use onnx_model::{FeatureSpec, OnnxEnergyModel, OnnxError, Runtime, TcnManifest};
pub use weights::{
    BlockWeights, ConvWeights, Normalisation, STATIC_FEATURES, TIME_VARYING_FEATURES, TcnWeights,
};
