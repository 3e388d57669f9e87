"""The FumeBot CNN pilot (the FumeBot paper): everything of it in one place.

- `operator`: the scripted course operator that records key-driving data;
- `driving`, `samples`: recorded drives and the training samples read from them;
- `cnn`: `CNNPilot`, with its networks (`cnn_nets`), inputs and memory models
  (`cnn_inputs`), training loop (`cnn_train`), runtimes (torch, int8, ONNX Runtime:
  `cnn_runtime`) and checkpoint files (`cnn_io`);
- `metrics`: what `visavoid train cnn` reports (accuracy per key, the confusion matrix,
  the previous-key baseline, the errors near key switches, the int8 and ONNX accuracy);
- `policy`: the `cnn` policy and its typed config; `ray_memory` and `guards`: what it
  remembers of what left the view, and the rules that read it.

The key and motion vocabulary that the robot side shares lives in
`visavoid.robot.fumebot_keys`, without MuJoCo or torch.
"""
