"""`fabricdiffusion train texture|print|pbr|delight --data DIR --out RUN [--resume]`: train a compact model."""

from __future__ import annotations

import argparse
import json


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the compact texture normaliser, print model, PBR estimator or delighting network",
                       description="Train on shards built by `fabricdiffusion synth`. Multi-process: "
                                   "torchrun --nproc_per_node N -m app.cli train ...")
    p.add_argument("kind", choices=("texture", "print", "pbr", "delight"),
                   help="delight trains on texture pairs built with `synth --passes albedo`")
    p.add_argument("--data", required=True, help="a training folder built by `fabricdiffusion synth`")
    p.add_argument("--out", required=True, help="run folder (checkpoints, logs, sample sheets, weights)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out exactly where it stopped")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=2e-4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-minutes", type=float, help="stop and checkpoint after this much wall time")
    p.add_argument("--checkpoint-every", type=int, default=100)
    p.add_argument("--sample-every", type=int, default=250)
    p.add_argument("--sample-guidance", type=float, default=1.5,
                   help="image guidance of the sample sheets (1.5: the released recipe; 1: off)")
    p.add_argument("--log-every", type=int, default=10)
    p.add_argument("--no-bf16", action="store_true", help="train in fp32 (it does anyway where bf16 is emulated)")
    p.add_argument("--no-base-cache", action="store_true",
                   help="keep the analytic bases of residual-on-analytic models in memory only, not beside "
                        "the shards (DATA/analytic_bases, about 3 GB per 8000 pairs)")
    p.add_argument("--init-from", help="start from another run's weights (folder or .safetensors), e.g. the "
                                        "print model from the texture normaliser")
    p.add_argument("--align-targets", action="store_true",
                   help="texture: roll each flat target to the crop's phase (a tile has no origin); print: warp "
                        "each target into the crop's frame (pairs built with the target-to-crop map)")
    p.add_argument("--ship", metavar="MODELS_DIR",
                   help="do not train: copy the run's EMA weights (fp16) and model card into MODELS_DIR "
                        "(assets/models for the product)")
    p.add_argument("--metrics", metavar="EVAL_JSON", nargs="+",
                   help="with --ship: scores from `fabricdiffusion eval --json` to record in the model card (one "
                        "file, or several: a list, e.g. the dev set's and the synthetic test split's)")
    p.add_argument("--data-licence", metavar="TEXT",
                   help="with --ship: the licence of the training data, recorded in the model card")
    p.add_argument("--model", default="{}", help='model config overrides as JSON, e.g. \'{"block_out_channels": [32, 64, 64]}\'')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from inference.compact.training import TrainConfig, ship, train
    if args.ship:
        from inference.compact.weights import NAMES
        metrics = []
        for name in args.metrics or []:
            try:
                metrics.append(json.loads(open(name).read()))
            except (OSError, json.JSONDecodeError) as exc:
                raise ValueError(f"--metrics {name}: not a readable eval JSON ({exc})")
        metrics = (metrics[0] if len(metrics) == 1 else metrics) or None
        path = ship(args.out, args.ship, NAMES[args.kind], metrics=metrics, data_licence=args.data_licence)
        print(f"shipped {path} ({path.stat().st_size / 1e6:.1f} MB) with its model card")
        return 0
    try:
        model = json.loads(args.model)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--model is not valid JSON ({exc})")
    cfg = TrainConfig(kind=args.kind, steps=args.steps, batch_size=args.batch_size, lr=args.lr, seed=args.seed,
                      max_minutes=args.max_minutes, checkpoint_every=args.checkpoint_every,
                      sample_every=args.sample_every, sample_guidance=args.sample_guidance,
                      log_every=args.log_every, bf16=not args.no_bf16,
                      model=model, init_from=args.init_from,
                      align_targets=args.align_targets, base_cache_on_disk=not args.no_base_cache)
    result = train(cfg, args.data, args.out, resume=args.resume, print_fn=lambda m: print(m, flush=True))
    print(f"trained to step {result['step']}; weights and model card in {result['run']}")
    return 0
