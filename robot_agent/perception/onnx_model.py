"""Loading the perception networks: one onnxruntime session each, on one CPU core."""

from __future__ import annotations

import os
from pathlib import Path

import onnxruntime as ort


def load_session(path: str | os.PathLike, what: str, hint: str = "",
                 error: type[ValueError] = ValueError) -> ort.InferenceSession:
    """A one-thread CPU session of the ONNX model at `path`.

    FileNotFoundError names `what` (and `hint`) when the file is missing; `error` says a file
    that onnxruntime cannot load is not a model (it raises its own untyped errors).
    """
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(f"{what} {file} not found{hint}")
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(file), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001
        raise error(f"{file} is not a loadable ONNX model: {exc}") from None
