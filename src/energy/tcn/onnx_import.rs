//! Reads a [`TcnWeights`] back out of an ONNX file written by [`super::export_onnx`], so the
//! native kernel runs the weights the file holds. A file is recognised only when its graph is
//! the one the exporter writes for those weights (the same nodes, attributes, inputs, outputs,
//! and weight names and shapes), so the weights mean what the reference forward pass makes of
//! them; any other layout gives `None` (and runs on tract where the build has it).

use super::onnx_proto::{
    DataType, GraphProto, ModelProto, NodeProto, OperatorSetIdProto, TensorProto,
};
use super::{BlockWeights, ConvWeights, Normalisation, TcnWeights};
use prost::Message;
use std::collections::HashMap;

/// The network in `bytes`, when it has the exporter's layout.
pub fn weights_from_onnx(bytes: &[u8]) -> Option<TcnWeights> {
    let model = ModelProto::decode(bytes).ok()?;
    let graph = model.graph?;
    let init: HashMap<&str, &TensorProto> = graph
        .initializer
        .iter()
        .map(|t| (t.name.as_str(), t))
        .collect();
    let floats = |name: &str| -> Option<(Vec<usize>, Vec<f32>)> {
        let t = init.get(name)?;
        if t.data_type != DataType::Float as i32 || t.float_data.is_empty() {
            return None;
        }
        let dims: Vec<usize> = t
            .dims
            .iter()
            .map(|&d| usize::try_from(d).ok())
            .collect::<Option<_>>()?;
        (dims.iter().product::<usize>() == t.float_data.len()).then(|| (dims, t.float_data.clone()))
    };
    let conv = |name: &str| -> Option<(ConvWeights, usize)> {
        let (dims, w) = floats(&format!("{name}_w"))?;
        let (bdims, b) = floats(&format!("{name}_b"))?;
        let [outputs, inputs, taps] = dims[..] else {
            return None;
        };
        if bdims != [outputs] || !(1..=2).contains(&taps) {
            return None;
        }
        let dilation = conv_dilation(&graph.node, &format!("{name}_w"))?;
        Some((
            ConvWeights {
                outputs,
                inputs,
                taps,
                w,
                b,
            },
            dilation,
        ))
    };
    let mut blocks = Vec::new();
    while let Some((conv1, dilation)) = conv(&format!("b{}c1", blocks.len())) {
        let i = blocks.len();
        let (conv2, d2) = conv(&format!("b{i}c2"))?;
        let shortcut = match conv(&format!("b{i}sc")) {
            Some((c, 1)) if c.taps == 1 => Some(c),
            Some(_) => return None,
            None => None,
        };
        if d2 != dilation {
            return None;
        }
        blocks.push(BlockWeights {
            dilation,
            conv1,
            conv2,
            shortcut,
        });
    }
    let inv = |v: Vec<f32>| v.into_iter().map(|s| 1.0 / s).collect::<Vec<_>>();
    let (_, tv_mean) = floats("tv_mean")?;
    let (_, tv_inv) = floats("tv_inv_std")?;
    let (_, st_mean) = floats("st_mean")?;
    let (_, st_inv) = floats("st_inv_std")?;
    let (_, dense_static) = floats("dense_static")?;
    let (_, dense_bias) = floats("dense_bias")?;
    let (_, dense_embedding) = floats("dense_embedding")?;
    let (_, out_w) = floats("out_w")?;
    let (_, p_std) = floats("power_std")?;
    let (_, p_off) = floats("power_offset")?;
    let w = TcnWeights {
        blocks,
        dense_embedding,
        dense_static,
        dense_bias,
        out_w,
        // The exporter folds the output bias into the offset.
        out_b: 0.0,
        norm: Normalisation {
            time_varying_mean: tv_mean,
            time_varying_std: inv(tv_inv),
            static_mean: st_mean,
            static_std: inv(st_inv),
            power_mean_w: p_off[0],
            power_std_w: p_std[0],
        },
    };
    (is_consistent(&w) && is_exported_layout(&model.opset_import, &graph, &w)).then_some(w)
}

/// Whether `graph` is what the exporter writes for `w`, weight values aside (the stored ones are
/// the reciprocals of what `w` holds, so they are not compared bit for bit).
fn is_exported_layout(opsets: &[OperatorSetIdProto], graph: &GraphProto, w: &TcnWeights) -> bool {
    let want = super::onnx_export::export_model(w, "");
    let Some(want_graph) = &want.graph else {
        return false;
    };
    let layout = |ts: &[TensorProto]| -> Vec<TensorProto> {
        ts.iter()
            .map(|t| TensorProto {
                float_data: Vec::new(),
                ..t.clone()
            })
            .collect()
    };
    opsets == want.opset_import
        && graph.node == want_graph.node
        && graph.input == want_graph.input
        && graph.output == want_graph.output
        && layout(&graph.initializer) == layout(&want_graph.initializer)
}

/// The `dilations` of the Conv node whose weight input is `weight`.
fn conv_dilation(nodes: &[NodeProto], weight: &str) -> Option<usize> {
    let node = nodes
        .iter()
        .find(|n| n.op_type == "Conv" && n.input.get(1).is_some_and(|i| i == weight))?;
    let d = node.attribute.iter().find(|a| a.name == "dilations")?;
    match d.ints[..] {
        [d] if d >= 1 => usize::try_from(d).ok(),
        _ => None,
    }
}

/// Shapes chain from the 5 inputs through the blocks to the dense layer and the output.
fn is_consistent(w: &TcnWeights) -> bool {
    let mut inputs = 5;
    for b in &w.blocks {
        let c = b.conv1.outputs;
        let short_ok = match &b.shortcut {
            Some(s) => s.inputs == inputs && s.outputs == c,
            None => inputs == c,
        };
        if b.conv1.inputs != inputs || b.conv2.inputs != c || b.conv2.outputs != c || !short_ok {
            return false;
        }
        inputs = c;
    }
    let h = w.dense_bias.len();
    !w.blocks.is_empty()
        && w.norm.time_varying_mean.len() == 5
        && w.norm.time_varying_std.len() == 5
        && w.norm.static_mean.len() == 2
        && w.norm.static_std.len() == 2
        && w.dense_embedding.len() == inputs * h
        && w.dense_static.len() == 2 * h
        && w.out_w.len() == h
}

#[cfg(test)]
mod tests {
    use super::super::export_onnx;
    use super::super::weights::tests::{random_sequence, random_tcn};
    use super::*;

    #[test]
    fn reads_back_what_the_exporter_wrote() {
        let w = random_tcn(16, 2);
        let back = weights_from_onnx(&export_onnx(&w, "t")).expect("recognised");
        assert_eq!(back.blocks, w.blocks);
        assert_eq!(back.parameter_count(), w.parameter_count());
        let seq = random_sequence(120, 1);
        for (a, b) in back.forward(&seq).iter().zip(&w.forward(&seq)) {
            assert!((a - b).abs() <= 1e-4 * b.abs(), "{a} vs {b}");
        }
    }

    #[test]
    fn other_files_are_not_recognised() {
        assert!(weights_from_onnx(b"not an onnx file").is_none());
        let mut m = ModelProto::decode(&export_onnx(&random_tcn(16, 2), "t")[..]).unwrap();
        let g = m.graph.as_mut().unwrap();
        g.initializer.retain(|t| t.name != "dense_bias");
        assert!(weights_from_onnx(&m.encode_to_vec()).is_none());
        // Every weight in place, but a graph that computes something else.
        let mut m = ModelProto::decode(&export_onnx(&random_tcn(16, 2), "t")[..]).unwrap();
        let g = m.graph.as_mut().unwrap();
        let relu = g.node.iter_mut().find(|n| n.op_type == "Relu").unwrap();
        relu.op_type = "Sigmoid".into();
        assert!(weights_from_onnx(&m.encode_to_vec()).is_none());
        let mut m = ModelProto::decode(&export_onnx(&random_tcn(16, 2), "t")[..]).unwrap();
        m.opset_import[0].version = 7;
        assert!(weights_from_onnx(&m.encode_to_vec()).is_none());
    }
}
