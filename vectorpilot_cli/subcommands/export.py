"""`vectorpilot export`: a policy into other formats, and other formats into a policy.

`vectorpilot export POLICY.npz --onnx OUT.onnx` writes the policy as ONNX with its self-test
(`learn.onnx_export`), `--tflite OUT.tflite` as TFLite for PX4's mc_nn_control
(`learn.tflite_export`, the optional extra `tflite`); `vectorpilot export --from-sb3 MODEL.zip
--vehicle V --out POLICY.npz` converts a Stable-Baselines3 model (`learn.sb3_policy`), and
`--onnx`/`--tflite` beside it write the converted policy too. Every file written is read back
and checked before it is kept.
"""

from __future__ import annotations

import argparse

from vectorpilot.vehicle import VEHICLES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("policy", nargs="?", metavar="POLICY.npz", help="the policy to export (an .npz policy file)")
    parser.add_argument("--onnx", metavar="OUT.onnx", help="write the policy as ONNX here")
    parser.add_argument("--tflite", metavar="OUT.tflite",
                        help="write the policy as float32 TFLite here (needs the extra 'tflite': litert-torch)")
    parser.add_argument("--from-sb3", metavar="MODEL.zip", help="convert this Stable-Baselines3 model (PPO, A2C, SAC)")
    parser.add_argument("--vehicle", choices=VEHICLES, help="--from-sb3: the vehicle the model flies")
    parser.add_argument("--out", metavar="POLICY.npz", help="--from-sb3: write the converted policy here")


def run(args: argparse.Namespace) -> int:
    from autopilot.control.policy import PolicyError
    from vectorpilot.config import ConfigError

    if bool(args.policy) == bool(args.from_sb3):
        raise ConfigError("give either a POLICY.npz to export or --from-sb3 MODEL.zip to convert")
    if args.from_sb3 and not (args.vehicle and args.out):
        raise ConfigError("--from-sb3 needs --vehicle and --out POLICY.npz")
    if args.policy and not (args.onnx or args.tflite):
        raise ConfigError("say what to export the policy as: --onnx OUT.onnx and/or --tflite OUT.tflite")
    try:
        policy = args.policy
        if args.from_sb3:
            from learn.sb3_policy import convert_sb3

            policy, error = convert_sb3(args.from_sb3, args.vehicle, args.out)
            print(f"{policy}: {args.vehicle} policy from {args.from_sb3}; its actions equal the model's "
                  f"predict(deterministic=True) to {error:.1e} on its check observations")
        if args.onnx:
            from learn.onnx_export import OPSET, export_onnx

            out, error = export_onnx(policy, args.onnx)
            print(f"{out}: ONNX opset {OPSET} of {policy}; self-test passed (onnxruntime within {error:.1e} "
                  f"of the numpy actor on the stored reference)")
        if args.tflite:
            from learn.tflite_export import export_tflite

            out, error = export_tflite(policy, args.tflite)
            print(f"{out}: float32 TFLite of {policy}; the TFLite interpreter's actions are within {error:.1e} "
                  f"of the numpy actor's on the reference observations")
    except PolicyError as exc:
        raise ConfigError(str(exc)) from None
    return 0
