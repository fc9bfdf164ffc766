#!/usr/bin/python3
"""Make an Ultralytics YOLOv8-seg ONNX export loadable by OpenCV 4.6 DNN.

OpenCV 4.6 cannot broadcast the [1, N] stride constant of the box-decode
multiply (Mul(boxes[1,4,N], strides[1,N])) and fails in forward()
("shape_utils.hpp ... total"). This tool expands every such constant to the
full [1, k, N] shape and checks the two outputs (output0 1x116xN, output1
1x32xPxP). Export the model with opset=12, simplify=True, dynamic=False first.

    export_model.py in.onnx out.onnx
    export_model.py --self-test DIR   # builds a small graph with the pattern, fixes it
"""
import argparse
import os
import sys

import numpy as np

try:
    import onnx
    from onnx import helper, numpy_helper, shape_inference, TensorProto
except ImportError:
    sys.exit("export_model: error: python3-onnx is missing (apt-get install python3-onnx)")


def shapes_of(model):
    inferred = shape_inference.infer_shapes(model)
    shapes = {}
    for vi in list(inferred.graph.value_info) + list(inferred.graph.input) + list(inferred.graph.output):
        dims = [d.dim_value if d.HasField("dim_value") else -1 for d in vi.type.tensor_type.shape.dim]
        shapes[vi.name] = dims
    for init in inferred.graph.initializer:
        shapes[init.name] = list(init.dims)
    return shapes


def expand_broadcast_constants(model):
    shapes = shapes_of(model)
    inits = {i.name: i for i in model.graph.initializer}
    constants = {}
    for node in model.graph.node:
        if node.op_type == "Constant":
            for attr in node.attribute:
                if attr.name == "value":
                    constants[node.output[0]] = attr
    fixed = 0
    for node in model.graph.node:
        if node.op_type != "Mul" or len(node.input) != 2:
            continue
        for k in (0, 1):
            name, other = node.input[k], node.input[1 - k]
            target = shapes.get(other)
            if name in inits:
                arr = numpy_helper.to_array(inits[name])
            elif name in constants:
                arr = numpy_helper.to_array(constants[name].t)
            else:
                continue
            if arr.ndim != 2 or arr.shape[0] != 1 or not target or len(target) != 3:
                continue
            if target[0] != 1 or target[2] != arr.shape[1] or target[1] <= 1:
                continue
            full = np.ascontiguousarray(np.broadcast_to(arr[:, None, :], (1, target[1], arr.shape[1]))).astype(arr.dtype)
            tensor = numpy_helper.from_array(full, name)
            if name in inits:
                inits[name].CopyFrom(tensor)
            else:
                constants[name].t.CopyFrom(tensor)
            fixed += 1
    return fixed


def check_outputs(model, require_yolo=True):
    shapes = shapes_of(model)
    names = [o.name for o in model.graph.output]
    if not require_yolo:
        return
    if "output0" not in names or "output1" not in names:
        raise ValueError("outputs are %s, expected output0 and output1 of a YOLOv8-seg export" % names)
    o0, o1 = shapes.get("output0"), shapes.get("output1")
    if not o0 or len(o0) != 3 or o0[1] != 116:
        raise ValueError("output0 has shape %s, expected 1x116xN (4 box + 80 classes + 32 mask coefficients)" % o0)
    if not o1 or len(o1) != 4 or o1[1] != 32 or o1[2] != o1[3]:
        raise ValueError("output1 has shape %s, expected 1x32xPxP (mask prototypes)" % o1)


def convert(src, dst, require_yolo=True):
    model = onnx.load(src)
    fixed = expand_broadcast_constants(model)
    check_outputs(model, require_yolo)
    try:
        onnx.checker.check_model(model)
    except Exception as e:  # e.g. an IR version newer than Debian's onnx knows
        print("export_model: warning: onnx checker skipped: %s" % str(e).splitlines()[0], file=sys.stderr)
    tmp = dst + ".tmp"
    onnx.save(model, tmp)
    os.replace(tmp, dst)
    return fixed


def self_test(folder):
    """A graph with the export's pattern, 4-D inputs as OpenCV DNN expects:
    output0 = Concat(Mul(Reshape(a)[1,4,N], stride[1,N]), Reshape(b)[1,112,N]),
    output1 = Sigmoid(p)[1,32,16,16]."""
    os.makedirs(folder, exist_ok=True)
    n = 84
    stride = (np.arange(n, dtype=np.float32) % 3 + 1)[None, :] * 8.0
    const = lambda name, arr: helper.make_node("Constant", [], [name], value=numpy_helper.from_array(arr, name))
    nodes = [
        const("shape_a", np.array([1, 4, n], np.int64)),
        const("shape_b", np.array([1, 112, n], np.int64)),
        const("stride", stride),
        helper.make_node("Reshape", ["a", "shape_a"], ["boxes_raw"]),
        helper.make_node("Reshape", ["b", "shape_b"], ["rest"]),
        helper.make_node("Mul", ["boxes_raw", "stride"], ["boxes"]),
        helper.make_node("Concat", ["boxes", "rest"], ["output0"], axis=1),
        helper.make_node("Sigmoid", ["p"], ["output1"]),
    ]
    graph = helper.make_graph(
        nodes, "yolo_pattern",
        [helper.make_tensor_value_info("a", TensorProto.FLOAT, [1, 4, 1, n]),
         helper.make_tensor_value_info("b", TensorProto.FLOAT, [1, 112, 1, n]),
         helper.make_tensor_value_info("p", TensorProto.FLOAT, [1, 32, 16, 16])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 116, n]),
         helper.make_tensor_value_info("output1", TensorProto.FLOAT, [1, 32, 16, 16])])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 12)])
    model.ir_version = 7
    src, dst = os.path.join(folder, "pattern.onnx"), os.path.join(folder, "pattern_fixed.onnx")
    onnx.save(model, src)
    fixed = convert(src, dst)
    out = onnx.load(dst)
    consts = {nd.output[0]: numpy_helper.to_array(nd.attribute[0].t) for nd in out.graph.node if nd.op_type == "Constant"}
    assert fixed == 1, "expected one constant to expand, got %d" % fixed
    assert consts["stride"].shape == (1, 4, n), consts["stride"].shape
    assert np.array_equal(consts["stride"][0, 3], stride[0]), "values changed"
    print("self-test: %s -> %s, stride constant %s -> %s" % (src, dst, stride.shape, consts["stride"].shape))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input", nargs="?")
    ap.add_argument("output", nargs="?")
    ap.add_argument("--self-test", metavar="DIR")
    a = ap.parse_args()
    try:
        if a.self_test:
            self_test(a.self_test)
            return 0
        if not a.input or not a.output:
            ap.error("need in.onnx and out.onnx")
        if not os.path.isfile(a.input):
            raise ValueError("model not found: %s" % a.input)
        fixed = convert(a.input, a.output)
        print("wrote %s: %d broadcast constant(s) expanded; outputs checked" % (a.output, fixed))
        return 0
    except Exception as e:  # one line, non-zero exit
        print("export_model: error: %s" % e, file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
