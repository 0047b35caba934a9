#!/usr/bin/env python3
"""Converts MediaPipe's face mesh and iris landmark models, as TensorFlow.js graph models
(model.json + weight shards), to ONNX models that OpenCV's dnn reads
(cv::dnn::readNetFromONNX, OpenCV 4.6).

Usage: tfjs_to_onnx.py MODEL.json OUT.onnx

Only the ops those models use are known (_FusedConv2D with BiasAdd and PReLU, depthwise
convolution, AddV2, Prelu, MaxPool, channel Pad, channel ConcatV2, Reshape, Sigmoid,
Identity); any other op, a weight file shorter than its manifest, or a shape that does not
fit is an error naming the file (exit 1), never a half-written model. The ONNX graph is NCHW
with input "input" [1, 3, H, W] (RGB in [0, 1]). Outputs: the face mesh's "mesh",
"face_flag", "contours" (the tfjs signature's output_mesh, output_faceflag,
output_contours); a model with one output (the iris model: 71 eye and brow contour points
and 5 iris points, x y z each) names it "landmarks".
"""
import base64
import json
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


class ConvertError(Exception):
    pass


def attr_str(node, key):
    return base64.b64decode(node["attr"][key]["s"]).decode()


def attr_ints(node, key):
    return [int(i) for i in node["attr"][key]["list"].get("i", [])]


def load_weights(model_path, manifest):
    """Every weight of the manifest, in order, from its shard files (float16 dequantized)."""
    folder = os.path.dirname(model_path)
    weights = {}
    for group in manifest:
        blob = b"".join(open(os.path.join(folder, p), "rb").read() for p in group["paths"])
        offset = 0
        for w in group["weights"]:
            count = int(np.prod(w["shape"])) if w["shape"] else 1
            stored = w.get("quantization", {}).get("dtype", w["dtype"])
            dtype = {"float16": np.float16, "float32": np.float32, "int32": np.int32}.get(stored)
            if dtype is None:
                raise ConvertError(f"{model_path}: weight {w['name']}: storage type {stored} is not known")
            size = count * np.dtype(dtype).itemsize
            if offset + size > len(blob):
                raise ConvertError(f"{model_path}: the weight files end at byte {len(blob)}, "
                                   f"weight {w['name']} needs bytes {offset}..{offset + size}")
            value = np.frombuffer(blob, dtype=dtype, count=count, offset=offset).reshape(w["shape"])
            weights[w["name"]] = value.astype(np.float32) if dtype == np.float16 else value
            offset += size
        if offset != len(blob):
            raise ConvertError(f"{model_path}: the weight files hold {len(blob)} bytes, the manifest {offset}")
    return weights


def same_pads(size, kernel, stride):
    """TensorFlow's SAME padding of one axis: (before, after), the extra one after."""
    out = -(-size // stride)
    total = max((out - 1) * stride + kernel - size, 0)
    return total // 2, total - total // 2, out


# OpenCV 4.6's depthwise convolution takes a slow scalar path on maps narrower than 18 columns
# (64 channels of 16x16: 124 us against 32 us for the same map computed 18 wide and sliced, one
# core); below 8 columns the widening no longer pays. Both measured on this machine's OpenCV.
FAST_DEPTHWISE_WIDTH = 18
NARROWEST_WIDENED = 8


def narrow_depthwise_extra(width):
    """Columns of zeros to compute past a stride-1 depthwise map so OpenCV takes its fast path."""
    return FAST_DEPTHWISE_WIDTH - width if NARROWEST_WIDENED <= width < FAST_DEPTHWISE_WIDTH else 0


class Converter:
    def __init__(self, model_path):
        with open(model_path) as f:
            model = json.load(f)
        self.path = model_path
        self.weights = load_weights(model_path, model["weightsManifest"])
        self.nodes = model["modelTopology"]["node"]
        # Converters put the signature at the top or in the user-defined metadata.
        self.signature = model.get("signature") or model.get("userDefinedMetadata", {}).get("signature")
        if not self.signature or "outputs" not in self.signature:
            raise ConvertError(f"{model_path}: no signature names the model's outputs")
        self.onnx_nodes, self.initializers = [], []
        self.shape = {}  # tensor name -> (channels, height, width)
        self.names = {}  # tfjs name -> onnx tensor name

    def const(self, name, value):
        self.initializers.append(numpy_helper.from_array(np.ascontiguousarray(value), name))
        return name

    def weight(self, name):
        if name not in self.weights:
            raise ConvertError(f"{self.path}: node input {name} is neither a weight nor a node")
        return self.weights[name]

    def src(self, name):
        name = name.split(":")[0]
        if name not in self.names:
            raise ConvertError(f"{self.path}: input {name} comes before its node")
        return self.names[name]

    def conv(self, node, depthwise):
        x = self.src(node["input"][0])
        c, h, w = self.shape[x]
        kernel = self.weight(node["input"][1])  # HWIO, depthwise HW C 1
        kh, kw = kernel.shape[:2]
        stride = attr_ints(node, "strides")[1:3]
        if attr_str(node, "padding") == "SAME":
            t, b, oh = same_pads(h, kh, stride[0])
            l, r, ow = same_pads(w, kw, stride[1])
        else:
            t = b = l = r = 0
            oh, ow = (h - kh) // stride[0] + 1, (w - kw) // stride[1] + 1
        if depthwise:
            if kernel.shape[2] != c or kernel.shape[3] != 1:
                raise ConvertError(f"{self.path}: {node['name']}: depthwise kernel {kernel.shape} for {c} channels")
            onnx_kernel, group, out_c = kernel.transpose(2, 3, 0, 1), c, c
        else:
            if kernel.shape[2] != c:
                raise ConvertError(f"{self.path}: {node['name']}: kernel {kernel.shape} for {c} channels")
            onnx_kernel, group, out_c = kernel.transpose(3, 2, 0, 1), 1, kernel.shape[3]
        name = node["name"]
        inputs = [x, self.const(name + "/W", onnx_kernel)]
        fused = []
        if not depthwise:
            fused = [base64.b64decode(s).decode() for s in node["attr"]["fused_ops"]["list"]["s"]]
            if not fused or fused[0] != "BiasAdd" or any(op not in ("BiasAdd", "Prelu", "Relu") for op in fused):
                raise ConvertError(f"{self.path}: {name}: fused ops {fused} are not known")
            inputs.append(self.const(name + "/B", self.weight(node["input"][2]).reshape(-1)))
        out = name if len(fused) <= 1 else name + "/conv"
        extra = narrow_depthwise_extra(ow) if depthwise and stride == [1, 1] else 0
        conv_out = out + "/wide" if extra else out
        self.onnx_nodes.append(helper.make_node("Conv", inputs, [conv_out], kernel_shape=[kh, kw], strides=stride,
                                                pads=[t, l, b, r + extra], group=group))
        if extra:
            # The extra columns on the right are computed from zeros past the map and never read:
            # the first ow columns are the narrow convolution's, exactly.
            self.onnx_nodes.append(helper.make_node(
                "Slice", [conv_out, self.const(name + "/wide/starts", np.array([0], np.int64)),
                          self.const(name + "/wide/ends", np.array([ow], np.int64)),
                          self.const(name + "/wide/axes", np.array([3], np.int64))], [out]))
        self.shape[out] = (out_c, oh, ow)
        if "Prelu" in fused:
            self.prelu(out, node["input"][3], name)
        elif "Relu" in fused:
            self.onnx_nodes.append(helper.make_node("Relu", [out], [name]))
            self.shape[name] = self.shape[out]
        self.names[name] = name

    def prelu(self, x, alpha_name, out):
        alpha = self.weight(alpha_name).reshape(-1)
        c = self.shape[x][0]
        if alpha.size != c:
            raise ConvertError(f"{self.path}: {out}: PReLU slope of {alpha.size} for {c} channels")
        self.onnx_nodes.append(helper.make_node("PRelu", [x, self.const(out + "/slope", alpha.reshape(c, 1, 1))], [out]))
        self.shape[out] = self.shape[x]
        self.names[out] = out

    def run(self):
        outputs = {}
        for node in self.nodes:
            op, name = node["op"], node["name"]
            if op == "Const":
                continue
            if op == "Placeholder":
                dims = [int(d["size"]) for d in node["attr"]["shape"]["shape"]["dim"]]
                if len(dims) != 4 or dims[3] != 3:
                    raise ConvertError(f"{self.path}: input {name} of shape {dims}, not [N, H, W, 3]")
                self.input = ("input", dims[1], dims[2])
                self.names[name] = "input"
                self.shape["input"] = (3, dims[1], dims[2])
            elif op == "_FusedConv2D":
                self.conv(node, depthwise=False)
            elif op == "DepthwiseConv2dNative":
                self.conv(node, depthwise=True)
                self.names[name] = name
            elif op == "AddV2":
                a, b = self.src(node["input"][0]), self.src(node["input"][1])
                if self.shape[a] != self.shape[b]:
                    raise ConvertError(f"{self.path}: {name}: adds {self.shape[a]} and {self.shape[b]}")
                self.onnx_nodes.append(helper.make_node("Add", [a, b], [name]))
                self.shape[name] = self.shape[a]
                self.names[name] = name
            elif op == "Prelu":
                self.prelu(self.src(node["input"][0]), node["input"][1], name)
            elif op == "MaxPool":
                x = self.src(node["input"][0])
                k, s = attr_ints(node, "ksize")[1:3], attr_ints(node, "strides")[1:3]
                if attr_str(node, "padding") != "VALID":
                    raise ConvertError(f"{self.path}: {name}: only VALID max pooling is known")
                c, h, w = self.shape[x]
                self.onnx_nodes.append(helper.make_node("MaxPool", [x], [name], kernel_shape=k, strides=s))
                self.shape[name] = (c, (h - k[0]) // s[0] + 1, (w - k[1]) // s[1] + 1)
                self.names[name] = name
            elif op == "Pad":
                x = self.src(node["input"][0])
                p = self.weight(node["input"][1])  # NHWC [[before, after] x 4]
                if p.shape != (4, 2) or p[:3].any():
                    raise ConvertError(f"{self.path}: {name}: only channel padding is known, got {p.tolist()}")
                # Padding channels with zeros is a concatenation with a zero tensor.
                c, h, w = self.shape[x]
                parts = [x]
                if p[3][1]:
                    parts.append(self.const(name + "/zeros", np.zeros((1, int(p[3][1]), h, w), np.float32)))
                if p[3][0]:
                    parts.insert(0, self.const(name + "/zeros_before", np.zeros((1, int(p[3][0]), h, w), np.float32)))
                self.onnx_nodes.append(helper.make_node("Concat", parts, [name], axis=1))
                self.shape[name] = (c + int(p[3].sum()), h, w)
                self.names[name] = name
            elif op == "ConcatV2":
                parts = [self.src(i) for i in node["input"][:-1]]
                axis = int(np.asarray(self.weight(node["input"][-1])).reshape(-1)[0])
                if axis not in (3, -1):
                    raise ConvertError(f"{self.path}: {name}: only channel concatenation is known, axis {axis}")
                sizes = {self.shape[x][1:] for x in parts}
                if len(sizes) != 1:
                    raise ConvertError(f"{self.path}: {name}: concatenates maps of sizes {sorted(sizes)}")
                self.onnx_nodes.append(helper.make_node("Concat", parts, [name], axis=1))
                self.shape[name] = (sum(self.shape[x][0] for x in parts),) + sizes.pop()
                self.names[name] = name
            elif op == "Sigmoid":
                x = self.src(node["input"][0])
                self.onnx_nodes.append(helper.make_node("Sigmoid", [x], [name]))
                self.shape[name] = self.shape[x]
                self.names[name] = name
            elif op == "Reshape":
                x = self.src(node["input"][0])
                c, h, w = self.shape[x]
                if h != 1 or w != 1:
                    raise ConvertError(f"{self.path}: {name}: reshapes a {h}x{w} map; only 1x1 heads are known")
                self.onnx_nodes.append(helper.make_node("Flatten", [x], [name], axis=1))
                self.shape[name] = (c, 1, 1)
                self.names[name] = name
            elif op == "Identity":
                self.names[name] = self.src(node["input"][0])
                outputs[name] = self.names[name]
            else:
                raise ConvertError(f"{self.path}: op {op} ({name}) is not known to this converter")
        sig = self.signature["outputs"]
        wanted = [("mesh", "output_mesh"), ("face_flag", "output_faceflag"), ("contours", "output_contours")]
        if "output_mesh" not in sig and len(sig) == 1:
            wanted = [("landmarks", next(iter(sig)))]
        graph_outputs = []
        for onnx_name, key in wanted:
            if key not in sig:
                raise ConvertError(f"{self.path}: the signature has no output {key}")
            tf_name = sig[key]["name"].split(":")[0]
            if tf_name not in outputs:
                raise ConvertError(f"{self.path}: output {key} ({tf_name}) is not produced by the graph")
            src = outputs[tf_name]
            c, h, w = self.shape[src]
            if h != 1 or w != 1:
                raise ConvertError(f"{self.path}: output {key} is a {h}x{w} map; only vectors are known")
            if onnx_name == "landmarks":  # the iris model's 1x1 map leaves as a vector, as the mesh's reshapes do
                self.onnx_nodes.append(helper.make_node("Flatten", [src], [src + "/flat"], axis=1))
                src = src + "/flat"
            self.onnx_nodes.append(helper.make_node("Identity", [src], [onnx_name]))
            graph_outputs.append(helper.make_tensor_value_info(onnx_name, TensorProto.FLOAT, [1, c]))
        _, h, w = self.input
        graph = helper.make_graph(self.onnx_nodes, "facemesh" if wanted[0][0] == "mesh" else "landmarks",
                                  [helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 3, h, w])],
                                  graph_outputs, self.initializers)
        model = helper.make_model(graph, producer_name="mbasic tfjs_to_onnx",
                                  opset_imports=[helper.make_opsetid("", 11)])
        onnx.checker.check_model(model)
        return model


def main(argv):
    if len(argv) != 3:
        print("usage: tfjs_to_onnx.py MODEL.json OUT.onnx", file=sys.stderr)
        return 2
    try:
        model = Converter(argv[1]).run()
    except (ConvertError, OSError, ValueError, KeyError, json.JSONDecodeError) as e:
        print(f"tfjs_to_onnx: {e if isinstance(e, ConvertError) else f'{argv[1]}: {type(e).__name__}: {e}'}",
              file=sys.stderr)
        return 1
    tmp = argv[2] + ".part"
    onnx.save(model, tmp)
    os.replace(tmp, argv[2])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
