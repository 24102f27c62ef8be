"""Writes a copy of an ONNX model whose only graph output is an intermediate tensor and whose
batch dimension is free, so that ONNX Runtime computes batches up to the layer vprfilter describes
(bench/ort_compare.sh).

    /usr/bin/python3 onnx_add_output.py IN.onnx TENSOR OUT.onnx   (Debian python3-onnx)
"""
import sys

import onnx


def main():
    source, tensor, target = sys.argv[1:4]
    model = onnx.load(source)
    produced = {name for node in model.graph.node for name in node.output}
    if tensor not in produced:
        sys.exit("{}: no node produces tensor {!r}".format(source, tensor))
    # Only the requested tensor as output: ORT then prunes the nodes after it, as we do.
    del model.graph.output[:]
    model.graph.output.append(onnx.helper.make_tensor_value_info(tensor, onnx.TensorProto.FLOAT,
                                                                 None))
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
