#!/usr/bin/env python3
"""Converts MediaPipe's Face Landmarker models (TFLite) to ONNX for hava-track.

    scripts/assets/convert_mediapipe.py [TASK] [OUT_DIR]

TASK defaults to ../shared/assets/mediapipe/face_landmarker.task (a zip), OUT_DIR to
assets/mediapipe/. Writes face_detector.onnx, face_landmarks_detector.onnx,
face_blendshapes.onnx and geometry.json (the canonical face and the Procrustes weights of
MediaPipe's geometry pipeline), then checks every converted model against the TFLite
interpreter (ai-edge-litert) on random and structured inputs.

Needs (a virtual environment: mediapipe pins numpy < 2):
    pip install -r scripts/reference/requirements-mediapipe.txt \
        tflite==2.18.0 onnx==1.22.0 onnxruntime==1.32.0 ai-edge-litert==2.4.1

Why a converter of our own: the PyPI converters either need TensorFlow or fail on these
graphs (tflite2onnx 0.4.1 rejects the fp16 weights). The graphs use a few ops only. The
ONNX graphs keep TFLite's semantics exactly: fp16 weights stay fp16 and are cast to f32
(TFLite's DEQUANTIZE), 4-D activations run channels-first (ONNX's Conv layout) and are
transposed back only where an op needs TFLite's channels-last order.
"""

import json
import sys
import zipfile
from pathlib import Path

import numpy as np
import onnx
import tflite
from onnx import TensorProto, helper, numpy_helper

OPSET = 13
OP_NAMES = {v: k for k, v in tflite.BuiltinOperator.__dict__.items() if isinstance(v, int)}
NP_TYPES = {
    tflite.TensorType.FLOAT32: np.float32,
    tflite.TensorType.FLOAT16: np.float16,
    tflite.TensorType.INT32: np.int32,
    tflite.TensorType.INT64: np.int64,
}
TO_NCHW = (0, 3, 1, 2)
TO_NHWC = (0, 2, 3, 1)


def options(op, cls):
    o = cls()
    table = op.BuiltinOptions()
    o.Init(table.Bytes, table.Pos)
    return o


class Converter:
    def __init__(self, buf, name):
        self.m = tflite.Model.GetRootAsModel(buf, 0)
        self.g = self.m.Subgraphs(0)
        self.name = name
        self.nodes, self.inits = [], []
        self.consts = {}  # tensor index -> numpy value (weights, shapes, dequantized)
        self.layout = {}  # tensor index -> "nchw" when held channels-first
        self.counter = 0
        for i in range(self.g.TensorsLength()):
            t = self.g.Tensors(i)
            data = self.m.Buffers(t.Buffer()).DataAsNumpy()
            if isinstance(data, np.ndarray) and data.size:
                shape = t.ShapeAsNumpy().tolist() if t.ShapeLength() else []
                self.consts[i] = np.frombuffer(data.tobytes(), NP_TYPES[t.Type()]).reshape(shape)

    def tname(self, i):
        return f"t{i}"

    def shape(self, i):
        t = self.g.Tensors(i)
        return t.ShapeAsNumpy().tolist() if t.ShapeLength() else []

    def fresh(self, hint):
        self.counter += 1
        return f"{hint}_{self.counter}"

    def node(self, op, inputs, outputs, **attrs):
        self.nodes.append(helper.make_node(op, inputs, outputs, **attrs))

    def const(self, value, hint="c"):
        name = self.fresh(hint)
        self.inits.append(numpy_helper.from_array(np.ascontiguousarray(value), name))
        return name

    def weight(self, value, hint="w"):
        """An f32 operand; fp16 constants stay fp16 on disk and are cast (TFLite's DEQUANTIZE)."""
        if value.dtype == np.float16:
            name = self.fresh(hint + "_f32")
            self.node("Cast", [self.const(value, hint)], [name], to=TensorProto.FLOAT)
            return name
        return self.const(value.astype(np.float32) if value.dtype.kind == "f" else value, hint)

    # Layout: a 4-D activation is either in TFLite's NHWC or (flag) ONNX's NCHW.
    def as_nhwc(self, i):
        if self.layout.get(i) != "nchw":
            return self.tname(i)
        name = self.fresh(f"t{i}_nhwc")
        self.node("Transpose", [self.tname(i)], [name], perm=list(TO_NHWC))
        return name

    def as_nchw(self, i):
        if self.layout.get(i) == "nchw":
            return self.tname(i)
        name = self.fresh(f"t{i}_nchw")
        self.node("Transpose", [self.tname(i)], [name], perm=list(TO_NCHW))
        return name

    def activation(self, out, fused):
        """Applies a fused activation to the value named `out` + '_pre' into `out`."""
        pre = out + "_pre"
        if fused == tflite.ActivationFunctionType.NONE:
            self.node("Identity", [pre], [out])
        elif fused == tflite.ActivationFunctionType.RELU:
            self.node("Relu", [pre], [out])
        elif fused == tflite.ActivationFunctionType.RELU6:
            self.node("Clip", [pre, self.const(np.float32(0)), self.const(np.float32(6))], [out])
        else:
            raise NotImplementedError(f"fused activation {fused}")

    def pads(self, padding, in_hw, kernel, stride, dilation=(1, 1)):
        if padding == tflite.Padding.VALID:
            return [0, 0, 0, 0]
        begin, end = [], []
        for size, k, s, d in zip(in_hw, kernel, stride, dilation):
            eff = (k - 1) * d + 1
            out = -(-size // s)
            total = max((out - 1) * s + eff - size, 0)
            begin.append(total // 2)
            end.append(total - total // 2)
        return begin + end

    def elementwise(self, onnx_op, op, fused=None):
        ins = [op.Inputs(j) for j in range(op.InputsLength())]
        out = op.Outputs(0)
        live = [i for i in ins if i not in self.consts]
        nchw = len(self.shape(out)) == 4 and any(self.layout.get(i) == "nchw" for i in live)
        names = []
        for i in ins:
            if i in self.consts:
                v = self.consts[i]
                if nchw and v.ndim > 0 and v.size > 1:
                    v = v.reshape((1,) * (4 - v.ndim) + v.shape).transpose(TO_NCHW)
                names.append(self.weight(v))
            elif len(self.shape(i)) == 4:
                names.append(self.as_nchw(i) if nchw else self.as_nhwc(i))
            elif nchw and self.shape(i) not in ([], [1]):
                raise NotImplementedError("broadcast of a lower-rank activation in NCHW")
            else:
                names.append(self.tname(i))
        if nchw:
            self.layout[out] = "nchw"
        target = self.tname(out) + ("_pre" if fused is not None else "")
        if onnx_op == "SquaredDifference":
            diff = self.fresh("diff")
            self.node("Sub", names, [diff])
            self.node("Mul", [diff, diff], [target])
        else:
            self.node(onnx_op, names, [target])
        if fused is not None:
            self.activation(self.tname(out), fused)

    def convert_op(self, op):
        code = self.m.OperatorCodes(op.OpcodeIndex())
        kind = OP_NAMES[max(code.BuiltinCode(), code.DeprecatedBuiltinCode())]
        ins = [op.Inputs(j) for j in range(op.InputsLength())]
        out = op.Outputs(0)
        o = self.tname(out)
        if kind == "DEQUANTIZE":
            self.consts[out] = self.consts[ins[0]]  # stays fp16; cast where used
        elif kind in ("CONV_2D", "DEPTHWISE_CONV_2D"):
            depthwise = kind == "DEPTHWISE_CONV_2D"
            opt = options(op, tflite.DepthwiseConv2DOptions if depthwise else tflite.Conv2DOptions)
            w = self.consts[ins[1]]
            _, kh, kw, _ = w.shape
            if depthwise:
                channels = self.shape(ins[0])[3]
                w = w.transpose(3, 0, 1, 2)  # [1,KH,KW,C*M] -> [C*M,1,KH,KW]
                group = channels
            else:
                w = w.transpose(0, 3, 1, 2)  # [O,KH,KW,I] -> [O,I,KH,KW]
                group = 1
            stride = (opt.StrideH(), opt.StrideW())
            dil = (opt.DilationHFactor(), opt.DilationWFactor())
            pads = self.pads(opt.Padding(), self.shape(ins[0])[1:3], (kh, kw), stride, dil)
            inputs = [self.as_nchw(ins[0]), self.weight(w)]
            if len(ins) > 2 and ins[2] >= 0:
                inputs.append(self.weight(self.consts[ins[2]]))
            self.node("Conv", inputs, [o + "_pre"], kernel_shape=[kh, kw], strides=list(stride),
                      dilations=list(dil), pads=pads, group=group)
            self.activation(o, opt.FusedActivationFunction())
            self.layout[out] = "nchw"
        elif kind == "MAX_POOL_2D":
            opt = options(op, tflite.Pool2DOptions)
            k = (opt.FilterHeight(), opt.FilterWidth())
            stride = (opt.StrideH(), opt.StrideW())
            pads = self.pads(opt.Padding(), self.shape(ins[0])[1:3], k, stride)
            self.node("MaxPool", [self.as_nchw(ins[0])], [o + "_pre"], kernel_shape=list(k),
                      strides=list(stride), pads=pads)
            self.activation(o, opt.FusedActivationFunction())
            self.layout[out] = "nchw"
        elif kind == "PAD":
            p = self.consts[ins[1]].astype(np.int64)  # [rank, 2] in TFLite order
            x = ins[0]
            if len(self.shape(x)) == 4 and self.layout.get(x) == "nchw":
                p = p[list(TO_NCHW)]
                self.layout[out] = "nchw"
                src = self.tname(x)
            else:
                src = self.as_nhwc(x)
            self.node("Pad", [src, self.const(np.concatenate([p[:, 0], p[:, 1]]))], [o])
        elif kind in ("ADD", "MUL", "SUB", "DIV"):
            cls = {"ADD": tflite.AddOptions, "MUL": tflite.MulOptions,
                   "SUB": tflite.SubOptions, "DIV": tflite.DivOptions}[kind]
            fused = options(op, cls).FusedActivationFunction() if op.BuiltinOptions() else 0
            self.elementwise(kind.capitalize(), op, fused)
        elif kind == "SQUARED_DIFFERENCE":
            self.elementwise("SquaredDifference", op)
        elif kind == "PRELU":
            self.elementwise("PRelu", op)
        elif kind in ("RELU", "LOGISTIC", "NEG", "SQRT", "RSQRT"):
            x = ins[0]
            if self.layout.get(x) == "nchw":
                self.layout[out] = "nchw"
            if kind == "RSQRT":
                root = self.fresh("sqrt")
                self.node("Sqrt", [self.tname(x)], [root])
                self.node("Reciprocal", [root], [o])
            else:
                onnx_op = {"RELU": "Relu", "LOGISTIC": "Sigmoid", "NEG": "Neg", "SQRT": "Sqrt"}[kind]
                self.node(onnx_op, [self.tname(x)], [o])
        elif kind == "RESHAPE":
            shape = np.array(self.shape(out), np.int64)
            self.node("Reshape", [self.as_nhwc(ins[0]), self.const(shape)], [o])
        elif kind == "TRANSPOSE":
            perm = self.consts[ins[1]].astype(int).tolist()
            self.node("Transpose", [self.as_nhwc(ins[0])], [o], perm=perm)
        elif kind == "CONCATENATION":
            opt = options(op, tflite.ConcatenationOptions)
            axis = opt.Axis()
            rank = len(self.shape(out))
            axis %= rank
            nchw = rank == 4 and all(self.layout.get(i) == "nchw" for i in ins if i not in self.consts)
            names = []
            for i in ins:
                if i in self.consts:
                    v = self.consts[i]
                    names.append(self.weight(v.transpose(TO_NCHW) if nchw else v))
                else:
                    names.append(self.tname(i) if nchw else self.as_nhwc(i))
            if nchw:
                axis = TO_NCHW.index(axis)
                self.layout[out] = "nchw"
            self.node("Concat", names, [o + "_pre"], axis=axis)
            self.activation(o, opt.FusedActivationFunction())
        elif kind in ("MEAN", "SUM"):
            keep = options(op, tflite.ReducerOptions).KeepDims()
            axes = np.atleast_1d(self.consts[ins[1]]).astype(np.int64)
            x = self.as_nhwc(ins[0])
            if kind == "MEAN":
                self.node("ReduceMean", [x], [o], axes=axes.tolist(), keepdims=int(keep))
            else:
                self.node("ReduceSum", [x, self.const(axes)], [o], keepdims=int(keep))
        elif kind == "STRIDED_SLICE":
            opt = options(op, tflite.StridedSliceOptions)
            assert opt.EllipsisMask() == 0 and opt.NewAxisMask() == 0
            begin, end, step = (self.consts[i].astype(np.int64) for i in ins[1:4])
            dims = self.shape(ins[0])
            big = np.iinfo(np.int64).max
            b = [0 if opt.BeginMask() >> a & 1 else begin[a] for a in range(len(dims))]
            e = [big if opt.EndMask() >> a & 1 else end[a] for a in range(len(dims))]
            shrink = [a for a in range(len(dims)) if opt.ShrinkAxisMask() >> a & 1]
            for a in shrink:
                e[a] = b[a] + 1
            sliced = self.fresh("slice") if shrink else o
            self.node("Slice", [self.as_nhwc(ins[0]), self.const(np.array(b, np.int64)),
                                self.const(np.array(e, np.int64)),
                                self.const(np.arange(len(dims), dtype=np.int64)),
                                self.const(step)], [sliced])
            if shrink:
                self.node("Squeeze", [sliced, self.const(np.array(shrink, np.int64))], [o])
        else:
            raise NotImplementedError(f"{self.name}: TFLite op {kind}")

    def convert(self):
        g = self.g
        inputs = [g.Inputs(i) for i in range(g.InputsLength())]
        outputs = [g.Outputs(i) for i in range(g.OutputsLength())]
        for i in range(g.OperatorsLength()):
            self.convert_op(g.Operators(i))
        graph_outputs = []
        for i in outputs:
            name = g.Tensors(i).Name().decode()
            self.node("Identity", [self.as_nhwc(i)], [name])
            graph_outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, self.shape(i)))
        graph_inputs = []
        for i in inputs:
            # The input keeps TFLite's own name and NHWC layout: hava fills it as MediaPipe does.
            graph_inputs.append(helper.make_tensor_value_info(self.tname(i), TensorProto.FLOAT, self.shape(i)))
        graph = helper.make_graph(self.nodes, self.name, graph_inputs, graph_outputs, self.inits)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                                  producer_name="hava scripts/assets/convert_mediapipe.py")
        model.ir_version = 8
        onnx.checker.check_model(model)
        return model


def check(tflite_bytes, onnx_path, seed=0):
    """Largest |ONNX - TFLite| over each output, on random inputs in the models' ranges."""
    import onnxruntime as ort
    from ai_edge_litert.interpreter import Interpreter

    interp = Interpreter(model_content=tflite_bytes)
    interp.allocate_tensors()
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(seed)
    worst = {}
    for trial in range(3):
        feeds = {}
        for detail, inp in zip(interp.get_input_details(), session.get_inputs()):
            shape = detail["shape"]
            if shape[-1] == 2:  # blendshapes: landmark pixels
                x = rng.uniform(100, 300, shape).astype(np.float32)
            else:
                x = rng.uniform(-1, 1, shape).astype(np.float32)
            interp.set_tensor(detail["index"], x)
            feeds[inp.name] = x
        interp.invoke()
        names = [o.name for o in session.get_outputs()]
        got = dict(zip(names, session.run(None, feeds)))
        for detail in interp.get_output_details():
            ref = interp.get_tensor(detail["index"])
            value = got[detail["name"]]
            err = float(np.max(np.abs(ref - value.reshape(ref.shape))))
            scale = float(np.max(np.abs(ref)))
            key = detail["name"]
            # Relative for large outputs (landmark pixels), absolute for scores in [0, 1].
            worst[key] = max(worst.get(key, 0.0), err / max(scale, 1.0))
    return worst


def geometry(metadata_bytes):
    """The canonical face (468 vertices, cm) and the Procrustes landmark weights."""
    from mediapipe.tasks.cc.vision.face_geometry.proto import geometry_pipeline_metadata_pb2 as pb

    meta = pb.GeometryPipelineMetadata()
    meta.ParseFromString(metadata_bytes)
    mesh = meta.canonical_mesh
    stride = 5  # x, y, z, u, v (VERTEX_PT layout)
    values = np.array(mesh.vertex_buffer, np.float64).reshape(-1, stride)
    weights = {int(w.landmark_id): float(w.weight) for w in meta.procrustes_landmark_basis}
    return {
        "source": "MediaPipe face_landmarker.task geometry_pipeline_metadata_landmarks.binarypb "
                  "(Apache-2.0), converted by scripts/assets/convert_mediapipe.py",
        "input_source": pb.InputSource.Name(meta.input_source),
        "units": "centimetres",
        "canonical_vertices": values[:, :3].round(6).tolist(),
        "canonical_uv": values[:, 3:5].round(6).tolist(),
        "triangles": np.array(mesh.index_buffer, np.int64).reshape(-1, 3).tolist(),
        "procrustes_weights": [[k, weights[k]] for k in sorted(weights)],
    }


def main():
    repo = Path(__file__).resolve().parents[2]
    task = Path(sys.argv[1]) if len(sys.argv) > 1 else repo.parent / "shared/assets/mediapipe/face_landmarker.task"
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else repo / "assets/mediapipe"
    out.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(task) as z:
        members = {n: z.read(n) for n in z.namelist()}
    for name in ("face_detector", "face_landmarks_detector", "face_blendshapes"):
        buf = members[f"{name}.tflite"]
        model = Converter(buf, name).convert()
        path = out / f"{name}.onnx"
        tmp = path.with_suffix(".onnx.tmp")
        onnx.save(model, tmp)
        tmp.replace(path)
        worst = check(buf, path)
        print(f"{path}: {path.stat().st_size} bytes; max |onnx - tflite| / max(1, |tflite|) per output: "
              + ", ".join(f"{k} {v:.2e}" for k, v in worst.items()))
        assert all(v < 1e-3 for v in worst.values()), f"{name}: converted model disagrees with TFLite"
    geo = geometry(members["geometry_pipeline_metadata_landmarks.binarypb"])
    (out / "geometry.json").write_text(json.dumps(geo, separators=(",", ":")) + "\n")
    print(f"{out / 'geometry.json'}: {len(geo['canonical_vertices'])} vertices, "
          f"{len(geo['procrustes_weights'])} Procrustes weights")


if __name__ == "__main__":
    main()
