//! ONNX export of a [`TcnWeights`], written with the messages of [`super::onnx_proto`].
//!
//! Contract: inputs `time_varying` f32 `[N, T, 5]` and `static` f32 `[N, 2]` in physical units
//! (order: [`super::TIME_VARYING_FEATURES`], [`super::STATIC_FEATURES`]), output `power_w` f32
//! `[N, T]` in watts; N and T symbolic. Opset 13. The convolutions run in NCT layout with left
//! padding `d` (causal); the dense layer on `[embedding, static]` is two MatMuls added, which
//! keeps the graph free of Concat/Expand on a symbolic T.

use super::onnx_proto::{
    AttributeProto, AttributeType, DataType, Dimension, DimensionValue, GraphProto, ModelProto,
    NodeProto, OperatorSetIdProto, TensorProto, TensorShapeProto, TensorTypeProto, TypeProto,
    ValueInfoProto,
};
use super::{ConvWeights, TcnWeights};
use prost::Message;

/// Serialised ONNX model of the network.
pub fn export_onnx(w: &TcnWeights, doc: &str) -> Vec<u8> {
    export_model(w, doc).encode_to_vec()
}

/// The ONNX model of the network, as messages (what [`export_onnx`] encodes).
pub(super) fn export_model(w: &TcnWeights, doc: &str) -> ModelProto {
    let mut g = Graph::default();
    let n = &w.norm;
    let inv = |v: &[f32]| v.iter().map(|s| 1.0 / s).collect::<Vec<_>>();
    let tv_mean = g.constant("tv_mean", &[5], n.time_varying_mean.clone());
    let tv_inv = g.constant("tv_inv_std", &[5], inv(&n.time_varying_std));
    let centred = g.node("Sub", &["time_varying", &tv_mean], vec![]);
    let tv = g.node("Mul", &[&centred, &tv_inv], vec![]);
    let mut x = g.node("Transpose", &[&tv], vec![ints("perm", &[0, 2, 1])]);
    let mut skip: Option<String> = None;
    for (i, b) in w.blocks.iter().enumerate() {
        let h1 = g.conv(&format!("b{i}c1"), &x, &b.conv1, b.dilation);
        let h1 = g.node("Relu", &[&h1], vec![]);
        let h2 = g.conv(&format!("b{i}c2"), &h1, &b.conv2, b.dilation);
        let h2 = g.node("Relu", &[&h2], vec![]);
        let short = match &b.shortcut {
            Some(c) => g.conv(&format!("b{i}sc"), &x, c, 1),
            None => x.clone(),
        };
        let sum = g.node("Add", &[&h2, &short], vec![]);
        x = g.node("Relu", &[&sum], vec![]);
        skip = Some(match skip {
            Some(s) => g.node("Add", &[&s, &h2], vec![]),
            None => h2,
        });
    }
    let (c, h) = (w.channels() as i64, w.hidden() as i64);
    let emb = g.node(
        "Transpose",
        &[&skip.expect("at least one block")],
        vec![ints("perm", &[0, 2, 1])],
    );
    let st_mean = g.constant("st_mean", &[2], n.static_mean.clone());
    let st_inv = g.constant("st_inv_std", &[2], inv(&n.static_std));
    let st_c = g.node("Sub", &["static", &st_mean], vec![]);
    let st = g.node("Mul", &[&st_c, &st_inv], vec![]);
    let w_st = g.constant("dense_static", &[2, h], w.dense_static.clone());
    let b_h = g.constant("dense_bias", &[h], w.dense_bias.clone());
    let sh = g.node("MatMul", &[&st, &w_st], vec![]);
    let sh = g.node("Add", &[&sh, &b_h], vec![]);
    let axis1 = g.constant_i64("axis1", &[1]);
    let sh = g.node("Unsqueeze", &[&sh, &axis1], vec![]);
    let w_e = g.constant("dense_embedding", &[c, h], w.dense_embedding.clone());
    let eh = g.node("MatMul", &[&emb, &w_e], vec![]);
    let hid = g.node("Add", &[&eh, &sh], vec![]);
    let hid = g.node("Relu", &[&hid], vec![]);
    let w_o = g.constant("out_w", &[h, 1], w.out_w.clone());
    let y = g.node("MatMul", &[&hid, &w_o], vec![]);
    let axis2 = g.constant_i64("axis2", &[2]);
    let y = g.node("Squeeze", &[&y, &axis2], vec![]);
    let p_std = g.constant("power_std", &[1], vec![n.power_std_w]);
    let p_off = g.constant(
        "power_offset",
        &[1],
        vec![w.out_b * n.power_std_w + n.power_mean_w],
    );
    let y = g.node("Mul", &[&y, &p_std], vec![]);
    let out = g.node("Add", &[&y, &p_off], vec![]);
    g.nodes.last_mut().expect("nodes").output = vec!["power_w".into()];
    let _ = out;
    let graph = GraphProto {
        node: g.nodes,
        name: "tcn".into(),
        initializer: g.init,
        input: vec![
            value_info("time_varying", &[Dim::N, Dim::T, Dim::Fixed(5)]),
            value_info("static", &[Dim::N, Dim::Fixed(2)]),
        ],
        output: vec![value_info("power_w", &[Dim::N, Dim::T])],
        doc_string: doc.into(),
    };
    ModelProto {
        ir_version: 8,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: 13,
        }],
        producer_name: "flightrisk".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        graph: Some(graph),
    }
}

enum Dim {
    N,
    T,
    Fixed(i64),
}

fn value_info(name: &str, dims: &[Dim]) -> ValueInfoProto {
    let dim = dims
        .iter()
        .map(|d| Dimension {
            value: Some(match d {
                Dim::N => DimensionValue::DimParam("N".into()),
                Dim::T => DimensionValue::DimParam("T".into()),
                Dim::Fixed(v) => DimensionValue::DimValue(*v),
            }),
        })
        .collect();
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            tensor_type: Some(TensorTypeProto {
                elem_type: DataType::Float as i32,
                shape: Some(TensorShapeProto { dim }),
            }),
        }),
    }
}

fn ints(name: &str, v: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Ints as i32,
        ints: v.to_vec(),
        ..Default::default()
    }
}

#[derive(Default)]
struct Graph {
    nodes: Vec<NodeProto>,
    init: Vec<TensorProto>,
}

impl Graph {
    fn constant(&mut self, name: &str, dims: &[i64], data: Vec<f32>) -> String {
        debug_assert_eq!(dims.iter().product::<i64>() as usize, data.len());
        self.init.push(TensorProto {
            name: name.into(),
            dims: dims.to_vec(),
            data_type: DataType::Float as i32,
            float_data: data,
            ..Default::default()
        });
        name.into()
    }

    fn constant_i64(&mut self, name: &str, data: &[i64]) -> String {
        self.init.push(TensorProto {
            name: name.into(),
            dims: vec![data.len() as i64],
            data_type: DataType::Int64 as i32,
            int64_data: data.to_vec(),
            ..Default::default()
        });
        name.into()
    }

    fn node(&mut self, op: &str, inputs: &[&str], attribute: Vec<AttributeProto>) -> String {
        let out = format!("{}_{}", op.to_lowercase(), self.nodes.len());
        self.nodes.push(NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![out.clone()],
            name: out.clone(),
            op_type: op.into(),
            attribute,
            ..Default::default()
        });
        out
    }

    /// Causal dilated convolution: left padding `(taps - 1) dilation`, none on the right.
    fn conv(&mut self, name: &str, x: &str, c: &ConvWeights, dilation: usize) -> String {
        let w = self.constant(
            &format!("{name}_w"),
            &[c.outputs as i64, c.inputs as i64, c.taps as i64],
            c.w.clone(),
        );
        let b = self.constant(&format!("{name}_b"), &[c.outputs as i64], c.b.clone());
        let pad = ((c.taps - 1) * dilation) as i64;
        self.node(
            "Conv",
            &[x, &w, &b],
            vec![
                ints("kernel_shape", &[c.taps as i64]),
                ints("dilations", &[dilation as i64]),
                ints("pads", &[pad, 0]),
                ints("strides", &[1]),
            ],
        )
    }
}
