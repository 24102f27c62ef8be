"""Writes a copy of an ONNX model with intermediate tensors as graph outputs.

    /usr/bin/python3 onnx_add_output.py IN.onnx TENSOR OUT.onnx            (bench/ort_compare.sh)
    /usr/bin/python3 onnx_add_output.py --keep IN.onnx TENSOR... OUT.onnx  (ort_reference.js)

Without --keep the requested tensors are the only outputs and the batch dimension is made free,
so that ONNX Runtime computes batches only up to the layer vprfilter describes. With --keep the
model's own outputs and input shapes stay, and the tensors are added after them.
Needs Debian's python3-onnx.
"""
import sys

import onnx


def main():
    args = sys.argv[1:]
    keep = "--keep" in args
    args = [a for a in args if a != "--keep"]
    if len(args) < 3:
        sys.exit(__doc__)
    source, tensors, target = args[0], args[1:-1], args[-1]
    model = onnx.load(source)
    produced = {name for node in model.graph.node for name in node.output}
    for tensor in tensors:
        if tensor not in produced:
            sys.exit("{}: no node produces tensor {!r}".format(source, tensor))
    if keep:
        present = {o.name for o in model.graph.output}
        types = {v.name: v.type.tensor_type.elem_type for v in model.graph.value_info}
        for tensor in tensors:
            if tensor not in present:
                model.graph.output.append(onnx.helper.make_tensor_value_info(
                    tensor, types.get(tensor, onnx.TensorProto.FLOAT), None))
        onnx.save(model, target)
        return
    # Only the requested tensors as outputs: ORT then prunes the nodes after them, as we do.
    del model.graph.output[:]
    for tensor in tensors:
        model.graph.output.append(onnx.helper.make_tensor_value_info(tensor,
                                                                     onnx.TensorProto.FLOAT, None))
    # A free batch dimension; the stored intermediate shapes (batch 1) would contradict it.
    for graph_input in model.graph.input:
        dims = graph_input.type.tensor_type.shape.dim
        if dims:
            dims[0].ClearField("dim_value")
            dims[0].dim_param = "N"
    del model.graph.value_info[:]
    onnx.save(model, target)


if __name__ == "__main__":
    main()
